// When a face was on screen: its onset and offset from animation-frame timestamps, and the frame interval.
//
// A trial's measurements live on its trial state `t` (see trial.js): `t.face` is {onset, offset, frames,
// running, hidden, measured}; `t.ended` is set once the response ended the face's screen; `t.backstop` is the
// timer that takes the face off when frames stop; `t.clickAt` is the time of the click on a response button.

import { median, round3 } from "./util.js";

/** The timestamp of the next animation frame, or performance.now() after `limit` ms (hidden tabs). */
export function nextFrame(limit = 100) {
  return new Promise((resolve) => {
    let settled = false;
    const timer = setTimeout(() => {
      if (!settled) {
        settled = true;
        resolve(performance.now());
      }
    }, limit || 100);
    requestAnimationFrame((ts) => {
      if (!settled) {
        settled = true;
        clearTimeout(timer);
        resolve(ts);
      }
    });
  });
}

/**
 * Measure the face `image` on screen. Its onset is the timestamp of the first animation frame after it is in
 * the DOM (rAF timestamps are those of the start of the frame that draws the change), and later frames give
 * the frame interval. A face shown for `hideAfter` ms is taken off by frame count, as lab software does: in
 * the first frame at least `hideAfter` minus half a frame after the onset, `hide()` runs inside that frame's
 * callback, so the change is drawn in that very frame and its timestamp is the offset. A timer 250 ms later
 * backs this up for a page whose frames have stopped (a hidden tab). `dataOnly` (jsPsych's data-only
 * simulation: nothing is drawn) measures nothing.
 */
export function watchFace(t, image, hideAfter, hide, { dataOnly = false } = {}) {
  const face = { onset: null, offset: null, frames: [], running: true, hidden: false, measured: !dataOnly };
  t.face = face;
  if (dataOnly) return;
  const takeOff = (ts) => {
    if (face.hidden || t.ended) return;
    face.hidden = true;
    hide();
    if (ts !== undefined) {
      face.offset = ts;
      face.running = false;
    } else {
      faceGone(t);
    }
  };
  let shortest = 1000 / 60; // the frame interval, never more than a 60 Hz frame: late frames only add
  let last = null;
  const loop = (ts) => {
    if (!face.running) return;
    if (face.onset === null) face.onset = ts;
    else face.frames.push(ts);
    if (last !== null && ts - last > 1) shortest = Math.min(shortest, ts - last);
    last = ts;
    if (hideAfter > 0 && !face.hidden && !t.ended && ts - face.onset >= hideAfter - shortest / 2) {
      takeOff(ts);
      return;
    }
    if (face.frames.length < 600) requestAnimationFrame(loop);
  };
  const begin = () => {
    requestAnimationFrame(loop);
    if (hideAfter > 0) t.backstop = setTimeout(() => takeOff(), hideAfter + 250);
  };
  const probe = new Image();
  probe.src = image;
  if (probe.complete && probe.naturalWidth !== 0) begin();
  else probe.onload = probe.onerror = begin; // not preloaded: the plugin draws it when it arrives
}

/**
 * The face has left the screen (replaced or cleared): the next rAF timestamp is its offset. Resolves once the
 * offset is known; at once when there is nothing to measure (no face, an offset already, data-only).
 */
export function faceGone(t) {
  const face = t.face;
  if (!face || !face.measured || face.offset !== null) return Promise.resolve();
  if (face.pending) return face.pending;
  face.pending = nextFrame(100).then((ts) => {
    if (face.offset === null) face.offset = ts;
    face.running = false;
  });
  return face.pending;
}

/**
 * Record in `t.clickAt` the time of the first click on a response button under `display` (capture phase:
 * before the plugin's own handler ends the screen); `t.unwatch()` stops listening.
 */
export function watchClicks(t, display) {
  const handler = (event) => {
    const button = event.target && event.target.closest ? event.target.closest("[data-choice]") : null;
    if (button && !button.disabled && t.clickAt === null) t.clickAt = performance.now();
  };
  t.clickAt = null;
  display.addEventListener("click", handler, true);
  t.unwatch = () => display.removeEventListener("click", handler, true);
}

/**
 * A trial record's timing fields from its measured `face`: `onset`, `offset` (ms, performance.now() clock),
 * `duration` (offset - onset) and `frame_interval` (the median interval between the frames drawn while the
 * face was up), each rounded to 3 decimals; null where not measured.
 */
export function faceTiming(face = {}) {
  const onset = face.onset ?? null;
  const offset = face.offset ?? null;
  const stamps = [onset, ...(face.frames || [])].filter((x) => x !== null && (offset === null || x < offset));
  if (offset !== null) stamps.push(offset);
  const intervals = [];
  for (let i = 1; i < stamps.length; i++) intervals.push(stamps[i] - stamps[i - 1]);
  return {
    onset: round3(onset),
    offset: round3(offset),
    duration: onset !== null && offset !== null ? round3(offset - onset) : null,
    frame_interval: round3(median(intervals)),
  };
}

