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
from starlette.testclient import TestClient

from study.server import ServerSetupError, create_app
from study.security import CSP, token_hash

from .study_set import STUDY_PROTOCOL, make_study

TOKEN = "test-token-0123456789abcdef"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return make_study(tmp_path_factory.mktemp("server-study"))


def app_for(study, tmp_path, protocol=None, db=None):
    path, folder = study
    if protocol is not None:
        path = protocol
    db = db or tmp_path / "study.db"
    return create_app(path, folder, db_url=f"sqlite:///{db}", cache_dir=tmp_path / "served",
                      token_hash_value=token_hash(TOKEN)), db


@pytest.fixture
def client(study, tmp_path):
    app, db = app_for(study, tmp_path)
    with TestClient(app) as c:
        c.db = db
        c.set_dir = study[1]
        yield c


def open_session(client, participant="p-0001", resume=None):
    r = client.post("/api/sessions", json={"params": {"participant": participant}, "client": {}, "resume": resume})
    assert r.status_code == 200, r.text
    return r.json()


def data_for(node, choice=0):
    kind = node["kind"]
    if kind == "consent":
        return {"consent": True}
    if kind == "browser-check":
        return {"width": 1024, "height": 768, "passed": True}
    if kind == "fullscreen":
        return {"fullscreen": True}
    if kind in ("instructions", "break"):
        return {"rt": 1000.0}
    if kind == "demographics":
        return {"responses": {"age": 30}}
    def moved(r):  # a slider moved one step from its drawn start (down when it starts at the top)
        return (r["start"] + 1 if r["start"] < r["max"] else r["start"] - 1) if r["scale"] == "slider" else 1

    ratings = {r["name"]: {"value": moved(r), "start": r["start"], "moved": True, "rt": 500.0}
               for r in node["ratings"]}
    return {"choice": choice, "rt": 700.0, "onset": 10.0, "offset": None, "duration": None, "frame_interval": 16.7,
            "ratings": ratings, "free_text": None, "fullscreen_exits": 0, "simulated": True}


def post(client, s, records, key=None):
    return client.post(f"/api/sessions/{s['session']}/records", headers={"X-Write-Key": key or s["key"]},
                       json={"records": records})


def rec(node, **kw):
    return {"node": node["index"], "data": data_for(node, **kw), "client_time": 1.7e12}


def recording(s):
    return [n for n in s["nodes"] if n["record"]]


def stored_rows(db):
    with sqlite3.connect(db) as con:
        return con.execute("SELECT session_id, node_index, payload FROM records ORDER BY node_index").fetchall()


def test_a_session_gets_a_public_plan_and_a_key(client):
    s = open_session(client)
    assert s["status"] == "active" and s["recorded"] == [] and len(s["key"]) >= 24 and len(s["session"]) >= 16
    kinds = [n["kind"] for n in s["nodes"]]
    assert kinds[0] == "consent" and kinds[-1] == "end" and "trial" in kinds and "break" in kinds
    text = json.dumps(s["nodes"])
    assert "private" not in text and "stimulus" not in text.replace("stimulus_ms", "").replace("after_stimulus", "")
    ids = pd.read_csv(client.set_dir / "manifest.csv")["id"]
    assert not [i for i in ids if i in text] and "anger" not in text.split('"choices"')[0]
    assert all(n["image"].startswith("/stimuli/") for n in s["nodes"] if n["kind"] == "trial")


def test_records_are_stored_once_and_acknowledged(client):
    s = open_session(client)
    nodes = recording(s)
    r = post(client, s, [rec(n) for n in nodes[:3]])
    assert r.status_code == 200 and r.json()["stored"] == [n["index"] for n in nodes[:3]]
    assert r.json()["remaining"] == len(nodes) - 3
    first = stored_rows(client.db)
    again = post(client, s, [rec(nodes[0]), rec(nodes[1])])  # a retry after a lost answer
    assert again.status_code == 200 and sorted(again.json()["stored"]) == [nodes[0]["index"], nodes[1]["index"]]
    assert stored_rows(client.db) == first and len(first) == 3
    resumed = open_session(client, resume={"session": s["session"], "key": s["key"]})
    assert resumed["key"] == s["key"] and resumed["recorded"] == [n["index"] for n in nodes[:3]]


