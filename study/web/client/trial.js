// The trial node: fixation, the face (with a mask: the face alone, then the mask with the buttons; a clip:
// jsPsych's video-button-response, the buttons live while it plays or once it has played, as the node says),
// one rating screen per rating, free text, practice feedback; one record after the last part.

import { finishWith } from "./nodes.js";
import { simulationData } from "./observer.js";
import { clipTiming, faceGone, faceTiming, watchClicks, watchClip, watchFace } from "./timing.js";
import { BLANK_IMAGE, esc, finite, FREE_TEXT_MAX, plainText, round3 } from "./util.js";

const ms = (description) => ({ type: "number", nullable: true, description });

/** A Likert rating's labels: one per point; with two anchors, the ends only; else the points' numbers. */
function ratingLabels(r) {
  const points = r.points || 7;
  const anchors = (r.anchors || []).map(esc);
  const labels = [];
  for (let i = 0; i < points; i++) {
    if (anchors.length === points) labels.push(anchors[i]);
    else if (anchors.length === 2 && (i === 0 || i === points - 1)) labels.push(anchors[i === 0 ? 0 : 1]);
    else labels.push(anchors.length === 2 ? "" : String(i + 1));
  }
  return labels;
}

/** The record's timing fields: a picture's (timing.js faceTiming), and a clip's frames (clipTiming). */
function clipRecord(t) {
  const face = faceTiming(t.face || {});
  const { apex_onset, ...frames } = clipTiming(t.clip, face.frame_interval);
  return { onset: face.onset, apex_onset, offset: face.offset, duration: face.duration,
    frame_interval: face.frame_interval, ...frames };
}

