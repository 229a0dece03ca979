"""Plausibility flags on the real app, the real store (SQLite and PostgreSQL) and a real rendered stimulus set: a
script that posts every record at once is flagged and, with ``code_when_flagged = false``, gets no code (and
loses nothing); a paced participant and a person in Chromium are not flagged; the same browser under two
participant ids flags both sessions; the flags reach the dashboard, the export's ``flag_`` columns and the
analysis's exclusions."""

from __future__ import annotations

import sqlite3
import time

import pytest
from pydantic import ValidationError

#: Four masked faces after a 500 ms cross: the plan's fixed durations take 4 x (500 + 150 - 20) ms = 2.52 s.
FLAGS_STUDY = """
facsim_protocol = 1
[study]
name = "flags-test"
code_when_flagged = false
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness", "sadness"]
intensities = [1.0]
[presentation]
fixation_ms = 500
stimulus_ms = 150
after_stimulus = "mask"
fullscreen = false
min_width = 0
min_height = 0
[recruitment]
completion_code = "FLAGSOK"
"""

BROWSER = {"user_agent": "Mozilla/5.0 (X11; Linux x86_64) Chrome/131.0.0.0", "screen_width": 1920,
           "screen_height": 1080, "window_width": 1200, "window_height": 800, "device_pixel_ratio": 1,
           "language": "en-GB", "timezone": "Europe/London"}


@pytest.fixture(scope="module")
def study(make_study):
    return make_study(text=FLAGS_STUDY)


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def client_on(request, study, study_app):
    """A client of the flags study on SQLite or on a PostgreSQL schema of its own; ``client.store``: a store
    on the same database."""
    from study.store import Store

    if request.param == "sqlite":
        with study_app(study) as c:
            with Store(f"sqlite:///{c.db}") as store:
                c.store = store
                yield c
        return
    with Store(request.getfixturevalue("pg_db")) as store:
        with study_app(study, store=store) as c:
            c.store = store
            yield c


def complete(client, session):
    return client.post(f"/api/sessions/{session['session']}/complete", headers={"X-Write-Key": session["key"]})


def measured(client, node, *, rt=700.0, duration=150.0, client_time=1.7e12):
    """A trial record as the real client makes it: a measured onset and duration, the rt from the onset."""
    rec = client.record(node)
    if node["kind"] == "trial":
        rec["data"].update(rt=rt, onset=10.0, offset=10.0 + duration, duration=duration, frame_interval=16.7,
                           simulated=False)
    rec["client_time"] = client_time
    return rec


def open_with(client, participant, browser):
    r = client.post("/api/sessions", json={"params": {"participant": participant}, "client": browser})
    assert r.status_code == 200, r.text
    return r.json()


def test_a_script_posting_every_record_at_once_is_flagged_and_gets_no_code(client_on):
    c = client_on
    s = c.open_session("p-script")
    nodes = c.recording(s)
    r = c.post_records(s, [c.record(n) for n in nodes])  # all of it, right after the start
    assert r.status_code == 200 and r.json()["remaining"] == 0
    r = complete(c, s)
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["complete"] is True and answer["review"] is True and answer["code"] == ""
    assert answer["redirect"] == "" and "review" in answer["message"]
    assert "FLAGSOK" not in r.text and "too_fast" not in r.text  # neither the code nor what gave it away
    flags = c.store.session_flags_sync(s["session"])
    assert {"too_fast_session", "burst_submit", "display_mismatch"} <= set(flags), flags
    assert "fixed durations" in flags["too_fast_session"] and "no measured duration" in flags["display_mismatch"]
    # nothing is lost: every record stored, the session complete; asking again gives the same answer
    assert sorted(c.store.recorded_nodes_sync(s["session"])) == [n["index"] for n in nodes]
    assert c.store.get_session_sync(s["session"]).status == "complete"
    again = complete(c, s)
    assert again.status_code == 200 and again.json()["review"] is True and again.json()["code"] == ""
    page = c.get("/experimenter", headers={"Authorization": f"Bearer {c.token}"})
    assert page.status_code == 200
    assert "Flagged sessions (1)" in page.text and s["session"] in page.text and "too_fast_session" in page.text


