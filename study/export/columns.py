"""The data dictionary of the tidy table: every column's name, type word, unit and meaning, in table order.

This module is the one place that names the tidy table's columns (:func:`study.export.tidy_table`) and says
what they mean; the Psych-DS ``dataset_description.json`` is written from it, so the table and its
documentation cannot drift apart.

:data:`COLUMNS` maps a column name to ``(type, description)``. ``type`` is a schema.org data type word
(``Text``, ``Integer``, ``Number``, ``Boolean``); the pandas dtype of each is in :data:`DTYPES`
(``string``, ``Int64``, ``Float64``, ``boolean``: nullable, so a missing value is ``<NA>`` in every
column). Names with ``<name>`` are families of columns, one per stimulus factor, rating or demographic
question a study has (:func:`describe_column` resolves a concrete name such as ``rating.intensity.rt_ms``).
The table's columns, in order::

    SESSION + TRIAL columns, factor.<name>..., RESPONSE columns, rating.<name>... (four per rating),
    free_text ... server_time_us (AFTER), flag_<name>... flag_reasons (FLAGS), demographic.<name>...

The type of a ``factor.`` or ``demographic.`` column follows its values: all booleans ``Boolean``, all
integers ``Integer``, all numbers ``Number``, anything else ``Text`` (a list or table as compact JSON).

In the CSV files a ``Text`` cell that begins with ``=``, ``+``, ``-``, ``@``, tab, CR or an apostrophe is
written with a leading apostrophe (:mod:`study.export.spreadsheet`; the analysis drops it when it reads the
CSV); the table in Python and the raw JSONL are not changed.
"""

from __future__ import annotations

import re

from stimuli.protocol.analysis import SESSION_FLAGS

__all__ = ["COLUMNS", "DTYPES", "UNITS", "LEADING", "RESPONSE", "RATING_PARTS", "TRAILING", "FLAGS", "FAMILIES",
           "describe_column", "type_word"]

_CLOCK = "the browser's requestAnimationFrame timestamp (ms since the page's time origin, performance.now)"
_VIDEO_CLOCK = ("the presentation time of the video frame (requestVideoFrameCallback's expectedDisplayTime, "
                "else the requestAnimationFrame timestamp of the refresh that showed it; ms since the page's "
                "time origin, performance.now)")

#: Session and trial columns, before the ``factor.`` columns.
LEADING: dict[str, tuple[str, str]] = {
    "study": ("Text", "The study's name (the protocol's [study] name)."),
    "protocol_hash": ("Text", "SHA-256 of the canonical protocol the session's plan was made from: the "
                              "preregistered version of the study."),
    "participant": ("Text", "The recruitment platform's participant id (e.g. PROLIFIC_PID), as given in the "
                            "study link."),
    "session": ("Text", "Opaque id of the participant's session (one per participant and protocol)."),
    "condition": ("Text", "The between-participants condition the session was assigned."),
    "status": ("Text", "The session's status at export: active (not finished), complete (every expected "
                       "record stored and the completion code released) or declined (consent refused); a "
                       "withdrawn or deleted session has no rows (its records were erased)."),
    "seed": ("Integer", "The randomisation seed the session's plan was drawn from (trial order, practice "
                        "sample, attention checks, button order, slider starts); with the protocol and the "
                        "stimulus set it rebuilds the plan."),
    "phase": ("Text", "practice, test or attention (an attention-check trial)."),
    "block": ("Text", "The stimulus block of a test trial; for an attention check, the block of the test trial "
                      "before it; empty for practice trials."),
    "trial": ("Integer", "The trial's number within its phase, from 1 (test trials and attention checks are "
                         "numbered separately)."),
    "node_index": ("Integer", "Position of the trial in the session's plan (every node counted, from 0): the "
                              "order in which the participant saw it."),
    "stimulus_id": ("Text", "Opaque id of the face shown: the id column of the stimulus set's manifest, which "
                            "holds its full description (AU and shape weights, skin and tint figures)."),
}

