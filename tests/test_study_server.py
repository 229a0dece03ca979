"""The study server's API on the real app, the real SQLite store and a real rendered stimulus set (through
Starlette's in-process client): sessions and resume, durable idempotent records, strict validation with
nothing stored on a bad body, keys and tokens, completion withheld while records are missing, declined
consent, counterbalancing, files without traversal, security headers."""

from __future__ import annotations

import json
import sqlite3
import struct

import pandas as pd
import pytest

from study.server import ServerSetupError
from study.security import CSP


@pytest.fixture(scope="module")
def study(make_study):
    return make_study()


@pytest.fixture
def client(study, study_app):
    with study_app(study) as c:
        yield c


def stored_rows(db):
    with sqlite3.connect(db) as con:
        return con.execute("SELECT session_id, node_index, payload FROM records ORDER BY node_index").fetchall()


def test_a_session_gets_a_public_plan_and_a_key(client):
    s = client.open_session()
    assert s["status"] == "active" and s["recorded"] == [] and len(s["key"]) >= 24 and len(s["session"]) >= 16
    kinds = [n["kind"] for n in s["nodes"]]
    assert kinds[0] == "consent" and kinds[-1] == "end" and "trial" in kinds and "break" in kinds
    text = json.dumps(s["nodes"])
    assert "private" not in text and "stimulus" not in text.replace("stimulus_ms", "").replace("after_stimulus", "")
    ids = pd.read_csv(client.set_dir / "manifest.csv")["id"]
    assert not [i for i in ids if i in text] and "anger" not in text.split('"choices"')[0]
    assert all(n["image"].startswith("/stimuli/") for n in s["nodes"] if n["kind"] == "trial")


def test_records_are_stored_once_and_acknowledged(client):
    s = client.open_session()
    nodes = client.recording(s)
    r = client.post_records(s, [client.record(n) for n in nodes[:3]])
    assert r.status_code == 200 and r.json()["stored"] == [n["index"] for n in nodes[:3]]
    assert r.json()["remaining"] == len(nodes) - 3
    first = stored_rows(client.db)
    again = client.post_records(s, [client.record(nodes[0]), client.record(nodes[1])])  # a retry after a lost answer
    assert again.status_code == 200 and sorted(again.json()["stored"]) == [nodes[0]["index"], nodes[1]["index"]]
    assert stored_rows(client.db) == first and len(first) == 3
    resumed = client.open_session(resume={"session": s["session"], "key": s["key"]})
    assert resumed["key"] == s["key"] and resumed["recorded"] == [n["index"] for n in nodes[:3]]


def test_the_same_participant_returns_to_the_same_session_with_a_new_key(client):
    s = client.open_session("p-return")
    assert client.post_records(s, [client.record(client.recording(s)[0])]).status_code == 200
    other = client.open_session("p-return")  # another browser: no stored key
    assert other["session"] == s["session"] and other["key"] != s["key"] and other["recorded"] == [0]
    second = client.record(client.recording(s)[1])
    assert client.post_records(s, [second]).status_code == 403  # the old key stopped working
    assert client.post_records(other, [second]).status_code == 200
    assert client.open_session("p-someone-else")["session"] != s["session"]


def test_wrong_keys_and_unknown_sessions_are_refused(client):
    s = client.open_session("p-a")
    t = client.open_session("p-b")
    node = client.recording(s)[0]
    assert client.post_records(s, [client.record(node)], key=t["key"]).status_code == 403
    assert client.post_records(s, [client.record(node)], key="x").status_code == 403
    r = client.post(f"/api/sessions/{s['session']}/records", json={"records": [client.record(node)]})
    assert r.status_code == 403
    for unknown in ("nosuchsession000", "../../etc/passwd"):
        assert client.post_records({"session": unknown, "key": s["key"]}, [client.record(node)]).status_code == 404
    assert stored_rows(client.db) == []