def test_a_paced_participant_is_not_flagged_and_gets_the_code(study, study_app, make_clock):
    clock = make_clock()
    with study_app(study, clock=clock) as c:
        s = c.open_session("p-paced")
        t = 1.7e12
        for node in c.recording(s):  # a record a second, each made just before it is sent
            clock.advance(1.0)
            t += 1000.0
            assert c.post_records(s, [measured(c, node, client_time=t)]).status_code == 200
        r = complete(c, s)
        assert r.status_code == 200 and r.json() == {"complete": True, "code": "FLAGSOK", "redirect": ""}
        from study.store import Store

        with Store(f"sqlite:///{c.db}") as store:
            assert store.session_flags_sync(s["session"]) == {}


def test_the_same_browser_under_two_participant_ids_flags_both(client_on):
    c = client_on
    a = open_with(c, "p-one", BROWSER)
    b = open_with(c, "p-two", BROWSER)
    other = open_with(c, "p-three", {**BROWSER, "timezone": "Europe/Berlin"})
    again = open_with(c, "p-one", BROWSER)  # the same participant again: the same session, no new flag
    assert again["session"] == a["session"]
    fa, fb = (c.store.session_flags_sync(x["session"]) for x in (a, b))
    assert set(fa) == set(fb) == {"duplicate_fingerprint"}
    assert b["session"] in fa["duplicate_fingerprint"] and "p-two" in fa["duplicate_fingerprint"]
    assert a["session"] in fb["duplicate_fingerprint"]
    assert c.store.session_flags_sync(other["session"]) == {}
    # the flag stands at completion, and holds the code back like any other
    nodes = c.recording(b)
    assert c.post_records(b, [measured(c, n) for n in nodes]).status_code == 200
    assert complete(c, b).json()["review"] is True
    assert "duplicate_fingerprint" in c.store.session_flags_sync(b["session"])


def test_flags_are_exported_and_exclude_by_name(client_on):
    from analysis.load import apply_exclusions
    from stimuli.protocol.analysis import ExclusionsSection
    from study.export import COLUMNS, describe_column, tidy_table

    c = client_on
    script = c.open_session("p-script")
    c.post_records(script, [c.record(n) for n in c.recording(script)])
    complete(c, script)
    person = open_with(c, "p-person", BROWSER)
    c.post_records(person, [measured(c, n) for n in c.recording(person)])  # not complete: not checked yet
    table = tidy_table(c.store)
    flag_columns = [col for col in table.columns if col.startswith("flag_")]
    assert flag_columns == [col for col in COLUMNS if col.startswith("flag_")]
    for col in flag_columns:
        assert describe_column(col)[0] == ("Text" if col == "flag_reasons" else "Boolean")
    mine = table[table["participant"] == "p-script"]
    assert mine["flag_too_fast_session"].all() and mine["flag_burst_submit"].all()
    assert mine["flag_reasons"].str.contains("too_fast_session: completed").all()
    theirs = table[table["participant"] == "p-person"]
    assert not theirs["flag_too_fast_session"].any() and theirs["flag_reasons"].isna().all()

    rules = ExclusionsSection(exclude_simulated=False, exclude_incomplete=False, min_attention_pass=0,
                              flags=["flag_too_fast_session"])
    kept = apply_exclusions(table, rules)
    assert set(kept.trials["participant"]) == {"p-person"}
    step = kept.flow[kept.flow["criterion"] == "flagged sessions"].iloc[0]
    assert step["participants_excluded"] == 1 and "too_fast_session" in step["rule"]
    assert "flagged too_fast_session" in kept.participants.set_index("participant").loc["p-script", "rules_met"]
    every = apply_exclusions(table, rules.model_copy(update={"flags": [], "flagged": True}))
    assert set(every.trials["participant"]) == {"p-person"}


