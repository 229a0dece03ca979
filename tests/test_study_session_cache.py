"""The study server's session cache on the real app and the real SQLite store, timed by a clock the test moves:
the refresher keeps every session in use fresh with one read for all of them, so requests do not read a
session's key and status themselves; a key rotated by another server process stops working within the cache's
lifetime; a change made by a request while a refresh reads is kept; a session without a refresher is still read
when it is due."""

from __future__ import annotations

import asyncio
import copy
import dataclasses

import pytest

from study.server.participant import CACHE_S
from study.store import Store


@pytest.fixture(scope="module")
def study(make_study):
    return make_study()


def parts(client):
    """The running app's participant API and its store."""
    route = next(r for r in client.app.app.routes if getattr(r, "path", "") == "/api/sessions/{session}/records")
    api = route.endpoint.__self__
    return api, api.state.store


def count_calls(obj, name, calls):
    original = getattr(obj, name)

    async def counted(*a, **kw):
        calls.append(a)
        return await original(*a, **kw)

    setattr(obj, name, counted)


def test_the_refresher_reads_every_session_at_once_and_a_rotated_key_stops_working(study, study_app, clock):
    client = study_app(study, clock=clock)
    api, store = parts(client)
    single, many = [], []
    count_calls(store, "session_state", single)
    count_calls(store, "session_states", many)
    with client:
        sessions = [client.open_session(f"p-cache-{i}") for i in range(3)]
        nodes = client.recording(sessions[0])
        for s in sessions:
            assert client.post_records(s, [client.record(client.recording(s)[0])]).status_code == 200
        # another server process on the same database gives the first participant a new key
        with Store(f"sqlite:///{client.db}") as other:
            new_key = other.rotate_key_sync(sessions[0]["session"])
        clock.wait_sleeping()  # the refresher waits for its first round
        step, refused_after = CACHE_S / 8, None
        for k in range(1, 25):
            clock.advance(step)
            for s in sessions[1:]:  # the others keep working throughout (a resent record: acknowledged again)
                assert client.post_records(s, [client.record(client.recording(s)[0])]).status_code == 200
            if client.post_records(sessions[0], [client.record(nodes[1])]).status_code == 403:
                refused_after = k * step
                break
        assert refused_after is not None and refused_after <= CACHE_S, \
            f"the old key still worked {refused_after} s after the rotation"
        assert client.post_records(sessions[0], [client.record(nodes[1])], key=new_key).status_code == 200
    assert single == [], "no request read its session's key and status itself: the refresher did"
    assert many and max(len(args[0]) for args in many) == 3, "one read for every session in use"


def test_a_refresh_keeps_what_a_request_changed_while_it_read(study, study_app):
    with study_app(study) as client:
        api, store = parts(client)
        a, b = client.open_session("p-race-a"), client.open_session("p-race-b")
        original = store.session_states

        async def read_while_a_request_changes_a(ids):
            states = await original(ids)
            entry = api._cache[a["session"]]
            entry.row = dataclasses.replace(entry.row, status="declined")  # as records() does on a refusal
            return states

        store.session_states = read_while_a_request_changes_a
        api._cache["gone-session-0000"] = copy.copy(api._cache[b["session"]])  # not in the store
        with Store(f"sqlite:///{client.db}") as other:
            other.set_status_sync(b["session"], "complete")
        refreshed = client.portal.call(api.refresh)
        assert refreshed == 1
        assert api._cache[a["session"]].row.status == "declined", "the request's change was kept"
        assert api._cache[b["session"]].row.status == "complete", "the other session was refreshed"
        assert "gone-session-0000" not in api._cache


def test_without_the_refresher_a_due_session_is_read_by_its_request(study, study_app, clock):
    client = study_app(study, clock=clock)  # not entered: no lifespan, so no refresher
    api, store = parts(client)
    single = []
    count_calls(store, "session_state", single)
    s = client.open_session("p-no-refresher")
    nodes = client.recording(s)
    assert client.post_records(s, [client.record(nodes[0])]).status_code == 200
    with Store(f"sqlite:///{client.db}") as other:
        other.rotate_key_sync(s["session"])
    clock.advance(1.5 * CACHE_S)
    assert client.post_records(s, [client.record(nodes[1])]).status_code == 403
    assert len(single) == 1


def test_the_refresher_survives_a_failing_store(study, study_app, clock, caplog):
    client = study_app(study, clock=clock)
    api, store = parts(client)

    async def broken(ids):
        raise OSError("the database is away")

    single = []
    count_calls(store, "session_state", single)
    with client:
        s = client.open_session("p-broken-store")
        store.session_states = broken
        clock.wait_sleeping()
        clock.advance(1.25 * CACHE_S)  # one round of the refresher fails; the session's cached state is due
        assert "could not refresh the cached sessions" in caplog.text
        # the request reads its session itself, and works
        assert client.post_records(s, [client.record(client.recording(s)[0])]).status_code == 200
        assert len(single) == 1
    assert asyncio.iscoroutinefunction(api.keep_fresh)