#: Response, timing and scoring columns, after the ``factor.`` columns and before the ratings.
RESPONSE: dict[str, tuple[str, str]] = {
    "response_label": ("Text", "The label of the button chosen, decoded on the server from the button order "
                               "stored in the plan and the index the browser sent; empty when no button was "
                               "chosen (a time-out) or the trial asked for no choice."),
    "response_text": ("Text", "The text of the button chosen, as the participant read it."),
    "correct_label": ("Text", "The label that scores as correct: the face's expression for a test or practice "
                              "trial (empty for a face without one, such as a morph or a domain-map point); "
                              "the instructed label for an attention check."),
    "correct": ("Boolean", "Whether response_label equals correct_label (false when no button was chosen); empty "
                           "when there is no correct label. For an attention check: whether the instructed "
                           "label was chosen."),
    "button_position": ("Integer", "Position of the button chosen, 0-based from the left (the index the browser "
                                   "sent), for position-bias checks; empty when none was chosen."),
    "n_buttons": ("Integer", "The number of buttons shown."),
    "button_order": ("Text", "The labels of the buttons in the order shown, left to right, joined by |."),
    "rt_ms": ("Number", "Response time of the choice: ms from the face's measured onset (a clip's first frame) "
                        "to the click (jsPsych's rt where no onset was measured)."),
    "onset_ms": ("Number", f"Measured onset of the face: {_CLOCK} of the first animation frame that "
                           "showed it; for a clip, the presentation time of its first frame (see "
                           "apex_onset_ms)."),
    "offset_ms": ("Number", f"Measured offset of the face: {_CLOCK} of the first animation frame after it "
                            "left the screen (after stimulus_ms, or at the response when it stayed)."),
    "duration_ms": ("Number", "Measured presentation duration, offset_ms - onset_ms (compare with "
                              "stimulus_ms)."),
    "frame_interval_ms": ("Number", "Median interval between the animation frames while the face was shown "
                                    "(1000 / the display's refresh rate)."),
    "rt_apex_ms": ("Number", "For a clip: ms from the measured presentation of its apex frame (apex_onset_ms) to "
                             "the click; empty when the click came before the apex, or for a picture."),
    "apex_onset_ms": ("Number", f"For a clip: {_VIDEO_CLOCK} of its first frame at or after the apex (the "
                                "manifest's clip.apex_onset_ms); onset_ms is then its first frame's. Empty for a "
                                "picture."),
    "frames_presented": ("Integer", "For a clip: how many of its frames were seen presented (compare with the "
                                    "manifest's clip.frames)."),
    "frames_dropped": ("Integer", "For a clip: frames between the first and the last presented that never were "
                                  "(skipped by the player)."),
    "frames_repeated": ("Integer", "For a clip: display refreshes on which a frame stayed on screen past its due "
                                   "time (the player fell behind the clip's frame rate), summed over the clip."),
    "timing_source": ("Text", "For a clip: how its frames were timed: requestVideoFrameCallback (the browser "
                              "reports each video frame it presents) or requestAnimationFrame (the playback "
                              "position read at each display refresh, where the browser lacks the former)."),
    "stimulus_ms": ("Integer", "The presentation duration the protocol asked for, ms (0: until the response)."),
}

#: The four columns of each rating ``<name>`` (``rating.<name>`` and three suffixed ones), after the response.
RATING_PARTS: dict[str, tuple[str, str]] = {
    "": ("Number", "The rating's value: the slider position (on the protocol's min..max), or the Likert "
                   "point chosen, 1 (the leftmost) to the number of points."),
    ".start": ("Number", "Where the slider started (drawn per trial from the seed when the protocol says "
                         "random); empty for a Likert scale."),
    ".moved": ("Boolean", "Whether the participant moved the slider from its start."),
    ".rt_ms": ("Number", "Response time of the rating: ms from the rating screen's onset (jsPsych's rt)."),
}

