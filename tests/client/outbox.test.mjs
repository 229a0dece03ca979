// The outbox (study/web/client/outbox.js) without a browser: a fake fetch, fake timers, a fake localStorage.

import assert from "node:assert/strict";
import { afterEach, beforeEach, describe, test } from "node:test";

import { BATCH, BODY_MAX, KEEPALIVE_MAX, Outbox } from "../../study/web/client/outbox.js";
import { jsonStore } from "../../study/web/client/storage.js";
import { acknowledgeAll, FakeServer, FakeStorage, fakeClock, offline, QuietLog, record, response, settle }
  from "./fakes.mjs";

const KEY = "facsim:s1:outbox:sess-1";
const ACKED = "facsim:s1:acked:sess-1";
const REJECTED = "facsim:s1:rejected:sess-1";

let clock;
beforeEach(() => {
  clock = fakeClock();
});
afterEach(() => clock.reset());

/** An outbox for study s1, session sess-1, over `storage`, sending to `server`. */
function outboxOf(server, storage = new FakeStorage(), extra = {}) {
  const log = new QuietLog();
  const box = new Outbox({ study: "s1", session: "sess-1", writeKey: "key-1", store: jsonStore(() => storage, log),
                           fetch: server.fetch, log, ...extra });
  return { box, storage, log };
}

/** `n` records of about `bytes` bytes each, for nodes from `first` on. */
function records(n, bytes = 0, first = 1) {
  return Array.from({ length: n }, (_, i) => record(first + i, { free_text: "x".repeat(bytes), rt: 1 }));
}

describe("sending and acknowledgement", () => {
  test("a record is in localStorage before its request goes out, and leaves once acknowledged", async () => {
    const storage = new FakeStorage();
    const seen = [];
    const server = new FakeServer((req) => {
      seen.push(storage.json(KEY)); // what the browser kept when the request left
      return acknowledgeAll(req);
    });
    const { box } = outboxOf(server, storage);
    box.add(record(3));
    assert.equal(server.calls.length, 1, "sent at once");
    await settle();
    assert.deepEqual(seen, [[record(3)]]);
    const call = server.calls[0];
    assert.equal(call.url, "/api/sessions/sess-1/records");
    assert.equal(call.method, "POST");
    assert.equal(call.headers["X-Write-Key"], "key-1");
    assert.equal(call.headers["Content-Type"], "application/json");
    assert.deepEqual(call.records, [record(3)]);
    assert.deepEqual(box.items, []);
    assert.deepEqual(storage.json(KEY), []);
    assert.deepEqual(storage.json(ACKED), { 3: record(3) }, "a copy of the acknowledged record is kept");
    assert.deepEqual(box.acknowledged, [3]);
  });

  test("only the records the server's stored list names leave the outbox", async () => {
    const storage = new FakeStorage();
    let first = true;
    const server = new FakeServer((req) => {
      if (!first) return acknowledgeAll(req);
      first = false;
      return response(200, { stored: [1, 3], remaining: 2 }); // 2 and 4 not (yet) durable
    });
    storage.setItem(KEY, JSON.stringify(records(4)));
    const { box } = outboxOf(server, storage);
    box.send();
    await settle();
    assert.deepEqual(server.batches(), [[1, 2, 3, 4], [2, 4]], "the rest is sent again at once");
    assert.deepEqual(box.acknowledged, [1, 3, 2, 4]);
    assert.deepEqual(box.items, []);
    assert.deepEqual(Object.keys(storage.json(ACKED)).map(Number), [1, 2, 3, 4]);
  });

  test("records stay in localStorage until acknowledged, through a partial acknowledgement", async () => {
    const storage = new FakeStorage();
    const answers = [response(200, { stored: [1], remaining: 1 })];
    const server = new FakeServer(() => answers.shift() || offline()); // the resend of node 2 gets no answer
    storage.setItem(KEY, JSON.stringify(records(2)));
    const { box } = outboxOf(server, storage);
    box.send();
    await settle();
    assert.deepEqual(server.batches(), [[1, 2], [2]]);
    assert.deepEqual(storage.json(KEY), [records(2)[1]]);
    assert.deepEqual(box.items, [records(2)[1]]);
  });

  test("an answer without a stored list acknowledges nothing and is retried", async () => {
    const answers = [response(200, { ok: true }), response(200, "not json"), response(200)];
    const server = new FakeServer((req) => answers.shift() || acknowledgeAll(req));
    const { box, storage } = outboxOf(server);
    box.add(record(1));
    await settle();
    assert.deepEqual(box.items, [record(1)]);
    assert.deepEqual(storage.json(KEY), [record(1)]);
    await clock.advance(1000);
    await clock.advance(2000);
    assert.deepEqual(box.items, [record(1)]);
    await clock.advance(4000);
    assert.deepEqual(box.items, []);
    assert.equal(server.calls.length, 4);
  });

  test("a node is answered once: the first record stands", async () => {
    const server = new FakeServer(offline);
    const { box, storage } = outboxOf(server);
    box.add(record(5, { rt: 1 }));
    box.add(record(5, { rt: 2 }));
    await settle();
    assert.deepEqual(storage.json(KEY), [record(5, { rt: 1 })]);
  });

  test("drained() resolves only when nothing waits and nothing is in flight", async () => {
    let up = false;
    const server = new FakeServer((req) => (up ? acknowledgeAll(req) : offline()));
    const { box } = outboxOf(server);
    let drained = false;
    assert.equal(await Promise.race([box.drained().then(() => "empty"), settle().then(() => "waiting")]), "empty");
    box.add(record(1));
    box.drained().then(() => {
      drained = true;
    });
    await clock.advance(1000);
    await clock.advance(2000);
    assert.equal(drained, false);
    up = true;
    await clock.advance(4000);
    assert.equal(drained, true);
  });

  test("requeue sends an acknowledged record again (a 409 'missing' at completion)", async () => {
    const server = new FakeServer();
    const { box } = outboxOf(server);
    box.add(record(7));
    await settle();
    assert.equal(box.requeue([7, 8]), 1, "node 8 was never acknowledged here");
    await settle();
    assert.deepEqual(server.batches(), [[7], [7]]);
    assert.deepEqual(box.items, []);
  });
});

