// Plan nodes onto stock jsPsych 8 plugins: every kind of node but the trial (trial.js).
//
// A builder is `{kind, fields, build(node, run)}`. `build` returns the node's jsPsych trials (its "parts");
// a recording node calls `run.record(node, data)` once, when its last part finishes. `fields` declares the
// record's `data` as jsPsych plugins declare theirs: name -> {type, nullable, description}, `type` one of
// JSON Schema's ("boolean", "integer", "number", "string", "object", "array"; "number" includes integers),
// `nullable` when the field may be null, and for an object of records or an array of them the fields of
// each (`values`, `items`). The server validates each kind's data against the same fields
// (study/server/bodies.py; tests/test_client_units.py holds the two together).
//
// `run` is what builders share with the page (boot.js): `plugins` (the jsPsych plugin classes by name, e.g.
// `plugins.HtmlButtonResponse`), `simulate` (null, "data-only" or "visual"), `hooks` (window.facsim),
// `jsPsych` (the instance, once made: for callbacks only), `record(node, data)`, `stop(state)` (end the
// timeline after this node, the page's state becoming `state`), `observation(node)` (the observer hook's
// answer, or null), `waiting(what)` (the status line says the page waits for the server; null: done).
// The parts may carry `loop`, a function: the node's parts run again while it returns true (jsPsych's
// loop_function of the node's timeline).

import { Backoff } from "./net.js";
import { esc, finite, shortText, SHORT_MAX, textHtml } from "./util.js";

/** Make the node's record when its last part finishes: `finish(data)` runs after the part's own on_finish. */
export function finishWith(parts, finish) {
  const last = parts[parts.length - 1];
  const own = last.on_finish;
  last.on_finish = (data) => Promise.resolve(own ? own(data) : undefined).then(() => finish(data));
  return parts;
}

const ms = (description) => ({ type: "number", nullable: true, description });

export const consent = {
  kind: "consent",
  fields: { consent: { type: "boolean", description: "true: the participant agreed; false ends the study" } },
  build(node, run) {
    const paragraphs = (node.paragraphs || []).map((p) => `<p>${esc(p).replace(/\n/g, "<br>")}</p>`).join("");
    return finishWith(
      [
        {
          type: run.plugins.HtmlButtonResponse,
          stimulus: `<div class="facsim-text facsim-consent">${paragraphs}</div>`,
          choices: [esc(node.accept_text || "I agree"), esc(node.decline_text || "I do not agree")],
          button_layout: "flex",
          simulation_options: { data: { response: 0 } },
        },
      ],
      (data) => {
        const agreed = data.response === 0;
        run.record(node, { consent: agreed });
        if (!agreed) run.stop("declined");
      }
    );
  },
};

export const browserCheck = {
  kind: "browser-check",
  fields: {
    width: { type: "integer", nullable: true, description: "the window's inner width (CSS px)" },
    height: { type: "integer", nullable: true, description: "the window's inner height (CSS px)" },
    browser: { type: "string", nullable: true, description: "the browser's name, as the plugin detects it" },
    browser_version: { type: "string", nullable: true, description: "the browser's version" },
    mobile: { type: "boolean", nullable: true, description: "a mobile device" },
    os: { type: "string", nullable: true, description: "the operating system" },
    fullscreen: { type: "boolean", nullable: true, description: "the browser can go fullscreen" },
    vsync_rate: { type: "number", nullable: true, description: "measured screen refreshes per second" },
    passed: { type: "boolean", description: "the window is at least the node's min_width x min_height" },
  },
  build(node, run) {
    const minW = node.min_width || 0;
    const minH = node.min_height || 0;
    const fits = (d) => (d.width || 0) >= minW && (d.height || 0) >= minH;
    return finishWith(
      [
        {
          type: run.plugins.BrowserCheck,
          features: ["width", "height", "browser", "browser_version", "mobile", "os", "fullscreen", "vsync_rate"],
          minimum_width: minW,
          minimum_height: minH,
          window_resize_message:
            "<p>Your browser window is too small for this study. Please make it larger, or maximise it.</p>" +
            '<p>It needs to be at least <span id="browser-check-min-width"></span> &times; ' +
            '<span id="browser-check-min-height"></span> pixels; it is now ' +
            '<span id="browser-check-actual-width"></span> &times; ' +
            '<span id="browser-check-actual-height"></span>.</p>',
          resize_fail_button_text: "I cannot make the window any larger",
          inclusion_function: fits,
          exclusion_message: () =>
            '<div class="facsim-text"><p>Sorry: this study needs a larger browser window or screen, so it ' +
            "cannot go on in this browser. Thank you for your interest.</p></div>",
        },
      ],
      (data) => {
        const passed = fits(data);
        run.record(node, {
          width: typeof data.width === "number" ? Math.round(data.width) : null,
          height: typeof data.height === "number" ? Math.round(data.height) : null,
          browser: shortText(data.browser),
          browser_version: shortText(data.browser_version),
          mobile: typeof data.mobile === "boolean" ? data.mobile : null,
          os: shortText(data.os),
          fullscreen: typeof data.fullscreen === "boolean" ? data.fullscreen : null,
          vsync_rate: finite(data.vsync_rate),
          passed,
        });
        if (!passed) run.stop("excluded");
      }
    );
  },
};

