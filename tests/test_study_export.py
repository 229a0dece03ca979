"""The export against a real SQLite store: the tidy table (labels decoded from a shuffled button order,
correctness of test, attention and no-correct trials, ratings, browser, demographics, fullscreen exits, several
sessions and conditions, row order, dtypes), the raw JSONL, and the Psych-DS folder (file names, the data
dictionary listing every CSV column, atomic replacement, an empty database)."""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest

from study.export import COLUMNS, ExportError, describe_column, raw_records, raw_sessions, tidy_table, write_dataset
from study.export.psychds import keyword_value
from study.store import RecordIn, Store

HASH = "a" * 64
LABELS = ["anger", "fear", "happiness", "neutral"]
FACTORS_ANGER = {"block": "faces", "design": "factorial", "recipes": "emfacs", "expression": "anger",
                 "intensity": 0.5, "view": "frontal", "tints": ""}
FACTORS_MAP = {"block": "map", "design": "domain-map", "recipes": "emfacs", "expression": None, "map_x": 0.5,
               "map_y": -0.5, "view": "frontal", "tints": ""}
RATINGS = [{"name": "intensity", "prompt": "How intense?", "scale": "slider", "min": 0, "max": 100, "start": 37,
            "require_movement": False, "points": 7, "anchors": []},
           {"name": "valence", "prompt": "How pleasant?", "scale": "likert", "min": 1, "max": 5, "start": None,
            "require_movement": False, "points": 5, "anchors": []}]


# ------------------------------------------------------------------------------------------------ helpers
def choices(order):
    return [{"label": label, "text": label.capitalize()} for label in order]


def trial(*, phase, block, number, stimulus, correct, factors, order, ratings=(), instructed=None,
          stimulus_ms=0):
    private = {"stimulus": stimulus, "correct": correct, "factors": dict(factors)}
    if instructed is not None:
        private["correct"] = private["instructed"] = instructed
    return {"index": None, "kind": "trial", "record": True, "rerun": False, "phase": phase, "block": block,
            "trial": number, "image": f"/stimuli/{stimulus}.png", "image_px": 400, "fixation_ms": 0,
            "stimulus_ms": stimulus_ms, "after_stimulus": "blank", "mask": None, "prompt": "Which emotion?",
            "choices": choices(order), "feedback": None, "ratings": [dict(r) for r in ratings],
            "free_text": None, "private": private}


def node(kind, record=True, **public):
    return {"index": None, "kind": kind, "record": record, "rerun": False, **public, "private": {}}


def number(nodes):
    for i, n in enumerate(nodes):
        n["index"] = i
    return nodes


def make_plan(*, shuffled=("happiness", "neutral", "anger", "fear"), demographics=True):
    """consent 0, browser-check 1, demographics 2 (optional), preload, practice, test x3, attention, end."""
    nodes = [node("consent", paragraphs=["Agree?"], accept_text="I agree", decline_text="I do not agree"),
             node("browser-check", min_width=800, min_height=600)]
    if demographics:
        nodes.append(node("demographics", questions=[
            {"name": "age", "prompt": "Your age", "type": "number", "choices": []},
            {"name": "gender", "prompt": "Your gender", "type": "choice", "choices": ["woman", "man"]}]))
    nodes += [
        node("preload", record=False, images=[]),
        trial(phase="practice", block=None, number=1, stimulus="s1", correct="anger", factors=FACTORS_ANGER,
              order=LABELS),
        trial(phase="test", block="faces", number=1, stimulus="s1", correct="anger", factors=FACTORS_ANGER,
              order=list(shuffled), ratings=RATINGS, stimulus_ms=500),
        trial(phase="test", block="map", number=2, stimulus="s2", correct=None, factors=FACTORS_MAP,
              order=LABELS, ratings=RATINGS),
        trial(phase="attention", block="map", number=1, stimulus="s1", correct="anger", factors=FACTORS_ANGER,
              order=LABELS, instructed="fear"),
        trial(phase="test", block="faces", number=3, stimulus="s1", correct="anger", factors=FACTORS_ANGER,
              order=LABELS),
        node("end", record=False, text="Thanks"),
    ]
    return number(nodes)


def trial_payload(choice, **extra):
    out = {"choice": choice, "rt": 812.5, "onset": 1000.0, "offset": 1500.25, "duration": 500.25,
           "frame_interval": 16.7, "ratings": {}, "free_text": None, "fullscreen_exits": 0, "simulated": False}
    out.update(extra)
    return out


