// The experimenter dashboard's live part: every 5 s, GET /experimenter/api/participants (JSON) and redraw the
// participants table, the audit log and the recruitment state (study/server/controls.py draws them first); the
// summary table per condition is taken from the dashboard page itself, fetched again.

const PERIOD_MS = 5000;

const esc = (s) => String(s ?? "").replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);

function ago(seconds) {
  const s = Math.floor(seconds);
  return s < 120 ? `${s} s` : s < 7200 ? `${Math.floor(s / 60)} min` : `${Math.floor(s / 3600)} h`;
}

function participantRow(p, csrf) {
  const sid = esc(p.id);
  const erased = p.status === "withdrawn" || p.status === "deleted";
  const last = p.last_node === null ? "" : `${p.last_node} (${esc(p.last_kind)})`;
  const flags = esc(p.flags.join(", ")) || "none";
  const raw = erased ? "" : ` <a href="/experimenter/participants/${sid}/records.jsonl">records</a>`;
  const del = erased ? "" :
    `<form method="post" action="/experimenter/participants/${sid}/delete" class="facsim-inline">` +
    `<input type="hidden" name="csrf" value="${esc(csrf)}"><button type="submit">Delete&hellip;</button></form>`;
  return `<tr data-session="${sid}"><td><code>${sid.slice(0, 10)}</code>${raw}</td><td>${esc(p.participant)}</td>` +
    `<td>${esc(p.condition)}</td><td>${esc(p.status)}</td><td>${p.records} / ${p.expected}</td><td>${last}</td>` +
    `<td>${ago(p.since_last_s)}</td><td>${flags}</td><td>${del}</td></tr>`;
}

function auditRow(a) {
  const when = new Date(a.at * 1000).toISOString().slice(0, 19).replace("T", " ");
  return `<tr><td>${when}</td><td>${esc(a.action)}</td><td>${esc(a.actor)}</td><td>${esc(a.origin)}</td>` +
    `<td><code>${esc(a.session_id)}</code></td><td>${a.records}</td></tr>`;
}

async function refresh() {
  const table = document.getElementById("facsim-participants");
  if (!table) return;
  const res = await fetch("/experimenter/api/participants", { credentials: "same-origin", cache: "no-store" });
  if (!res.ok) return;
  const data = await res.json();
  const csrf = table.dataset.csrf;
  table.tBodies[0].innerHTML = data.participants.map((p) => participantRow(p, csrf)).join("");
  const audit = document.getElementById("facsim-audit");
  if (audit) audit.tBodies[0].innerHTML = data.audit.map(auditRow).join("") || '<tr><td colspan="6">none yet</td></tr>';
  const state = document.getElementById("facsim-recruitment");
  if (state) state.dataset.state = data.recruitment;
  const page = await fetch("/experimenter", { credentials: "same-origin", cache: "no-store",
    headers: { accept: "text/html" } });
  const summary = document.getElementById("facsim-summary");
  if (page.ok && summary) {
    const fresh = new DOMParser().parseFromString(await page.text(), "text/html").getElementById("facsim-summary");
    if (fresh) summary.innerHTML = fresh.innerHTML;
  }
  window.facsimDashboard = { refreshed: (window.facsimDashboard?.refreshed || 0) + 1, data };
}

setInterval(() => refresh().catch(() => {}), PERIOD_MS);
