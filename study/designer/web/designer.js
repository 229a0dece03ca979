// The facsim designer page: the domain control map, AU sliders and look controls, drawn live by the server.
//
// Every change updates the page's URL (the same keys as `facsim render`) and asks the server for a frame.
// At most `maxInflight` requests are on their way at once; changes made meanwhile are folded into the next
// request, and the server skips a request when a newer one from this page is waiting, so the renderer is
// always drawing the newest face: when the browser or the renderer falls behind, intermediate faces are
// dropped, never queued. window.facsimDesigner.stats records frames, drops and the time from each input to
// the frame that shows it.
//
// While the cursor keeps moving (inputs less than REST_MS apart) the page asks for preview frames: the same
// picture without multisampling, cheaper to draw. REST_MS after the last input it asks for the exact frame,
// the pixels `facsim render` writes; the label beside the face says which one is shown.
//
// A dynamic face (the Timeline box) moves over a timeline the server computes (stimuli.motion's
// Timeline.face_at: no easing maths here): the page sends the timing and a frame index of the frame grid
// (t_k = 1000 k / fps ms), the scrub slider moves over those indices, and Play asks for the frame due at each
// moment, so playback keeps wall-clock time at whatever rate the server draws (frames it cannot draw in time
// are skipped; the stats record which were shown).
//
// This module only defines the page; boot.js starts it with the defaults. The options are for comparing
// designs (bench/designer_speed.py serves its own boot): `maxInflight` (default 3), `exactOnly` (exact
// frames throughout), `queue` (every input gets its own exact frame, in order: the naive design this page
// avoids).

