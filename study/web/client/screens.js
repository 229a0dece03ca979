// The page's own screens around jsPsych's display: messages (#facsim-screen), the experiment (#facsim-root),
// and the status line at the foot of the page (#facsim-status).

/** Show `html` in place of the experiment. */
export function showScreen(html) {
  const root = document.getElementById("facsim-root");
  document.getElementById("facsim-screen-content").innerHTML = html;
  document.getElementById("facsim-screen").hidden = false;
  if (root) root.hidden = true;
}

export function showExperiment() {
  document.getElementById("facsim-screen").hidden = true;
  document.getElementById("facsim-root").hidden = false;
}

const statusLine = () => document.getElementById("facsim-status");
let hideTimer = null;

/** The status line while a request to the server is being retried (`what`: "loading", "starting"). */
export function showWaiting(what) {
  const el = statusLine();
  if (!el) return;
  el.textContent = `Waiting for the study server (${what})...`;
  el.hidden = false;
}

export function hideWaiting() {
  const el = statusLine();
  if (el) el.hidden = true;
}

/** The status line says when answers are waiting in `outbox` because the browser is offline or sends fail. */
export function showOutbox(outbox) {
  const el = statusLine();
  if (!el || !outbox) return;
  clearTimeout(hideTimer);
  const n = outbox.items.length;
  if (n > 0 && (!navigator.onLine || outbox.failures > 0)) {
    el.textContent =
      `${navigator.onLine ? "Cannot reach the server" : "You are offline"}: ${n} answer${n === 1 ? " is" : "s are"}` +
      " kept in this browser and will be sent automatically.";
    el.hidden = false;
  } else {
    hideTimer = setTimeout(() => {
      el.hidden = true;
    }, 300);
  }
}
