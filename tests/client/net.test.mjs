// Requests, the backoff and localStorage (study/web/client/net.js, storage.js) without a browser.

import assert from "node:assert/strict";
import { afterEach, beforeEach, describe, test } from "node:test";

import { Backoff, getJSON, persistently, postJSON, waitOrOnline } from "../../study/web/client/net.js";
import { jsonStore } from "../../study/web/client/storage.js";
import { FakeServer, FakeStorage, fakeClock, offline, QuietLog, response, settle } from "./fakes.mjs";

let clock;
beforeEach(() => {
  clock = fakeClock();
});
afterEach(() => clock.reset());

describe("the backoff", () => {
  test("waits 1 s, doubling to 15 s, and starts over on reset", () => {
    const b = new Backoff();
    assert.deepEqual(Array.from({ length: 7 }, () => b.next()), [1000, 2000, 4000, 8000, 15000, 15000, 15000]);
    b.reset();
    assert.equal(b.next(), 1000);
  });

  test("a wait ends early on the online event", async () => {
    const events = new EventTarget();
    let woke = false;
    waitOrOnline(15000, events).then(() => {
      woke = true;
    });
    await clock.advance(100);
    assert.equal(woke, false);
    events.dispatchEvent(new Event("online"));
    await settle();
    assert.equal(woke, true);
  });
});

describe("persistently", () => {
  test("retries a request without an answer or with a 5xx, with the backoff's waits", async () => {
    const answers = [offline, () => response(500), () => response(502, "<html>"), offline,
                     () => response(200, { a: 1 })];
    const server = new FakeServer(() => answers.shift()());
    const events = new EventTarget();
    let retries = 0;
    let answered = null;
    let result = null;
    persistently(() => postJSON("/api/sessions", "{}", { fetch: server.fetch }), {
      events,
      onRetry: () => retries++,
      onAnswer: (retried) => {
        answered = retried;
      },
    }).then((r) => {
      result = r;
    });
    await settle();
    for (const wait of [1000, 2000, 4000, 8000]) await clock.advance(wait);
    assert.deepEqual(server.calls.map((c) => c.at), [0, 1000, 3000, 7000, 15000]);
    assert.equal(retries, 4);
    assert.equal(answered, true);
    assert.deepEqual(result, { status: 200, ok: true, json: { a: 1 } });
  });

  for (const [status, json] of [[400, { error: "bad" }], [404, null], [409, { error: "declined" }],
                                [503, { error: "full", message: "This study is full." }]]) {
    test(`returns a ${status}${json && json.error === "full" ? " full" : ""} at once: retrying cannot change it`,
      async () => {
        const server = new FakeServer(() => response(status, json === null ? undefined : json));
        let result = null;
        let retries = 0;
        persistently(() => postJSON("/x", "{}", { fetch: server.fetch }), { events: new EventTarget(),
                                                                               onRetry: () => retries++ })
          .then((r) => {
            result = r;
          });
        await settle();
        assert.deepEqual(result, { status, ok: false, json });
        assert.equal(retries, 0);
        assert.equal(server.calls.length, 1);
      });
  }

  test("a 503 that is not 'full' is retried; the online event cuts the wait short", async () => {
    const answers = [() => response(503, { error: "busy" }), () => response(200, {})];
    const server = new FakeServer(() => answers.shift()());
    const events = new EventTarget();
    let result = null;
    persistently(() => getJSON("/api/study", { fetch: server.fetch }), { events }).then((r) => {
      result = r;
    });
    await settle();
    await clock.advance(500);
    events.dispatchEvent(new Event("online"));
    await settle();
    assert.deepEqual(server.calls.map((c) => c.at), [0, 500]);
    assert.deepEqual(result, { status: 200, ok: true, json: {} });
  });
});

describe("postJSON", () => {
  test("sends JSON with the write key, no caching, and the keepalive asked for", async () => {
    const server = new FakeServer(() => response(201, { stored: [1] }));
    const res = await postJSON("/p", '{"a":1}', { writeKey: "k", keepalive: true, fetch: server.fetch });
    assert.deepEqual(res, { status: 201, ok: true, json: { stored: [1] } });
    const c = server.calls[0];
    assert.deepEqual(c.headers, { "Content-Type": "application/json", "X-Write-Key": "k" });
    assert.equal(c.body, '{"a":1}');
    assert.deepEqual([c.method, c.keepalive, c.cache, c.credentials], ["POST", true, "no-store", "same-origin"]);
    await postJSON("/p", "{}", { fetch: server.fetch });
    assert.deepEqual(server.calls[1].headers, { "Content-Type": "application/json" });
    assert.equal(server.calls[1].keepalive, false);
  });

  test("an answer that is not JSON has json null; no answer rejects", async () => {
    const res = await postJSON("/p", "{}", { fetch: new FakeServer(() => response(502, "<html>")).fetch });
    assert.deepEqual(res, { status: 502, ok: false, json: null });
    await assert.rejects(postJSON("/p", "{}", { fetch: new FakeServer(offline).fetch }), TypeError);
  });
});

describe("the JSON store", () => {
  test("values go to localStorage as JSON", () => {
    const storage = new FakeStorage();
    const store = jsonStore(() => storage);
    store.set("k", { a: [1, 2] });
    assert.equal(storage.getItem("k"), '{"a":[1,2]}');
    assert.deepEqual(jsonStore(() => storage).get("k"), { a: [1, 2] }, "another page's store reads it");
    assert.equal(store.get("missing"), null);
  });

  test("where localStorage throws, values are kept in memory", () => {
    const log = new QuietLog();
    const store = jsonStore(() => {
      throw new Error("SecurityError: localStorage is not available");
    }, log);
    store.set("k", [1]);
    assert.deepEqual(store.get("k"), [1]);
    assert.equal(store.get("other"), null);
    assert.equal(log.warnings.length, 1);
  });
});