@pytest.mark.parametrize("mutate, status", [
    (lambda r: r[0]["data"].update(label="anger"), 422),                 # the browser never sends a label
    (lambda r: r[0]["data"].update(choice=99), 422),                     # not one of the buttons
    (lambda r: r[0]["data"].update(rt="fast"), 422),
    (lambda r: r[0]["data"]["ratings"].update(nosuch={"value": 1}), 422),
    (lambda r: r[0]["data"]["ratings"]["intensity"].update(value=101), 422),
    (lambda r: r[0].update(node=10_000), 422),
    (lambda r: r[0].update(node=-1), 422),
    (lambda r: r[0].update(extra=1), 422),
    (lambda r: r.append({"node": 0, "data": {"consent": "yes"}}), 422),   # one bad record: none is stored
])
def test_malformed_records_are_refused_and_nothing_is_stored(client, mutate, status):
    s = client.open_session()
    trial = next(n for n in s["nodes"] if n["kind"] == "trial" and n["ratings"])
    records = [client.record(trial)]
    mutate(records)
    r = client.post_records(s, records)
    assert r.status_code == status, r.text
    assert "error" in r.json() and "Traceback" not in r.text
    assert stored_rows(client.db) == []


def test_bad_bodies_get_4xx_and_nothing_is_stored(client):
    s = client.open_session()
    url = f"/api/sessions/{s['session']}/records"
    h = {"X-Write-Key": s["key"], "content-type": "application/json"}
    assert client.post(url, headers=h, content=b"{not json").status_code == 400
    assert client.post(url, headers=h, content=b'{"records": []}').status_code == 422
    assert client.post(url, headers=h, content=b'{"records": [{"node": NaN, "data": {}}]}').status_code in (400, 422)
    assert client.post(url, headers={**h, "content-type": "text/plain"}, content=b"{}").status_code == 415
    big = json.dumps({"records": [client.record(client.recording(s)[0])], "pad": "x" * 300_000}).encode()
    r = client.post(url, headers=h, content=big)
    assert r.status_code == 413 and "limit" in r.json()["error"]
    assert client.post("/api/sessions", headers={"content-type": "application/json"},
                       content=b'{"params": {}}').status_code == 400
    assert client.post("/api/sessions", json={"params": {"participant": "a b/c"}}).status_code == 400
    assert stored_rows(client.db) == []


def test_completion_is_withheld_until_every_record_is_stored(client):
    s = client.open_session("p-complete")
    nodes = client.recording(s)
    assert client.post_records(s, [client.record(n) for n in nodes[:-1]]).status_code == 200
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 409 and r.json()["missing"] == [nodes[-1]["index"]]
    assert "FACSIMOK" not in r.text
    assert client.post_records(s, [client.record(nodes[-1])]).status_code == 200
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 200 and r.json() == {"complete": True, "code": "FACSIMOK", "redirect": ""}
    again = client.open_session("p-complete")  # a finished participant cannot start again
    assert again["status"] == "complete" and again["session"] == s["session"]


def test_declining_consent_keeps_only_the_consent_record(client):
    s = client.open_session("p-decline")
    consent = s["nodes"][0]
    r = client.post_records(s, [{"node": 0, "data": {"consent": False}}])
    assert r.status_code == 200 and r.json()["stored"] == [0] and consent["kind"] == "consent"
    r = client.post_records(s, [client.record(client.recording(s)[1])])
    assert r.status_code == 409
    assert [row[1] for row in stored_rows(client.db)] == [0]
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 409 and "FACSIMOK" not in r.text
    assert client.open_session("p-decline")["status"] == "declined"


def test_the_experimenter_pages_need_the_token(client):
    for path in ("/experimenter", "/experimenter/api/summary", "/experimenter/export/trials.csv",
                 "/experimenter/export/records.jsonl"):
        assert client.get(path).status_code == 401, path
        assert client.get(path, headers={"Authorization": "Bearer wrong-token-xxxxxxxx"}).status_code == 401
    s = client.open_session("p-dash")
    client.post_records(s, [client.record(n) for n in client.recording(s)[:4]])
    r = client.get("/experimenter/api/summary", headers={"Authorization": f"Bearer {client.token}"})
    assert r.status_code == 200
    (row,) = r.json()["conditions"]
    assert (row["condition"], row["started"], row["records"]) == ("main", 1, 4)
    assert client.post("/experimenter/login", data={"token": "nope"}).status_code == 401
    r = client.post("/experimenter/login", data={"token": client.token}, follow_redirects=False)
    assert r.status_code == 303 and "httponly" in r.headers["set-cookie"].lower()
    page = client.get("/experimenter")  # the cookie now set on the client
    assert page.status_code == 200 and "study-test" in page.text and "trials.csv" in page.text


