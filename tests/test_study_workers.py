"""Several server processes on one database: two ``facsim serve`` processes on loopback sharing one PostgreSQL
database, scripted participants alternating their requests between them (the plan, resuming, records,
resending, completing), one process killed with ``kill -9`` mid-run and the participants going on with the
other; ``facsim serve --workers 2``, one of whose workers is killed; two servers building one new cache folder
at once; and the login limit behind a TLS proxy. Every record must be stored exactly once, every participant
must have one session, and every completion must give the same code."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

CODE = "FACSIMOK"  # tests/studies/basic.toml's completion code


@pytest.fixture(scope="module")
def study(web_client, make_study):
    return make_study("basic")


@pytest.fixture
def shared(serve):
    """``shared(study, db_url, args=...)``: a started ``facsim serve`` on a database others may share, stopped at
    the end of the test (before its database goes: request the database first)."""
    started = []

    def start(*args, **kw):
        server = serve.shared(*args, **kw)
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


@pytest.fixture(params=["postgresql", "sqlite"])
def db_url(request, tmp_path):
    return request.getfixturevalue("pg_db") if request.param == "postgresql" else f"sqlite:///{tmp_path / 'w.db'}"


def call(url: str, path: str, body: dict | None = None, key: str | None = None, timeout: float = 10.0,
         headers: dict | None = None):
    """``(status, JSON answer)`` of a request to the server at ``url``; a connection error raises ``OSError``."""
    headers = {"content-type": "application/json", **(headers or {})}
    if key:
        headers["x-write-key"] = key
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url + path, data=data, headers=headers, method="GET" if body is None else "POST")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"{}")


class Participant:
    """A scripted participant who sends each request to the next of ``urls`` in turn, and, as the client does,
    sends a request again (to the next server) when its connection fails."""

    def __init__(self, name: str, urls: list[str], answer, offset: int = 0):
        self.name, self.urls, self.answer = name, urls, answer
        self.turn = offset
        self.session = self.key = None
        self.nodes: list[dict] = []
        self.acknowledged: set[int] = set()
        self.codes: list[str] = []

    def send(self, path: str, body: dict | None = None, key: str | None = None, *, alive=lambda url: True):
        for _ in range(20 * len(self.urls)):
            url = self.urls[self.turn % len(self.urls)]
            self.turn += 1
            if not alive(url):
                continue
            try:
                return call(url, path, body, key)
            except OSError:  # the server is gone (or going): the next one
                time.sleep(0.05)
        raise AssertionError(f"{self.name}: no server answered {path}")

    def open(self, **kw) -> None:
        resume = {"session": self.session, "key": self.key} if self.session else None
        status, got = self.send("/api/sessions", {"params": {"participant": self.name}, "client": {},
                                                  "resume": resume}, **kw)
        assert status == 200, got
        if self.session:
            assert got["session"] == self.session and got["key"] == self.key  # resumed, on either server
            assert set(got["recorded"]) >= self.acknowledged
        self.session, self.key, self.nodes = got["session"], got["key"], got["nodes"]

    def post(self, nodes: list[dict], **kw) -> None:
        body = {"records": [self.answer(n) for n in nodes]}
        status, got = self.send(f"/api/sessions/{self.session}/records", body, self.key, **kw)
        assert status == 200, (self.name, got)
        assert set(got["stored"]) >= {n["index"] for n in nodes}
        self.acknowledged.update(got["stored"])

    def complete(self, **kw) -> None:
        status, got = self.send(f"/api/sessions/{self.session}/complete", {}, self.key, **kw)
        assert status == 200, (self.name, got)
        assert got["complete"] is True
        self.codes.append(got["code"])

    def recording(self) -> list[dict]:
        return [n for n in self.nodes if n["record"]]


def run_participants(participants: list[Participant], midway, **kw) -> None:
    """Each participant in its own thread: open, every record one per request (every third one resent with the
    next), try to complete early once (refused: records missing), complete twice; ``midway()`` runs once
    every participant has sent half of its records."""
    half = threading.Barrier(len(participants) + 1)
    errors = []

    def run(p: Participant):
        try:
            p.open(**kw)
            nodes = p.recording()
            for i, node in enumerate(nodes):
                if i == len(nodes) // 2:
                    half.wait(timeout=60)
                    half.wait(timeout=60)  # midway() has run
                    p.open(**kw)  # the page reloaded: its session again, from whichever server
                    status, got = p.send(f"/api/sessions/{p.session}/complete", {}, p.key, **kw)
                    assert status == 409 and got["missing"], got
                p.post([node] + ([nodes[i - 1]] if i % 3 == 2 else []), **kw)  # a resend rides along
            p.complete(**kw)
            p.complete(**kw)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)
            half.abort()

    threads = [threading.Thread(target=run, args=(p,)) for p in participants]
    for t in threads:
        t.start()
    try:
        half.wait(timeout=120)
        midway()
        half.wait(timeout=60)
    except threading.BrokenBarrierError:
        pass
    for t in threads:
        t.join(timeout=120)
    if errors:
        raise errors[0]


def check_stored(server, participants: list[Participant]) -> None:
    """Every expected record stored once, one complete session per participant, one completion code."""
    for p in participants:
        rows = server.query("SELECT node_index FROM records WHERE session_id = :s ORDER BY node_index", s=p.session)
        assert [n for (n,) in rows] == [n["index"] for n in p.recording()], p.name  # all of them, none twice
        assert p.acknowledged == {n for (n,) in rows}
        assert p.codes == [CODE, CODE]
    sessions = server.query("SELECT participant, status FROM sessions")
    assert sorted(sessions) == sorted((p.name, "complete") for p in participants)


def test_two_servers_on_one_database_one_killed_mid_run(study, pg_db, shared, answer):
    a, b = shared(study, pg_db), shared(study, pg_db)
    participants = [Participant(f"p-two-{i}", [a.url, b.url], answer, offset=i) for i in range(6)]
    run_participants(participants, midway=b.kill)  # kill -9, requests of the others on their way
    assert not b.running
    check_stored(a, participants)
    b.start()  # back on the same database: it serves what the other stored
    p = participants[0]
    status, got = call(b.url, "/api/sessions", {"params": {"participant": p.name}, "client": {},
                                                "resume": {"session": p.session, "key": p.key}})
    assert status == 200 and got["status"] == "complete" and len(got["recorded"]) == len(p.recording())


def worker_pids(server) -> list[int]:
    """The pids of the worker processes of a ``facsim serve --workers N`` server (uvicorn's children)."""
    pid = server.proc.pid
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(c) for c in children if "resource_tracker" not in Path(f"/proc/{c}/cmdline").read_text()]