CHECK = {"width": 1280, "height": 720, "browser": "chrome", "browser_version": "126.0", "mobile": False,
         "os": "Linux", "fullscreen": True, "vsync_rate": 60.0, "passed": True}
CLIENT = {"user_agent": "Mozilla/5.0", "screen_width": 1920, "screen_height": 1080, "window_width": 1200,
          "window_height": 700, "device_pixel_ratio": 1, "language": "en", "timezone": "UTC"}


def open_session(store, participant, *, plan, condition="plain", study="pilot", protocol_hash=HASH, seed=7,
                 client=CLIENT):
    row, _key, created = store.open_session_sync(
        study=study, protocol_hash=protocol_hash, participant=participant, platform="link", params={"pid": participant},
        client=dict(client), choose=lambda counts: (condition, seed, plan))
    assert created
    return row


def submit(store, row, records):
    items = [RecordIn(index, kind, phase, payload, client_time) for index, kind, phase, payload, client_time in records]
    store.submit_sync(row.id, items, protocol_hash=row.protocol_hash)


def full_session(store, participant, *, condition="plain", shuffled=("happiness", "neutral", "anger", "fear"),
                 answers=(0, 2, 1, 3, None), **kw):
    """A session with every node recorded; ``answers``: the button indices of the five trials."""
    plan = make_plan(shuffled=shuffled)
    row = open_session(store, participant, plan=plan, condition=condition, **kw)
    recs = [(0, "consent", None, {"consent": True}, 1.7e12),
            (1, "browser-check", None, dict(CHECK), 1.7e12 + 10),
            (2, "demographics", None, {"responses": {"age": 31, "gender": "woman"}}, 1.7e12 + 20)]
    trial_nodes = [n for n in plan if n["kind"] == "trial"]
    for i, (n, answer) in enumerate(zip(trial_nodes, answers)):
        extra = {}
        if n["ratings"]:
            extra["ratings"] = {"intensity": {"value": 64, "start": 37, "moved": True, "rt": 900.0},
                                "valence": {"value": 2, "start": None, "moved": None, "rt": 700.0}}
        if i == 2:
            extra["fullscreen_exits"] = 2
        recs.append((n["index"], "trial", n["phase"], trial_payload(answer, **extra), 1.7e12 + 100 * (i + 1)))
    submit(store, row, reversed(recs))  # arrival order must not matter
    return row, plan


@pytest.fixture
def store(tmp_path, make_clock):
    """A SQLite store whose clock moves a millisecond at every reading: each session has a creation time of its
    own."""
    with Store(f"sqlite:///{tmp_path / 'study.db'}", clock=make_clock(tick=0.001)) as s:
        yield s


# ------------------------------------------------------------------------------------------------ the table
def test_every_column_has_a_type_and_a_description():
    for name, (kind, text) in COLUMNS.items():
        assert kind in ("Text", "Integer", "Number", "Boolean") and len(text) > 20, name


def test_labels_are_decoded_from_the_shuffled_button_order(store):
    row, plan = full_session(store, "p1", shuffled=("happiness", "neutral", "anger", "fear"))
    t = tidy_table(store)
    assert list(t["phase"]) == ["practice", "test", "test", "attention", "test"]
    first = t[t["phase"] == "test"].iloc[0]
    # the browser sent index 2; the buttons were happiness | neutral | anger | fear
    assert first["button_position"] == 2
    assert first["response_label"] == "anger" and first["response_text"] == "Anger"
    assert first["button_order"] == "happiness|neutral|anger|fear"
    assert first["n_buttons"] == 4
    assert bool(first["correct"]) is True
    # the practice trial had the fixed order: index 0 is anger
    practice = t.iloc[0]
    assert practice["response_label"] == "anger" and practice["button_order"] == "anger|fear|happiness|neutral"