def test_the_dashboards_trials_csv_writes_times_in_full(client):
    import io

    import colour  # noqa: F401  (the designer's renderer imports it in the server: numpy's legacy printing)

    s = client.open_session("p-times")
    client.post_records(s, [client.record(n) for n in client.recording(s)])
    auth = {"Authorization": f"Bearer {client.token}"}
    table = pd.read_csv(io.StringIO(client.get("/experimenter/export/trials.csv", headers=auth).text))
    raw = client.get("/experimenter/export/records.jsonl", headers=auth).text
    records = [json.loads(line) for line in raw.splitlines()]
    stored = {r["node_index"]: r for r in records}
    assert len(table) and "e+" not in table.to_csv()
    for _, row in table.iterrows():
        rec = stored[row["node_index"]]
        assert row["server_time_us"] == round(rec["server_time"] * 1e6)
        assert pd.isna(row["client_time_us"]) if rec["client_time"] is None else (
            row["client_time_us"] == round(rec["client_time"] * 1e3))


def test_stimuli_are_served_without_metadata_and_without_traversal(client):
    s = client.open_session()
    url = next(n["image"] for n in s["nodes"] if n["kind"] == "trial")
    r = client.get(url)
    assert r.status_code == 200 and r.headers["content-type"] == "image/png" and "immutable" in r.headers[
        "cache-control"]
    chunks, data, i = [], r.content, 8
    while i < len(data):
        length, kind = struct.unpack(">I4s", data[i:i + 8])
        chunks.append(kind)
        i += 12 + length
    assert not {b"tEXt", b"iTXt", b"zTXt"} & set(chunks)
    for bad in ("/stimuli/" + "0" * 64 + ".png", "/stimuli/..%2f..%2fmanifest.csv.png", "/stimuli/../manifest.csv",
                "/static/npm/jspsych/../../package.json", "/static/npm/jspsych/package.json",
                "/static/npm/left-pad/dist/index.js", "/static/facsim/../package.json",
                "/static/facsim/package-lock.json", "/static/npm/jspsych/dist/../../../server/app.py",
                "/static/facsim/client/../package.json", "/static/facsim/client/nothing.js",
                "/static/facsim/node_modules/jspsych/package.json", "/static/facsim/client/boot.js/x"):
        assert client.get(bad).status_code == 404, bad
    assert client.get("/static/npm/jspsych/dist/index.browser.min.js").status_code == 200
    # the client's ES modules: a browser runs a module only when it comes as JavaScript
    for module in ("/static/facsim/client/boot.js", "/static/facsim/client/outbox.js", "/static/facsim/lab.js"):
        r = client.get(module)
        assert r.status_code == 200 and r.headers["content-type"] == "text/javascript; charset=utf-8", module


def test_every_response_carries_the_security_headers(client):
    for r in (client.get("/study"), client.get("/api/study"), client.get("/nowhere"),
              client.post("/api/sessions", content=b"x", headers={"content-type": "application/json"})):
        assert r.headers["content-security-policy"] == CSP
        assert r.headers["x-content-type-options"] == "nosniff" and r.headers["x-frame-options"] == "DENY"
    assert client.get("/nowhere").json() == {"error": "not found"}


def test_counterbalancing_fills_the_least_filled_condition(study, make_study, study_app, tmp_path):
    text = study.protocol.read_text().replace('[[responses.ratings]]', '''[[presentation.conditions]]
name = "a"
blocks = ["faces"]
[[presentation.conditions]]
name = "b"
blocks = ["faces"]
[[responses.ratings]]''')
    with study_app(make_study(text=text), db=tmp_path / "cb.db") as c:
        for i in range(9):
            s = c.open_session(f"p-{i}")
            if i == 0:  # declined participants do not count towards a condition
                c.post_records(s, [{"node": 0, "data": {"consent": False}}])
        with sqlite3.connect(tmp_path / "cb.db") as con:
            got = dict(con.execute("SELECT condition, count(*) FROM sessions WHERE status != 'declined' "
                                   "GROUP BY condition").fetchall())
    assert got == {"a": 4, "b": 4}


def test_a_full_study_turns_new_participants_away(study, make_study, study_app):
    code = 'completion_code = "FACSIMOK"'
    text = study.protocol.read_text().replace(code, code + "\ntarget = 1")
    with study_app(make_study(text=text)) as c:
        first = c.open_session("p-first")
        r = c.post("/api/sessions", json={"params": {"participant": "p-second"}})
        assert r.status_code == 503 and r.json()["error"] == "full"
        assert c.open_session("p-first")["session"] == first["session"]  # a returning participant still gets in


