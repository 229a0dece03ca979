// The outbox: records waiting for the server, kept in localStorage until the server says they are stored.

import { Backoff, postJSON } from "./net.js";
import { byteLength } from "./util.js";

export const BATCH = 50; // records in one request at most
export const KEEPALIVE_MAX = 60000; // bytes: browsers refuse keepalive bodies over 64 KiB in flight
export const BODY_MAX = 250000; // bytes: the server takes at most 256 KiB per request

/** Answers that no resend can change: the record is set aside (`rejected`) instead of being retried. */
const REFUSED = new Set([400, 409, 413, 422]);

/**
 * Records waiting for the server, one outbox per session, kept under `facsim:STUDY:outbox:SESSION` in
 * `store` (see storage.js). `add` writes a record through to the store before it is sent; a record leaves
 * only when a response's `stored` list names its node. Sends go out at once, `BATCH` records at a time
 * (halved until the body fits `BODY_MAX`), with `keepalive` when the body is at most `KEEPALIVE_MAX` bytes.
 *
 * A request that gets no answer, or an answer that neither acknowledges nor refuses (a 5xx, a 4xx other than
 * those below, a 200 without a `stored` list), is retried after a backoff of 1 s doubling to 15 s, or at once
 * on `now()` (the `online` event, see `listen`). A 400/409/413/422 for a batch makes the outbox send one
 * record at a time until it is empty, so the record the server refuses is found and set aside in `rejected`
 * (kept under `facsim:STUDY:rejected:SESSION`) while the others are stored. A 403/404 first calls
 * `onAuthError(status)` (the session's key may have changed), then retries.
 *
 * A copy of every acknowledged record is kept (`facsim:STUDY:acked:SESSION`), so `requeue` can send again a
 * record the server says at completion that it lacks. A new Outbox over the same store (the next page load)
 * starts with the records that were still waiting.
 *
 * Options: `fetch` (the browser's by default), `onChange(outbox)` after every change of what waits or of
 * `failures` (the status line), `log` (console).
 */
export class Outbox {
  constructor({ study, session, writeKey, store, fetch = globalThis.fetch, onChange = () => {}, log = console }) {
    this.url = `/api/sessions/${encodeURIComponent(session)}/records`;
    this.storeKey = `facsim:${study}:outbox:${session}`;
    this.ackKey = `facsim:${study}:acked:${session}`;
    this.rejectKey = `facsim:${study}:rejected:${session}`;
    this.writeKey = writeKey;
    this.store = store;
    this.fetch = fetch;
    this.onChange = onChange;
    this.log = log;
    this.onAuthError = null;
    this.onGone = null; // called with the 410's JSON when the server says the session was erased
    this.closed = false; // discarded: nothing is kept or sent any more
    this.items = store.get(this.storeKey) || [];
    this.acked = store.get(this.ackKey) || {};
    this.rejected = store.get(this.rejectKey) || [];
    this.acknowledged = []; // node indices acknowledged by this instance, in order
    this.inflight = false;
    this.timer = null;
    this.backoff = new Backoff();
    this.failures = 0; // failed sends since the last acknowledgement
    this.oneByOne = false;
    this.waiters = [];
  }

  /** Send at once when the browser comes back online (`events`: the window). */
  listen(events) {
    events.addEventListener("online", () => {
      this.now();
      this.onChange(this);
    });
  }

  has(node) {
    return this.items.some((r) => r.node === node);
  }

  save() {
    this.store.set(this.storeKey, this.items);
  }

  /** Keep `record` ({node, data, client_time}) and send it; a node is answered once: the first answer stands. */
  add(record) {
    if (this.closed || this.has(record.node)) return;
    this.items.push(record);
    this.save();
    this.send();
  }

  /** Put the acknowledged records of `nodes` back in the outbox and send them; returns how many were found. */
  requeue(nodes) {
    let added = 0;
    for (const n of nodes) {
      const r = this.acked[n];
      if (r && !this.has(n)) {
        this.items.push(r);
        added++;
      }
    }
    if (added) {
      this.save();
      this.send();
    }
    return added;
  }