def test_correctness_of_test_attention_and_no_correct_trials(store):
    full_session(store, "p1", answers=(0, 1, 1, 1, None))
    t = tidy_table(store).set_index("node_index")
    practice, test1, map_point, attention, test3 = (t.loc[i] for i in t.index)
    assert practice["correct_label"] == "anger" and bool(practice["correct"]) is True
    assert test1["response_label"] == "neutral" and bool(test1["correct"]) is False
    # a domain-map point has no correct label: correct is missing, the response still decoded
    assert pd.isna(map_point["correct_label"]) and pd.isna(map_point["correct"])
    assert map_point["response_label"] == "fear"
    # the attention check asked for fear (the face shows anger) and fear was chosen
    assert attention["correct_label"] == "fear" and bool(attention["correct"]) is True
    assert bool(attention["attention_passed"]) is True
    # a time-out: no label, not correct, no position
    assert pd.isna(test3["response_label"]) and bool(test3["correct"]) is False
    assert pd.isna(test3["button_position"])
    # attention_passed only on attention rows
    assert t["attention_passed"].isna().sum() == 4


def test_a_failed_attention_check(store):
    full_session(store, "p1", answers=(0, 2, 1, 0, 0))
    t = tidy_table(store)
    row = t[t["phase"] == "attention"].iloc[0]
    assert row["response_label"] == "anger"  # the face's expression, not the instructed label
    assert bool(row["correct"]) is False and bool(row["attention_passed"]) is False


def test_factor_rating_timing_and_session_columns(store):
    row, plan = full_session(store, "p1")
    t = tidy_table(store)
    test1 = t[t["node_index"] == 5].iloc[0]
    assert test1["stimulus_id"] == "s1" and test1["block"] == "faces" and test1["trial"] == 1
    assert test1["factor.expression"] == "anger" and test1["factor.intensity"] == 0.5
    assert test1["rating.intensity"] == 64 and test1["rating.intensity.start"] == 37
    assert bool(test1["rating.intensity.moved"]) is True and test1["rating.intensity.rt_ms"] == 900.0
    assert test1["rating.valence"] == 2 and pd.isna(test1["rating.valence.start"])
    assert test1["rt_ms"] == 812.5 and test1["onset_ms"] == 1000.0 and test1["offset_ms"] == 1500.25
    assert test1["duration_ms"] == 500.25 and test1["frame_interval_ms"] == 16.7 and test1["stimulus_ms"] == 500
    assert test1["client_time_us"] == (1.7e12 + 200) * 1000 and test1["server_time_us"] > 1.6e15
    # rows without ratings asked have them missing; map rows have no intensity factor
    assert t["rating.intensity"].isna().sum() == 3
    map_row = t[t["node_index"] == 6].iloc[0]
    assert pd.isna(map_row["factor.intensity"]) and map_row["factor.map_x"] == 0.5
    assert pd.isna(test1["factor.map_x"])
    # the browser check, the screen and the window, on every row
    assert set(t["browser"]) == {"chrome"} and set(t["os"]) == {"Linux"} and set(t["browser_version"]) == {"126.0"}
    assert not t["mobile"].any()
    assert set(t["screen_width"]) == {1920} and set(t["screen_height"]) == {1080}
    assert set(t["window_width"]) == {1280} and set(t["window_height"]) == {720}  # the check's, not the client's
    # fullscreen exits: per trial, and the session's total on every row
    assert list(t["fullscreen_exits"]) == [0, 0, 2, 0, 0] and set(t["fullscreen_exits_total"]) == {2}
    assert not t["simulated"].any()
    # the session
    assert set(t["session"]) == {row.id} and set(t["participant"]) == {"p1"} and set(t["seed"]) == {7}
    assert set(t["status"]) == {"active"} and set(t["condition"]) == {"plain"} and set(t["study"]) == {"pilot"}
    assert set(t["protocol_hash"]) == {HASH}


def test_demographics_are_on_every_row_of_their_session(store):
    full_session(store, "p1")
    plan = make_plan(demographics=False)
    other = open_session(store, "p2", plan=plan)
    submit(store, other, [(4, "trial", "practice", trial_payload(0), None)])
    t = tidy_table(store)
    mine = t[t["participant"] == "p1"]
    assert set(mine["demographic.age"]) == {31} and set(mine["demographic.gender"]) == {"woman"}
    assert str(t["demographic.age"].dtype) == "Int64"
    theirs = t[t["participant"] == "p2"]
    assert theirs["demographic.age"].isna().all() and theirs["demographic.gender"].isna().all()
    # no browser check recorded: the window comes from what the browser said when the session opened
    assert set(theirs["window_width"]) == {1200} and theirs["browser"].isna().all()
    assert pd.isna(theirs.iloc[0]["client_time_us"])