#: Columns after the ratings and before the ``demographic.`` columns.
TRAILING: dict[str, tuple[str, str]] = {
    "free_text": ("Text", "The free-text answer of the trial, when the protocol asks for one."),
    "attention_passed": ("Boolean", "For an attention check: whether the instructed label was chosen; empty "
                                    "for other trials."),
    "browser": ("Text", "The browser's name (jsPsych browser-check, e.g. chrome, firefox, safari)."),
    "browser_version": ("Text", "The browser's version (jsPsych browser-check)."),
    "os": ("Text", "The operating system (jsPsych browser-check)."),
    "mobile": ("Boolean", "Whether the browser reported a mobile device (jsPsych browser-check)."),
    "screen_width": ("Integer", "Screen width in CSS pixels, as the browser reported it when the session "
                                "opened."),
    "screen_height": ("Integer", "Screen height in CSS pixels, as the browser reported it when the session "
                                 "opened."),
    "window_width": ("Integer", "Browser window (viewport) width in CSS pixels, from the browser check, else as "
                                "reported when the session opened."),
    "window_height": ("Integer", "Browser window (viewport) height in CSS pixels, from the browser check, else "
                                 "as reported when the session opened."),
    "fullscreen_exits": ("Integer", "Times the participant left fullscreen during this trial."),
    "fullscreen_exits_total": ("Integer", "Times the participant left fullscreen during the whole session (sum "
                                          "over its trials)."),
    "simulated": ("Boolean", "True when the record was made by a simulated participant (jsPsych.simulate), "
                             "not a person: exclude these rows from any analysis of people."),
    "client_time_us": ("Integer", "The participant's clock when the browser made the record (Date.now, epoch "
                                  "milliseconds), in whole microseconds since the epoch."),
    "server_time_us": ("Integer", "The server's clock when the record was stored durably, in whole "
                                  "microseconds since the epoch."),
}

#: The session's plausibility flags (:mod:`study.server.plausibility`), after :data:`TRAILING`: one Boolean
#: ``flag_<name>`` per flag of :data:`stimuli.protocol.analysis.SESSION_FLAGS`, then their reasons.
FLAGS: dict[str, tuple[str, str]] = {
    **{f"flag_{name}": ("Boolean", f"True when the study server flagged the session: {text}. The timing checks "
                                   "run when a session completes (false for an unfinished one); the same on every "
                                   "row of a session.")
       for name, text in SESSION_FLAGS.items()},
    "flag_reasons": ("Text", "The session's flags with the reason of each, 'name: reason' joined by ' | '; empty "
                             "when it has none."),
}

#: Families of columns named after a factor, rating or question: template -> (type, description).
FAMILIES: dict[str, tuple[str, str]] = {
    "factor.<name>": ("Text", "The level of the stimulus factor <name> for the face shown, from the stimulus "
                              "set's manifest (the manifest's factor.<name> column); empty where the factor does "
                              "not apply to the face."),
    **{f"rating.<name>{part}": (kind, f"Rating <name>: {text}") for part, (kind, text) in RATING_PARTS.items()},
    "demographic.<name>": ("Text", "The participant's answer to the demographic question <name> (the same on "
                                   "every row of a session); empty when not answered."),
}

#: Every column and family of the tidy table, in table order: name -> (schema.org type word, description).
COLUMNS: dict[str, tuple[str, str]] = {
    **LEADING,
    "factor.<name>": FAMILIES["factor.<name>"],
    **RESPONSE,
    **{f"rating.<name>{part}": FAMILIES[f"rating.<name>{part}"] for part in RATING_PARTS},
    **TRAILING,
    **FLAGS,
    "demographic.<name>": FAMILIES["demographic.<name>"],
}

#: schema.org type word -> the pandas dtype of a column of that type.
DTYPES: dict[str, str] = {"Text": "string", "Integer": "Int64", "Number": "Float64", "Boolean": "boolean"}

