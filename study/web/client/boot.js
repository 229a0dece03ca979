/*
 * facsim study client: where a click becomes a record on its way to the server. This module starts the page
 * (study.html loads it with <script type="module">, after jsPsych and its plugins' classic scripts).
 *
 * The server sends one plan per participant (GET /api/study, POST /api/sessions); the client maps each plan
 * node onto stock jsPsych 8 plugins, used unmodified from their dist/ builds (nodes.js, trial.js), and turns
 * what each node measured (timing.js) into exactly one record. Records go into an outbox in localStorage
 * *before* they are sent (outbox.js), are sent at once (batches of up to 50, fetch with keepalive for small
 * bodies) and leave the outbox only when the server's `stored` list names them; a failed send is retried
 * with exponential backoff (1 s doubling to 15 s), on the `online` event and on the next page load. A
 * returning participant (reload, crash, reopened tab, another browser with the same platform id) resumes at
 * the first node that is neither stored nor in the outbox, after re-running the nodes marked `rerun` that
 * come before it (preload, fullscreen).
 *
 * URL parameters: the platform's own (see GET /api/study's `params`), and `simulate=data-only|visual`, which
 * runs the same timeline through `jsPsych.simulate` (trial records then carry `simulated: true`).
 *
 * The observer hook (simulation only; `facsim simulate --via browser` provides it with Playwright's
 * `page.expose_function`): if `window.facsimObserver` is a function when the plan has arrived, the client calls
 * `await window.facsimObserver(nodes)` (the plan's public nodes) before it starts the timeline, and gets back
 *   { "<node index>": { "choice": <index into that node's choices>, "rt": <ms from the face's onset>,
 *                       "ratings": { <name>: <value on the rating's scale; Likert: the point 1..points> },
 *                       "rating_rts": { <name>: <ms> },            (optional)
 *                       "free_text": <string or null> },            for trial nodes;
 *     "<node index>": { "responses": { <question name>: <answer> } } for demographics nodes }
 * Each answer becomes the `simulation_options: {data: ...}` of the node's plugins (jsPsych's per-trial
 * simulation data: image-button-response `{response: choice, rt}`, after a mask `rt - stimulus_ms`;
 * image-slider-response `{response: value, rt}`; survey-likert `{response: {Q0: point - 1}, rt}`; survey-text
 * `{response: {free_text: text}}`), so the stored record carries exactly that choice, rt and those ratings.
 * Nodes it leaves out keep jsPsych's random simulation; a malformed answer stops the page (state "error").
 *
 * Hooks for tests and for the curious, on `window.facsim`:
 *   state          "loading" | "connecting" | "running" | "saving" | "complete" | "already-complete" |
 *                  "review" | "declined" | "excluded" | "full" | "paused" | "closed" | "withdrawing" |
 *                  "withdrawn" | "error" ("review": complete, but the server withholds the code of a session it
 *                  flagged: the protocol's code_when_flagged = false)
 *   done           true once nothing is left to do: the completion was acknowledged (complete,
 *                  already-complete), a declined / excluded participant's records are all stored, or the
 *                  withdrawal was acknowledged (withdrawn: the server erased the records; withdraw.js)
 *   study, platform, participant, session, simulate, status (the session status the server first reported)
 *   nodes          the plan's nodes; start: the index the session (re)started at
 *   node, kind     the index and kind of the node running now (null once the timeline is over)
 *   screen         a counter of the jsPsych trials (screens) started so far on this page
 *   ran            indices of the plan nodes this page load put on its timeline, in order
 *   recorded       indices recorded so far (server-acknowledged or waiting in the outbox)
 *   acknowledged   indices the server has acknowledged during this page load
 *   rejected       records the server refused (400/409/413/422) and that were set aside; should stay empty
 *   code, redirect the completion code and redirect URL, once released
 *   review         true when the server holds the session for review instead of releasing its code;
 *                  reviewMessage: what the server said to show then
 *   error          the message shown when state is "error" or "full"
 *   outboxSize()   records waiting in the outbox
 *   flush()        send now; resolves when the outbox is empty
 *   fullscreenExits  exits from fullscreen seen on this page load
 *   observed       true once the answers came from window.facsimObserver (the observer hook, above)
 *   jsPsych        the jsPsych instance, once the timeline starts
 */

