// Every node builder writes a record with exactly the fields it declares, of the declared types
// (study/web/client/nodes.js, trial.js): its jsPsych trials are run here by a fake jsPsych that calls each
// part's on_start and on_finish with data of the shape the stock plugin reports.

import assert from "node:assert/strict";
import { after, before, describe, test } from "node:test";

import { BUILDERS, FIELDS } from "../../study/web/client/builders.js";

const TYPES = new Set(["boolean", "integer", "number", "string", "object", "array"]);

/** The data each stock plugin reports when its trial ends (jsPsych 8), by the plugin's name. */
const PLUGIN_DATA = {
  BrowserCheck: () => ({ width: 1280.4, height: 720, browser: "chrome", browser_version: "150.0", mobile: false,
                         os: "linux", fullscreen: true, vsync_rate: 59.94 }),
  CallFunction: () => ({ value: undefined }),
  Fullscreen: () => ({ success: true }),
  HtmlButtonResponse: () => ({ response: 0, rt: 812.3, stimulus: "<p>" }),
  HtmlKeyboardResponse: () => ({ response: null, rt: null }),
  ImageButtonResponse: () => ({ response: 2, rt: 640.1 }),
  ImageKeyboardResponse: () => ({ response: null, rt: null }),
  ImageSliderResponse: () => ({ response: "64", rt: 903, slider_start: 37 }),
  Instructions: () => ({ rt: 5012, view_history: [{ page_index: 0, viewing_time: 2000 },
                                                   { page_index: 1, viewing_time: 3012 }] }),
  Preload: () => ({ success: true, timeout: false, failed_images: [] }),
  SurveyHtmlForm: () => ({ response: { age: "41", gender: "woman" }, rt: 4000 }),
  SurveyLikert: () => ({ response: { Q0: 2 }, rt: 700 }),
  SurveyText: () => ({ response: { free_text: "looks cross" }, rt: 1500 }),
  VideoButtonResponse: () => ({ response: 1, rt: 1210, stimulus: ["/stimuli/c.webm"] }),
};

/** Stand-ins for the plugin classes: each knows its name. */
const plugins = Object.fromEntries(Object.keys(PLUGIN_DATA).map((name) => [name, { pluginName: name }]));

const CHOICES = ["anger", "happiness", "fear"].map((label) => ({ text: label, label }));
const SLIDER = { name: "intensity", scale: "slider", min: 0, max: 100, start: 37, prompt: "How intense?",
                 anchors: ["not at all", "extremely"], require_movement: true };
const LIKERT = { name: "confidence", scale: "likert", points: 5, min: 1, max: 5, prompt: "How sure?",
                 anchors: ["not at all", "completely"] };
const TRIAL = { kind: "trial", record: true, image: "/stimuli/a.png", image_px: 240, choices: CHOICES,
                prompt: "Which emotion?", fixation_ms: 100, stimulus_ms: 0, ratings: [SLIDER] };

/** Plan nodes of every kind, several ways each (the server's plan gives them the same keys). */
const NODES = [
  { kind: "consent", record: true, paragraphs: ["Take part?"], accept_text: "Yes", decline_text: "No" },
  { kind: "browser-check", record: true, min_width: 800, min_height: 600 },
  { kind: "browser-check", record: true, min_width: 4000, min_height: 600 },
  { kind: "fullscreen", record: true, rerun: true, message: "Full screen, please." },
  { kind: "instructions", record: true, pages: ["One", "Two"] },
  { kind: "demographics", record: true,
    questions: [{ name: "age", type: "number", prompt: "Age" },
                { name: "gender", type: "choice", prompt: "Gender", choices: ["woman", "man"] },
                { name: "country", type: "text", prompt: "Country" }] },
  { kind: "preload", record: false, rerun: true, images: ["/stimuli/a.png"] },
  { kind: "break", record: true, text: "A break." },
  TRIAL,
  { ...TRIAL, ratings: [SLIDER, LIKERT], free_text: "One word?", phase: "practice",
    feedback: { correct: "anger", text: "anger", ms: 300 } },
  { ...TRIAL, fixation_ms: 0, stimulus_ms: 150, after_stimulus: "mask", mask: "/stimuli/mask.png",
    ratings: [LIKERT], free_text: "One word?" },
  { ...TRIAL, stimulus_ms: 100, after_stimulus: "blank", ratings: [] },
  { ...TRIAL, image: "/stimuli/c.webm", ratings: [LIKERT],
    clip: { fps: 10, frames: 7, duration_ms: 700, apex_onset_ms: 300, response_during: false } },
  { kind: "preload", record: false, rerun: true, images: [], videos: ["/stimuli/c.webm"] },
].map((node, index) => ({ index, ...node }));