def test_serve_with_two_workers_answers_and_replaces_a_killed_worker(study, db_url, shared, answer):
    server = shared(study, db_url, args=("--workers", "2"))
    deadline = time.monotonic() + 30
    while len(worker_pids(server)) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = worker_pids(server)
    assert len(workers) == 2, server.log_text()
    participants = [Participant(f"p-workers-{i}", [server.url], answer) for i in range(4)]
    run_participants(participants, midway=lambda: os.kill(workers[0], signal.SIGKILL))
    check_stored(server, participants)
    deadline = time.monotonic() + 30  # uvicorn's supervisor starts a new worker in its place
    while (len(worker_pids(server)) < 2 or workers[0] in worker_pids(server)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(worker_pids(server)) == 2 and workers[0] not in worker_pids(server)
    assert call(server.url, "/healthz") == (200, {"ok": True})


def test_behind_a_proxy_the_login_limit_counts_the_forwarded_address(study, tmp_path, shared):
    """A proxy on this machine (a request from 127.0.0.1 with ``X-Forwarded-For``): the wrong tokens count
    against the participant's address, not the proxy's, so one address's guesses never hold up another's."""
    server = shared(study, f"sqlite:///{tmp_path / 'proxy.db'}")

    def summary(address: str, token: str = "wrong-token-0123456789"):
        return call(server.url, "/experimenter/api/summary", headers={
            "authorization": f"Bearer {token}", "x-forwarded-for": address, "x-forwarded-proto": "https"})[0]

    assert [summary("203.0.113.7") for _ in range(5)] == [401] * 5
    assert summary("203.0.113.7") == 429  # that address waits now
    assert summary("203.0.113.8") == 401  # another participant behind the same proxy does not
    assert summary("203.0.113.8", server.token) == 200


def test_two_servers_starting_at_once_on_a_new_set_make_one_sound_cache(study, pg_db, shared, tmp_path):
    """Both check the protocol and copy the pictures into the same new ``.served`` folder at the same time:
    every file there is whole (written to a temporary name, then renamed), and both serve the same bytes."""
    import hashlib
    import shutil

    fresh = type(study)(study.protocol, tmp_path / "set")
    shutil.copytree(study.stimuli, fresh.stimuli, ignore=shutil.ignore_patterns(".served"))
    started: list = []
    threads = [threading.Thread(target=lambda: started.append(shared(fresh, pg_db))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert len(started) == 2 and all(s.running for s in started)
    served = fresh.stimuli / ".served"
    assert not [p.name for p in served.iterdir() if p.name.endswith(".tmp")]
    pictures = sorted(served.glob("*.png"))
    assert pictures and all(hashlib.sha256(p.read_bytes()).hexdigest() == p.stem for p in pictures)
    for note in served.glob("*.json"):
        json.loads(note.read_text())
    for server in started:
        with urllib.request.urlopen(f"{server.url}/stimuli/{pictures[0].name}", timeout=10) as r:
            assert r.read() == pictures[0].read_bytes()


def test_a_worker_waits_for_a_store_it_cannot_open_yet(study, tmp_path, monkeypatch):
    """A worker started in place of a dead one while the database cannot be opened tries again, rather than
    failing its start (which would make uvicorn's supervisor stop every worker). Here the SQLite file's folder
    is a plain file until a second later."""
    from study import commands
    from study.security import token_hash

    blocker = tmp_path / "data"
    blocker.write_text("not a folder yet")
    monkeypatch.setenv(commands.WORKER_ENV, json.dumps({
        "protocol": str(study.protocol), "stimuli": str(study.stimuli), "db": f"sqlite:///{blocker / 'study.db'}",
        "token_hash": token_hash("worker-test-token-0123456789")}))
    monkeypatch.setattr(commands, "_quiet_collector", lambda: None)  # leave this test process's collector be
    threading.Timer(1.0, blocker.unlink).start()
    began = time.monotonic()
    app = commands.worker_app()
    try:
        assert time.monotonic() - began >= 1.0 and (blocker / "study.db").is_file()
    finally:
        app.app.state.study.store.close()