export const fullscreen = {
  kind: "fullscreen",
  fields: { fullscreen: { type: "boolean", description: "the page was fullscreen once the node ended" } },
  build(node, run) {
    if (run.simulate) {
      // fullscreen needs a real user gesture: a simulated participant stays windowed
      return finishWith([{ type: run.plugins.CallFunction, func: () => {} }], () => {
        run.record(node, { fullscreen: false });
      });
    }
    return finishWith(
      [
        {
          type: run.plugins.Fullscreen,
          fullscreen_mode: true,
          message: `<div class="facsim-text">${textHtml(node.message || "The study runs in full screen.")}</div>`,
          button_label: "Continue in full screen",
          delay_after: 300,
        },
      ],
      () => {
        run.record(node, { fullscreen: !!document.fullscreenElement });
      }
    );
  },
};

export const instructions = {
  kind: "instructions",
  fields: {
    rt: ms("ms from the first page's onset to leaving the last"),
    view_history: {
      type: "array",
      description: "each page viewed, in order (going back included)",
      items: {
        page_index: { type: "integer", description: "the page's index, from 0" },
        viewing_time: ms("ms the page was shown"),
      },
    },
  },
  build(node, run) {
    return finishWith(
      [
        {
          type: run.plugins.Instructions,
          pages: (node.pages || [""]).map((p) => `<div class="facsim-text">${textHtml(p)}</div>`),
          show_clickable_nav: true,
          allow_backward: true,
          button_label_previous: "Back",
          button_label_next: "Next",
        },
      ],
      (data) => {
        run.record(node, {
          rt: finite(data.rt),
          view_history: (data.view_history || []).map((v) => ({
            page_index: v.page_index,
            viewing_time: finite(v.viewing_time),
          })),
        });
      }
    );
  },
};

function demographicsForm(questions) {
  return questions
    .map((q, i) => {
      const id = `facsim-q-${i}`;
      const label = `<label for="${id}">${esc(q.prompt)}</label>`;
      let input;
      if (q.type === "number") {
        input = `<input type="number" id="${id}" name="${esc(q.name)}" min="0" max="150" step="1" inputmode="numeric">`;
      } else if (q.type === "choice") {
        const options = (q.choices || []).map((c) => `<option value="${esc(c)}">${esc(c)}</option>`).join("");
        input = `<select id="${id}" name="${esc(q.name)}"><option value="">(choose)</option>${options}</select>`;
      } else {
        input = `<input type="text" id="${id}" name="${esc(q.name)}" maxlength="${SHORT_MAX}">`;
      }
      return `<div class="facsim-question">${label}${input}</div>`;
    })
    .join("");
}

function demographicValue(q, raw) {
  if (raw === undefined || raw === null || raw === "") return null;
  if (q.type === "number") {
    const n = Number(raw);
    return Number.isFinite(n) ? n : null;
  }
  return shortText(raw);
}

function simulatedDemographics(questions) {
  const out = {};
  for (const q of questions) {
    if (q.type === "number") out[q.name] = 18 + Math.floor(Math.random() * 50);
    else if (q.type === "choice" && q.choices && q.choices.length) {
      out[q.name] = q.choices[Math.floor(Math.random() * q.choices.length)];
    } else out[q.name] = "simulated";
  }
  return out;
}