def test_column_order_and_dtypes(store):
    full_session(store, "p1")
    t = tidy_table(store)
    cols = list(t.columns)
    leading = ["study", "protocol_hash", "participant", "session", "condition", "status", "seed", "phase", "block",
               "trial", "node_index", "stimulus_id"]
    assert cols[:12] == leading
    factors = [c for c in cols if c.startswith("factor.")]
    assert factors == ["factor.block", "factor.design", "factor.recipes", "factor.expression", "factor.intensity",
                       "factor.view", "factor.tints", "factor.map_x", "factor.map_y"]
    assert cols[12:12 + len(factors)] == factors
    after = cols[12 + len(factors):]
    assert after == ["response_label", "response_text", "correct_label", "correct", "button_position", "n_buttons",
                     "button_order", "rt_ms", "onset_ms", "offset_ms", "duration_ms", "frame_interval_ms",
                     "rt_apex_ms", "apex_onset_ms", "frames_presented", "frames_dropped", "frames_repeated",
                     "timing_source", "stimulus_ms",
                     "rating.intensity", "rating.intensity.start", "rating.intensity.moved", "rating.intensity.rt_ms",
                     "rating.valence", "rating.valence.start", "rating.valence.moved", "rating.valence.rt_ms",
                     "free_text", "attention_passed", "browser", "browser_version", "os", "mobile", "screen_width",
                     "screen_height", "window_width", "window_height", "fullscreen_exits", "fullscreen_exits_total",
                     "simulated", "client_time_us", "server_time_us", "flag_too_fast_session", "flag_burst_submit",
                     "flag_clock_mismatch", "flag_rt_too_short", "flag_display_mismatch", "flag_duplicate_fingerprint",
                     "flag_reasons", "demographic.age", "demographic.gender"]
    dtypes = {c: str(t[c].dtype) for c in cols}
    assert dtypes["seed"] == dtypes["node_index"] == dtypes["button_position"] == dtypes["n_buttons"] == "Int64"
    assert dtypes["correct"] == dtypes["attention_passed"] == dtypes["simulated"] == dtypes["mobile"] == "boolean"
    assert dtypes["rt_ms"] == dtypes["rating.intensity"] == "Float64"
    assert dtypes["client_time_us"] == dtypes["server_time_us"] == "Int64"
    assert dtypes["response_label"] == dtypes["study"] == dtypes["factor.expression"] == "string"
    assert dtypes["factor.intensity"] == "Float64" and dtypes["factor.map_x"] == "Float64"
    # every column is documented, with the type the table has for the fixed ones
    for c in cols:
        kind, text, _unit = describe_column(c)
        assert text
        if c in COLUMNS:
            assert {"Text": "string", "Integer": "Int64", "Number": "Float64", "Boolean": "boolean"}[kind] == dtypes[c]


def test_empty_table_has_the_fixed_columns_and_dtypes(store):
    t = tidy_table(store)
    assert len(t) == 0
    fixed = [c for c in COLUMNS if "<name>" not in c]
    assert list(t.columns) == fixed
    assert str(t["correct"].dtype) == "boolean" and str(t["rt_ms"].dtype) == "Float64"
    assert str(t["seed"].dtype) == "Int64" and str(t["study"].dtype) == "string"


def test_sessions_in_creation_order_then_node_index_and_study_filter(store):
    a, _ = full_session(store, "zed", condition="tinted")
    b, _ = full_session(store, "amy", condition="plain")
    c, _ = full_session(store, "kim", condition="tinted", study="other", protocol_hash="b" * 64)
    t = tidy_table(store)
    assert list(dict.fromkeys(t["session"])) == [a.id, b.id, c.id]
    for _sid, part in t.groupby("session", sort=False):
        assert list(part["node_index"]) == sorted(part["node_index"])
    assert list(t.index) == list(range(len(t)))
    by = t.groupby("session", sort=False)["condition"].first()
    assert list(by) == ["tinted", "plain", "tinted"]
    only = tidy_table(store, study="other")
    assert set(only["session"]) == {c.id} and set(only["protocol_hash"]) == {"b" * 64}
    assert len(tidy_table(store, study="nobody")) == 0


def test_non_trial_records_and_status(store):
    row, plan = full_session(store, "p1")
    store.set_status_sync(row.id, "complete")
    declined = open_session(store, "p2", plan=make_plan())
    submit(store, declined, [(0, "consent", None, {"consent": False}, None)])
    store.set_status_sync(declined.id, "declined")
    t = tidy_table(store)
    assert len(t) == 5 and set(t["status"]) == {"complete"}  # consent, check, demographics make no rows


