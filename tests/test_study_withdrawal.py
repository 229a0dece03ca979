"""Withdrawal and deletion on real SQLite and PostgreSQL stores, through the real app: a participant withdraws
(records erased, tombstone counted, completion code given where the protocol says so, every later request
refused, idempotent), the experimenter deletes one participant's data with ``facsim data delete`` (audit entry,
unknown participant: exit 2 and nothing changed), and afterwards no file the export writes holds a byte of
the erased data. In Chromium, a participant clicks "Withdraw from the study" mid-study."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from facsim.cli import main as facsim
from study.export import write_dataset
from study.store import Store
from study.store.control import audit_log, erase_session_sync, recruitment

PROTOCOL = """\
facsim_protocol = 1
[study]
name = "withdraw-test"
title = "Withdrawal test"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness"]
intensities = [1.0]
[presentation]
fixation_ms = 0
fullscreen = false
min_width = 0
min_height = 0
[responses]
free_text = true
[recruitment]
platform = "prolific"
completion_code = "WDCODE1"
code_on_withdrawal = true
"""

#: What one participant gives that is theirs alone: platform id and parameters, browser, free text, an rt.
SECRET = {"pid": "PIDSECRET00A1", "study_id": "STUDYSECRETQ7", "session_id": "PSESSIONSECRETZ3",
          "agent": "UA-SECRET-BROWSER-9", "text": "FREETEXTSECRET-kumquat", "rt": 7123.625}
OTHER = {"pid": "PIDOTHER00B2", "study_id": "STUDYOTHERQ8", "session_id": "PSESSIONOTHERZ4",
         "agent": "UA-OTHER-BROWSER-8", "text": "FREETEXTOTHER-quince", "rt": 6211.375}


@pytest.fixture(scope="module")
def wstudy(make_study):
    return make_study(text=PROTOCOL)


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'withdraw.db'}"
    return request.getfixturevalue("pg_db")


def arrive(client, who: dict) -> dict:
    r = client.post("/api/sessions", json={
        "params": {"PROLIFIC_PID": who["pid"], "STUDY_ID": who["study_id"], "SESSION_ID": who["session_id"]},
        "client": {"user_agent": who["agent"]}})
    assert r.status_code == 200, r.text
    return r.json()


def answer_all(client, session: dict, who: dict, upto: int | None = None) -> int:
    """Post a record for each recording node (the first ``upto`` of them); returns how many."""
    nodes = client.recording(session)[:upto]
    records = []
    for node in nodes:
        rec = client.record(node)
        if node["kind"] == "trial":
            rec["data"]["free_text"] = who["text"]
            rec["data"]["rt"] = who["rt"]
        records.append(rec)
    r = client.post_records(session, records)
    assert r.status_code == 200, r.text
    return len(records)


def withdraw(client, session: dict, key: str | None = None):
    return client.post(f"/api/sessions/{session['session']}/withdraw", headers={"X-Write-Key": key or session["key"]},
                       json={})


def export_bytes(store, folder: Path) -> dict[str, bytes]:
    out = write_dataset(store, folder)
    files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert any(name.endswith("_sessions.jsonl") for name in files)
    return files


def traces(files: dict[str, bytes], who: dict) -> list[tuple[str, str]]:
    """(file, secret) for every secret of ``who`` found in any exported file."""
    needles = [who["pid"], who["study_id"], who["session_id"], who["agent"], who["text"], repr(who["rt"])]
    return [(name, n) for name, data in files.items() for n in needles if n.encode() in data]


def test_a_withdrawal_erases_every_record_and_the_export_holds_none_of_it(wstudy, study_app, db_url, tmp_path):
    store = Store(db_url)
    try:
        with study_app(wstudy, store=store) as client:
            mine, other = arrive(client, SECRET), arrive(client, OTHER)
            n = answer_all(client, mine, SECRET)
            answer_all(client, other, OTHER, upto=3)
            done = client.post(f"/api/sessions/{mine['session']}/complete", headers={"X-Write-Key": mine["key"]})
            assert done.status_code == 200 and done.json()["code"] == "WDCODE1"
            before = export_bytes(store, tmp_path / "before")
            assert traces(before, SECRET), "the markers are in the export before the withdrawal"

            r = withdraw(client, mine)
            assert r.status_code == 200, r.text
            body = r.json()
            assert body["withdrawn"] is True and body["status"] == "withdrawn" and body["records_deleted"] == n
            # code_on_withdrawal: the code, and Prolific's redirect with it
            assert body["code"] == "WDCODE1" and body["redirect"].endswith("cc=WDCODE1")
            again = withdraw(client, mine)
            assert again.status_code == 200 and again.json()["records_deleted"] == 0  # idempotent
            assert again.json()["code"] == "WDCODE1"

            # every later request of the session is refused, clearly
            late = client.post_records(mine, [client.record(client.recording(mine)[0])])
            assert late.status_code == 410 and late.json()["error"] == "withdrawn"
            assert "withdrew" in late.json()["message"]
            gone = client.post(f"/api/sessions/{mine['session']}/complete", headers={"X-Write-Key": mine["key"]})
            assert gone.status_code == 410
            resumed = client.post("/api/sessions", json={
                "params": {"PROLIFIC_PID": SECRET["pid"]}, "client": {},
                "resume": {"session": mine["session"], "key": mine["key"]}})
            assert resumed.status_code == 410 and resumed.json()["status"] == "withdrawn"
            assert withdraw(client, mine, key="x" * 32).status_code == 403  # still the session's key only

            # the tombstone is counted, the audit entry exists and holds no data
            summary = client.get("/experimenter/api/summary", headers={"Authorization": f"Bearer {client.token}"})
            counts = summary.json()["conditions"]
            assert sum(c["withdrawn"] for c in counts) == 1 and sum(c["started"] for c in counts) == 2
            raw = client.get("/experimenter/export/records.jsonl",
                             headers={"Authorization": f"Bearer {client.token}"}).content
            sessions = client.get("/experimenter/export/sessions.jsonl",
                                  headers={"Authorization": f"Bearer {client.token}"}).content
            trials = client.get("/experimenter/export/trials.csv",
                                headers={"Authorization": f"Bearer {client.token}"}).content
        entries = audit_log(store, "withdraw-test")
        assert [(e["action"], e["actor"], e["origin"], e["session_id"], e["records"]) for e in entries] == [
            ("withdraw", "participant", "", mine["session"], n)]
        tomb = store.get_session_sync(mine["session"])
        assert (tomb.status, tomb.params, tomb.client, tomb.plan, tomb.seed) == ("withdrawn", {}, {}, [], 0)
        assert tomb.participant == f"withdrawn/{mine['session']}"
        assert list(store.iter_records(mine["session"])) == []

        after = export_bytes(store, tmp_path / "after")
        assert traces(after, SECRET) == []
        for name, data in (("records.jsonl", raw), ("sessions.jsonl", sessions), ("trials.csv", trials)):
            assert traces({name: data}, SECRET) == [], name
        assert traces(after, OTHER), "the other participant's data are all still there"
        tombstones = [json.loads(line) for name, data in after.items() if name.endswith("_sessions.jsonl")
                      for line in data.decode().splitlines() if json.loads(line)["status"] == "withdrawn"]
        assert [t["id"] for t in tombstones] == [mine["session"]]
    finally:
        store.close()


def test_a_withdrawal_leaves_no_trace_in_the_flags_of_a_session_that_shared_its_browser(wstudy, study_app, db_url,
                                                                                       tmp_path):
    """Two participant ids from one browser flag each other ``duplicate_fingerprint``, each reason naming the
    other's session and platform id; once one withdraws, the other's flag no longer names it (nor anything of
    it in the export), and with a third id on that browser the flag names only who is left."""
    shared = dict(OTHER, agent="UA-SHARED-BROWSER-1")
    third = dict(OTHER, pid="PIDTHIRD00C3", agent="UA-SHARED-BROWSER-1")
    store = Store(db_url)
    try:
        with study_app(wstudy, store=store) as client:
            mine = arrive(client, dict(SECRET, agent="UA-SHARED-BROWSER-1"))
            other = arrive(client, shared)
            flagged = store.session_flags_sync(other["session"])
            assert SECRET["pid"] in flagged["duplicate_fingerprint"]
            assert withdraw(client, mine).status_code == 200
            assert store.session_flags_sync(other["session"]) == {}  # one participant id is left on that browser
            assert store.session_flags_sync(mine["session"]) == {}
            assert traces(export_bytes(store, tmp_path / "two"), SECRET) == []

            last = arrive(client, third)
            reasons = store.session_flags_sync(other["session"])["duplicate_fingerprint"]
            assert last["session"] in reasons and mine["session"] not in reasons
    finally:
        store.close()


def test_a_record_sent_through_another_process_after_the_withdrawal_is_refused(wstudy, study_app, db_url):
    """Two server processes on one database: the second's cache still says "active" when the first withdraws
    the session; the store does not write to a tombstone, so the late record is refused, never stored."""
    store_a, store_b = Store(db_url), Store(db_url)
    try:
        with study_app(wstudy, store=store_a) as a, study_app(wstudy, store=store_b) as b:
            mine = arrive(a, SECRET)
            first = a.recording(mine)[0]
            assert b.post_records(mine, [a.record(first)]).status_code == 200  # b caches the session
            assert withdraw(a, mine).json()["records_deleted"] == 1
            late = b.post_records(mine, [a.record(n) for n in a.recording(mine)[1:3]])
            assert late.status_code == 410, late.text
        assert list(store_a.iter_records(mine["session"])) == []
    finally:
        store_a.close()
        store_b.close()


def test_facsim_data_delete_by_platform_id_with_an_audit_entry(wstudy, study_app, db_url, tmp_path, capsys):
    store = Store(db_url)
    try:
        with study_app(wstudy, store=store) as client:
            mine, other = arrive(client, SECRET), arrive(client, OTHER)
            n = answer_all(client, mine, SECRET)
            answer_all(client, other, OTHER, upto=2)
        # an unknown participant: exit status 2, a clear message, nothing changed
        assert facsim(["data", "delete", "--db", db_url, "--participant", "nobody-here"]) == 2
        assert "no session" in capsys.readouterr().err
        assert audit_log(store) == [] and len(list(store.iter_records())) == n + 2

        assert facsim(["data", "delete", "--db", db_url, "--participant", SECRET["pid"]]) == 0
        assert f"session {mine['session']} (study withdraw-test) deleted: {n} records" in capsys.readouterr().out
        (entry,) = audit_log(store)
        assert (entry["action"], entry["actor"], entry["session_id"], entry["records"]) == (
            "delete", "cli", mine["session"], n)
        assert "@" in entry["origin"]
        # by session id now: a tombstone is found by its id, nothing more to delete
        assert facsim(["data", "delete", "--db", db_url, "--participant", mine["session"]]) == 0
        assert "nothing to delete" in capsys.readouterr().out
        assert len(audit_log(store)) == 1
        assert store.summary("withdraw-test")[0]["deleted"] == 1
        files = export_bytes(store, tmp_path / "out")
        assert traces(files, SECRET) == [] and traces(files, OTHER)

        assert facsim(["data", "audit", "--db", db_url]) == 0
        assert json.loads(capsys.readouterr().out.splitlines()[0])["session_id"] == mine["session"]
    finally:
        store.close()


def test_recruitment_paused_and_closed_turns_new_participants_away(wstudy, study_app, db_url, capsys):
    store = Store(db_url)
    try:
        with study_app(wstudy, store=store) as client:
            started = arrive(client, SECRET)
            assert facsim(["data", "recruitment", "--db", db_url, "--study", "withdraw-test", "pause"]) == 0
            r = client.post("/api/sessions", json={"params": {"PROLIFIC_PID": "NEWCOMER1"}, "client": {}})
            assert r.status_code == 503 and r.json()["error"] == "paused"
            back = client.post("/api/sessions", json={"params": {"PROLIFIC_PID": SECRET["pid"]}, "client": {},
                                                      "resume": {"session": started["session"],
                                                                 "key": started["key"]}})
            assert back.status_code == 200 and back.json()["session"] == started["session"]  # started: go on
            assert client.post_records(started, [client.record(client.recording(started)[0])]).status_code == 200
            assert facsim(["data", "recruitment", "--db", db_url, "--study", "withdraw-test", "close"]) == 0
            r = client.post("/api/sessions", json={"params": {"PROLIFIC_PID": "NEWCOMER2"}, "client": {}})
            assert r.status_code == 503 and r.json()["error"] == "closed" and "closed" in r.json()["message"]
            capsys.readouterr()
            assert facsim(["data", "recruitment", "--db", db_url, "--study", "withdraw-test", "resume"]) == 2
            assert "closed" in capsys.readouterr().err
        assert recruitment(store, "withdraw-test") == "closed"
        assert [e["action"] for e in audit_log(store)] == ["close", "pause"]
    finally:
        store.close()


def test_erasing_an_unknown_session_changes_nothing(tmp_path):
    from study.store.control import UnknownParticipant

    with Store(f"sqlite:///{tmp_path / 's.db'}") as store:
        with pytest.raises(UnknownParticipant, match="no session 'nope'"):
            erase_session_sync(store, "nope", status="withdrawn", actor="participant")
        assert audit_log(store) == []


# ------------------------------------------------------------------------------------------------- Chromium
def test_a_participant_withdraws_mid_study_in_chromium(wstudy, chromium, web_client, serve, new_page, hooks):
    server = serve.study(wstudy)
    page, console = new_page()
    page.goto(f"{server.url}/study?PROLIFIC_PID={SECRET['pid']}&STUDY_ID=S1&SESSION_ID=X1")
    hooks.wait_state(page, "running")
    driver = hooks.driver(page)
    trials = [n["index"] for n in page.evaluate("() => window.facsim.nodes") if n["kind"] == "trial"]
    driver.until(trials[1])  # consent, instructions, a trial answered
    page.evaluate("() => window.facsim.flush()")
    session = page.evaluate("() => window.facsim.session")
    assert server.stored(session), "some records are stored before the withdrawal"
    assert page.is_visible("#facsim-withdraw")
    page.click("#facsim-withdraw")
    assert page.is_visible("#facsim-withdraw-confirm")
    page.click("#facsim-withdraw-no")  # going back changes nothing
    assert page.is_hidden("#facsim-withdraw-confirm") and page.evaluate("() => window.facsim.state") == "running"
    page.click("#facsim-withdraw")
    page.click("#facsim-withdraw-yes")
    h = hooks.wait_state(page, "withdrawn")
    assert h["done"] and h["code"] == "WDCODE1" and h["outbox"] == 0
    assert "You have withdrawn" in page.text_content("#facsim-screen")
    assert page.text_content("#facsim-code") == "WDCODE1"
    assert page.get_attribute("#facsim-withdrawn-return", "href").endswith("cc=WDCODE1")
    assert page.is_hidden("#facsim-withdraw-bar")
    assert server.stored(session) == [] and server.session_row(session) == {"status": "withdrawn", "plan": []}
    page.reload()  # the browser that withdrew is shown the page again, never a new start
    h = hooks.wait_state(page, "withdrawn")
    assert h["session"] is None and "You have withdrawn" in page.text_content("#facsim-screen")
    assert server.stored(session) == []
    assert console.errors == []