export const demographics = {
  kind: "demographics",
  fields: {
    responses: {
      type: "object",
      description: "question name -> the answer: a number for a number question, else the text; null if blank",
    },
  },
  build(node, run) {
    const questions = node.questions || [];
    const answer = (raw) => {
      const responses = {};
      for (const q of questions) responses[q.name] = demographicValue(q, raw[q.name]);
      run.record(node, { responses });
    };
    if (run.simulate) {
      // plugin-survey-html-form cannot simulate: answer as a simulated participant would
      return finishWith([{ type: run.plugins.CallFunction, func: () => {} }], () => {
        const obs = run.observation(node);
        answer(obs ? obs.responses : simulatedDemographics(questions));
      });
    }
    return finishWith(
      [
        {
          type: run.plugins.SurveyHtmlForm,
          preamble: '<div class="facsim-text"><p>A few questions about you. You may leave any of them blank.</p></div>',
          html: `<div class="facsim-form">${demographicsForm(questions)}</div>`,
          button_label: "Continue",
          autocomplete: false,
        },
      ],
      (data) => answer(data.response || {})
    );
  },
};

/**
 * Preloading, until every picture and clip has arrived: the preload plugin loads what is still missing
 * (continuing after an error; clips as jsPsych preloads video, whole, into a blob the video plugin plays),
 * then, while something is missing, a screen that says the page waits for the server stays up for the
 * backoff's wait (1 s doubling to 15 s) and the missing files are asked for again; a server that was down,
 * restarting or overloaded is waited for, and the study goes on by itself once it answers. A clip counts as
 * arrived once jsPsych holds its blob (a refused request reports no error for video); in a data-only
 * simulation, which loads nothing, once no error was reported.
 */
export const preload = {
  kind: "preload",
  fields: {}, // records nothing
  build(node, run) {
    const all = [...new Set(node.images || [])];
    const allVideos = [...new Set(node.videos || [])];
    let pending = all; // the pictures not loaded yet
    let pendingVideos = allVideos; // the clips not loaded yet
    let failed = new Set();
    let tries = 0;
    const backoff = new Backoff();
    const missing = () => pending.length + pendingVideos.length;
    const waitingHtml = () =>
      '<div class="facsim-text"><p>Waiting for the study server to send the pictures ' +
      `(${missing()} of ${all.length + allVideos.length} still to come). This page goes on by itself as soon as ` +
      "they arrive: your answers so far are saved.</p></div>";
    const parts = [
      {
        type: run.plugins.Preload,
        images: () => pending,
        video: () => pendingVideos,
        show_progress_bar: true,
        message: () => (tries === 0 ? '<p class="facsim-quiet">Loading the pictures...</p>' : waitingHtml()),
        continue_after_error: true,
        on_start: () => {
          failed = new Set();
        },
        on_error: (src) => failed.add(src),
        on_finish: () => {
          tries++;
          pending = pending.filter((src) => failed.has(src));
          // (a data-only simulation loads nothing: there only the errors count)
          const api = run.simulate !== "data-only" && run.jsPsych && run.jsPsych.pluginAPI;
          pendingVideos = pendingVideos.filter((src) => failed.has(src) || (api && !api.getVideoBuffer(src)));
          if (missing()) {
            if (run.waiting) run.waiting("pictures");
          } else if (tries > 1 && run.waiting) {
            run.waiting(null);
          }
        },
      },
      {
        // the wait before the next try (none once everything has loaded)
        type: run.plugins.HtmlKeyboardResponse,
        stimulus: () => (missing() ? waitingHtml() : ""),
        choices: "NO_KEYS",
        trial_duration: () => (missing() ? backoff.next() : 0),
      },
    ];
    parts.loop = () => missing() > 0;
    return parts;
  },
};

export const pause = {
  kind: "break",
  fields: { rt: ms("ms from the break screen's onset to the click on Continue") },
  build(node, run) {
    return finishWith(
      [
        {
          type: run.plugins.HtmlButtonResponse,
          stimulus: `<div class="facsim-text">${textHtml(node.text || "Time for a short break.")}</div>`,
          choices: ["Continue"],
          button_layout: "flex",
        },
      ],
      (data) => {
        run.record(node, { rt: finite(data.rt) });
      }
    );
  },
};