import { BUILDERS } from "./builders.js";
import { Backoff, getJSON, persistently, postJSON, waitOrOnline } from "./net.js";
import { checkObserved, observation } from "./observer.js";
import { Outbox } from "./outbox.js";
import { hideWaiting, showExperiment, showOutbox, showScreen, showWaiting } from "./screens.js";
import { jsonStore } from "./storage.js";
import { esc, finite, plainText, SHORT_MAX, textHtml } from "./util.js";
import { finish as finishWithdrawal, installWithdrawal, postWithdrawal } from "./withdraw.js";

/** The jsPsych plugins the builders use, by the name they go by in `run.plugins` (global: jsPsych + name). */
const PLUGINS = ["BrowserCheck", "CallFunction", "Fullscreen", "HtmlButtonResponse", "HtmlKeyboardResponse",
  "ImageButtonResponse", "ImageKeyboardResponse", "ImageSliderResponse", "Instructions", "Preload",
  "SurveyHtmlForm", "SurveyLikert", "SurveyText", "VideoButtonResponse"];

let outbox = null;

const facsim = {
  state: "loading",
  done: false,
  study: null,
  platform: null,
  participant: null,
  session: null,
  simulate: null,
  status: null,
  nodes: [],
  start: null,
  node: null,
  kind: null,
  screen: 0,
  ran: [],
  recorded: [],
  acknowledged: [],
  rejected: [],
  code: null,
  redirect: null,
  review: false,
  reviewMessage: "",
  error: null,
  fullscreenExits: 0,
  observed: false,
  outboxSize: () => (outbox ? outbox.items.length : 0),
  flush: () => (outbox ? outbox.drained() : Promise.resolve()),
};
window.facsim = facsim;

const store = jsonStore(() => window.localStorage);
const done = new Set(); // node indices recorded (stored by the server or waiting in the outbox)
let stopped = false; // a declined consent or a failed browser check ends the timeline
let observed = null; // node index -> the observer hook's answer (simulation only), or null
let withdrawing = false; // the participant withdrew (or the session was erased): nothing more is sent

let wasFullscreen = false;
document.addEventListener("fullscreenchange", () => {
  const now = !!document.fullscreenElement;
  if (wasFullscreen && !now) facsim.fullscreenExits++;
  wasFullscreen = now;
});

// ------------------------------------------------------------------ what the builders share (see nodes.js)

const run = {
  plugins: null,
  simulate: null,
  hooks: facsim,
  jsPsych: null,
  record(node, data) {
    if (!node.record || done.has(node.index)) return;
    done.add(node.index);
    facsim.recorded.push(node.index);
    outbox.add({ node: node.index, data, client_time: Date.now() });
  },
  stop(state) {
    stopped = true;
    facsim.state = state;
  },
  observation: (node) => observation(observed, node),
  waiting(what) {
    if (what) showWaiting(what);
    else hideWaiting();
  },
};

function loadPlugins() {
  const plugins = {};
  for (const name of PLUGINS) {
    plugins[name] = window[`jsPsych${name}`];
    if (!plugins[name]) throw new Error(`the jsPsych plugin jsPsych${name} did not load`);
  }
  return plugins;
}

/**
 * The node's parts as one timeline: each part updates the hooks as it starts; skipped once stopped; run again
 * while `parts.loop()` says so (preloading until every picture has arrived).
 */
function nodeTimeline(node, parts) {
  for (const part of parts) {
    const own = part.on_start;
    part.on_start = (trial) => {
      facsim.node = node.index;
      facsim.kind = node.kind;
      facsim.screen++;
      if (own) own(trial);
    };
  }
  const timeline = { timeline: parts, conditional_function: () => !stopped };
  if (parts.loop) timeline.loop_function = () => !stopped && parts.loop();
  return timeline;
}

// ------------------------------------------------------------------ the session