def test_simulated_records_are_flagged(store):
    row = open_session(store, "sim", plan=make_plan())
    submit(store, row, [(4, "trial", "practice", trial_payload(1, simulated=True), None)])
    t = tidy_table(store)
    assert list(t["simulated"]) == [True] and t.iloc[0]["response_label"] == "fear"


# ------------------------------------------------------------------------------------------------ raw rows
def test_raw_records_and_sessions_round_trip_through_jsonl(store, tmp_path):
    a, plan = full_session(store, "p1")
    b, _ = full_session(store, "p2")
    recs = list(raw_records(store))
    assert len(recs) == 2 * 8
    assert set(recs[0]) == {"session", "node_index", "kind", "phase", "payload", "client_time", "server_time",
                            "protocol_hash"}
    assert [r["session"] for r in recs] == [a.id] * 8 + [b.id] * 8
    assert [r["node_index"] for r in recs[:8]] == [0, 1, 2, 4, 5, 6, 7, 8]
    assert recs[3]["payload"]["choice"] == 0  # the raw payload: the index, as the browser sent it
    sessions = list(raw_sessions(store))
    assert [s["id"] for s in sessions] == [a.id, b.id]
    assert set(sessions[0]) == {"id", "study", "protocol_hash", "participant", "platform", "params", "condition",
                                "seed", "status", "client", "created_at", "updated_at", "completed_at",
                                "n_expected", "plan", "flags"}
    assert sessions[0]["flags"] == {}  # the sessions' plausibility flags: name -> reason
    assert sessions[0]["plan"] == plan and sessions[0]["n_expected"] == 8 and sessions[0]["client"] == CLIENT
    for items in (recs, sessions):
        path = tmp_path / "x.jsonl"
        path.write_text("".join(json.dumps(r, sort_keys=True, allow_nan=False) + "\n" for r in items))
        assert [json.loads(line) for line in path.read_text().splitlines()] == items


# ------------------------------------------------------------------------------------------------ Psych-DS
DATAFILE = re.compile(r"([a-z]+-[a-zA-Z0-9]+)(_[a-z]+-[a-zA-Z0-9]+)*_data\.csv")


def test_psychds_folder(store, tmp_path, clock):
    full_session(store, "p1")
    full_session(store, "p2", condition="tinted")
    full_session(store, "p3", study="face_study-2", protocol_hash="b" * 64)
    out = write_dataset(store, tmp_path / "ds", clock=clock)
    assert out == tmp_path / "ds"
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == ["README.md", "data/study-facestudy2_data.csv", "data/study-pilot_data.csv",
                     "dataset_description.json", "raw_data/study-facestudy2_records.jsonl",
                     "raw_data/study-facestudy2_sessions.jsonl", "raw_data/study-pilot_records.jsonl",
                     "raw_data/study-pilot_sessions.jsonl"]
    for p in (out / "data").iterdir():
        assert DATAFILE.fullmatch(p.name)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    desc = json.loads((out / "dataset_description.json").read_text())
    assert desc["@context"] == "https://schema.org/" and desc["@type"] == "Dataset"
    assert desc["schemaVersion"] == "Psych-DS 0.1.0" and desc["name"] and desc["description"]
    assert desc["dateCreated"] == clock.now().isoformat() == "2023-11-14T22:13:20+00:00"
    names = [v["name"] for v in desc["variableMeasured"]]
    assert all(v["@type"] == "PropertyValue" and v["description"] for v in desc["variableMeasured"])
    csv_columns: list[str] = []
    for p in sorted((out / "data").iterdir()):
        header = p.read_text().splitlines()[0].split(",")
        csv_columns += [c for c in header if c not in csv_columns]
    assert sorted(names) == sorted(csv_columns) and len(names) == len(set(names))
    units = {v["name"]: v.get("unitText") for v in desc["variableMeasured"]}
    assert units["rt_ms"] == "ms" and units["rating.intensity.rt_ms"] == "ms" and units["study"] is None
    kinds = {v["name"]: v["additionalType"] for v in desc["variableMeasured"]}
    assert kinds["correct"] == "https://schema.org/Boolean" and kinds["factor.intensity"] == "https://schema.org/Number"
    assert {d["contentUrl"] for d in desc["distribution"]} == set(files) - {"README.md", "dataset_description.json"}
    # the CSV reads back as the tidy table of its study
    back = pd.read_csv(out / "data/study-pilot_data.csv")
    tidy = tidy_table(store, study="pilot")
    assert list(back.columns) == list(tidy.columns) and len(back) == len(tidy) == 10
    assert back["response_label"].fillna("").tolist() == tidy["response_label"].fillna("").tolist()
    assert back["rt_ms"].tolist() == tidy["rt_ms"].astype(float).tolist()
    # the raw files hold that study's records and sessions only
    lines = (out / "raw_data/study-facestudy2_records.jsonl").read_text().splitlines()
    assert len(lines) == 8 and {json.loads(x)["protocol_hash"] for x in lines} == {"b" * 64}
    sessions = [json.loads(x) for x in (out / "raw_data/study-pilot_sessions.jsonl").read_text().splitlines()]
    assert [s["participant"] for s in sessions] == ["p1", "p2"]
    readme = (out / "README.md").read_text()
    assert "data/study-pilot_data.csv" in readme and "raw_data/study-pilot_records.jsonl" in readme