/** Start the designer on this page (designer.html). */
export function startDesigner({ maxInflight = 3, exactOnly = false, queue = false } = {}) {
  const QUEUE = queue;
  const EXACT_ONLY = queue || exactOnly;
  const MAX_INFLIGHT = queue ? Infinity : maxInflight;
  const REST_MS = 120;
  const DEFAULT_RECIPES = "alkawaz2015";
  const DEFAULT_BACKGROUND = "188";
  const $ = (id) => document.getElementById(id);
  const face = $("face");
  const faceCtx = face.getContext("2d");
  const pad = $("pad");
  const padCtx = pad.getContext("2d");

  let options = null;
  const state = { recipes: DEFAULT_RECIPES, mode: "map", map: [0, 0], poles: null, expression: null, intensity: 1,
    aus: new Map(), identity: "base", calibrate: false, view: "frontal", light: "neutral", skin: "", skinCustom: "", tints: "", size: 512,
    background: DEFAULT_BACKGROUND, mask: false,
    motion: false, rise: 500, apex: 1000, offset: 500, easing: "natural", slope: 10, fps: 30, delays: "", frame: null };
  const TIMING_DEFAULTS = { rise: 500, apex: 1000, offset: 500, fps: 30 };
  let timeline = null;              // the server's frame grid: {frames, end_ms, last_ms, apex_onset_ms, apex_end_ms}
  const play = { on: false, startedAt: 0, shown: [], requested: 0 };

  const page = Math.random().toString(36).slice(2, 12);
  let seq = 0, inflight = 0, dirty = false, lastDrawn = 0, urlTimer = null;
  let lastInputAt = -1e9, moving = false, lastQuality = "", refineTimer = null;
  let pendingInputs = [];           // input times not yet sent
  let awaiting = [];                // {seq, t}: inputs sent, waiting for a frame at least that new
  const stats = { inputs: 0, requests: 0, frames: 0, exactFrames: 0, skipped: 0, stale: 0, errors: 0,
    latencies: [], settle: [], renderMs: [], frameTimes: [], timeline: [] };
  const api = { stats, ready: false, lastSeq: () => lastDrawn, query: () => buildQuery(), message: () =>
    ($("message").hidden ? "" : $("message").textContent),
    exact: () => lastQuality === "exact" && !dirty && inflight === 0 && pendingInputs.length === 0,
    play, timeline: () => timeline, shownFrame: () => shownFrame };
  window.facsimDesigner = api;

  // ------------------------------------------------------------------ the query (the page's state)
  const enc = (v) => encodeURIComponent(v).replace(/%3A/gi, ":").replace(/%2C/gi, ",").replace(/%3B/gi, ";");
  const num = (x) => String(Math.round(x * 1000) / 1000);

  function auTokens() {
    const out = [];
    [...state.aus.entries()].sort((a, b) => a[0] - b[0]).forEach(([code, a]) => {
      if (a.weight > 0) out.push(`${a.side}${code}:${a.weight.toFixed(3)}`);
    });
    return out;
  }

  function tintList() {
    return state.tints.split(";").map((t) => t.trim()).filter((t) => t);
  }

  function easingToken() {
    return state.easing === "sigmoid" ? `sigmoid:${Number(state.slope)}` : state.easing;
  }

  function delaysText() {
    return state.delays.split(/[\s,;]+/).map((t) => t.trim()).filter((t) => t).join(",");
  }

  function buildQuery({ frame = true } = {}) {
    const p = [];
    if (state.recipes !== DEFAULT_RECIPES) p.push(["recipes", state.recipes]);
    if (state.mode === "map" && (state.map[0] !== 0 || state.map[1] !== 0)) p.push(["map", state.map.map(num).join(",")]);
    if (state.poles && state.poles.join(",") !== options.poles.join(",")) p.push(["poles", state.poles.join(",")]);
    if (state.mode === "expression" && state.expression) {
      p.push(["expression", `${state.expression}:${state.intensity.toFixed(2)}`]);
    }
    auTokens().forEach((t) => p.push(["au", t]));
    if (state.identity !== "base") p.push(["identity", state.identity]);
    if (state.calibrate) p.push(["calibrate", "1"]);
    if (state.view !== "frontal") p.push(["view", state.view]);
    if (state.light !== "neutral") p.push(["light", state.light]);
    const skin = state.skinCustom.trim() || state.skin;
    if (skin) p.push(["skin", skin]);
    tintList().forEach((t) => p.push(["tint", t]));
    if (state.size !== 512) p.push(["size", String(state.size)]);
    if (state.background.trim() !== DEFAULT_BACKGROUND) p.push(["background", state.background.trim()]);
    if (state.mask) p.push(["mask", "1"]);
    if (state.motion) {
      p.push(["motion", "dynamic"]);
      for (const key of ["rise", "apex", "offset"]) if (state[key] !== TIMING_DEFAULTS[key]) p.push([key, String(state[key])]);
      if (easingToken() !== "natural") p.push(["easing", easingToken()]);
      if (state.fps !== TIMING_DEFAULTS.fps) p.push(["fps", String(state.fps)]);
      if (delaysText()) p.push(["delays", delaysText()]);
      if (frame && state.frame !== null) p.push(["frame", String(state.frame)]);
    }
    return p.map(([k, v]) => `${k}=${enc(v)}`).join("&");
  }

  function letterFor(w) {
    if (!(w > 0)) return "–";
    const { names, upper } = options.letters;
    for (let i = 0; i < names.length; i++) if (w <= upper[i] + 1e-9) return names[i];
    return names[names.length - 1];
  }

  // ------------------------------------------------------------------ frames
  function changed() {
    stats.inputs++;
    const now = performance.now();
    // inputs close together are a moving cursor (or slider): previews until it rests
    moving = moving || now - lastInputAt < REST_MS;
    lastInputAt = now;
    pendingInputs.push(now);
    dirty = true;
    if (QUEUE && api.ready) { send(); return; }
    scheduleUrl();
    pump();
  }

  function pump() {
    while (dirty && inflight < MAX_INFLIGHT && api.ready) send();
  }

  function send(refine = false) {
    dirty = false;
    const quality = !EXACT_ONLY && moving && !refine ? "preview" : "exact";
    moving = false;
    const my = ++seq;
    pendingInputs.forEach((t) => awaiting.push({ seq: my, t }));
    pendingInputs = [];
    inflight++;
    stats.requests++;
    const sentAt = performance.now();
    // in queue mode every request has its own page id, so the server draws each one
    const id = QUEUE ? `${page}-${my}` : page;
    fetch(`api/frame?${buildQuery()}`, { cache: "no-store",
      headers: { "x-facsim-page": id, "x-facsim-seq": String(my), "x-facsim-quality": quality } })
      .then(async (r) => {
        if (r.status === 204) { stats.skipped++; return; }
        if (!r.ok) {
          const body = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
          stats.errors++;
          showMessage(body.error || `HTTP ${r.status}`);
          return;
        }
        const headersAt = performance.now();
        const buf = await r.arrayBuffer();
        const bodyAt = performance.now();
        if (my < lastDrawn) { stats.stale++; return; }
        drawFrame(Number(r.headers.get("x-facsim-size")), r.headers.get("x-facsim-rect"),
          r.headers.get("x-facsim-fill"), buf);
        const first = lastDrawn === 0;
        lastDrawn = my;
        showTime(r.headers.get("x-facsim-frame"), r.headers.get("x-facsim-time-ms"));
        lastQuality = r.headers.get("x-facsim-quality");
        stats.frames++;
        if (lastQuality === "exact") stats.exactFrames++;
        stats.renderMs.push(Number(r.headers.get("x-facsim-render-ms")));
        $("quality").textContent = lastQuality === "exact" ? "exact: the stimulus's pixels"
          : "preview while moving (no anti-aliasing)";
        $("quality").className = lastQuality;
        clearMessageIfFrameError();
        if (lastQuality === "preview") scheduleRefine();
        const settled = lastQuality === "exact" && my === seq && !dirty;
        requestAnimationFrame(() => {
          const now = performance.now();
          stats.frameTimes.push(now);
          if (settled) stats.settle.push(now - lastInputAt);
          // where a frame's time went: sent -> headers (server) -> body (transfer) -> shown
          stats.timeline.push([sentAt, headersAt - sentAt, bodyAt - headersAt, now - bodyAt,
            Number(r.headers.get("x-facsim-wait-ms")), Number(r.headers.get("x-facsim-total-ms"))]);
          if (stats.timeline.length > 2000) stats.timeline.shift();
          awaiting = awaiting.filter((a) => {
            if (a.seq > my) return true;
            // the first frame waits for the render process to start: shown, not counted as the page's speed
            if (!first) stats.latencies.push(now - a.t);
            else stats.inputs--;
            return false;
          });
        });
      })
      .catch((e) => { stats.errors++; showMessage(`the server did not answer (${e.message}); change anything to retry`); })
      .finally(() => { inflight--; pump(); });
  }

  // A frame comes as the rectangle that holds the face; every pixel outside it is the background colour
  // ("fill"). What the last frame drew outside the new rectangle is painted over with the background from a
  // full-size background image (putImageData copies bytes exactly, whatever the alpha).
  let shownRect = null;
  let background = { key: "", image: null };

  function drawFrame(size, rectHeader, fillHeader, buf) {
    const [x, y, w, h] = rectHeader.split(",").map(Number);
    const fill = fillHeader.split(",").map(Number);
    if (face.width !== size) { face.width = size; face.height = size; shownRect = null; }
    const key = `${size}:${fillHeader}`;
    if (background.key !== key) {
      const bg = new Uint8ClampedArray(size * size * 4);
      for (let i = 0; i < bg.length; i += 4) bg.set(fill, i);
      background = { key, image: new ImageData(bg, size, size) };
      shownRect = [0, 0, size, size];  // everything is to be painted
    }
    const prev = shownRect || [0, 0, size, size];
    const inside = prev[0] >= x && prev[1] >= y && prev[0] + prev[2] <= x + w && prev[1] + prev[3] <= y + h;
    if (!inside) faceCtx.putImageData(background.image, 0, 0, prev[0], prev[1], prev[2], prev[3]);
    if (w > 0 && h > 0) faceCtx.putImageData(new ImageData(new Uint8ClampedArray(buf), w, h), x, y);
    shownRect = [x, y, w, h];
  }

  function scheduleRefine() {
    clearTimeout(refineTimer);
    refineTimer = setTimeout(() => {
      refineTimer = null;
      if (performance.now() - lastInputAt < REST_MS || dirty || inflight > 0) { scheduleRefine(); return; }
      if (lastQuality === "preview") send(true);
    }, REST_MS);
  }

  function scheduleUrl() {
    if (urlTimer) return;
    urlTimer = setTimeout(() => {
      urlTimer = null;
      const q = buildQuery();
      history.replaceState(null, "", q ? `?${q}` : location.pathname);
    }, 200);
  }

  let frameError = false;
  function showMessage(text, fromFrame = true) {
    const m = $("message");
    m.textContent = text;
    m.hidden = false;
    frameError = fromFrame;
  }
  function clearMessageIfFrameError() {
    if (frameError) { $("message").hidden = true; frameError = false; }
  }

  function showStats() {
    const now = performance.now();
    const recent = stats.frameTimes.filter((t) => t > now - 2000).length / 2;
    const lat = stats.latencies.slice(-40).sort((a, b) => a - b);
    const p95 = lat.length ? lat[Math.min(lat.length - 1, Math.floor(0.95 * lat.length))] : NaN;
    const dropped = stats.inputs - stats.frames;
    $("stats").textContent = `${recent.toFixed(1)} frames/s · input→image p95 ${isNaN(p95) ? "–" : p95.toFixed(0)} ms` +
      ` · ${stats.frames} frames · ${Math.max(0, dropped)} inputs folded`;
  }

  // ------------------------------------------------------------------ the timeline
  let shownFrame = null;  // the frame index on the canvas (null: the still face)
  const fmtMs = (t) => (Math.abs(t - Math.round(t)) < 1e-6 ? String(Math.round(t)) : t.toFixed(1));

  function frameMs(k) { return (1000 * k) / state.fps; }

  function showTime(frameHeader, timeHeader) {
    shownFrame = frameHeader === null ? null : Number(frameHeader);
    if (!state.motion || !timeline) return;
    if (shownFrame === null) { $("time-out").textContent = "the still face (apex)"; return; }
    const t = Number(timeHeader);
    const phase = t < timeline.apex_onset_ms ? "rise" : t <= timeline.apex_end_ms ? "apex" : "offset";
    $("time-out").textContent = `t = ${fmtMs(t)} / ${fmtMs(timeline.last_ms)} ms · frame ${shownFrame + 1} of ` +
      `${timeline.frames} · ${phase}`;
    if (play.on) play.shown.push(shownFrame);
  }

  function showTimelineControls() {
    $("timeline-box").hidden = !state.motion;
    $("player").hidden = !state.motion;
    $("slope-box").hidden = state.easing !== "sigmoid";
  }

  // The frame grid comes from the server (its end depends on the delays); the scrub slider covers it.
  async function refreshTimeline() {
    if (!state.motion) { timeline = null; showTimelineControls(); return true; }
    const r = await fetch(`api/state?${buildQuery({ frame: false })}`, { cache: "no-store" });
    const body = await r.json();
    if (!r.ok) { showMessage(body.error, true); return false; }
    timeline = body.timeline;
    const last = timeline.frames - 1;
    $("scrub").max = String(last);
    if (state.frame === null) state.frame = Math.min(last, Math.ceil((timeline.apex_onset_ms * state.fps) / 1000 - 1e-9));
    state.frame = Math.min(state.frame, last);
    $("scrub").value = String(state.frame);
    // tick marks where the apex starts and ends
    const mark = (ms) => Math.min(last, Math.round((ms * state.fps) / 1000));
    $("scrub-marks").replaceChildren(...[0, mark(timeline.apex_onset_ms), mark(timeline.apex_end_ms), last].map((k) => {
      const o = document.createElement("option"); o.value = String(k); return o;
    }));
    $("timeline-about").textContent = `${timeline.frames} frames over ${fmtMs(timeline.end_ms)} ms; apex from ` +
      `${fmtMs(timeline.apex_onset_ms)} to ${fmtMs(timeline.apex_end_ms)} ms`;
    showTimelineControls();
    return true;
  }

  async function timelineChanged() {
    stopPlay();
    if (await refreshTimeline()) changed();
  }

  function setFrame(k) {
    state.frame = k;
    $("scrub").value = String(k);
    changed();
  }

  function startPlay() {
    if (!timeline) return;
    const last = timeline.frames - 1;
    if (state.frame === null || state.frame >= last) setFrame(0);
    play.on = true;
    play.shown = [];
    play.requested = 0;
    play.startedAt = performance.now() - frameMs(state.frame);
    $("play").textContent = "❚❚ Pause";
    $("play").setAttribute("aria-label", "pause");
    requestAnimationFrame(tick);
  }

  function tick() {
    if (!play.on) return;
    const last = timeline.frames - 1;
    // the frame due now (the nearest on the grid): late frames are skipped, so the clip keeps its duration
    const k = Math.min(last, Math.round(((performance.now() - play.startedAt) * state.fps) / 1000));
    if (k !== state.frame) { play.requested++; setFrame(k); }
    if (k >= last) { stopPlay(); return; }
    requestAnimationFrame(tick);
  }

  function stopPlay() {
    if (!play.on) return;
    play.on = false;
    $("play").textContent = "▶ Play";
    $("play").setAttribute("aria-label", "play the timeline");
    // the last frame's answer may still be on its way: count it once shown
    setTimeout(() => {
      const distinct = new Set(play.shown).size;
      if (timeline) $("play-note").textContent = `Last play: ${distinct} of ${timeline.frames} frames drawn in time ` +
        "(the server's speed); the others were skipped so the clip kept its real duration. The clip itself has every frame.";
    }, 300);
  }

  function buildTimelineControls() {
    fill($("easing"), Object.keys(options.easings), Object.keys(options.easings));
    [...$("easing").options].forEach((o) => { o.title = options.easings[o.value]; });
    $("fps").min = String(options.fps[0]); $("fps").max = String(options.fps[1]);
    $("motion").addEventListener("change", () => {
      state.motion = $("motion").checked;
      if (!state.motion) { stopPlay(); state.frame = null; }
      timelineChanged();
    });
    for (const key of ["rise", "apex", "offset", "fps"]) {
      $(key).addEventListener("change", () => {
        const v = Math.round(Number($(key).value));
        if (!Number.isFinite(v)) return;
        // another frame rate keeps the time shown: the nearest frame of the new grid
        if (key === "fps" && state.frame !== null) state.frame = Math.round((frameMs(state.frame) * v) / 1000);
        state[key] = v;
        $(key).value = String(v);
        timelineChanged();
      });
    }
    $("easing").addEventListener("change", () => { state.easing = $("easing").value; timelineChanged(); });
    $("slope").addEventListener("change", () => { state.slope = Number($("slope").value); timelineChanged(); });
    $("delays").addEventListener("change", () => { state.delays = $("delays").value; timelineChanged(); });
    $("scrub").addEventListener("input", () => { stopPlay(); setFrame(Number($("scrub").value)); });
    $("play").addEventListener("click", () => { if (play.on) stopPlay(); else startPlay(); });
  }

  function applyTimeline(f) {
    state.motion = f.motion === "dynamic";
    $("motion").checked = state.motion;
    if (state.motion) {
      for (const key of ["rise", "apex", "offset", "fps"]) { state[key] = f[key]; $(key).value = String(f[key]); }
      const [name, slope] = f.easing.split(":");
      state.easing = name; $("easing").value = name;
      if (slope) { state.slope = Number(slope); $("slope").value = slope; }
      state.delays = Object.entries(f.delays).map(([c, ms]) => `${c}:${ms}`).join(", ");
      $("delays").value = state.delays;
      state.frame = f.frame;
    } else {
      state.frame = null;
    }
    showTimelineControls();
  }

  // ------------------------------------------------------------------ the domain control map
  // The pad's grid and labels change only with the poles: drawn once into an offscreen canvas; a cursor move
  // redraws at most once per animation frame (pointer events can come faster than the screen refreshes).
  let padBackground = null, padPoles = "", padQueued = false;

  function drawPad() {
    if (padQueued) return;
    padQueued = true;
    requestAnimationFrame(() => { padQueued = false; paintPad(); });
  }

  function paintPad() {
    const w = pad.width, h = pad.height;
    const poles = state.poles || options.poles;
    if (!padBackground || padPoles !== poles.join(",")) {
      padBackground = document.createElement("canvas");
      padBackground.width = w; padBackground.height = h;
      paintPadBackground(padBackground.getContext("2d"), w, h, poles);
      padPoles = poles.join(",");
    }
    padCtx.drawImage(padBackground, 0, 0);
    const active = state.mode === "map";
    const [x, y] = state.map;
    padCtx.fillStyle = active ? "#0b5cad" : "#aaa";
    padCtx.beginPath();
    padCtx.arc(((x + 1) / 2) * w, ((1 - y) / 2) * h, 7, 0, 2 * Math.PI);
    padCtx.fill();
    $("map-out").textContent = `x ${x.toFixed(3)}, y ${y.toFixed(3)}`;
  }

  function paintPadBackground(padCtx, w, h, poles) {
    padCtx.fillStyle = "#f7f7f7";
    padCtx.fillRect(0, 0, w, h);
    padCtx.strokeStyle = "#ccc";
    for (let i = 1; i < 8; i++) {
      padCtx.beginPath(); padCtx.moveTo((i * w) / 8, 0); padCtx.lineTo((i * w) / 8, h); padCtx.stroke();
      padCtx.beginPath(); padCtx.moveTo(0, (i * h) / 8); padCtx.lineTo(w, (i * h) / 8); padCtx.stroke();
    }
    padCtx.strokeStyle = "#888";
    padCtx.beginPath(); padCtx.moveTo(w / 2, 0); padCtx.lineTo(w / 2, h); padCtx.moveTo(0, h / 2); padCtx.lineTo(w, h / 2); padCtx.stroke();
    padCtx.fillStyle = "#333";
    padCtx.font = "12px system-ui, sans-serif";
    padCtx.textAlign = "center";
    padCtx.fillText(poles[0], w / 2, 13);
    padCtx.fillText(poles[1], w / 2, h - 5);
    padCtx.save(); padCtx.translate(w - 6, h / 2); padCtx.rotate(Math.PI / 2); padCtx.fillText(poles[2], 0, 0); padCtx.restore();
    padCtx.save(); padCtx.translate(12, h / 2); padCtx.rotate(-Math.PI / 2); padCtx.fillText(poles[3], 0, 0); padCtx.restore();
    padCtx.fillText("neutral", w / 2 + 26, h / 2 - 5);
  }

  let padRect = null;  // measured when a drag starts: reading it on every move would force a layout

  function padPoint(ev) {
    const r = padRect || pad.getBoundingClientRect();
    const clamp = (v) => Math.max(-1, Math.min(1, v));
    const x = clamp(((ev.clientX - r.left) / r.width) * 2 - 1);
    const y = clamp(1 - ((ev.clientY - r.top) / r.height) * 2);
    return [Math.round(x * 1000) / 1000, Math.round(y * 1000) / 1000];
  }

  function setMap(point) {
    if (state.mode !== "map") setMode("map");
    state.map = point;
    drawPad();
    changed();
  }

  pad.tabIndex = 0;
  pad.addEventListener("pointerdown", (ev) => {
    ev.preventDefault();  // no text selection following the drag across the page (costly re-paints)
    pad.focus();
    try { pad.setPointerCapture(ev.pointerId); } catch (e) { /* a synthetic pointer (tests) has none */ }
    padRect = pad.getBoundingClientRect();
    setMap(padPoint(ev));
  });
  pad.addEventListener("pointermove", (ev) => { if (padRect) setMap(padPoint(ev)); });
  const endDrag = () => { padRect = null; };
  pad.addEventListener("pointerup", endDrag);
  pad.addEventListener("lostpointercapture", endDrag);
  pad.addEventListener("keydown", (ev) => {
    const step = ev.shiftKey ? 0.2 : 0.05;
    const d = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] }[ev.key];
    if (!d) return;
    ev.preventDefault();
    const c = (v) => Math.round(Math.max(-1, Math.min(1, v)) * 1000) / 1000;
    setMap([c(state.map[0] + d[0]), c(state.map[1] + d[1])]);
  });

  function setMode(mode) {
    state.mode = mode;
    document.querySelectorAll("input[name=mode]").forEach((r) => { r.checked = r.value === mode; });
    $("map-box").hidden = mode !== "map";
    $("expression-box").hidden = mode !== "expression";
    if (mode === "expression" && !state.expression) state.expression = $("expression").value;
    drawPad();
  }

  // ------------------------------------------------------------------ controls
  function fill(select, values, labels = null) {
    select.replaceChildren(...values.map((v, i) => {
      const o = document.createElement("option");
      o.value = v;
      o.textContent = labels ? labels[i] : v;
      return o;
    }));
  }

  function fillRecipeControls() {
    const names = options.recipes[state.recipes];
    fill($("expression"), names);
    if (state.expression && names.includes(state.expression)) $("expression").value = state.expression;
    else state.expression = names.includes("happiness") ? "happiness" : names[0];
    $("expression").value = state.expression;
    const poles = state.poles || options.poles;
    for (let i = 0; i < 4; i++) { fill($(`pole${i}`), names); $(`pole${i}`).value = poles[i]; }
  }

  function auRow(au) {
    const row = document.createElement("div");
    row.className = "au";
    row.dataset.code = au.code;
    row.dataset.search = `${au.code} au${au.code} ${au.name}`.toLowerCase();
    const code = document.createElement("span");
    code.className = "code";
    code.textContent = `AU${au.code}`;
    const name = document.createElement("span");
    name.className = "name";
    name.textContent = au.name;
    name.title = au.name;
    const side = document.createElement("select");
    const sides = au.laterality === "required" ? ["L", "R"] : au.laterality === "optional" ? ["", "L", "R"] : [""];
    fill(side, sides, sides.map((s) => (s === "" ? "both" : s)));
    side.disabled = sides.length === 1;
    side.setAttribute("aria-label", `AU${au.code} side`);
    const range = document.createElement("input");
    range.type = "range"; range.min = "0"; range.max = "1"; range.step = "0.01"; range.value = "0";
    range.setAttribute("aria-label", `AU${au.code} ${au.name}`);
    range.id = `au-${au.code}`;
    const letter = document.createElement("output");
    letter.className = "letter";
    letter.textContent = "–";
    const update = () => {
      const w = Number(range.value);
      state.aus.set(au.code, { side: side.value, weight: w });
      letter.textContent = w > 0 ? `${letterFor(w)} ${w.toFixed(2)}` : "–";
      row.classList.toggle("on", w > 0);
    };
    range.addEventListener("input", () => { update(); changed(); });
    side.addEventListener("change", () => { update(); if (Number(range.value) > 0) changed(); });
    row.append(code, name, side, range, letter);
    row.set = (s, w) => { side.value = s || side.options[0].value; range.value = String(w); update(); };
    update();
    return row;
  }

  function buildControls() {
    fill($("recipes"), Object.keys(options.recipes));
    $("recipes").value = state.recipes;
    fillRecipeControls();
    $("aus").replaceChildren(...options.aus.map(auRow));
    const ids = Object.keys(options.identities);
    fill($("identity"), ids);
    const describe = () => { $("identity-about").textContent = options.identities[$("identity").value] || ""; };
    $("identity").addEventListener("change", () => { state.identity = $("identity").value; describe(); changed(); });
    $("calibrate").addEventListener("change", () => { state.calibrate = $("calibrate").checked; changed(); });
    fill($("view"), options.views);
    fill($("light"), Object.keys(options.lights));
    const skins = Object.keys(options.skins);
    fill($("skin"), ["", ...skins.map((s) => `preset:${s}`)],
      ["default", ...skins.map((s) => `${s} (ITA ${options.skins[s].ita}°)`)]);
    fill($("size"), options.sizes.map(String));
    $("size").value = "512";

    $("recipes").addEventListener("change", () => { state.recipes = $("recipes").value; state.poles = null; fillRecipeControls(); drawPad(); changed(); });
    document.querySelectorAll("input[name=mode]").forEach((r) => r.addEventListener("change", () => { setMode(r.value); changed(); }));
    $("expression").addEventListener("change", () => { state.expression = $("expression").value; changed(); });
    $("intensity").addEventListener("input", () => { state.intensity = Number($("intensity").value); showIntensity(); changed(); });
    for (let i = 0; i < 4; i++) {
      $(`pole${i}`).addEventListener("change", () => {
        state.poles = [0, 1, 2, 3].map((j) => $(`pole${j}`).value);
        drawPad();
        if (state.mode === "map") changed();
      });
    }
    $("au-filter").addEventListener("input", () => {
      const f = $("au-filter").value.trim().toLowerCase();
      document.querySelectorAll(".au").forEach((row) => { row.hidden = f !== "" && !row.dataset.search.includes(f); });
    });
    $("au-reset").addEventListener("click", () => { document.querySelectorAll(".au").forEach((row) => row.set("", 0)); changed(); });
    for (const [id, key, ev] of [["view", "view", "change"], ["light", "light", "change"], ["skin", "skin", "change"],
      ["skin-custom", "skinCustom", "change"], ["tints", "tints", "change"], ["background", "background", "change"]]) {
      $(id).addEventListener(ev, () => { state[key] = $(id).value; changed(); });
    }
    $("size").addEventListener("change", () => { state.size = Number($("size").value); changed(); });
    $("mask").addEventListener("change", () => { state.mask = $("mask").checked; changed(); });
    buildTimelineControls();
    $("save-button").addEventListener("click", save);
    $("link-button").addEventListener("click", () => {
      const q = buildQuery();
      history.replaceState(null, "", q ? `?${q}` : location.pathname);
      if (navigator.clipboard) navigator.clipboard.writeText(location.href).catch(() => {});
    });
  }

  function showIntensity() {
    $("intensity-out").textContent = `${state.intensity.toFixed(2)} ${letterFor(state.intensity)}`;
  }

  async function save() {
    const q = buildQuery();
    history.replaceState(null, "", q ? `?${q}` : location.pathname);
    const r = await fetch(`api/state?${q}`, { cache: "no-store" });
    const body = await r.json();
    if (!r.ok) { showMessage(body.error, false); return; }
    $("protocol-item").value = body.protocol_item;
    $("protocol-item").rows = Math.min(20, body.protocol_item.split("\n").length);
    $("command").value = body.command;
    const dynamic = Boolean(body.animate_command);
    $("command-label").textContent = dynamic ? "The apex as a still picture from the command line:"
      : "The same picture from the command line:";
    $("clip-box").hidden = !dynamic;
    $("clip-command").value = body.animate_command || "";
    $("download").href = `api/image.png?${buildQuery({ frame: false })}`;
    $("saved").hidden = false;
  }

  // ------------------------------------------------------------------ the state from a link
  function weightOf(level) {
    if (/^[A-Ea-e]$/.test(level)) return options.letters.weights[options.letters.names.indexOf(level.toUpperCase())];
    return level === "" ? 1 : Number(level);
  }

  function applyFields(f) {
    state.recipes = f.recipes;
    $("recipes").value = f.recipes;
    state.poles = f.poles.join(",") === options.poles.join(",") ? null : f.poles;
    if (f.expression) {
      const [name, level = ""] = f.expression.split(":");
      state.expression = name;
      state.intensity = weightOf(level);
    }
    fillRecipeControls();
    $("intensity").value = String(state.intensity);
    showIntensity();
    state.map = f.map ? f.map.map(Number) : [0, 0];
    setMode(f.expression ? "expression" : "map");
    const rows = new Map([...document.querySelectorAll(".au")].map((row) => [Number(row.dataset.code), row]));
    rows.forEach((row) => row.set("", 0));
    for (const token of f.au) {
      const m = /^([LR]?)(\d+)(?:([A-E])|:([0-9.]+))?$/.exec(token);
      if (m && rows.has(Number(m[2]))) rows.get(Number(m[2])).set(m[1], weightOf(m[3] || m[4] || ""));
    }
    state.identity = f.identity; $("identity").value = f.identity;
    $("identity-about").textContent = options.identities[f.identity] || "";
    state.calibrate = f.calibrate; $("calibrate").checked = f.calibrate;
    state.view = f.view; $("view").value = f.view;
    state.light = f.light; $("light").value = f.light;
    const preset = f.skin && [...$("skin").options].some((o) => o.value === f.skin);
    state.skin = preset ? f.skin : ""; $("skin").value = state.skin;
    state.skinCustom = f.skin && !preset ? f.skin : ""; $("skin-custom").value = state.skinCustom;
    state.tints = f.tint.join("; "); $("tints").value = state.tints;
    state.size = f.size;
    if (![...$("size").options].some((o) => o.value === String(f.size))) {
      const o = document.createElement("option"); o.value = String(f.size); o.textContent = String(f.size); $("size").append(o);
    }
    $("size").value = String(f.size);
    state.background = f.background; $("background").value = f.background;
    state.mask = f.mask; $("mask").checked = f.mask;
    applyTimeline(f);
    drawPad();
  }

  async function start() {
    try {
      options = await (await fetch("api/options", { cache: "no-store" })).json();
    } catch (e) {
      showMessage(`the designer's server did not answer (${e.message})`, false);
      return;
    }
    buildControls();
    // a bad value in the link is left out (with a message naming its key), the rest of the link is kept
    const given = new URLSearchParams(location.search);
    const problems = [];
    let body = null;
    for (let tries = 0; tries < 30; tries++) {
      const r = await fetch(`api/state?${given.toString()}`, { cache: "no-store" });
      body = await r.json();
      if (r.ok) break;
      problems.push(`This link's value for "${body.key}" cannot be used: ${body.error}.`);
      given.delete(body.key);
    }
    if (problems.length) showMessage(`${problems.join(" ")} It was left out; the rest of the link is shown.`, false);
    applyFields(body.fields);
    await refreshTimeline();
    api.ready = true;
    setInterval(showStats, 500);
    changed();
  }

  start();
}