  /** Resolves once nothing waits and nothing is in flight (sending now). */
  drained() {
    if (!this.items.length && !this.inflight) return Promise.resolve();
    return new Promise((resolve) => {
      this.waiters.push(resolve);
      this.send();
    });
  }

  /** Send now, and restart the backoff from its shortest wait. */
  now() {
    this.backoff.reset();
    this.send();
  }

  retryLater() {
    this.failures++;
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.send(), this.backoff.next());
    this.onChange(this);
  }

  /** The next batch and its body: at most BATCH records (one after a refusal), halved until it fits BODY_MAX. */
  batch() {
    let batch = this.items.slice(0, this.oneByOne ? 1 : BATCH);
    let body = JSON.stringify({ records: batch });
    let size = byteLength(body);
    while (size > BODY_MAX && batch.length > 1) {
      batch = batch.slice(0, Math.ceil(batch.length / 2));
      body = JSON.stringify({ records: batch });
      size = byteLength(body);
    }
    return { batch, body, size };
  }

  /** The participant withdrew: forget every record kept here (sent or not) and send nothing more. */
  discard() {
    this.closed = true;
    clearTimeout(this.timer);
    this.items = [];
    this.acked = {};
    this.store.set(this.ackKey, this.acked);
    this.save();
    this.settle();
  }

  async send() {
    if (this.inflight || this.closed) return; // what was added meanwhile goes with the next send
    clearTimeout(this.timer);
    if (!this.items.length) {
      this.settle();
      return;
    }
    const { batch, body, size } = this.batch();
    this.inflight = true;
    let res = null;
    try {
      res = await postJSON(this.url, body, { writeKey: this.writeKey, keepalive: size <= KEEPALIVE_MAX,
                                             fetch: this.fetch });
    } catch (e) {
      res = null;
    }
    this.inflight = false;
    if (this.closed) { // discarded while the request was out: keep nothing of what it answers
      this.settle();
      return;
    }
    if (res && res.ok && res.json && Array.isArray(res.json.stored)) {
      this.acknowledge(res.json.stored);
      this.failures = 0;
      this.backoff.reset();
      if (!this.items.length) this.oneByOne = false;
      this.onChange(this);
      if (this.items.length) this.send();
      else this.settle();
      return;
    }
    if (res && res.status === 410) { // the session was withdrawn or deleted: nothing of it is stored any more
      this.discard();
      if (this.onGone) this.onGone(res.json);
      return;
    }
    if (res && REFUSED.has(res.status)) {
      if (batch.length > 1) {
        this.oneByOne = true; // find the record the server refuses; send the others
      } else {
        const bad = this.items.shift();
        this.save();
        this.rejected.push({ record: bad, status: res.status, response: res.json });
        this.store.set(this.rejectKey, this.rejected);
        this.log.error("facsim: the server refused a record", bad, res.status, res.json);
      }
      this.send();
      return;
    }
    if (res && (res.status === 403 || res.status === 404) && this.onAuthError) {
      try {
        await this.onAuthError(res.status);
      } catch (e) {
        this.log.warn("facsim: could not renew the session key", e);
      }
    }
    this.retryLater();
  }

  /** The records whose nodes are in `stored` leave the outbox; a copy of each is kept in `acked`. */
  acknowledge(stored) {
    const set = new Set(stored.map(Number));
    const kept = [];
    for (const r of this.items) {
      if (set.has(r.node)) {
        this.acked[r.node] = r;
        this.acknowledged.push(r.node);
      } else {
        kept.push(r);
      }
    }
    this.items = kept;
    this.store.set(this.ackKey, this.acked);
    this.save();
  }

  settle() {
    if (this.items.length || this.inflight) return;
    const waiters = this.waiters;
    this.waiters = [];
    for (const w of waiters) w();
    this.onChange(this);
  }
}