describe("retries", () => {
  test("a send without an answer is retried after 1 s, doubling to 15 s", async () => {
    const server = new FakeServer(offline);
    const { box, storage } = outboxOf(server);
    box.add(record(1));
    await settle();
    for (const wait of [1000, 2000, 4000, 8000, 15000, 15000, 15000]) {
      const n = server.calls.length;
      await clock.advance(wait - 1);
      assert.equal(server.calls.length, n, `not before ${wait} ms`);
      await clock.advance(1);
      assert.equal(server.calls.length, n + 1, `after ${wait} ms`);
    }
    assert.deepEqual(server.calls.map((c) => c.at), [0, 1000, 3000, 7000, 15000, 30000, 45000, 60000]);
    assert.equal(box.failures, 8);
    assert.deepEqual(storage.json(KEY), [record(1)], "kept throughout");
  });

  for (const status of [500, 502, 503, 401, 404, 408, 429]) {
    test(`a ${status} is retried, not set aside`, async () => {
      let fail = 2;
      const server = new FakeServer((req) => (fail-- > 0 ? response(status, { error: "no" }) : acknowledgeAll(req)));
      const { box } = outboxOf(server);
      box.add(record(1));
      await settle();
      await clock.advance(1000);
      assert.equal(server.calls.length, 2);
      await clock.advance(2000);
      assert.equal(server.calls.length, 3);
      assert.deepEqual(box.items, []);
      assert.deepEqual(box.rejected, []);
      assert.deepEqual(box.acknowledged, [1]);
    });
  }

  test("an acknowledgement resets the backoff: the next failure waits 1 s again", async () => {
    let up = false;
    const server = new FakeServer((req) => (up ? acknowledgeAll(req) : offline()));
    const { box } = outboxOf(server);
    box.add(record(1));
    await settle();
    await clock.advance(1000);
    await clock.advance(2000);
    up = true;
    await clock.advance(4000);
    assert.deepEqual(box.items, []);
    assert.equal(box.failures, 0);
    up = false;
    box.add(record(2));
    await settle();
    const n = server.calls.length;
    await clock.advance(1000);
    assert.equal(server.calls.length, n + 1);
  });

  test("the online event sends at once and restarts the backoff", async () => {
    let up = false;
    const server = new FakeServer((req) => (up ? acknowledgeAll(req) : offline()));
    const events = new EventTarget();
    let changes = 0;
    const { box } = outboxOf(server, new FakeStorage(), { onChange: () => changes++ });
    box.listen(events);
    box.add(record(1));
    await settle();
    await clock.advance(1000);
    await clock.advance(2000);
    await clock.advance(4000); // the next try would be 8 s away
    assert.equal(server.calls.length, 4);
    events.dispatchEvent(new Event("online"));
    await settle();
    assert.equal(server.calls.length, 5, "sent on the event, not 8 s later");
    assert.equal(server.calls[4].at, 7000);
    await clock.advance(1000);
    assert.equal(server.calls.length, 6, "the wait after that is 1 s again");
    up = true;
    events.dispatchEvent(new Event("online"));
    await settle();
    assert.deepEqual(box.items, []);
    assert.ok(changes > 0, "the status line is told");
  });

  test("a 403 asks for the session's key again, then resends with the new key", async () => {
    const server = new FakeServer((req) =>
      req.headers["X-Write-Key"] === "key-2" ? acknowledgeAll(req) : response(403, { error: "wrong write key" }));
    const { box } = outboxOf(server);
    const asked = [];
    box.onAuthError = async (status) => {
      asked.push(status);
      box.writeKey = "key-2";
    };
    box.add(record(1));
    await settle();
    assert.deepEqual(asked, [403]);
    assert.deepEqual(box.items, [record(1)]);
    await clock.advance(1000);
    assert.deepEqual(server.calls.map((c) => c.headers["X-Write-Key"]), ["key-1", "key-2"]);
    assert.deepEqual(box.items, []);
  });
});