def test_the_same_participant_returns_to_the_same_session_with_a_new_key(client):
    s = open_session(client, "p-return")
    assert post(client, s, [rec(recording(s)[0])]).status_code == 200
    other = open_session(client, "p-return")  # another browser: no stored key
    assert other["session"] == s["session"] and other["key"] != s["key"] and other["recorded"] == [0]
    assert post(client, s, [rec(recording(s)[1])]).status_code == 403  # the old key stopped working
    assert post(client, other, [rec(recording(s)[1])]).status_code == 200
    assert open_session(client, "p-someone-else")["session"] != s["session"]


def test_wrong_keys_and_unknown_sessions_are_refused(client):
    s = open_session(client, "p-a")
    t = open_session(client, "p-b")
    node = recording(s)[0]
    assert post(client, s, [rec(node)], key=t["key"]).status_code == 403
    assert post(client, s, [rec(node)], key="x").status_code == 403
    r = client.post(f"/api/sessions/{s['session']}/records", json={"records": [rec(node)]})
    assert r.status_code == 403
    assert post(client, {"session": "nosuchsession000", "key": s["key"]}, [rec(node)]).status_code == 404
    assert post(client, {"session": "../../etc/passwd", "key": s["key"]}, [rec(node)]).status_code == 404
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
    s = open_session(client)
    trial = next(n for n in s["nodes"] if n["kind"] == "trial" and n["ratings"])
    records = [rec(trial)]
    mutate(records)
    r = post(client, s, records)
    assert r.status_code == status, r.text
    assert "error" in r.json() and "Traceback" not in r.text
    assert stored_rows(client.db) == []


def test_bad_bodies_get_4xx_and_nothing_is_stored(client):
    s = open_session(client)
    url = f"/api/sessions/{s['session']}/records"
    h = {"X-Write-Key": s["key"], "content-type": "application/json"}
    assert client.post(url, headers=h, content=b"{not json").status_code == 400
    assert client.post(url, headers=h, content=b'{"records": []}').status_code == 422
    assert client.post(url, headers=h, content=b'{"records": [{"node": NaN, "data": {}}]}').status_code in (400, 422)
    assert client.post(url, headers={**h, "content-type": "text/plain"}, content=b"{}").status_code == 415
    big = json.dumps({"records": [rec(recording(s)[0])], "pad": "x" * 300_000}).encode()
    r = client.post(url, headers=h, content=big)
    assert r.status_code == 413 and "limit" in r.json()["error"]
    assert client.post("/api/sessions", headers={"content-type": "application/json"},
                       content=b'{"params": {}}').status_code == 400
    assert client.post("/api/sessions", json={"params": {"participant": "a b/c"}}).status_code == 400
    assert stored_rows(client.db) == []


def test_completion_is_withheld_until_every_record_is_stored(client):
    s = open_session(client, "p-complete")
    nodes = recording(s)
    assert post(client, s, [rec(n) for n in nodes[:-1]]).status_code == 200
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 409 and r.json()["missing"] == [nodes[-1]["index"]]
    assert "FACSIMOK" not in r.text
    assert post(client, s, [rec(nodes[-1])]).status_code == 200
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 200 and r.json() == {"complete": True, "code": "FACSIMOK", "redirect": ""}
    again = open_session(client, "p-complete")  # a finished participant cannot start again
    assert again["status"] == "complete" and again["session"] == s["session"]


def test_declining_consent_keeps_only_the_consent_record(client):
    s = open_session(client, "p-decline")
    consent = s["nodes"][0]
    r = post(client, s, [{"node": 0, "data": {"consent": False}}])
    assert r.status_code == 200 and r.json()["stored"] == [0] and consent["kind"] == "consent"
    r = post(client, s, [rec(recording(s)[1])])
    assert r.status_code == 409
    assert [row[1] for row in stored_rows(client.db)] == [0]
    r = client.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
    assert r.status_code == 409 and "FACSIMOK" not in r.text
    assert open_session(client, "p-decline")["status"] == "declined"


