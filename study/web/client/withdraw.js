// Withdrawal: the "Withdraw from the study" link on every screen (#facsim-withdraw, study.html), its
// confirmation (#facsim-withdraw-confirm) and what follows a confirmed withdrawal: the timeline stops, every
// record kept in this browser is forgotten, POST /api/sessions/{id}/withdraw (retried until answered) has the
// server erase the session's records, and the page says so (with the completion code where the protocol gives
// it on withdrawal). Withdrawal is idempotent: a reload of a withdrawn session asks again and shows the page.

import { Backoff, postJSON, waitOrOnline } from "./net.js";
import { esc } from "./util.js";

/** The page a withdrawn participant sees; `status` "deleted": the researcher deleted the session. */
export function withdrawnHtml({ status = "withdrawn", code = "", redirect = "" } = {}) {
  const what = status === "deleted"
    ? "<p>The researcher has deleted this session and its answers. You may close this page.</p>"
    : "<p>You have withdrawn from the study. Your answers have been deleted; nothing you gave is kept.</p>" +
      "<p>Thank you for your time. You may close this page.</p>";
  const codeHtml = code
    ? '<p class="facsim-code-line">Your completion code: <strong id="facsim-code" class="facsim-code">' +
      `${esc(code)}</strong></p>`
    : "";
  const link = /^https?:\/\//i.test(redirect || "")
    ? `<p><a id="facsim-withdrawn-return" href="${esc(redirect)}">Return to the study platform</a></p>`
    : "";
  return `<div class="facsim-text" id="facsim-withdrawn"><h1>Withdrawn</h1>${what}${codeHtml}${link}</div>`;
}

/**
 * POST the withdrawal of `session` with `writeKey` until the server answers (200, or 410 for a session
 * already a tombstone without this key's knowledge); resolves to the answer's JSON
 * ({withdrawn, status, records_deleted, code, redirect}) or to `{status: ...}` from a 410.
 */
export async function postWithdrawal(session, writeKey, { fetch = globalThis.fetch, events = window } = {}) {
  const backoff = new Backoff();
  for (;;) {
    let res = null;
    try {
      res = await postJSON(`/api/sessions/${encodeURIComponent(session)}/withdraw`, "{}",
                           { writeKey, keepalive: true, fetch });
    } catch (e) {
      res = null;
    }
    if (res && res.ok && res.json) return res.json;
    if (res && res.status === 410) return res.json || { status: "withdrawn" };
    if (res && (res.status === 403 || res.status === 404)) return { status: "withdrawn", error: res.status };
    await waitOrOnline(backoff.next(), events);
  }
}

/**
 * Show the link and handle its confirmation. `hooks`: the page's `window.facsim`; `begin()` runs first on a
 * confirmed withdrawal (stop the timeline, forget the outbox) and returns {session, key}; `show(html)` shows
 * a screen; `remember()` marks the session withdrawn in this browser.
 */
export function installWithdrawal({ hooks, begin, show, remember }) {
  const bar = document.getElementById("facsim-withdraw-bar");
  const link = document.getElementById("facsim-withdraw");
  const dialog = document.getElementById("facsim-withdraw-confirm");
  if (!bar || !link || !dialog) return;
  const open = () => !dialog.hidden;
  // while the question is open, keys go to it, not to a keyboard-response trial behind it
  window.addEventListener("keydown", (e) => {
    if (open() && !dialog.contains(e.target)) e.stopImmediatePropagation();
  }, true);
  link.addEventListener("click", () => {
    dialog.hidden = false;
    document.getElementById("facsim-withdraw-no").focus();
  });
  document.getElementById("facsim-withdraw-no").addEventListener("click", () => {
    dialog.hidden = true;
  });
  document.getElementById("facsim-withdraw-yes").addEventListener("click", async () => {
    dialog.hidden = true;
    bar.hidden = true;
    hooks.state = "withdrawing";
    const { session, key } = begin();
    show('<div class="facsim-text"><p>Withdrawing and deleting your answers...</p></div>');
    const answer = await postWithdrawal(session, key);
    remember();
    finish(hooks, answer, show);
  });
  bar.hidden = false;
}

/** The end of a withdrawal: the hooks and the page. */
export function finish(hooks, answer, show) {
  const bar = document.getElementById("facsim-withdraw-bar");
  if (bar) bar.hidden = true;
  hooks.code = answer.code || null;
  hooks.redirect = answer.redirect || null;
  hooks.state = "withdrawn";
  hooks.done = true;
  show(withdrawnHtml(answer));
}