/** Run `node`'s parts as jsPsych would (no DOM: on_load is left out); what it recorded and stopped. */
async function runNode(node, simulate = null) {
  const records = [];
  const stops = [];
  const run = { plugins, simulate, hooks: { fullscreenExits: 0 }, jsPsych: null,
                record: (n, data) => records.push({ node: n.index, data }), stop: (state) => stops.push(state),
                observation: () => null };
  const parts = BUILDERS[node.kind].build(node, run);
  assert.ok(Array.isArray(parts) && parts.length > 0, `${node.kind}: no parts`);
  for (const part of parts) {
    assert.ok(part.type && PLUGIN_DATA[part.type.pluginName], `${node.kind}: a part without a known plugin`);
    if (part.on_start) part.on_start(part);
    if (part.on_finish) await part.on_finish(PLUGIN_DATA[part.type.pluginName]());
  }
  return { records, stops };
}

/** `value` is of the type `spec` declares (null only where nullable), its members too. */
function checkValue(value, spec, where) {
  if (value === null) {
    assert.ok(spec.nullable, `${where} is null, which its declaration does not allow`);
    return;
  }
  const ok = {
    boolean: () => typeof value === "boolean",
    integer: () => Number.isInteger(value),
    number: () => typeof value === "number" && Number.isFinite(value),
    string: () => typeof value === "string",
    object: () => typeof value === "object" && !Array.isArray(value),
    array: () => Array.isArray(value),
  }[spec.type];
  assert.ok(ok(), `${where} = ${JSON.stringify(value)} is not of type ${spec.type}`);
  if (spec.values) for (const [k, v] of Object.entries(value)) checkRecord(v, spec.values, `${where}.${k}`);
  if (spec.items) value.forEach((v, i) => checkRecord(v, spec.items, `${where}[${i}]`));
}

function checkRecord(data, fields, where) {
  assert.deepEqual(Object.keys(data).sort(), Object.keys(fields).sort(), `${where}: the fields written`);
  for (const [name, spec] of Object.entries(fields)) checkValue(data[name], spec, `${where}.${name}`);
}

function checkDeclaration(fields, where) {
  for (const [name, spec] of Object.entries(fields)) {
    assert.ok(TYPES.has(spec.type), `${where}.${name}: type ${spec.type}`);
    assert.ok(typeof spec.description === "string" && spec.description.length > 5, `${where}.${name}: description`);
    if (spec.values) checkDeclaration(spec.values, `${where}.${name}`);
    if (spec.items) checkDeclaration(spec.items, `${where}.${name}`);
  }
}

