"""The study server's session cache on the real app and the real SQLite store: the refresher keeps every
session in use fresh with one read for all of them, so requests do not read a session's key and status
themselves; a key rotated by another server process stops working within the cache's lifetime; a change made
by a request while a refresh reads is kept; a session without a refresher is still read when it is due."""

from __future__ import annotations

import asyncio
import copy
import dataclasses
import time

import pytest
from starlette.testclient import TestClient

from study.server import participant
from study.store import Store

from .test_study_server import app_for, open_session, post, rec, recording


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from .study_set import make_study

    return make_study(tmp_path_factory.mktemp("cache-study"))


def parts(app):
    """The running app's participant API and its store."""
    route = next(r for r in app.app.routes if getattr(r, "path", "") == "/api/sessions/{session}/records")
    api = route.endpoint.__self__
    return api, api.state.store


def count_calls(obj, name, calls):
    original = getattr(obj, name)

    async def counted(*a, **kw):
        calls.append(a)
        return await original(*a, **kw)

    setattr(obj, name, counted)


def test_the_refresher_reads_every_session_at_once_and_a_rotated_key_stops_working(study, tmp_path, monkeypatch):
    monkeypatch.setattr(participant, "CACHE_S", 1.0)
    app, db = app_for(study, tmp_path)
    api, store = parts(app)
    single, many = [], []
    count_calls(store, "session_state", single)
    count_calls(store, "session_states", many)
    with TestClient(app) as client:
        sessions = [open_session(client, f"p-cache-{i}") for i in range(3)]
        nodes = recording(sessions[0])
        for s in sessions:
            assert post(client, s, [rec(recording(s)[0])]).status_code == 200
        # another server process on the same database gives the first participant a new key
        with Store(f"sqlite:///{db}") as other:
            new_key = other.rotate_key_sync(sessions[0]["session"])
        rotated_at = time.monotonic()
        refused_after = None
        while time.monotonic() - rotated_at < 3.0:
            for s in sessions[1:]:  # the others keep working throughout (a resent record: acknowledged again)
                assert post(client, s, [rec(recording(s)[0])]).status_code == 200
            if post(client, sessions[0], [rec(nodes[1])]).status_code == 403:
                refused_after = time.monotonic() - rotated_at
                break
            time.sleep(0.05)
        assert refused_after is not None and refused_after <= 1.0 + 0.5 + 0.5, \
            f"the old key still worked {refused_after} s after the rotation"
        assert post(client, sessions[0], [rec(nodes[1])], key=new_key).status_code == 200
    assert single == [], "no request read its session's key and status itself: the refresher did"
    assert many and max(len(args[0]) for args in many) == 3, "one read for every session in use"


def test_a_refresh_keeps_what_a_request_changed_while_it_read(study, tmp_path):
    app, db = app_for(study, tmp_path)
    api, store = parts(app)
    with TestClient(app) as client:
        a, b = open_session(client, "p-race-a"), open_session(client, "p-race-b")
        original = store.session_states

        async def read_while_a_request_changes_a(ids):
            states = await original(ids)
            entry = api._cache[a["session"]]
            entry.row = dataclasses.replace(entry.row, status="declined")  # as records() does on a refusal
            return states

        store.session_states = read_while_a_request_changes_a
        api._cache["gone-session-0000"] = copy.copy(api._cache[b["session"]])  # not in the store
        with Store(f"sqlite:///{db}") as other:
            other.set_status_sync(b["session"], "complete")
        refreshed = client.portal.call(api.refresh)
        assert refreshed == 1
        assert api._cache[a["session"]].row.status == "declined", "the request's change was kept"
        assert api._cache[b["session"]].row.status == "complete", "the other session was refreshed"
        assert "gone-session-0000" not in api._cache


def test_without_the_refresher_a_due_session_is_read_by_its_request(study, tmp_path, monkeypatch):
    monkeypatch.setattr(participant, "CACHE_S", 0.2)
    app, db = app_for(study, tmp_path)
    api, store = parts(app)
    single = []
    count_calls(store, "session_state", single)
    client = TestClient(app)  # not entered: no lifespan, so no refresher
    s = open_session(client, "p-no-refresher")
    nodes = recording(s)
    assert post(client, s, [rec(nodes[0])]).status_code == 200
    with Store(f"sqlite:///{db}") as other:
        other.rotate_key_sync(s["session"])
    time.sleep(0.3)
    assert post(client, s, [rec(nodes[1])]).status_code == 403
    assert len(single) == 1


def test_the_refresher_survives_a_failing_store(study, tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(participant, "CACHE_S", 0.2)
    app, db = app_for(study, tmp_path)
    api, store = parts(app)

    async def broken(ids):
        raise OSError("the database is away")

    with TestClient(app) as client:
        s = open_session(client, "p-broken-store")
        store.session_states = broken
        time.sleep(0.5)
        assert "could not refresh the cached sessions" in caplog.text
        # the request reads its session itself, and works
        assert post(client, s, [rec(recording(s)[0])]).status_code == 200
    assert asyncio.iscoroutinefunction(api.keep_fresh)
