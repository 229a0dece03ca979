// A trial's timing fields from the measured frames (study/web/client/timing.js).

import assert from "node:assert/strict";
import { test } from "node:test";

import { faceTiming } from "../../study/web/client/timing.js";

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