describe("node builders", () => {
  before(() => {
    globalThis.window = { innerWidth: 1024 }; // the Likert scale's width
    globalThis.document = { fullscreenElement: { id: "html" } };
  });
  after(() => {
    delete globalThis.window;
    delete globalThis.document;
  });

  test("every kind declares its fields, each with a type and a description", () => {
    assert.deepEqual(Object.keys(FIELDS).sort(),
      ["break", "browser-check", "consent", "demographics", "fullscreen", "instructions", "preload", "trial"]);
    for (const [kind, fields] of Object.entries(FIELDS)) checkDeclaration(fields, kind);
    assert.deepEqual(FIELDS.preload, {}, "preloading records nothing");
  });

  for (const simulate of [null, "data-only", "visual"]) {
    for (const node of NODES) {
      test(`${node.kind} node ${node.index}${simulate ? ` (simulate=${simulate})` : ""} writes its declared fields`,
        async () => {
          const { records } = await runNode(node, simulate);
          if (!node.record) {
            assert.deepEqual(records, []);
            return;
          }
          assert.equal(records.length, 1, "one record per node");
          assert.equal(records[0].node, node.index);
          checkRecord(records[0].data, FIELDS[node.kind], node.kind);
        });
    }
  }

  test("what the plugins reported is what the records hold", async () => {
    const get = async (i, simulate = null) => (await runNode(NODES[i], simulate)).records[0].data;
    assert.deepEqual(await get(0), { consent: true });
    assert.deepEqual(await get(1), { width: 1280, height: 720, browser: "chrome", browser_version: "150.0",
                                     mobile: false, os: "linux", fullscreen: true, vsync_rate: 59.94, passed: true });
    assert.deepEqual(await get(3), { fullscreen: true });
    assert.deepEqual(await get(3, "visual"), { fullscreen: false }, "a simulated participant stays windowed");
    assert.deepEqual(await get(4), { rt: 5012, view_history: [{ page_index: 0, viewing_time: 2000 },
                                                               { page_index: 1, viewing_time: 3012 }] });
    assert.deepEqual(await get(5), { responses: { age: 41, gender: "woman", country: null } });
    assert.deepEqual(await get(7), { rt: 812.3 });
    const t = await get(9);
    assert.equal(t.choice, 2);
    assert.equal(t.rt, 640.1, "without a measured onset: the plugin's rt");
    assert.deepEqual(t.ratings, { intensity: { value: 64, start: 37, moved: true, rt: 903 },
                                  confidence: { value: 3, start: null, moved: null, rt: 700 } });
    assert.equal(t.free_text, "looks cross");
    assert.equal(t.simulated, false);
    assert.equal((await get(9, "data-only")).simulated, true);
    assert.equal((await get(10)).rt, 640.1 + 150, "after a mask: the buttons came stimulus_ms after the face");
  });

  test("declining consent and a window too small stop the study", async () => {
    const declined = { ...NODES[0] };
    const stops = [];
    const run = { plugins, simulate: null, hooks: { fullscreenExits: 0 }, record: () => {},
                  stop: (s) => stops.push(s), observation: () => null };
    const [part] = BUILDERS.consent.build(declined, run);
    await part.on_finish({ response: 1, rt: 1 });
    assert.deepEqual(stops, ["declined"]);
    assert.deepEqual((await runNode(NODES[2])).stops, ["excluded"]);
    assert.deepEqual((await runNode(NODES[1])).stops, []);
  });

  test("preloading asks again for the pictures that failed, after a growing wait, until all have come", () => {
    const waits = [];
    const run = { plugins, simulate: null, hooks: {}, record: () => {}, stop: () => {}, observation: () => null,
                  waiting: (what) => waits.push(what) };
    const node = { index: 0, kind: "preload", record: false, rerun: true, images: ["/a.png", "/b.png", "/a.png"] };
    const parts = BUILDERS.preload.build(node, run);
    const [load, pause] = parts;
    const round = (fails) => {
      load.on_start();
      const asked = load.images();
      for (const src of fails) load.on_error(src);
      load.on_finish({ success: !fails.length });
      return asked;
    };
    assert.deepEqual(round(["/a.png", "/b.png"]), ["/a.png", "/b.png"], "every picture once");
    assert.ok(parts.loop() && pause.trial_duration() === 1000 && /Waiting for the study server/.test(pause.stimulus()));
    assert.match(load.message(), /2 of 2 still to come/);
    assert.deepEqual(round(["/b.png"]), ["/a.png", "/b.png"]);
    assert.ok(parts.loop() && pause.trial_duration() === 2000, "the wait doubles");
    assert.deepEqual(round([]), ["/b.png"], "only what is still missing is asked for again");
    assert.ok(!parts.loop() && pause.trial_duration() === 0 && pause.stimulus() === "");
    assert.deepEqual(waits, ["pictures", "pictures", null], "the status line waits, then clears");
  });

  test("preloading asks again for a clip until jsPsych holds its blob (a refused clip reports no error)", () => {
    const buffers = {};
    const run = { plugins, simulate: null, hooks: {}, record: () => {}, stop: () => {}, observation: () => null,
                  waiting: () => {}, jsPsych: { pluginAPI: { getVideoBuffer: (src) => buffers[src] } } };
    const node = { index: 0, kind: "preload", record: false, rerun: true, images: ["/a.png"],
                   videos: ["/c.webm", "/d.webm"] };
    const parts = BUILDERS.preload.build(node, run);
    const [load] = parts;
    load.on_start();
    assert.deepEqual(load.video(), ["/c.webm", "/d.webm"]);
    buffers["/c.webm"] = "blob:c";
    load.on_finish({ success: true });
    assert.ok(parts.loop(), "a clip without its blob is still missing");
    assert.match(load.message(), /1 of 3 still to come/);
    load.on_start();
    assert.deepEqual(load.images(), [], "the pictures came");
    assert.deepEqual(load.video(), ["/d.webm"]);
    buffers["/d.webm"] = "blob:d";
    load.on_finish({ success: true });
    assert.ok(!parts.loop());
    // a data-only simulation loads nothing (no blob ever comes): only an error keeps a clip missing
    const dry = BUILDERS.preload.build(node, { ...run, simulate: "data-only",
      jsPsych: { pluginAPI: { getVideoBuffer: () => undefined } } });
    dry[0].on_start();
    dry[0].on_finish({ success: true });
    assert.ok(!dry.loop(), "a data-only run does not wait for blobs forever");
  });

  test("a clip trial plays the clip with the video plugin, its buttons live as the node says", () => {
    const clip = NODES.find((n) => n.clip);
    const run = { plugins, simulate: null, hooks: { fullscreenExits: 0 }, record: () => {}, stop: () => {},
                  observation: () => null };
    const parts = BUILDERS.trial.build(clip, run);
    const video = parts.find((p) => p.type.pluginName === "VideoButtonResponse");
    assert.deepEqual(video.stimulus, ["/stimuli/c.webm"]);
    assert.equal(video.response_allowed_while_playing, false);
    assert.equal(video.autoplay, true);
    assert.equal(video.controls, false);
    assert.equal(video.height, 240);
    const during = BUILDERS.trial.build({ ...clip, clip: { ...clip.clip, response_during: true } }, run);
    assert.equal(during.find((p) => p.type.pluginName === "VideoButtonResponse").response_allowed_while_playing, true);
    const likert = parts.find((p) => p.type.pluginName === "SurveyLikert");
    assert.equal(likert.preamble, null, "a clip is not shown again while it is rated");
  });
});