describe("refused records", () => {
  for (const status of [400, 409, 413, 422]) {
    test(`a ${status} sets the refused record aside and the others are stored`, async () => {
      const storage = new FakeStorage();
      const server = new FakeServer((req) =>
        req.records.some((r) => r.node === 2) ? response(status, { error: "refused" }) : acknowledgeAll(req));
      storage.setItem(KEY, JSON.stringify(records(4)));
      const { box, log } = outboxOf(server, storage);
      box.send();
      await settle();
      // the whole batch first, then one record at a time to find the one refused
      assert.deepEqual(server.batches(), [[1, 2, 3, 4], [1], [2], [3], [4]]);
      assert.deepEqual(box.items, []);
      assert.deepEqual(box.acknowledged, [1, 3, 4]);
      assert.equal(box.rejected.length, 1);
      assert.deepEqual(box.rejected[0], { record: records(4)[1], status, response: { error: "refused" } });
      assert.deepEqual(storage.json(REJECTED), box.rejected, "kept across page loads");
      assert.equal(log.errors.length, 1);
      assert.equal(box.oneByOne, false, "batches again once the outbox is empty");
      await clock.advance(60000);
      assert.equal(server.calls.length, 5, "never retried");
      box.add(record(5));
      box.add(record(6));
      await settle();
      assert.deepEqual(server.batches().slice(5), [[5], [6]]);
    });
  }

  test("records set aside on an earlier page load are still reported", async () => {
    const storage = new FakeStorage();
    const server = new FakeServer(() => response(422, { error: "refused" }));
    outboxOf(server, storage).box.add(record(1));
    await settle();
    const again = outboxOf(new FakeServer(), storage).box;
    assert.equal(again.rejected.length, 1);
    assert.equal(again.rejected[0].record.node, 1);
  });
});

describe("resend after reload", () => {
  test("a new outbox over the same storage sends what the last page left and what it adds", async () => {
    const storage = new FakeStorage();
    const down = new FakeServer(offline);
    const first = outboxOf(down, storage).box;
    first.add(record(1));
    first.add(record(2));
    await settle();
    assert.deepEqual(storage.json(KEY), [record(1), record(2)]);

    const server = new FakeServer();
    const again = outboxOf(server, storage).box; // the next page load
    assert.deepEqual(again.items, [record(1), record(2)]);
    again.send();
    await settle();
    assert.deepEqual(server.batches(), [[1, 2]]);
    assert.deepEqual(storage.json(KEY), []);
    again.add(record(3));
    await settle();
    assert.deepEqual(server.batches(), [[1, 2], [3]]);
    assert.deepEqual(Object.keys(storage.json(ACKED)).map(Number), [1, 2, 3]);
  });

  test("another session's outbox is kept apart", async () => {
    const storage = new FakeStorage();
    outboxOf(new FakeServer(offline), storage).box.add(record(1));
    await settle();
    const log = new QuietLog();
    const other = new Outbox({ study: "s1", session: "sess-2", writeKey: "k", store: jsonStore(() => storage, log),
                               fetch: new FakeServer().fetch, log });
    assert.deepEqual(other.items, []);
    assert.equal(other.url, "/api/sessions/sess-2/records");
  });

  test("without localStorage the outbox keeps its records in memory and still sends them", async () => {
    const storage = new FakeStorage();
    storage.broken = true;
    let up = false;
    const server = new FakeServer((req) => (up ? acknowledgeAll(req) : offline()));
    const { box, log } = outboxOf(server, storage);
    box.add(record(1));
    await settle();
    assert.ok(log.warnings.length > 0, "the page says so");
    up = true;
    await clock.advance(1000);
    assert.deepEqual(box.items, []);
    assert.deepEqual(box.acknowledged, [1]);
  });
});