#: Units of the columns that have one (schema.org ``unitText``).
UNITS: dict[str, str] = {
    "rt_ms": "ms", "onset_ms": "ms", "offset_ms": "ms", "duration_ms": "ms", "frame_interval_ms": "ms",
    "rt_apex_ms": "ms", "apex_onset_ms": "ms",
    "stimulus_ms": "ms", "screen_width": "px", "screen_height": "px", "window_width": "px",
    "window_height": "px", "client_time_us": "microseconds since 1970-01-01T00:00:00Z",
    "server_time_us": "microseconds since 1970-01-01T00:00:00Z", "rating.<name>.rt_ms": "ms",
}

#: What some factors of :data:`stimuli.protocol.design.FACTOR_KEYS` mean (the rest get the family text).
_FACTOR_TEXT: dict[str, str] = {
    "block": "the stimulus block (protocol [[stimuli.blocks]] name) the face belongs to",
    "design": "the block's design: factorial, list, domain-map or continuum",
    "recipes": "the recipe set the expression was built from (e.g. alkawaz2015, emfacs)",
    "expression": "the expression (emotion) displayed, the correct label of a forced choice",
    "intensity": "the expression's intensity, the blend weight 0..1 of its recipe",
    "aus": "extra FACS action units of the face, canonical tokens",
    "map_x": "x of the domain-control-map point, -1..1",
    "map_y": "y of the domain-control-map point, -1..1",
    "poles": "the domain map's pole expressions at +y, -y, +x, -x",
    "morph_from": "the expression at t = 0 of the morph continuum",
    "morph_to": "the expression at t = 1 of the morph continuum",
    "morph_t": "the position on the morph continuum, 0..1",
    "view": "the camera view",
    "light": "the light preset",
    "size": "the image side in pixels",
    "background": "the background colour (sRGB) or transparent",
    "mask": "whether the oval mask was applied",
    "repetition": "the repetition index of the stimulus in its block's design",
    "skin": "the skin colour asked for (canonical skin string)",
    "tints": "the emotional tints (flush, pallor) applied, canonical strings joined by ;",
    "motion": "static (a still image) or dynamic (a clip)",
    "rise_ms": "a clip's onset: ms from neutral to the apex",
    "apex_ms": "a clip's apex hold, ms",
    "offset_ms": "a clip's offset: ms from the apex back to neutral (0: the clip ends at the apex)",
    "easing": "the curve of a clip's rise and fall (natural, linear, smoothstep, sigmoid:SLOPE)",
}

_RATING = re.compile(r"^rating\.(?P<name>.+?)(?P<part>\.start|\.moved|\.rt_ms)?$")


def describe_column(name: str) -> tuple[str, str, str | None]:
    """``(type word, description, unit or None)`` of a concrete tidy column, e.g. ``factor.intensity`` or
    ``rating.valence.rt_ms``. The type of a ``factor.`` or ``demographic.`` column is that of the family
    (``Text``); the export uses the column's actual dtype (:func:`type_word`). ``KeyError`` for a name that is
    neither a column nor in a family."""
    if name in COLUMNS:
        kind, text = COLUMNS[name]
        return kind, text, UNITS.get(name)
    if name.startswith("factor."):
        factor = name[len("factor."):]
        kind, text = FAMILIES["factor.<name>"]
        own = _FACTOR_TEXT.get(factor)
        lead = f"Stimulus factor {factor}: {own}. " if own else ""
        return kind, lead + text.replace("<name>", factor), None
    if name.startswith("demographic."):
        question = name[len("demographic."):]
        kind, text = FAMILIES["demographic.<name>"]
        return kind, text.replace("<name>", question), None
    match = _RATING.match(name)
    if match:
        template = "rating.<name>" + (match["part"] or "")
        kind, text = FAMILIES[template]
        return kind, text.replace("<name>", match["name"]), UNITS.get(template)
    raise KeyError(f"{name!r} is not a column of the tidy table; its columns are {', '.join(COLUMNS)}")


def type_word(dtype) -> str:
    """The schema.org type word of a pandas dtype of the tidy table (``Text`` for anything unexpected)."""
    text = str(dtype)
    for word, name in DTYPES.items():
        if text == name:
            return word
    return "Text"