def test_the_experimenter_pages_need_the_token(client):
    for path in ("/experimenter", "/experimenter/api/summary", "/experimenter/export/trials.csv",
                 "/experimenter/export/records.jsonl"):
        assert client.get(path).status_code == 401, path
        assert client.get(path, headers={"Authorization": "Bearer wrong-token-xxxxxxxx"}).status_code == 401
    s = open_session(client, "p-dash")
    post(client, s, [rec(n) for n in recording(s)[:4]])
    r = client.get("/experimenter/api/summary", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200
    (row,) = r.json()["conditions"]
    assert (row["condition"], row["started"], row["records"]) == ("main", 1, 4)
    assert client.post("/experimenter/login", data={"token": "nope"}).status_code == 401
    r = client.post("/experimenter/login", data={"token": TOKEN}, follow_redirects=False)
    assert r.status_code == 303 and "httponly" in r.headers["set-cookie"].lower()
    page = client.get("/experimenter")  # the cookie now set on the client
    assert page.status_code == 200 and "study-test" in page.text and "trials.csv" in page.text


def test_stimuli_are_served_without_metadata_and_without_traversal(client):
    s = open_session(client)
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


def test_counterbalancing_fills_the_least_filled_condition(study, tmp_path):
    text = STUDY_PROTOCOL.replace('[[responses.ratings]]', '''[[presentation.conditions]]
name = "a"
blocks = ["faces"]
[[presentation.conditions]]
name = "b"
blocks = ["faces"]
[[responses.ratings]]''')
    proto = tmp_path / "cb.toml"
    proto.write_text(text)
    folder = make_study(tmp_path / "cb", text)[1]
    app = create_app(proto, folder, db_url=f"sqlite:///{tmp_path / 'cb.db'}", cache_dir=tmp_path / "served",
                     token_hash_value=token_hash(TOKEN))
    with TestClient(app) as c:
        for i in range(9):
            s = open_session(c, f"p-{i}")
            if i == 0:  # declined participants do not count towards a condition
                post(c, s, [{"node": 0, "data": {"consent": False}}])
        with sqlite3.connect(tmp_path / "cb.db") as con:
            got = dict(con.execute("SELECT condition, count(*) FROM sessions WHERE status != 'declined' "
                                   "GROUP BY condition").fetchall())
    assert got == {"a": 4, "b": 4}


def test_a_full_study_turns_new_participants_away(study, tmp_path):
    text = STUDY_PROTOCOL.replace('completion_code = "FACSIMOK"', 'completion_code = "FACSIMOK"\ntarget = 1')
    proto = tmp_path / "full.toml"
    proto.write_text(text)
    folder = make_study(tmp_path / "full", text)[1]
    app = create_app(proto, folder, db_url=f"sqlite:///{tmp_path / 'f.db'}", cache_dir=tmp_path / "served",
                     token_hash_value=token_hash(TOKEN))
    with TestClient(app) as c:
        first = open_session(c, "p-first")
        r = c.post("/api/sessions", json={"params": {"participant": "p-second"}})
        assert r.status_code == 503 and r.json()["error"] == "full"
        assert open_session(c, "p-first")["session"] == first["session"]  # a returning participant still gets in


def test_a_stimulus_set_of_another_protocol_is_refused(study, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(STUDY_PROTOCOL.replace('title = "Study test"', 'title = "Another"'))
    with pytest.raises(ServerSetupError, match="made from protocol"):
        create_app(other, study[1], db_url=f"sqlite:///{tmp_path / 'x.db'}", cache_dir=tmp_path / "served",
                   token_hash_value=token_hash(TOKEN))


def test_a_whole_session_on_postgresql_is_stored_and_exported(study, tmp_path, pg_url):
    """The same app on a real PostgreSQL server: a participant answers every node, completes, and the export
    decodes each choice from the plan's button order."""
    from study.export import tidy_table
    from study.store import Store

    from .pg_server import pg_schema

    with pg_schema(pg_url) as url:
        store = Store(url)
        try:
            app = create_app(study[0], study[1], store=store, cache_dir=tmp_path / "served",
                             token_hash_value=token_hash(TOKEN))
            with TestClient(app) as c:
                s = open_session(c, "p-pg")
                nodes = recording(s)
                for i in range(0, len(nodes), 4):  # several batches, one resent
                    assert post(c, s, [rec(n, choice=1) for n in nodes[max(0, i - 1):i + 4]]).status_code == 200
                r = c.post(f"/api/sessions/{s['session']}/complete", headers={"X-Write-Key": s["key"]})
                assert r.status_code == 200 and r.json()["code"] == "FACSIMOK"
            assert sorted(store.recorded_nodes_sync(s["session"])) == [n["index"] for n in nodes]
            table = tidy_table(store)
            trials = [n for n in nodes if n["kind"] == "trial"]
            assert len(table) == len(trials)
            assert table["response_label"].tolist() == [n["choices"][1]["label"] for n in trials]
            assert set(table["participant"]) == {"p-pg"} and set(table["status"]) == {"complete"}
        finally:
            store.close()
