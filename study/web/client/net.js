// Requests to the study server, and the backoff shared by everything that retries them.

export const BACKOFF_MIN = 1000; // ms: the first wait after a failed request
export const BACKOFF_MAX = 15000; // ms: the wait doubles up to this

/** Waits of BACKOFF_MIN ms doubling to BACKOFF_MAX: `next()` gives the wait to make now. */
export class Backoff {
  constructor(min = BACKOFF_MIN, max = BACKOFF_MAX) {
    this.min = min;
    this.max = max;
    this.delay = min;
  }

  next() {
    const delay = this.delay;
    this.delay = Math.min(delay * 2, this.max);
    return delay;
  }

  reset() {
    this.delay = this.min;
  }
}

/** Resolves after `ms`, or sooner when `events` (the window) fires `online`. */
export function waitOrOnline(ms, events) {
  return new Promise((resolve) => {
    const wake = () => {
      clearTimeout(timer);
      events.removeEventListener("online", wake);
      resolve();
    };
    const timer = setTimeout(wake, ms);
    events.addEventListener("online", wake);
  });
}

/** The answer to `fetch(...)` as `{status, ok, json}`; `json` is null when the body is empty or not JSON. */
async function answer(response) {
  const text = await response.text();
  let json = null;
  try {
    json = text ? JSON.parse(text) : null;
  } catch (e) {
    json = null;
  }
  return { status: response.status, ok: response.ok, json };
}

/**
 * POST `body` (a JSON string) to `url`; resolves to `{status, ok, json}`, rejects when no answer came
 * (offline, connection refused). `writeKey` goes in `X-Write-Key`; `keepalive` lets the request outlive the
 * page (browsers take such bodies only up to 64 KiB in flight).
 */
export async function postJSON(url, body, { writeKey = null, keepalive = false, fetch = globalThis.fetch } = {}) {
  const headers = { "Content-Type": "application/json" };
  if (writeKey) headers["X-Write-Key"] = writeKey;
  const response = await fetch(url, {
    method: "POST",
    headers,
    body,
    keepalive: !!keepalive,
    cache: "no-store",
    credentials: "same-origin",
  });
  return answer(response);
}

/** GET `url` as `{status, ok, json}`; rejects when no answer came or the body is not JSON. */
export async function getJSON(url, { fetch = globalThis.fetch } = {}) {
  const response = await fetch(url, { cache: "no-store", credentials: "same-origin" });
  const json = await response.json();
  return { status: response.status, ok: response.ok, json };
}

/**
 * Send `request()` until it gets an answer that retrying cannot change: anything below 500, or the server's
 * 503 "full". A request that gets no answer or a 5xx is sent again after the backoff's wait, or sooner on the
 * `online` event of `events`. `onRetry()` is called before each wait, `onAnswer(retried)` with the answer's
 * arrival (`retried`: whether any wait came first).
 */
export async function persistently(request, { events, onRetry = () => {}, onAnswer = () => {} }) {
  const backoff = new Backoff();
  let retried = false;
  for (;;) {
    let res = null;
    try {
      res = await request();
    } catch (e) {
      res = null;
    }
    if (res && (res.status < 500 || (res.json && res.json.error === "full"))) {
      onAnswer(retried);
      return res;
    }
    retried = true;
    onRetry();
    await waitOrOnline(backoff.next(), events);
  }
}