export const trial = {
  kind: "trial",
  fields: {
    choice: { type: "integer", nullable: true, description: "the index of the button chosen, in the order shown" },
    rt: ms("ms from the face's measured onset (a clip's first frame) to the click (without an onset: the plugin's rt)"),
    rt_apex: ms("a clip: ms from its apex frame's measured presentation to the click (null: before it, or a picture)"),
    onset: ms("the rAF timestamp of the first frame that drew the face; a clip: its first frame's presentation time"),
    apex_onset: ms("a clip: the presentation time of its first frame at or after the apex (performance.now() clock)"),
    offset: ms("the rAF timestamp of the frame that took the face off"),
    duration: ms("offset - onset"),
    frame_interval: ms("the median interval between the frames drawn while the face was up"),
    frames_presented: { type: "integer", nullable: true, description: "a clip: its frames seen presented" },
    frames_dropped: { type: "integer", nullable: true, description: "a clip: frames never presented between the first and last presented" },
    frames_repeated: { type: "integer", nullable: true, description: "a clip: display refreshes a frame stayed past its due time" },
    timing_source: { type: "string", nullable: true, description: "a clip: requestVideoFrameCallback or requestAnimationFrame" },
    ratings: {
      type: "object",
      description: "rating name -> the answer",
      values: {
        value: { type: "number", nullable: true, description: "a slider's value; a Likert rating's point, 1..points" },
        start: { type: "number", nullable: true, description: "the slider's start (null for Likert)" },
        moved: { type: "boolean", nullable: true, description: "the slider was moved (null for Likert)" },
        rt: ms("ms from the rating screen's onset to Continue"),
      },
    },
    free_text: { type: "string", nullable: true, description: "the free-text answer, at most 5000 characters" },
    fullscreen_exits: { type: "integer", description: "exits from fullscreen during the trial" },
    simulated: { type: "boolean", description: "made by jsPsych's simulation" },
  },

  build(node, run) {
    const { plugins } = run;
    const t = { node, choice: null, rt: null, rtApex: null, ratings: {}, free_text: null, face: null, clip: null,
      clickAt: null };
    const parts = [];
    const timed = node.stimulus_ms > 0;
    const masked = timed && node.after_stimulus === "mask" && !!node.mask;
    const buttons = (node.choices || []).map((c) => esc(c.text));
    const prompt = node.prompt ? `<p class="facsim-prompt">${esc(node.prompt)}</p>` : null;
    const simulated = !!run.simulate;
    const measure = { dataOnly: run.simulate === "data-only" };
    let exits0 = 0;
    const obs = simulated ? run.observation(node) : null; // the observer hook's answer (simulation only)

    // invisible copies of the buttons and the question: a screen without them (the fixation cross, a masked
    // face) keeps the face where the response screen shows it, so the cross marks the face's centre
    const ghost =
      '<div class="jspsych-btn-group-flex facsim-ghost" aria-hidden="true">' +
      buttons.map((b) => `<button class="jspsych-btn" disabled tabindex="-1">${b}</button>`).join("") +
      "</div>" + (prompt || "");

    if (node.fixation_ms > 0) {
      parts.push({
        type: plugins.HtmlKeyboardResponse,
        stimulus: `<div class="facsim-fixation" style="height:${node.image_px}px">+</div>${ghost}`,
        choices: "NO_KEYS",
        trial_duration: node.fixation_ms,
        response_ends_trial: false,
      });
    }

    // the response: the rt counts from the face's measured onset when both it and the click were seen
    const afterChoice = (data, extra) => {
      t.ended = true;
      clearTimeout(t.backstop);
      if (t.unwatch) t.unwatch();
      t.choice = typeof data.response === "number" ? data.response : null;
      if (t.choice !== null) {
        if (t.face && t.face.onset !== null && t.clickAt !== null) t.rt = t.clickAt - t.face.onset;
        else t.rt = finite(data.rt) === null ? null : data.rt + (extra || 0);
        const apex = t.clip ? clipTiming(t.clip, 0).apex_onset : null;
        if (apex !== null && t.clickAt !== null && t.clickAt >= apex) t.rtApex = t.clickAt - apex;
      }
      return faceGone(t);
    };

    if (node.clip) {
      // a clip: played muted (it has no sound; a muted clip may start without a gesture), its frames timed
      parts.push({
        type: plugins.VideoButtonResponse,
        stimulus: [node.image],
        height: node.image_px,
        choices: buttons,
        button_layout: "flex",
        prompt,
        autoplay: true,
        controls: false,
        response_allowed_while_playing: node.clip.response_during !== false,
        on_load: () => {
          const video = document.getElementById("jspsych-video-button-response-stimulus");
          if (video) {
            video.muted = true;
            video.playsInline = true;
          }
          watchClip(t, video, node.clip, { dataOnly: measure.dataOnly || !video });
          watchClicks(t, run.jsPsych.getDisplayElement());
        },
        on_finish: (data) => afterChoice(data, 0),
      });
      if (obs) parts[parts.length - 1].simulation_options = { data: { response: obs.choice, rt: obs.rt } };
    } else if (masked) {
      // the face alone for stimulus_ms (no response possible), then the mask with the buttons
      parts.push({
        type: plugins.ImageKeyboardResponse,
        stimulus: node.image,
        stimulus_height: node.image_px,
        choices: "NO_KEYS",
        trial_duration: node.stimulus_ms + 250, // a backstop: the face is taken off by frame count
        response_ends_trial: false,
        prompt: ghost,
        on_load: () => {
          t.inFace = true;
          watchFace(t, node.image, node.stimulus_ms, () => {
            if (t.inFace) run.jsPsych.finishTrial({}); // the mask replaces the face in this same frame
          }, measure);
        },
        on_finish: () => {
          t.inFace = false;
          clearTimeout(t.backstop);
        },
      });
      parts.push({
        type: plugins.ImageButtonResponse,
        stimulus: node.mask,
        stimulus_height: node.image_px,
        choices: buttons,
        button_layout: "flex",
        prompt,
        on_load: () => {
          faceGone(t); // when the backstop ended the face: the mask's first frame
          watchClicks(t, run.jsPsych.getDisplayElement());
        },
        on_finish: (data) => afterChoice(data, node.stimulus_ms),
      });
      if (obs) {
        // the buttons come with the mask: its rt counts from the mask, the record's from the face
        parts[parts.length - 1].simulation_options = {
          data: { response: obs.choice, rt: Math.max(0, obs.rt - node.stimulus_ms) },
        };
      }
    } else {
      parts.push({
        type: plugins.ImageButtonResponse,
        stimulus: node.image,
        stimulus_height: node.image_px,
        choices: buttons,
        button_layout: "flex",
        prompt,
        on_load: () => {
          const el = document.getElementById("jspsych-image-button-response-stimulus");
          watchFace(t, node.image, timed ? node.stimulus_ms : 0, () => {
            if (el) el.style.visibility = "hidden"; // what the plugin's stimulus_duration does, by frame
          }, measure);
          watchClicks(t, run.jsPsych.getDisplayElement());
        },
        on_finish: (data) => afterChoice(data, 0),
      });
      if (obs) parts[parts.length - 1].simulation_options = { data: { response: obs.choice, rt: obs.rt } };
    }

    for (const r of node.ratings || []) {
      const showFace = !timed && !node.clip; // a face shown for a set time, or a clip, is not shown again while rated
      const ratingRt = obs ? (obs.rating_rts || {})[r.name] : undefined;
      if (r.scale === "likert") {
        parts.push({
          type: plugins.SurveyLikert,
          preamble: showFace
            ? `<img class="facsim-rating-face" alt="" src="${esc(node.image)}" ` +
              `style="height:${Math.round(node.image_px * 0.8)}px">`
            : null,
          // unnamed (so Q0): the plugin's visual simulation looks its radio buttons up by the data key
          questions: [{ prompt: esc(r.prompt), labels: ratingLabels(r), required: true }],
          button_label: "Continue",
          scale_width: Math.max(300, Math.min(600, window.innerWidth - 80)),
          simulation_options: obs ? simulationData({ response: { Q0: obs.ratings[r.name] - 1 } }, ratingRt) : undefined,
          on_finish: (data) => {
            const v = data.response ? data.response.Q0 : null;
            t.ratings[r.name] = {
              // the plugin reports the 0-based index of the point; stored as the point itself, 1..points
              value: typeof v === "number" ? v + 1 : null,
              start: null,
              moved: null,
              rt: finite(data.rt),
            };
          },
        });
      } else {
        let moved = false;
        const anchors = r.anchors && r.anchors.length === 2 ? r.anchors.map(esc) : [];
        parts.push({
          type: plugins.ImageSliderResponse,
          stimulus: showFace ? node.image : BLANK_IMAGE,
          stimulus_height: showFace ? Math.round(node.image_px * 0.8) : 1,
          min: r.min,
          max: r.max,
          slider_start: r.start,
          step: 1,
          labels: anchors,
          slider_width: 500,
          require_movement: !!r.require_movement,
          prompt: `<p class="facsim-prompt">${esc(r.prompt)}</p>`,
          button_label: "Continue",
          simulation_options: obs ? simulationData({ response: obs.ratings[r.name] }, ratingRt) : undefined,
          on_load: () => {
            moved = false;
            const el = document.getElementById("jspsych-image-slider-response-response");
            if (!el) return;
            for (const type of ["input", "change", "mousedown", "touchstart", "keydown"]) {
              el.addEventListener(type, () => {
                moved = true;
              });
            }
          },
          on_finish: (data) => {
            const value = finite(typeof data.response === "string" ? Number(data.response) : data.response);
            t.ratings[r.name] = {
              value,
              start: finite(r.start),
              moved: moved || (value !== null && value !== r.start),
              rt: finite(data.rt),
            };
          },
        });
      }
    }

    if (node.free_text) {
      parts.push({
        type: plugins.SurveyText,
        questions: [{ prompt: esc(node.free_text), name: "free_text", rows: 3, columns: 50, required: false }],
        button_label: "Continue",
        simulation_options: obs ? { data: { response: { free_text: obs.free_text ?? null } } } : undefined,
        on_finish: (data) => {
          const v = data.response ? data.response.free_text : null;
          t.free_text = plainText(v, FREE_TEXT_MAX);
        },
      });
    }

    if (node.feedback) {
      const fb = node.feedback;
      parts.push({
        type: plugins.HtmlKeyboardResponse,
        stimulus: () => {
          const right =
            typeof fb.correct === "number"
              ? t.choice === fb.correct
              : t.choice !== null && node.choices[t.choice] && node.choices[t.choice].label === fb.correct;
          return right
            ? '<p class="facsim-feedback facsim-right">Correct</p>'
            : `<p class="facsim-feedback facsim-wrong">The answer was: ${esc(fb.text)}</p>`;
        },
        choices: "NO_KEYS",
        trial_duration: fb.ms || 1000,
        response_ends_trial: false,
      });
    }

    parts[0].on_start = () => {
      exits0 = run.hooks.fullscreenExits;
    };

    return finishWith(parts, () => {
      run.record(node, {
        choice: t.choice,
        rt: round3(finite(t.rt)),
        rt_apex: round3(finite(t.rtApex)),
        ...clipRecord(t),
        ratings: t.ratings,
        free_text: t.free_text,
        fullscreen_exits: run.hooks.fullscreenExits - exits0,
        simulated,
      });
    });
  },
};
