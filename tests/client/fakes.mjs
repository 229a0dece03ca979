// Fakes for the client's modules under Node: localStorage, the server behind fetch, a quiet console, and a
// clock driven by node:test's mock timers.

import { mock } from "node:test";

/** A localStorage: a Map of strings; `broken` makes every call throw, as a blocked storage does. */
export class FakeStorage {
  constructor() {
    this.data = new Map();
    this.broken = false;
  }

  getItem(key) {
    if (this.broken) throw new Error("SecurityError: storage is blocked");
    return this.data.has(key) ? this.data.get(key) : null;
  }

  setItem(key, value) {
    if (this.broken) throw new Error("QuotaExceededError");
    this.data.set(key, String(value));
  }

  /** The JSON value under `key` (null when absent). */
  json(key) {
    return this.data.has(key) ? JSON.parse(this.data.get(key)) : null;
  }
}

/** A fetch Response with `status` and the body `json` (a value, a raw string, or undefined for none). */
export function response(status, json) {
  const text = json === undefined ? "" : typeof json === "string" ? json : JSON.stringify(json);
  return { status, ok: status >= 200 && status < 300, text: async () => text, json: async () => JSON.parse(text) };
}

/** What fetch rejects with when no answer comes (offline, connection refused). */
export const offline = () => {
  throw new TypeError("Failed to fetch");
};

/** Acknowledge every record of the request, as the server does once they are durable. */
export const acknowledgeAll = (req) => response(200, { stored: req.records.map((r) => r.node), remaining: 0 });

/**
 * The server behind a fake fetch: `answer(request)` returns a Response (or throws: no answer). Every call is
 * kept in `calls` as {url, method, headers, body, keepalive, records, bytes, at (Date.now(), mocked)}.
 */
export class FakeServer {
  constructor(answer = acknowledgeAll) {
    this.answer = answer;
    this.calls = [];
    this.fetch = (url, init = {}) => {
      const body = init.body === undefined ? null : init.body;
      const req = { url, ...init, records: body ? JSON.parse(body).records : null,
                    bytes: body ? new TextEncoder().encode(body).length : 0, at: Date.now() };
      this.calls.push(req);
      return Promise.resolve().then(() => this.answer(req));
    };
  }

  /** The node indices sent in each request, in order. */
  batches() {
    return this.calls.map((c) => c.records.map((r) => r.node));
  }
}

/** A console that keeps what is logged instead of printing it. */
export class QuietLog {
  constructor() {
    this.errors = [];
    this.warnings = [];
  }

  error(...args) {
    this.errors.push(args);
  }

  warn(...args) {
    this.warnings.push(args);
  }
}

/** Let every promise that can settle now settle (a macrotask turn; setImmediate is not mocked). */
export async function settle() {
  for (let i = 0; i < 5; i++) await new Promise((resolve) => setImmediate(resolve));
}

/** Fake setTimeout, clearTimeout and Date from 0 ms; `advance(ms)` moves the clock and settles. */
export function fakeClock() {
  mock.timers.enable({ apis: ["setTimeout", "Date"], now: 0 });
  return {
    async advance(ms) {
      mock.timers.tick(ms);
      await settle();
    },
    reset: () => mock.timers.reset(),
  };
}

/** A record as the client makes it, for node `node`, with `data` (default: a break's). */
export function record(node, data = { rt: 1234.5 }) {
  return { node, data, client_time: 1700000000000 + node };
}
