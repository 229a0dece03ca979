// The withdrawal's request and page (study/web/client/withdraw.js) without a browser: a fake fetch, fake timers.

import assert from "node:assert/strict";
import { afterEach, beforeEach, describe, test } from "node:test";

import { postWithdrawal, withdrawnHtml } from "../../study/web/client/withdraw.js";
import { FakeServer, fakeClock, offline, response, settle } from "./fakes.mjs";

let clock;
beforeEach(() => {
  clock = fakeClock();
});
afterEach(() => clock.reset());

describe("the withdrawal request", () => {
  test("is posted with the write key and retried with backoff until the server answers", async () => {
    let n = 0;
    const answer = { withdrawn: true, status: "withdrawn", records_deleted: 3, code: "C1", redirect: "" };
    const server = new FakeServer(() => (++n < 3 ? offline() : response(200, answer)));
    const got = postWithdrawal("sess-1", "key-1", { fetch: server.fetch, events: new EventTarget() });
    await settle();
    await clock.advance(1000);
    await clock.advance(2000);
    assert.deepEqual(await got, answer);
    assert.equal(server.calls.length, 3);
    assert.equal(server.calls[0].url, "/api/sessions/sess-1/withdraw");
    assert.equal(server.calls[0].headers["X-Write-Key"], "key-1");
  });

  test("a 410 (a tombstone already) is an answer too", async () => {
    const server = new FakeServer(() => response(410, { error: "withdrawn", status: "deleted" }));
    const got = await postWithdrawal("sess-1", "key-1", { fetch: server.fetch, events: new EventTarget() });
    assert.equal(got.status, "deleted");
  });
});

describe("the withdrawal page", () => {
  test("says the answers were deleted, gives the code and links only an http(s) redirect", () => {
    const page = withdrawnHtml({ code: "C<1>", redirect: "https://app.example/complete?cc=C1" });
    assert.match(page, /Your answers have been deleted/);
    assert.match(page, /C&lt;1&gt;/);
    assert.match(page, /href="https:\/\/app\.example\/complete\?cc=C1"/);
    assert.doesNotMatch(withdrawnHtml({ redirect: "javascript:alert(1)" }), /href=/);
    assert.match(withdrawnHtml({ status: "deleted" }), /researcher has deleted/);
  });
});
