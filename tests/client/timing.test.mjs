// A trial's timing fields from the measured frames (study/web/client/timing.js).

import assert from "node:assert/strict";
import { test } from "node:test";

import { apexFrame, clipTiming, faceTiming } from "../../study/web/client/timing.js";

test("onset, offset, duration and the median frame interval while the face was up", () => {
  const face = { onset: 1000.1234, offset: 1100.5, frames: [1016.7, 1033.4, 1050, 1066.7, 1083.4, 1100.5, 1117] };
  assert.deepEqual(faceTiming(face), { onset: 1000.123, offset: 1100.5, duration: 100.377, frame_interval: 16.7 });
});

test("frames after the offset do not count; the offset closes the last interval", () => {
  const face = { onset: 0, offset: 50, frames: [20, 40, 60, 80] };
  assert.deepEqual(faceTiming(face), { onset: 0, offset: 50, duration: 50, frame_interval: 20 });
});

test("nothing measured (data-only simulation) gives nulls", () => {
  assert.deepEqual(faceTiming({ onset: null, offset: null, frames: [] }),
    { onset: null, offset: null, duration: null, frame_interval: null });
  assert.deepEqual(faceTiming(), { onset: null, offset: null, duration: null, frame_interval: null });
});

/** watchClip's state for a clip of `frames` frames at `fps`, apex at `apex` ms, frames shown at `times`. */
function clipState(times, { fps = 10, frames = 7, apex = 300, source = "requestVideoFrameCallback" } = {}) {
  return { shown: new Map(Object.entries(times).map(([k, v]) => [Number(k), v])), source, fps, frames,
           apexFrame: apexFrame({ fps, frames, apex_onset_ms: apex }), measured: true };
}

test("the apex frame is the first at or after the apex onset", () => {
  assert.equal(apexFrame({ fps: 10, frames: 7, apex_onset_ms: 300 }), 3);
  assert.equal(apexFrame({ fps: 30, frames: 31, apex_onset_ms: 500 }), 15);
  assert.equal(apexFrame({ fps: 30, frames: 31, apex_onset_ms: 510 }), 16);
  assert.equal(apexFrame({ fps: 10, frames: 4, apex_onset_ms: 900 }), 3, "never past the last frame");
});

test("a clip played on time: every frame presented, none dropped or repeated, the apex's time", () => {
  const times = { 0: 1000, 1: 1100, 2: 1200, 3: 1300, 4: 1400, 5: 1500, 6: 1600 };
  assert.deepEqual(clipTiming(clipState(times), 16.7), { apex_onset: 1300, frames_presented: 7, frames_dropped: 0,
    frames_repeated: 0, timing_source: "requestVideoFrameCallback" });
});

test("a skipped frame is dropped; a frame held two refreshes too long is repeated twice", () => {
  const times = { 0: 1000, 1: 1100, 3: 1300, 4: 1433.4, 5: 1533.4, 6: 1633.4 };
  const got = clipTiming(clipState(times, { source: "requestAnimationFrame" }), 16.7);
  assert.deepEqual(got, { apex_onset: 1300, frames_presented: 6, frames_dropped: 1, frames_repeated: 2,
    timing_source: "requestAnimationFrame" });
});

test("a dropped apex frame: the apex is the next frame presented; nothing measured gives nulls", () => {
  assert.equal(clipTiming(clipState({ 0: 0, 1: 100, 2: 200, 4: 400 }), 16.7).apex_onset, 400);
  assert.deepEqual(clipTiming(null, 16.7), { apex_onset: null, frames_presented: null, frames_dropped: null,
    frames_repeated: null, timing_source: null });
  assert.deepEqual(clipTiming({ ...clipState({}), measured: false }, null).frames_presented, null);
  assert.equal(clipTiming(clipState({ 0: 5 }), null).frames_repeated, null, "no refresh interval measured");
});