/** The browser as the session stores it. */
function clientInfo() {
  let tz = "";
  try {
    tz = Intl.DateTimeFormat().resolvedOptions().timeZone || "";
  } catch (e) {
    tz = "";
  }
  return {
    user_agent: plainText(navigator.userAgent, 1000),
    screen_width: Math.round(screen.width),
    screen_height: Math.round(screen.height),
    window_width: Math.round(window.innerWidth),
    window_height: Math.round(window.innerHeight),
    device_pixel_ratio: finite(window.devicePixelRatio),
    language: plainText(navigator.language || "", SHORT_MAX),
    timezone: plainText(tz, SHORT_MAX),
  };
}

/** A participant id for platform "none": "p-" and 22 URL-safe random characters. */
function randomId() {
  const alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  const bytes = new Uint8Array(22);
  window.crypto.getRandomValues(bytes);
  let out = "p-";
  for (const b of bytes) out += alphabet[b & 63];
  return out;
}

/** Retry `request` until the server answers; the state says "connecting" and the status line waits meanwhile. */
function untilAnswered(what, request) {
  return persistently(request, {
    events: window,
    onRetry() {
      if (facsim.state === "loading") facsim.state = "connecting";
      showWaiting(what);
    },
    onAnswer(retried) {
      if (retried) hideWaiting();
    },
  });
}

/** Open (or, with the {session, key} kept under `storageKey`, re-open) the participant's session. */
async function register(params, storageKey) {
  const kept = store.get(storageKey);
  const resume = kept && kept.session && kept.key ? { session: kept.session, key: kept.key } : null;
  const res = await untilAnswered("starting", () =>
    postJSON("/api/sessions", JSON.stringify({ params, client: clientInfo(), resume })));
  if (!res.ok) return res;
  store.set(storageKey, { session: res.json.session, key: res.json.key });
  return res;
}

/**
 * The end: once the outbox is empty, POST .../complete until the server releases the code (retried with the
 * backoff; a 409 `missing` is answered by sending those records again), then the end text, the code and the
 * redirect. `already`: the session was complete when the page loaded.
 */
async function complete(already) {
  facsim.state = already ? "already-complete" : "saving";
  if (!already) showScreen('<div class="facsim-text"><p>Saving your answers...</p></div>');
  const backoff = new Backoff();
  let lacking = 0;
  for (;;) {
    await outbox.drained();
    if (withdrawing) return;
    let res = null;
    try {
      res = await postJSON(`/api/sessions/${encodeURIComponent(facsim.session)}/complete`, "{}",
                           { writeKey: outbox.writeKey, keepalive: true });
    } catch (e) {
      res = null;
    }
    if (res && res.ok && res.json && res.json.complete) {
      facsim.code = res.json.code || "";
      facsim.redirect = res.json.redirect || "";
      facsim.review = res.json.review === true;
      facsim.reviewMessage = facsim.review && typeof res.json.message === "string" ? res.json.message : "";
      break;
    }
    if (res && res.status === 409 && res.json && res.json.error === "declined") {
      facsim.state = "declined";
      await afterStop();
      return;
    }
    if (res && res.status === 409 && res.json && Array.isArray(res.json.missing)) {
      const missing = res.json.missing.filter((n) => !outbox.has(n));
      if (missing.length && !outbox.requeue(missing)) {
        console.error("facsim: the server lacks records this browser does not have", missing);
        if (++lacking === 5) {
          showScreen('<div class="facsim-text"><p>Saving your answers...</p><p class="facsim-quiet">' +
            "Some answers have not reached the study server. Please keep this page open; if this message " +
            "stays, contact the researcher.</p></div>");
        }
      }
    }
    if (res && (res.status === 403 || res.status === 404) && outbox.onAuthError) {
      try {
        await outbox.onAuthError(res.status);
      } catch (e) {
        /* retried below */
      }
    }
    await waitOrOnline(backoff.next(), window);
  }
  if (withdrawing) return;
  const end = facsim.nodes.find((n) => n.kind === "end");
  const text = already
    ? "<p>You have already completed this study. Thank you!</p>"
    : textHtml(end && end.text ? end.text : "Thank you for taking part.");
  const codeHtml = facsim.code
    ? '<p class="facsim-code-line">Your completion code: <strong id="facsim-code" class="facsim-code">' +
      `${esc(facsim.code)}</strong></p>`
    : "";
  const review = facsim.reviewMessage || "Your answers are saved; your session is under review.";
  const reviewHtml = facsim.review ? `<p id="facsim-review" class="facsim-quiet">${esc(review)}</p>` : "";
  const redirect = /^https?:\/\//i.test(facsim.redirect || "") ? facsim.redirect : "";
  showScreen(`<div class="facsim-text">${text}${codeHtml}${reviewHtml}` +
    `${redirect ? '<p class="facsim-quiet">Taking you back in a moment...</p>' : ""}</div>`);
  facsim.state = facsim.review ? "review" : already ? "already-complete" : "complete";
  facsim.done = true;
  if (redirect && !facsim.simulate) {
    setTimeout(() => {
      if (!withdrawing) window.location.assign(redirect);
    }, 1500);
  }
}