describe("batches", () => {
  test(`at most ${BATCH} records go in one request`, async () => {
    const storage = new FakeStorage();
    storage.setItem(KEY, JSON.stringify(records(120)));
    const server = new FakeServer();
    const { box } = outboxOf(server, storage);
    box.send();
    await settle();
    assert.deepEqual(server.calls.map((c) => c.records.length), [50, 50, 20]);
    assert.deepEqual(server.batches().flat(), records(120).map((r) => r.node), "in order, each once");
    assert.deepEqual(box.items, []);
  });

  test("records added while a request is in flight go in the next one", async () => {
    let release;
    const server = new FakeServer((req) =>
      req.records[0].node === 1 ? new Promise((resolve) => (release = () => resolve(acknowledgeAll(req))))
        : acknowledgeAll(req));
    const { box } = outboxOf(server);
    box.add(record(1));
    for (const r of records(3, 0, 2)) box.add(r);
    await settle();
    assert.equal(server.calls.length, 1, "one request in flight at a time");
    release();
    await settle();
    assert.deepEqual(server.batches(), [[1], [2, 3, 4]]);
  });

  test(`a batch over ${BODY_MAX} bytes is halved until it fits`, async () => {
    const storage = new FakeStorage();
    storage.setItem(KEY, JSON.stringify(records(10, 40000))); // 10 x 40 kB: 400 kB
    const server = new FakeServer();
    const { box } = outboxOf(server, storage);
    box.send();
    await settle();
    assert.deepEqual(server.calls.map((c) => c.records.length), [5, 5]);
    for (const c of server.calls) assert.ok(c.bytes <= BODY_MAX && c.bytes > 5 * 40000, c.bytes);
    assert.deepEqual(box.items, []);
  });

  test(`keepalive only for bodies of at most ${KEEPALIVE_MAX} bytes`, async () => {
    // the body is {"records":[...]}: find the text length that makes one record's body exactly the limit
    const overhead = JSON.stringify({ records: [record(1, { free_text: "", rt: 1 })] }).length;
    const storage = new FakeStorage();
    const server = new FakeServer();
    const { box } = outboxOf(server, storage);
    box.add(record(1, { free_text: "x".repeat(KEEPALIVE_MAX - overhead), rt: 1 }));
    await settle();
    box.add(record(2, { free_text: "x".repeat(KEEPALIVE_MAX - overhead + 1), rt: 1 }));
    await settle();
    box.add(record(3));
    await settle();
    assert.deepEqual(server.calls.slice(0, 2).map((c) => c.bytes), [KEEPALIVE_MAX, KEEPALIVE_MAX + 1]);
    assert.deepEqual(server.calls.map((c) => c.keepalive), [true, false, true]);
    for (const c of server.calls) assert.equal(c.cache, "no-store");
  });
});

describe("withdrawal", () => {
  test("discard forgets every record kept (sent or not) and nothing is kept or sent afterwards", async () => {
    const storage = new FakeStorage();
    const server = new FakeServer(acknowledgeAll);
    const { box } = outboxOf(server, storage);
    box.add(record(1));
    await settle();
    storage.setItem(KEY, JSON.stringify(records(2, 0, 2)));
    const again = outboxOf(server, storage).box;
    again.discard();
    assert.deepEqual(again.items, []);
    assert.deepEqual(storage.json(KEY), []);
    assert.deepEqual(storage.json(ACKED), {}, "the acknowledged copies go too");
    again.add(record(9));
    await again.drained();
    await clock.advance(60000);
    assert.deepEqual(server.batches(), [[1]], "nothing sent after the discard");
  });

  test("a request in flight when the outbox is discarded leaves nothing behind when it is answered", async () => {
    const storage = new FakeStorage();
    let release;
    const server = new FakeServer((req) => new Promise((resolve) => {
      release = () => resolve(acknowledgeAll(req));
    }));
    const { box } = outboxOf(server, storage);
    box.add(record(1));
    await settle();
    box.discard();
    release();
    await settle();
    assert.deepEqual(storage.json(ACKED), {});
    assert.deepEqual(storage.json(KEY), []);
    assert.deepEqual(box.acknowledged, []);
  });

  test("a 410 (the session was withdrawn or deleted) discards the outbox and calls onGone, never retried", async () => {
    const storage = new FakeStorage();
    const server = new FakeServer(() => response(410, { error: "withdrawn", status: "deleted" }));
    const { box } = outboxOf(server, storage);
    const gone = [];
    box.onGone = (json) => gone.push(json);
    box.add(record(1));
    box.add(record(2));
    await settle();
    await clock.advance(60000);
    assert.equal(server.calls.length, 1);
    assert.deepEqual(gone, [{ error: "withdrawn", status: "deleted" }]);
    assert.deepEqual(box.items, []);
    assert.deepEqual(storage.json(KEY), []);
  });
});