def test_an_unknown_flag_name_is_refused_with_the_valid_ones():
    from stimuli.protocol.analysis import SESSION_FLAGS, ExclusionsSection

    with pytest.raises(ValidationError, match="unknown flag 'too_fast'; did you mean 'too_fast_session'"):
        ExclusionsSection(flags=["too_fast"])
    assert ExclusionsSection(flags=["FLAG_burst_submit"]).flags == ["burst_submit"]
    assert list(SESSION_FLAGS)[:2] == ["too_fast_session", "burst_submit"]


def test_the_flag_keys_at_their_defaults_leave_the_protocol_hash_alone(tmp_path):
    from stimuli.protocol import load_protocol

    plain = FLAGS_STUDY.replace("code_when_flagged = false\n", "")
    paths = {}
    for name, text in {"plain": plain, "default": plain.replace('[study]\n', '[study]\ncode_when_flagged = true\n'),
                       "off": FLAGS_STUDY}.items():
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_text(text)
    hashes = {name: load_protocol(path).hash for name, path in paths.items()}
    assert hashes["plain"] == hashes["default"] != hashes["off"]
    assert "code_when_flagged" not in load_protocol(paths["plain"]).model.canonical()["study"]


# ------------------------------------------------------------------------------- the checks, one by one
def _plan(n=3, fixation=500, stimulus=150, mask=True):
    nodes = [{"index": 0, "kind": "consent", "record": True}]
    for i in range(1, n + 1):
        nodes.append({"index": i, "kind": "trial", "record": True, "fixation_ms": fixation, "stimulus_ms": stimulus,
                      "after_stimulus": "mask" if mask else "blank", "mask": "/stimuli/mask.png" if mask else None,
                      "feedback": None})
    return nodes


def _recs(plan, *, start=100.0, step=2.0, client0=1.7e12, rt=600.0, duration=150.0, together=False):
    out = []
    for node in plan:
        i = node["index"]
        payload = {"consent": True} if node["kind"] == "consent" else {"rt": rt, "duration": duration,
                                                                       "frame_interval": 16.7}
        out.append({"node_index": i, "kind": node["kind"], "payload": payload, "client_time": client0 + i * step * 1e3,
                    "server_time": start + (len(plan) * step if together else (i + 0.5) * step)})
    return out


def test_a_plausible_session_passes_every_check():
    from study.server.plausibility import check_session

    plan = _plan()
    assert check_session(plan, _recs(plan), created_at=99.0, completed_at=120.0) == {}
    # sent late and all together (an outbox that waited out a lost connection): still plausible
    assert check_session(plan, _recs(plan, together=True), created_at=99.0, completed_at=120.0) == {}


def test_made_up_client_times_and_impossible_rts_are_flagged():
    from study.server.plausibility import check_session

    plan = _plan()
    # client times spread over a minute, all sent one second after the session opened
    spread = _recs(plan, step=20.0, start=0.0)
    for r in spread:
        r["server_time"] = 100.0
    found = check_session(plan, spread, created_at=99.0, completed_at=130.0)
    assert "clock_mismatch" in found and "existed for 1.0 s" in found["clock_mismatch"]
    # records made closer together than the plan's fixation and face allow
    close = _recs(plan, step=0.1, together=True)
    found = check_session(plan, close, created_at=0.0, completed_at=200.0)
    assert set(found) == {"clock_mismatch"} and "fixed durations between them" in found["clock_mismatch"]
    # a masked trial answered before its buttons came; then many anticipations on unmasked faces
    blind = check_session(plan, _recs(plan, rt=60.0), created_at=99.0, completed_at=120.0)
    assert "before the buttons were shown" in blind["rt_too_short"]
    unmasked = _plan(mask=False)
    fast = check_session(unmasked, _recs(unmasked, rt=50.0, duration=55.0), created_at=99.0, completed_at=120.0)
    assert "within 100 ms" in fast["rt_too_short"] and "display_mismatch" not in fast
    # a face that was up far longer than asked
    long = check_session(plan, _recs(plan, duration=1400.0), created_at=99.0, completed_at=120.0)
    assert "1400 ms for 150 ms" in long["display_mismatch"]