/** A declined consent or a failed browser check: keep sending what was recorded. */
async function afterStop() {
  if (facsim.state === "declined") {
    showScreen('<div class="facsim-text"><p>You chose not to take part. Thank you for your time; you may ' +
      "close this page.</p></div>");
  }
  await outbox.drained();
  facsim.done = true;
}

/**
 * The first node still to do (a recording node not yet recorded, or the end) and the nodes to run: the
 * `rerun` nodes before it, then every node from it on that is neither the end nor recorded.
 */
function pick(nodes, isDone) {
  let start = nodes.findIndex((n) => (n.record && !isDone(n.index)) || n.kind === "end");
  if (start < 0) start = nodes.length;
  const rest = nodes.slice(start).filter((n) => n.kind !== "end" && !(n.record && isDone(n.index)));
  const rerun = rest.length ? nodes.slice(0, start).filter((n) => n.rerun) : [];
  return { start: start < nodes.length ? nodes[start].index : null, run: [...rerun, ...rest] };
}

async function main() {
  const url = new URL(window.location.href);
  const sim = url.searchParams.get("simulate");
  facsim.simulate = sim === "data-only" || sim === "visual" ? sim : null;
  run.simulate = facsim.simulate;
  run.plugins = loadPlugins();

  const infoRes = await untilAnswered("loading", () => getJSON("/api/study"));
  if (!infoRes.ok) throw new Error(`the study could not be loaded (${infoRes.status})`);
  const info = infoRes.json;
  facsim.study = info.study;
  facsim.platform = info.platform;
  if (info.title) document.title = info.title;

  const params = {};
  for (const name of info.params || []) {
    const v = url.searchParams.get(name);
    if (v !== null && v !== "") params[name] = plainText(v, SHORT_MAX);
  }
  const pp = info.participant_param;
  if (!params[pp]) {
    if (info.platform === "none") {
      const idKey = `facsim:${info.study}:participant`;
      let id = store.get(idKey);
      if (!id) {
        id = randomId();
        store.set(idKey, id);
      }
      params[pp] = id;
    } else if (info.platform === "lab") {
      window.location.replace("/lab");
      return;
    } else {
      facsim.state = "error";
      facsim.error = `This study link is incomplete: it lacks the participant parameter (${pp}).`;
      showScreen(`<div class="facsim-text"><p>${esc(facsim.error)} Please open the study again from ` +
        "the page that sent you here.</p></div>");
      return;
    }
  }
  facsim.participant = params[pp];

  const sessionKey = `facsim:${info.study}:session:${facsim.participant}`;
  const kept = store.get(sessionKey);
  const reg = kept && kept.withdrawn ? { ok: false, status: 410, json: null } : await register(params, sessionKey);
  if (!reg.ok && reg.status === 410 && kept && kept.session) {
    // withdrawn from this browser before (or deleted by the researcher): the page again, never a new start
    withdrawing = true;
    finishWithdrawal(facsim, await postWithdrawal(kept.session, kept.key), showScreen);
    return;
  }
  if (!reg.ok) {
    const j = reg.json || {};
    facsim.state = ["full", "paused", "closed"].includes(j.error) ? j.error : "error";
    facsim.error = j.message || j.error || `The study could not start (${reg.status}).`;
    const shown = j.error === "full" ? j.message || "This study is full. Thank you for your interest." : facsim.error;
    showScreen(`<div class="facsim-text"><p>${esc(shown)}</p></div>`);
    return;
  }
  const s = reg.json;
  facsim.session = s.session;
  facsim.status = s.status;
  facsim.nodes = s.nodes || [];
  if (s.title) document.title = s.title;

  outbox = new Outbox({ study: info.study, session: s.session, writeKey: s.key, store, onChange: showOutbox });
  facsim.rejected = outbox.rejected;
  facsim.acknowledged = outbox.acknowledged;
  outbox.onAuthError = async () => {
    // another browser took over this participant's session (a new key), or the key was lost: ask again
    const again = await register(params, sessionKey);
    if (again.ok && again.json.session === facsim.session) outbox.writeKey = again.json.key;
  };
  const stopForGood = () => {
    withdrawing = true;
    stopped = true;
    outbox.discard();
    try {
      if (run.jsPsych) run.jsPsych.abortExperiment();
    } catch (e) {
      console.warn("facsim: the timeline had ended already", e); // withdrawn from the end screen
    }
  };
  outbox.onGone = (answer) => {
    // the session was erased meanwhile (the researcher deleted it, or another tab withdrew)
    if (withdrawing) return;
    stopForGood();
    finishWithdrawal(facsim, answer || {}, showScreen);
  };
  installWithdrawal({
    hooks: facsim,
    begin() {
      stopForGood();
      return { session: facsim.session, key: outbox.writeKey };
    },
    show: showScreen,
    remember: () => store.set(sessionKey, { session: facsim.session, key: outbox.writeKey, withdrawn: true }),
  });
  outbox.listen(window);
  window.addEventListener("offline", () => showOutbox(outbox));
  const sendNow = () => {
    if (outbox.items.length && !outbox.inflight) outbox.now();
  };
  window.addEventListener("pagehide", sendNow);
  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState === "hidden") sendNow();
  });
  outbox.send(); // leftovers from an earlier page

  const known = new Set([...(s.recorded || []), ...outbox.items.map((r) => r.node)].map(Number));
  for (const n of [...known].sort((a, b) => a - b)) {
    done.add(n);
    facsim.recorded.push(n);
  }

  if (s.status === "complete") {
    await complete(true);
    return;
  }
  if (s.status === "declined") {
    facsim.state = "declined";
    await afterStop();
    return;
  }

  if (facsim.simulate && typeof window.facsimObserver === "function") {
    // the observer hook: the simulated participant's answers, chosen outside the page (see the top)
    observed = checkObserved(await window.facsimObserver(facsim.nodes), facsim.nodes);
    facsim.observed = true;
  }

  const plan = pick(facsim.nodes, (i) => done.has(i));
  facsim.start = plan.start;
  facsim.ran = plan.run.map((n) => n.index);

  const timeline = [];
  for (const node of plan.run) {
    const builder = BUILDERS[node.kind];
    if (!builder) {
      console.warn("facsim: no client support for node kind", node.kind);
      continue;
    }
    timeline.push(nodeTimeline(node, builder.build(node, run)));
  }

  if (timeline.length) {
    const jsPsych = initJsPsych({ display_element: "facsim-root", default_iti: 0 });
    run.jsPsych = jsPsych;
    facsim.jsPsych = jsPsych;
    facsim.state = "running";
    showExperiment();
    if (facsim.simulate) await jsPsych.simulate(timeline, facsim.simulate);
    else await jsPsych.run(timeline);
    facsim.node = null;
    facsim.kind = null;
  }
  if (withdrawing) return;
  if (stopped) {
    await afterStop();
    return;
  }
  await complete(false);
}

function start() {
  main().catch((e) => {
    console.error("facsim:", e);
    facsim.state = "error";
    facsim.error = String(e && e.message ? e.message : e);
    showScreen(`<div class="facsim-text"><p>Something went wrong: ${esc(facsim.error)}` +
      ". Your answers so far are kept; please reload this page.</p></div>");
  });
}

// a module script runs once the document has been parsed (and after the page's classic scripts: jsPsych)
start();
