"""The experimenter's controls of a running study, on a real SQLite store through the real app: each
participant's progress (JSON and the dashboard), one session's raw records, deleting a participant's data from
the dashboard (confirmed, CSRF-safe, audited), pausing, resuming and closing recruitment (stored, so it holds
after a restart); and, in Chromium, the dashboard refreshing itself while a participant answers."""

from __future__ import annotations

import json

import pytest

from study.store import Store
from study.store.control import audit_log

from .test_study_withdrawal import OTHER, SECRET, answer_all, arrive

BEARER = {"Authorization": "Bearer test-token-0123456789abcdef"}


@pytest.fixture(scope="module")
def dstudy(make_study):
    from .test_study_withdrawal import PROTOCOL

    return make_study(text=PROTOCOL)


def login(client):
    r = client.post("/experimenter/login", data={"token": client.token}, follow_redirects=False)
    assert r.status_code == 303


def csrf_of(page: str) -> str:
    return page.split('name="csrf" value="', 1)[1].split('"', 1)[0]


def test_progress_per_participant_and_their_raw_records(dstudy, study_app):
    with study_app(dstudy) as client:
        mine, other = arrive(client, SECRET), arrive(client, OTHER)
        n = answer_all(client, mine, SECRET, upto=3)
        assert client.get("/experimenter/api/participants").status_code == 401
        data = client.get("/experimenter/api/participants", headers=BEARER).json()
        assert data["recruitment"] == "open"
        rows = {p["id"]: p for p in data["participants"]}
        assert list(rows) == [mine["session"], other["session"]]  # the most recently written first
        mine_row = rows[mine["session"]]
        last = client.recording(mine)[n - 1]
        assert (mine_row["records"], mine_row["expected"], mine_row["last_node"], mine_row["last_kind"]) == (
            n, len(client.recording(mine)), last["index"], last["kind"])
        assert mine_row["status"] == "active" and 0 <= mine_row["since_last_s"] < 60 and mine_row["flags"] == []
        assert (rows[other["session"]]["records"], rows[other["session"]]["last_node"]) == (0, None)

        page = client.get("/experimenter", headers=BEARER).text
        assert 'id="facsim-participants"' in page and "<th>flags</th>" in page
        assert f'/experimenter/participants/{mine["session"]}/records.jsonl' in page
        assert f"{n} / {len(client.recording(mine))}" in page
        assert '<script type="module" src="/static/facsim/dashboard.js">' in page
        assert client.get("/static/facsim/dashboard.js").status_code == 200

        raw = client.get(f"/experimenter/participants/{mine['session']}/records.jsonl", headers=BEARER)
        assert raw.status_code == 200 and raw.headers["content-type"].startswith("application/x-ndjson")
        lines = [json.loads(line) for line in raw.text.splitlines()]
        assert [r["node_index"] for r in lines] == [n["index"] for n in client.recording(mine)[:n]]
        assert all(r["session_id"] == mine["session"] for r in lines)
        assert client.get(f"/experimenter/participants/{mine['session']}/records.jsonl").status_code == 401
        assert client.get("/experimenter/participants/nosuchsession0/records.jsonl",
                          headers=BEARER).status_code == 404


def test_the_dashboard_deletes_one_participant_after_a_confirmation(dstudy, study_app, tmp_path):
    db = tmp_path / "dash.db"
    with study_app(dstudy, db=db) as client:
        mine, other = arrive(client, SECRET), arrive(client, OTHER)
        n = answer_all(client, mine, SECRET)
        answer_all(client, other, OTHER, upto=2)
        login(client)
        csrf = csrf_of(client.get("/experimenter").text)
        url = f"/experimenter/participants/{mine['session']}/delete"
        # no form token, or a form from another site: refused, nothing changed
        assert client.post(url, data={"confirm": "yes"}).status_code == 403
        assert client.post(url, data={"csrf": csrf, "confirm": "yes"},
                           headers={"origin": "https://elsewhere.example"}).status_code == 403
        assert client.post(url, data={"csrf": "0" * 32, "confirm": "yes"}).status_code == 403
        # the first click asks
        ask = client.post(url, data={"csrf": csrf})
        assert ask.status_code == 200 and "Delete this participant's data?" in ask.text
        assert f"{n} records" in ask.text and 'id="facsim-confirm-delete"' in ask.text
        with Store(f"sqlite:///{db}", create=False) as store:
            assert len(list(store.iter_records(mine["session"]))) == n and audit_log(store) == []
        done = client.post(url, data={"csrf": csrf_of(ask.text), "confirm": "yes"})
        assert done.status_code == 200 and f"{n} records erased" in done.text
        # an unknown session: a clear 404, nothing changed
        unknown = client.post("/experimenter/participants/nosuchsession0/delete", data={"csrf": csrf, "confirm": "yes"})
        assert unknown.status_code == 404 and "nothing was changed" in unknown.text
        # a script with the bearer token needs no form token
        assert client.post(f"/experimenter/participants/{other['session']}/delete",
                           data={"confirm": "yes"}, headers=BEARER).status_code == 200
        page = client.get("/experimenter").text
        assert ">deleted<" in page
        data = client.get("/experimenter/api/participants").json()
        assert {p["status"] for p in data["participants"]} == {"deleted"}
        assert [(a["action"], a["actor"], a["session_id"]) for a in data["audit"]] == [
            ("delete", "dashboard", other["session"]), ("delete", "dashboard", mine["session"])]
        assert data["audit"][1]["records"] == n and data["audit"][1]["origin"] == "testclient"
        late = client.post_records(mine, [client.record(client.recording(mine)[0])])
        assert late.status_code == 410 and late.json()["status"] == "deleted"
        assert "the researcher deleted this session" in late.json()["message"]
    with Store(f"sqlite:///{db}", create=False) as store:
        assert list(store.iter_records()) == []
        assert SECRET["pid"] not in json.dumps([s.__dict__ for s in store.iter_sessions()])