/** Which clock times a clip's frames here: "requestVideoFrameCallback" where the browser has it, else
 * "requestAnimationFrame". */
export function clipTimingSource(video = globalThis.HTMLVideoElement && HTMLVideoElement.prototype) {
  return video && typeof video.requestVideoFrameCallback === "function"
    ? "requestVideoFrameCallback"
    : "requestAnimationFrame";
}

/**
 * Measure the clip playing in `video` (`clip`: the node's {fps, frames, apex_onset_ms}). `t.face` gets the
 * same {onset, offset, frames, running, measured} as a picture's (the rAF frames drawn while it is up, for
 * the frame interval and the offset), and `t.clip` the clip's own: `shown` (clip frame index -> the time it
 * was first presented), `source`, `fps`, `frames`, `apexFrame`, `measured`.
 *
 * With requestVideoFrameCallback, a frame's time is its callback's `expectedDisplayTime` and its index
 * `round(mediaTime * fps)`; with rAF, a frame is taken as presented at the first animation frame whose
 * `currentTime` has reached it. `source` forces one of the two (tests).
 */
export function watchClip(t, video, clip, { dataOnly = false, source = null } = {}) {
  const face = { onset: null, offset: null, frames: [], running: true, hidden: false, measured: !dataOnly };
  const state = { shown: new Map(), source: dataOnly ? null : source || clipTimingSource(video), fps: clip.fps,
    frames: clip.frames, apexFrame: apexFrame(clip), measured: !dataOnly };
  t.face = face;
  t.clip = state;
  if (dataOnly) return;
  const fps = clip.fps;
  const seen = (index, ts) => {
    if (!face.running || index < 0 || index >= clip.frames || state.shown.has(index)) return;
    state.shown.set(index, ts);
    if (face.onset === null) face.onset = ts;
  };
  const onVideoFrame = (now, meta) => {
    if (!face.running) return;
    seen(Math.round(meta.mediaTime * fps), meta.expectedDisplayTime ?? now);
    video.requestVideoFrameCallback(onVideoFrame);
  };
  let last = null; // the rAF fallback: the clip frame shown at the last refresh, and since when
  const loop = (ts) => {
    if (!face.running) return;
    if (face.onset !== null) face.frames.push(ts);
    if (state.source === "requestAnimationFrame" && !video.paused && video.readyState >= 2) {
      const index = Math.min(clip.frames - 1, Math.floor(video.currentTime * fps + 1e-6));
      if (!last || index !== last.index) {
        seen(index, ts);
        last = { index, ts };
      }
    }
    if (face.frames.length < 3600) requestAnimationFrame(loop);
  };
  if (state.source === "requestVideoFrameCallback") video.requestVideoFrameCallback(onVideoFrame);
  requestAnimationFrame(loop);
}

/** The index of a clip's first frame at or after its apex onset (the frame at `k / fps` s is frame k). */
export function apexFrame(clip) {
  const k = Math.ceil(((clip.apex_onset_ms || 0) * clip.fps) / 1000 - 1e-6);
  return Math.max(0, Math.min(clip.frames - 1, k));
}

/**
 * A clip trial's frame fields from its measured `state` (watchClip's `t.clip`) and `face`: `apex_onset`
 * (when the first frame at or after the apex was presented), `frames_presented` (the clip's frames seen
 * presented), `frames_dropped` (frames between the first and the last presented that never were),
 * `frames_repeated` (display refreshes on which a frame stayed past its due time: the gap to the next frame
 * presented, less the frames between them at 1000 / fps ms each, in whole refreshes), `timing_source`.
 * `refresh` is the display's frame interval (ms). Null fields where nothing was measured.
 */
export function clipTiming(state, refresh) {
  if (!state || !state.measured) {
    return { apex_onset: null, frames_presented: null, frames_dropped: null, frames_repeated: null,
      timing_source: null };
  }
  const shown = [...state.shown.entries()].sort((a, b) => a[0] - b[0]);
  if (!shown.length) {
    return { apex_onset: null, frames_presented: 0, frames_dropped: null, frames_repeated: null,
      timing_source: state.source };
  }
  let apex = null;
  for (const [index, ts] of shown) {
    if (index >= state.apexFrame) {
      apex = ts;
      break;
    }
  }
  const span = shown[shown.length - 1][0] - shown[0][0] + 1;
  let repeated = 0;
  const period = 1000 / state.fps;
  if (refresh > 0) {
    for (let i = 1; i < shown.length; i++) {
      const late = shown[i][1] - shown[i - 1][1] - (shown[i][0] - shown[i - 1][0]) * period;
      if (late > refresh / 2) repeated += Math.round(late / refresh);
    }
  }
  return {
    apex_onset: round3(apex),
    frames_presented: shown.length,
    frames_dropped: span - shown.length,
    frames_repeated: refresh > 0 ? repeated : null,
    timing_source: state.source,
  };
}