# ------------------------------------------------------------------------------- a person in Chromium
@pytest.fixture(scope="module")
def rich(chromium, web_client, make_study, serve):
    return serve.study(make_study("rich"))


def flags_in(server, session):
    with sqlite3.connect(server.db) as con:
        return dict(con.execute("SELECT flag, reason FROM flags WHERE session_id = ?", (session,)).fetchall())


def looks_first(node):
    """A participant's choice: the first button, after looking at the face as a person does (the test driver
    itself clicks as soon as the buttons are there, faster than anyone can)."""
    time.sleep(0.4)
    return 0


def test_a_person_clicking_through_in_chromium_is_not_flagged(rich, new_page, hooks):
    page, console = new_page(800, 600)
    page.goto(rich.url + "/study")
    hooks.wait_state(page, "running")
    hooks.driver(page, choose=looks_first).finish()
    h = hooks.wait_done(page)
    assert h["state"] == "complete" and h["code"] == "FACSIM-TEST-1"
    assert flags_in(rich, h["session"]) == {}
    assert console.errors == []


@pytest.fixture(scope="module")
def timed(chromium, web_client, make_study, serve):
    return serve.study(make_study("timed"))


def test_a_visual_simulation_of_brief_masked_faces_is_not_flagged(timed, new_page, hooks):
    page, console = new_page()
    page.goto(timed.url + "/study?simulate=visual")
    h = hooks.wait_done(page, timeout=90)
    assert h["state"] == "complete"
    assert flags_in(timed, h["session"]) == {}  # each face measured on screen as long as asked, rt after it
    assert console.errors == []


def test_a_protocol_with_an_unknown_flag_names_the_key_and_line(tmp_path):
    from stimuli.protocol import ProtocolError, load_protocol

    path = tmp_path / "p.toml"
    path.write_text(FLAGS_STUDY + '[analysis.exclusions]\nflags = ["burst_submit", "too_slow"]\n')
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    text = str(info.value)
    assert "analysis.exclusions.flags" in text and "'too_slow'" in text and "too_fast_session" in text
    assert f"{path}:" in text


def test_a_store_made_before_the_flags_gets_their_tables(tmp_path):
    from study.store import Store

    db = tmp_path / "old.db"
    with Store(f"sqlite:///{db}"):
        pass
    with sqlite3.connect(db) as con:  # the layout before the flags
        con.execute("DROP TABLE flags")
        con.execute("DROP TABLE fingerprints")
    with Store(f"sqlite:///{db}") as store:
        assert store.flags_by_session() == {} and store.flagged_sessions() == []
    with sqlite3.connect(db) as con:
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"flags", "fingerprints", "sessions", "records"} <= names


def test_the_flag_columns_survive_the_export_and_the_analysis_reads_them(client_on, tmp_path):
    from analysis.load import read_trials
    from study.export import write_dataset

    c = client_on
    s = c.open_session("p-script")
    c.post_records(s, [c.record(n) for n in c.recording(s)])
    complete(c, s)
    write_dataset(c.store, tmp_path / "out")
    trials = read_trials(tmp_path / "out" / "data" / "study-flagstest_data.csv")
    assert str(trials["flag_burst_submit"].dtype) == "boolean" and trials["flag_burst_submit"].all()
    assert not trials["flag_duplicate_fingerprint"].any()
    assert trials["flag_reasons"].str.startswith("burst_submit: ").all()


def test_lab_participants_share_computers_and_are_not_flagged_for_it(make_study, study_app):
    from study.store import Store

    with study_app(make_study("lab")) as c:
        a, b = open_with(c, "L-001", BROWSER), open_with(c, "L-002", BROWSER)
        with Store(f"sqlite:///{c.db}") as store:
            assert store.session_flags_sync(a["session"]) == store.session_flags_sync(b["session"]) == {}