def test_a_stimulus_set_of_another_protocol_is_refused(study, study_app, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(study.protocol.read_text().replace('title = "Study test"', 'title = "Another"'))
    with pytest.raises(ServerSetupError, match="made from protocol"):
        study_app(study, protocol=other)


def test_the_refusal_suggests_a_new_folder_and_following_it_serves(study, study_app, tmp_path):
    import re
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from tests.fixtures.studies import Study

    served = tmp_path / "set"
    shutil.copytree(study.stimuli, served)
    before = {p.relative_to(served): p.read_bytes() for p in served.rglob("*") if p.is_file()}
    other = tmp_path / "other.toml"
    other.write_text(study.protocol.read_text().replace('title = "Study test"', 'title = "Another"'))
    with pytest.raises(ServerSetupError) as info:
        study_app(Study(study.protocol, served), protocol=other)
    command = re.search(r"`facsim stimuli (\S+) -o (\S+)`", str(info.value))
    assert command and Path(command[1]) == other, str(info.value)
    suggested = Path(command[2])
    assert suggested.parent == tmp_path and suggested != served and not suggested.exists()
    p = subprocess.run([sys.executable, "-m", "facsim", "stimuli", command[1], "-o", command[2]], capture_output=True,
                       text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stderr
    with study_app(Study(study.protocol, suggested), protocol=other) as c:
        assert c.open_session("p-1")["session"]
    assert {p.relative_to(served): p.read_bytes() for p in served.rglob("*") if p.is_file()} == before


def test_a_whole_session_on_postgresql_is_stored_and_exported(study, study_app, pg_db):
    """The same app on a real PostgreSQL server: a participant answers every node, completes, and the export
    decodes each choice from the plan's button order."""
    from study.export import tidy_table
    from study.store import Store

    with Store(pg_db) as store:
        with study_app(study, store=store) as c:
            s = c.open_session("p-pg")
            nodes = c.recording(s)
            for i in range(0, len(nodes), 4):  # several batches, one resent
                assert c.post_records(s, [c.record(n, choice=1) for n in nodes[max(0, i - 1):i + 4]]).status_code == 200
            r = c.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
            assert r.status_code == 200 and r.json()["code"] == "FACSIMOK"
        assert sorted(store.recorded_nodes_sync(s["session"])) == [n["index"] for n in nodes]
        table = tidy_table(store)
        trials = [n for n in nodes if n["kind"] == "trial"]
        assert len(table) == len(trials)
        assert table["response_label"].tolist() == [n["choices"][1]["label"] for n in trials]
        assert set(table["participant"]) == {"p-pg"} and set(table["status"]) == {"complete"}


# ------------------------------------------------------------------------------- records on both back ends
@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def client_on(request, study, study_app):
    """A client of the study app on a SQLite file, or on a PostgreSQL schema of its own; ``client.store`` is
    a store beside the app's on the same database, to read what was stored."""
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


def status_of(client, session):
    return client.store.get_session_sync(session["session"]).status


def payloads(client, session):
    return {r["node_index"]: r["payload"] for r in client.store.iter_records(session["session"])}


def complete(client, session):
    return client.post(f"/api/sessions/{session['session']}/complete", headers={"X-Write-Key": session["key"]})


def test_a_resent_record_that_differs_is_refused_and_changes_nothing(client_on):
    c = client_on
    s = c.open_session("p-resend")
    nodes = c.recording(s)
    assert c.post_records(s, [{"node": 0, "data": {"consent": True}}]).status_code == 200
    r = c.post_records(s, [{"node": 0, "data": {"consent": False}}])
    assert r.status_code == 409 and r.json()["node"] == 0 and "node 0" in r.json()["error"], r.text
    assert status_of(c, s) == "active" and payloads(c, s) == {0: {"consent": True}}
    again = c.post_records(s, [{"node": 0, "data": {"consent": True}}])  # the same record again: acknowledged
    assert again.status_code == 200 and again.json()["stored"] == [0]
    trial = next(n for n in nodes if n["kind"] == "trial")
    assert c.post_records(s, [c.record(n) for n in nodes[1:] if n["index"] <= trial["index"]]).status_code == 200
    r = c.post_records(s, [c.record(nodes[-1]), c.record(trial, choice=1)])  # one differs: nothing is stored
    assert r.status_code == 409 and r.json()["node"] == trial["index"], r.text
    assert nodes[-1]["index"] not in payloads(c, s)
    r = c.post_records(s, [c.record(nodes[-1]), c.record(nodes[-1], choice=1)])  # differing twice in one request
    assert r.status_code == 409 and r.json()["node"] == nodes[-1]["index"]
    assert c.post_records(s, [c.record(n) for n in nodes]).status_code == 200
    r = complete(c, s)
    assert r.status_code == 200 and r.json()["code"] == "FACSIMOK"
    assert status_of(c, s) == "complete" and payloads(c, s)[0] == {"consent": True}


def test_records_out_of_order_are_refused_until_their_gates_are_stored(client_on):
    c = client_on
    s = c.open_session("p-order")
    nodes = c.recording(s)
    trial = next(n for n in nodes if n["kind"] == "trial")
    r = c.post_records(s, [c.record(trial)])  # a scripted client: a trial before any consent
    assert r.status_code == 409 and r.json()["node"] == trial["index"] and "node 0" in r.json()["error"], r.text
    assert payloads(c, s) == {}
    assert c.post_records(s, [{"node": 0, "data": {"consent": False}}]).status_code == 200
    assert status_of(c, s) == "declined"
    r = c.post_records(s, [c.record(trial)])
    assert r.status_code == 409 and payloads(c, s) == {0: {"consent": False}}
    assert complete(c, s).status_code == 409
    from study.export import raw_records

    assert [(r["session"], r["node_index"]) for r in raw_records(c.store)] == [(s["session"], 0)]
    # consent and what follows it in one request: the gate is passed within the request
    t = c.open_session("p-in-order")
    assert c.post_records(t, [c.record(n) for n in nodes[:3]]).status_code == 200
    assert sorted(payloads(c, t)) == [n["index"] for n in nodes[:3]]
    # a declining consent and a later node in one request: neither is stored
    u = c.open_session("p-decline-and-go-on")
    r = c.post_records(u, [{"node": 0, "data": {"consent": False}}, c.record(nodes[1])])
    assert r.status_code == 409 and r.json()["node"] == nodes[1]["index"]
    assert payloads(c, u) == {} and status_of(c, u) == "active"


def test_a_failed_browser_check_gates_what_follows_it(make_study, study_app):
    """The plan marks the browser check as a gate (its ``passed``): after a failed check nothing more is stored."""
    with study_app(make_study("rich")) as c:
        s = c.open_session("p-small-window")
        check = next(n for n in s["nodes"] if n["kind"] == "browser-check")
        assert check["gate"] == "passed" and s["nodes"][0]["gate"] == "consent"
        later = next(n for n in c.recording(s) if n["index"] > check["index"])
        assert c.post_records(s, [{"node": 0, "data": {"consent": True}}]).status_code == 200
        r = c.post_records(s, [{"node": check["index"], "data": {"passed": False}}, c.record(later)])
        assert r.status_code == 409 and r.json()["node"] == later["index"]
        assert c.post_records(s, [{"node": check["index"], "data": {"passed": False}}]).status_code == 200
        r = c.post_records(s, [c.record(later)])
        assert r.status_code == 409 and f"node {check['index']}" in r.json()["error"]
        assert [row[1] for row in stored_rows(c.db)] == [0, check["index"]]


def test_an_oversized_chunked_body_gets_413_from_the_real_server(study, serve):
    """``facsim serve`` under uvicorn: a body over the limit sent with ``Transfer-Encoding: chunked`` (no
    Content-Length to check first) is refused while it streams in, as JSON with the headers of every 4xx."""
    import http.client
    from urllib.parse import urlsplit

    server = serve.study(study)
    where = urlsplit(server.url)

    def post(path, body, headers):
        conn = http.client.HTTPConnection(where.hostname, where.port, timeout=30)
        try:
            conn.request("POST", path, body=body, headers=headers, encode_chunked=True)
            r = conn.getresponse()
            return r.status, dict(r.getheaders()), r.read()
        finally:
            conn.close()

    status, _, text = post("/api/sessions", iter([json.dumps({"params": {"participant": "p-chunked"}}).encode()]),
                           {"Content-Type": "application/json", "Transfer-Encoding": "chunked"})
    assert status == 200, text  # a chunked body within the limit is read as any other
    s = json.loads(text)
    small = json.dumps({"records": [{"node": 0, "data": {"consent": "yes"}}]}).encode()
    status, reference, _ = post(f"/api/sessions/{s['session']}/records", small,
                                {"Content-Type": "application/json", "X-Write-Key": s["key"]})
    assert status == 422
    big = json.dumps({"records": [{"node": 0, "data": {"consent": True}}], "pad": "x" * 300_000}).encode()
    chunks = iter([big[i:i + 16_384] for i in range(0, len(big), 16_384)])
    status, headers, text = post(f"/api/sessions/{s['session']}/records", chunks,
                                 {"Content-Type": "application/json", "X-Write-Key": s["key"],
                                  "Transfer-Encoding": "chunked"})
    assert status == 413, text
    assert set(json.loads(text)) == {"error"} and "limit" in json.loads(text)["error"]
    drop = {"date", "content-length", "server"}
    assert {k.lower(): v for k, v in headers.items() if k.lower() not in drop} == {
        k.lower(): v for k, v in reference.items() if k.lower() not in drop}
    assert server.stored(s["session"]) == []


def test_wrong_experimenter_tokens_from_one_address_are_slowed_down(study, study_app, clock, caplog):
    """After a few wrong tokens an address waits (429, ``Retry-After``, doubling): even the right token is not
    checked meanwhile; a log line names the address; other addresses are not held up."""
    from starlette.testclient import TestClient

    caplog.set_level("WARNING", logger="facsim.study")
    with study_app(study, clock=clock) as c:
        statuses = [c.post("/experimenter/login", data={"token": f"wrong-token-{i}"}).status_code for i in range(30)]
        assert statuses[:5] == [401] * 5 and set(statuses[5:]) == {429}, statuses
        r = c.post("/experimenter/login", data={"token": c.token}, follow_redirects=False)
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        bearer = c.get("/experimenter/api/summary", headers={"Authorization": f"Bearer {c.token}"})
        assert bearer.status_code == 429 and "error" in bearer.json() and bearer.headers["retry-after"]
        assert bearer.headers["content-security-policy"] == CSP
        elsewhere = TestClient(c.app, client=("192.0.2.7", 50000))
        assert elsewhere.get("/experimenter/api/summary",
                             headers={"Authorization": f"Bearer {c.token}"}).status_code == 200
        clock.advance(int(r.headers["retry-after"]))
        assert c.post("/experimenter/login", data={"token": c.token}, follow_redirects=False).status_code == 303
        assert c.post("/experimenter/login", data={"token": "wrong-again"}).status_code == 401  # a success resets
    held = [rec.getMessage() for rec in caplog.records if "experimenter token" in rec.getMessage()]
    assert held and "testclient" in held[0], [rec.getMessage() for rec in caplog.records]


@pytest.mark.parametrize("bad", ["a\x00b", "\x1b[31m", "x\x7f", "\x0bv"])
def test_control_characters_are_refused_at_input(client, bad):
    """NUL and the other control characters but tab, newline and CR are refused (422, nothing stored) in every
    text a client sends: free text, platform parameters, browser strings; tab and newlines pass."""
    r = client.post("/api/sessions", json={"params": {"participant": "p-ctl", "STUDY_ID": bad}, "client": {}})
    assert r.status_code == 422 and "control character" in r.json()["error"], r.text[:300]
    r = client.post("/api/sessions", json={"params": {"participant": "p-ctl"}, "client": {"user_agent": bad}})
    assert r.status_code == 422 and "control character" in r.json()["error"], r.text[:300]
    s = client.open_session("p-ctl")
    nodes = client.recording(s)
    assert client.post_records(s, [client.record(n) for n in nodes[:1]]).status_code == 200
    trial = next(n for n in nodes if n["kind"] == "trial")
    rec = client.record(trial)
    rec["data"]["free_text"] = None
    before = stored_rows(client.db)
    r = client.post_records(s, [{"node": 1, "data": {"rt": 1.0, "view_history": [{bad: 1}]}}])
    assert r.status_code == 422 and "control character" in r.json()["error"], r.text[:300]
    assert stored_rows(client.db) == before
    r = client.post_records(s, [{"node": 1, "data": {"rt": 1.0, "view_history": [{"page": "tab\there\r\nnew"}]}}])
    assert r.status_code == 200, r.text[:300]