def test_times_and_every_number_are_written_without_loss_even_after_colour_is_imported(store, tmp_path):
    import colour  # noqa: F401  (it sets numpy's legacy printing, under which pandas wrote 12 digits)
    import numpy as np

    assert np.get_printoptions()["legacy"] is not False
    plan = make_plan()
    row = open_session(store, "p1", plan=plan)
    node = next(n for n in plan if n["kind"] == "trial")
    payload = trial_payload(0)
    payload.update(rt=812.1234567891234, onset=123456.78912345678, offset=123957.03312345678)
    store.clock.advance(97_889_688.3551234)  # the server's clock to 2026-12-22, as in the report of the fault
    submit(store, row, [(node["index"], "trial", node["phase"], payload, 1797889688355.0)])
    out = write_dataset(store, tmp_path / "ds")
    text = (out / "data/study-pilot_data.csv").read_text()
    table = pd.read_csv(out / "data/study-pilot_data.csv", dtype={"client_time_us": "Int64", "server_time_us": "Int64"})
    stored = next(raw_records(store))
    assert stored["server_time"] > 1.7978e9 and stored["server_time"] % 0.01 > 1e-6  # finer than 10 ms
    assert table.loc[0, "client_time_us"] == 1797889688355000
    assert table.loc[0, "server_time_us"] == round(stored["server_time"] * 1e6)
    assert table.loc[0, "rt_ms"] == 812.1234567891234 and table.loc[0, "onset_ms"] == 123456.78912345678
    assert "e+" not in text
    frame = tidy_table(store)
    for column in frame.columns:  # every numeric column of the CSV reads back as the table holds it
        if str(frame[column].dtype) in ("Float64", "Int64"):
            assert table[column].astype(frame[column].dtype).equals(frame[column]), column
    desc = json.loads((out / "dataset_description.json").read_text())
    units = {v["name"]: v.get("unitText") for v in desc["variableMeasured"]}
    assert units["client_time_us"] == units["server_time_us"] == "microseconds since 1970-01-01T00:00:00Z"


def test_one_study_and_an_unknown_study(store, tmp_path):
    full_session(store, "p1")
    full_session(store, "p2", study="other")
    out = write_dataset(store, tmp_path / "one", study="other")
    assert sorted(p.name for p in (out / "data").iterdir()) == ["study-other_data.csv"]
    with pytest.raises(ExportError, match="no session of study 'nope'.*other, pilot"):
        write_dataset(store, tmp_path / "two", study="nope")
    assert not (tmp_path / "two").exists()


def test_export_of_an_empty_database(store, tmp_path):
    out = write_dataset(store, tmp_path / "empty")
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == ["README.md", "data", "dataset_description.json",
                                                                       "raw_data"]
    desc = json.loads((out / "dataset_description.json").read_text())
    assert [v["name"] for v in desc["variableMeasured"]] == [c for c in COLUMNS if "<name>" not in c]
    assert desc["distribution"] == []
    assert "no sessions" in (out / "README.md").read_text()