def test_recruitment_is_paused_resumed_and_closed_from_the_dashboard_and_holds_after_a_restart(
        dstudy, study_app, tmp_path):
    db = tmp_path / "recruit.db"
    with study_app(dstudy, db=db) as client:
        started = arrive(client, SECRET)
        login(client)
        csrf = csrf_of(client.get("/experimenter").text)
        assert client.post("/experimenter/recruitment", data={"action": "pause"}).status_code == 403
        r = client.post("/experimenter/recruitment", data={"csrf": csrf, "action": "pause"}, follow_redirects=False)
        assert r.status_code == 303
        page = client.get("/experimenter").text
        assert "paused: new participants see" in page and 'id="facsim-resume"' in page
        r = client.post("/api/sessions", json={"params": {"PROLIFIC_PID": "NEWCOMER1"}, "client": {}})
        assert r.status_code == 503 and r.json()["error"] == "paused"
        assert "not taking new participants" in r.json()["message"]
        # a started session finishes
        answer_all(client, started, SECRET)
        assert client.post(f"/api/sessions/{started['session']}/complete",
                           headers={"X-Write-Key": started["key"]}).json()["code"] == "WDCODE1"
        client.post("/experimenter/recruitment", data={"csrf": csrf, "action": "resume"})
        assert client.post("/api/sessions", json={"params": {"PROLIFIC_PID": "NEWCOMER2"},
                                                  "client": {}}).status_code == 200
        ask = client.post("/experimenter/recruitment", data={"csrf": csrf, "action": "close"})
        assert "Close the study?" in ask.text and "can ever start it again" in ask.text
        assert client.get("/experimenter/api/participants").json()["recruitment"] == "open"  # not yet
        client.post("/experimenter/recruitment", data={"csrf": csrf, "action": "close", "confirm": "yes"})
    with study_app(dstudy, db=db) as client:  # a restart: the state is the database's
        login(client)
        page = client.get("/experimenter").text
        assert "closed: no new participant can ever start" in page and 'id="facsim-resume"' not in page
        r = client.post("/api/sessions", json={"params": {"PROLIFIC_PID": "NEWCOMER3"}, "client": {}})
        assert r.status_code == 503 and r.json()["error"] == "closed"
        refused = client.post("/experimenter/recruitment", data={"csrf": csrf_of(page), "action": "resume"})
        assert refused.status_code == 409 and "closed" in refused.text
        actions = [a["action"] for a in client.get("/experimenter/api/participants").json()["audit"]]
        assert actions == ["close", "resume", "pause"]


def test_the_dashboard_refreshes_itself_in_chromium(dstudy, chromium, web_client, serve, new_page):
    import urllib.request

    server = serve.study(dstudy)
    page, console = new_page(1200, 800)
    page.goto(server.url + "/experimenter")
    page.fill("input[name=token]", server.token)
    page.click("button[type=submit]")
    page.wait_for_selector("#facsim-participants")
    console.errors.clear()  # the login page's own 401
    assert page.locator("#facsim-participants tbody tr").count() == 0

    def post(path, body, key=None):
        req = urllib.request.Request(server.url + path, data=json.dumps(body).encode(), method="POST",
                                     headers={"content-type": "application/json", **({"x-write-key": key} if key
                                                                                     else {})})
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read())

    s = post("/api/sessions", {"params": {"PROLIFIC_PID": "LIVEPID0001"}, "client": {}})
    consent = next(n for n in s["nodes"] if n["record"])
    post(f"/api/sessions/{s['session']}/records",
         {"records": [{"node": consent["index"], "data": {"consent": True}, "client_time": 1.7e12}]}, s["key"])
    page.wait_for_function("() => (window.facsimDashboard || {}).refreshed >= 1", timeout=20000)
    row = page.locator(f'#facsim-participants tr[data-session="{s["session"]}"]')
    assert "LIVEPID0001" in row.text_content() and "1 / " in row.text_content()
    assert "consent" in row.text_content()
    page.wait_for_function("() => (window.facsimDashboard || {}).refreshed >= 2", timeout=20000)
    assert "1" in page.locator("#facsim-summary tr:last-child").text_content()
    # the live table's Delete button, in a real browser (its Origin, the form token the script put in)
    row.locator("button").click()
    page.wait_for_selector("#facsim-confirm-delete")
    assert "Delete this participant's data?" in page.text_content("body")
    page.click("#facsim-confirm-delete")
    page.wait_for_selector("text=records erased")
    assert server.stored(s["session"]) == [] and server.session_row(s["session"])["status"] == "deleted"
    assert console.errors == []