def test_an_earlier_export_is_replaced_and_other_folders_are_refused(store, tmp_path):
    out = tmp_path / "ds"
    write_dataset(store, out)
    full_session(store, "p1")
    write_dataset(store, out)
    assert (out / "data/study-pilot_data.csv").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # the old one and the temporary gone
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(ExportError, match="notes.txt"):
        write_dataset(store, busy)
    assert sorted(p.name for p in busy.iterdir()) == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (write_dataset(store, empty) / "dataset_description.json").is_file()


def test_a_failed_export_leaves_no_folder(store, tmp_path, monkeypatch):
    full_session(store, "p1")
    import study.export.psychds as psychds

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(psychds, "_readme", broken)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(store, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()
    assert not [p for p in tmp_path.iterdir() if not p.name.startswith("study.db")]  # no temporary folder either


def test_keyword_values_are_alphanumeric():
    assert keyword_value("face_study-2") == "facestudy2"
    assert keyword_value("___") == "study"
    assert DATAFILE.fullmatch(f"study-{keyword_value('Ünïcode name!')}_data.csv")


def test_describe_column_families():
    assert describe_column("factor.intensity")[1].startswith("Stimulus factor intensity")
    assert "valence" in describe_column("rating.valence.moved")[1]
    assert describe_column("rating.valence.moved")[0] == "Boolean"
    assert describe_column("rating.valence")[0] == "Number"
    assert describe_column("demographic.age")[0] == "Text"
    with pytest.raises(KeyError):
        describe_column("nonsense")


# ------------------------------------------------------------------------------------------------ a real plan
@pytest.fixture(scope="module")
def real_study(make_study, tmp_path_factory):
    from stimuli.protocol import load_protocol
    from study.catalogue import Catalogue

    path, stimuli = make_study()
    return load_protocol(path), Catalogue.build(stimuli, tmp_path_factory.mktemp("export-study") / "cache")


def test_a_plan_from_build_plan_exports(real_study, store, tmp_path):
    from study.plan import build_plan, conditions

    protocol, catalogue = real_study
    plan = build_plan(protocol, catalogue, seed=11, condition=conditions(protocol)[0])
    row = open_session(store, "real", plan=plan.to_json(), study=protocol.name, protocol_hash=protocol.hash,
                       condition=plan.condition, seed=11)
    records = []
    answers = {}
    for n in plan.nodes:
        if not n["record"]:
            continue
        if n["kind"] == "trial":
            pick = len(n["choices"]) - 1
            answers[n["index"]] = n["choices"][pick]["label"]
            ratings = {r["name"]: {"value": r["start"], "start": r["start"], "moved": False, "rt": 500.0}
                       for r in n["ratings"]}
            records.append((n["index"], "trial", n["phase"], trial_payload(pick, ratings=ratings), None))
        elif n["kind"] == "consent":
            records.append((n["index"], "consent", None, {"consent": True}, None))
        else:
            records.append((n["index"], n["kind"], None, {"rt": 100}, None))
    submit(store, row, records)
    t = tidy_table(store)
    trials = [n for n in plan.nodes if n["kind"] == "trial"]
    assert list(t["node_index"]) == [n["index"] for n in trials]
    assert list(t["response_label"]) == [answers[n["index"]] for n in trials]
    assert list(t["stimulus_id"]) == [n["private"]["stimulus"] for n in trials]
    expected = [n["private"].get("instructed") or n["private"]["correct"] for n in trials]
    assert list(t["correct_label"]) == expected
    assert list(t["correct"]) == [a == e for a, e in zip(t["response_label"], expected)]
    assert (t["factor.expression"].notna()).all() and "factor.block" in t
    assert list(t["rating.intensity.start"]) == [n["ratings"][0]["start"] for n in trials]
    assert set(t["phase"]) == {"practice", "test", "attention"}
    out = write_dataset(store, tmp_path / "ds")
    header = (out / f"data/study-{keyword_value(protocol.name)}_data.csv").read_text().splitlines()[0].split(",")
    desc = json.loads((out / "dataset_description.json").read_text())
    assert [v["name"] for v in desc["variableMeasured"]] == header


def test_docstring_examples(doctests):
    doctests("study.export.psychds", optionflags=0)
    doctests("study.export.spreadsheet", optionflags=0)


# ------------------------------------------------------------------------------------- spreadsheet safety
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def spreadsheet_cells(path):
    """The CSV at ``path`` read as a spreadsheet imports it: every cell with what the spreadsheet makes of it,
    ``("formula", text)`` for a cell it would run (one starting with = + - @ tab or CR that is not a plain
    number), ``("number", float)``, ``("text", text)``; raises on a NUL byte (the file is then binary)."""
    import csv
    import io

    data = path.read_bytes()
    assert b"\x00" not in data, "a NUL byte: spreadsheets and text tools take the file for binary"
    rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
    out = []
    for row in rows[1:]:
        cells = []
        for cell in row:
            try:
                cells.append(("number", float(cell)))
            except ValueError:
                cells.append(("formula" if cell.startswith(FORMULA_START) else "text", cell))
        out.append(dict(zip(rows[0], cells)))
    return out


def test_text_that_a_spreadsheet_would_run_is_neutralised_in_the_csv(store, tmp_path):
    """Free text, platform ids and browser strings beginning with = + - @ tab or CR get a leading apostrophe in
    the CSV (a spreadsheet shows them as text); numbers stay numbers (-0.5 too); the raw JSONL keeps the exact
    text. A NUL stored before the server refused control characters does not reach the CSV, and a CR does not
    break a row."""
    plan = make_plan()
    ratings = [dict(RATINGS[0], min=-1, max=1, start=0)]
    plan[5]["ratings"] = ratings
    nasty = {"free": "=HYPERLINK(\"http://x\",\"y\")", "ua": "+cmd|' /C calc'!A0", "os": "@SUM(1+1)",
             "browser": "\t=1", "browser_version": "\r=2", "participant": "-2+3"}
    row = open_session(store, nasty["participant"], plan=plan, client=dict(CLIENT, user_agent=nasty["ua"]))
    check = dict(CHECK, os=nasty["os"], browser=nasty["browser"], browser_version=nasty["browser_version"])
    submit(store, row, [
        (0, "consent", None, {"consent": True}, 1.7e12),
        (1, "browser-check", None, check, 1.7e12),
        (5, "trial", "test", trial_payload(0, free_text=nasty["free"], ratings={
            "intensity": {"value": -0.5, "start": 0, "moved": True, "rt": 900.0}}), 1.7e12),
        (6, "trial", "test", trial_payload(1, free_text="-", rt=-3.0), 1.7e12),
        (8, "trial", "test", trial_payload(1, free_text="a\x00b"), 1.7e12)])
    out = write_dataset(store, tmp_path / "ds")
    cells = spreadsheet_cells(out / "data" / "study-pilot_data.csv")
    assert not [(c, v) for r in cells for c, v in r.items() if v[0] == "formula"]
    first = cells[0]
    assert first["free_text"] == ("text", "'" + nasty["free"]) and first["participant"] == ("text", "'-2+3")
    assert first["os"] == ("text", "'@SUM(1+1)") and first["browser"] == ("text", "'\t=1")
    assert first["browser_version"] == ("text", "'\n=2")  # a CR inside a text cell: a newline
    assert first["rating.intensity"] == ("number", -0.5) and cells[1]["rt_ms"] == ("number", -3.0)
    assert cells[1]["free_text"] == ("text", "'-")
    assert cells[2]["free_text"] == ("text", "a\ufffdb")
    table = pd.read_csv(out / "data" / "study-pilot_data.csv")
    assert table["rating.intensity"].iloc[0] == -0.5 and table["rt_ms"].iloc[1] == -3.0
    raw = [json.loads(line) for line in (out / "raw_data" / "study-pilot_records.jsonl").read_text().splitlines()]
    assert {r["node_index"]: r["payload"].get("free_text") for r in raw}[5] == nasty["free"]
    assert {r["node_index"]: r["payload"].get("free_text") for r in raw}[8] == "a\x00b"
    sessions = [json.loads(line) for line in (out / "raw_data" / "study-pilot_sessions.jsonl").read_text().splitlines()]
    assert sessions[0]["participant"] == nasty["participant"] and sessions[0]["client"]["user_agent"] == nasty["ua"]
    desc = json.loads((out / "dataset_description.json").read_text())
    assert "apostrophe" in desc["description"]
    from analysis.load import read_trials  # the analysis reads the stored text back, not the quoted one

    back = read_trials(out / "data" / "study-pilot_data.csv", needed=())
    assert back["participant"].iloc[0] == nasty["participant"] and back["free_text"].iloc[0] == nasty["free"]
    assert back["os"].iloc[0] == nasty["os"] and back["free_text"].iloc[1] == "-"
    assert back["browser_version"].iloc[0] == "\n=2"  # (a CR inside a text stays a newline)
