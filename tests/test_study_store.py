"""The study store against real SQLite files and a real PostgreSQL server: sessions, keys, idempotent records,
durability across close and kill, group commit, least-filled assignment under concurrency, summaries, errors.

Every test that takes ``db_url`` runs on both back ends; each PostgreSQL test has a schema of its own.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import event, func, select, update
from sqlalchemy.engine import make_url

import study.store
from stimuli.errors import FacsimError
from study.store import RecordIn, SessionRow, Store, StoreError
from study.store.tables import meta, records, sessions

ROOT = Path(__file__).resolve().parents[1]
H = "c0ffee" * 10 + "abcd"  # a protocol hash
PLAN = [{"kind": "consent", "record": False}, {"kind": "trial", "record": True}, {"kind": "trial", "record": True},
        {"kind": "break"}, {"kind": "survey", "record": True}]


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request, tmp_path):
    """A fresh, empty database: a SQLite file, or a PostgreSQL schema of its own."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'study.db'}"
    return request.getfixturevalue("pg_db")


def chooser(conditions=("a", "b"), *, calls=None, seed=2**62 + 7):
    """The least-filled condition (ties: the first name), a big seed and :data:`PLAN`."""

    def choose(counts):
        if calls is not None:
            calls.append(dict(counts))
        return min(conditions, key=lambda c: (counts.get(c, 0), c)), seed, PLAN

    return choose


def open_sync(store, participant, *, study="st", protocol_hash=H, choose=None):
    return store.open_session_sync(study=study, protocol_hash=protocol_hash, participant=participant,
                                   platform="prolific", params={"PROLIFIC_PID": participant, "x": "é"},
                                   client={"ua": "test"}, choose=choose or chooser())


async def open_async(store, participant, *, choose=None):
    return await store.open_session(study="st", protocol_hash=H, participant=participant, platform="prolific",
                                    params={}, client={}, choose=choose or chooser())


def rec(node, payload=None, *, kind="trial", phase="main"):
    return RecordIn(node, kind, phase, payload if payload is not None else {"node": node}, 1.7e12 + node)


def count_records(store):
    with store.engine.connect() as conn:
        return conn.execute(select(func.count()).select_from(records)).scalar_one()


# --------------------------------------------------------------------------------------------------- sessions
def test_open_session_then_find(db_url):
    with Store(db_url) as store:
        row, key, created = open_sync(store, "p1")
        assert created and isinstance(key, str) and len(key) >= 32
        assert isinstance(row, SessionRow) and row.status == "active" and row.completed_at is None
        assert (row.study, row.protocol_hash, row.participant, row.platform) == ("st", H, "p1", "prolific")
        assert row.params == {"PROLIFIC_PID": "p1", "x": "é"} and row.client == {"ua": "test"}
        assert row.condition == "a" and row.seed == 2**62 + 7 and row.plan == PLAN and row.n_expected == 3
        assert key not in repr(row) and row.key_hash not in repr(row)
        assert store.find_session_sync("st", H, "p1") == row
        assert store.get_session_sync(row.id) == row
        assert store.find_session_sync("st", H, "nobody") is None and store.get_session_sync("nope") is None
        with store.engine.connect() as conn:  # the key itself is nowhere in the table
            stored = conn.execute(select(sessions)).one()._asdict()
        assert key not in stored.values()


def test_same_participant_gets_the_same_session_and_no_new_key(db_url):
    calls = []
    with Store(db_url) as store:
        first, key, _ = open_sync(store, "p1", choose=chooser(calls=calls))
        again, no_key, created = open_sync(store, "p1", choose=chooser(calls=calls))
        assert again == first and no_key is None and not created
        assert calls == [{}], "choose() is not asked for a participant who already has a session"
        other, other_key, created = open_sync(store, "p1", protocol_hash="f" * 64, choose=chooser(calls=calls))
        assert created and other.id != first.id and other_key != key  # another protocol: another session
        assert again.key_ok(key)


def test_key_ok_and_rotate_key(db_url):
    with Store(db_url) as store:
        row, key, _ = open_sync(store, "p1")
        assert row.key_ok(key)
        assert not row.key_ok(key + "x") and not row.key_ok("") and not row.key_ok(None)
        new_key = store.rotate_key_sync(row.id)
        assert new_key != key
        fresh = store.get_session_sync(row.id)
        assert fresh.key_ok(new_key) and not fresh.key_ok(key), "the old key stops working"
        with pytest.raises(StoreError, match="no session 'nope'"):
            store.rotate_key_sync("nope")


def test_session_states_read_many_sessions_at_once(db_url, monkeypatch):
    with Store(db_url) as store:
        rows = [open_sync(store, f"p{i}")[0] for i in range(5)]
        store.rotate_key_sync(rows[1].id)
        store.set_status_sync(rows[2].id, "complete")
        ids = [r.id for r in rows] + ["nope", rows[0].id]  # an unknown id and a repeat
        monkeypatch.setattr(store, "_read", counting(store._read, calls := []))
        states = store.session_states_sync(ids)
        assert set(states) == {r.id for r in rows} and len(calls) == 1, "one read, unknown ids absent"
        for r in rows:
            assert states[r.id] == store.session_state_sync(r.id)
        assert states[rows[2].id].status == "complete" and states[rows[1].id].key_hash != rows[1].key_hash
        assert asyncio.run(store.session_states([rows[3].id])) == {rows[3].id: states[rows[3].id]}
        assert store.session_states_sync([]) == {}


def counting(fn, calls):
    def wrapped(*a, **kw):
        calls.append(a)
        return fn(*a, **kw)
    return wrapped


def test_study_full_returns_no_session(db_url):
    with Store(db_url) as store:
        assert store.open_session_sync(study="st", protocol_hash=H, participant="p1", platform="link", params={},
                                       client={}, choose=lambda counts: None) == (None, None, False)
        assert store.find_session_sync("st", H, "p1") is None


def test_set_status_and_condition_counts(db_url):
    with Store(db_url) as store:
        rows = [open_sync(store, f"p{i}")[0] for i in range(4)]
        assert store.condition_counts("st", H) == {"a": 2, "b": 2}
        done = store.set_status_sync(rows[0].id, "complete")
        assert done.status == "complete" and done.completed_at >= rows[0].created_at
        assert store.set_status_sync(rows[0].id, "complete").completed_at == done.completed_at  # kept
        assert store.set_status_sync(rows[1].id, "declined").status == "declined"
        assert store.condition_counts("st", H) == {"a": 2, "b": 1}, "declined sessions are not counted"
        assert store.condition_counts("st", "other") == {}
        with pytest.raises(StoreError, match="valid values: active, complete, declined"):
            store.set_status_sync(rows[2].id, "finished")
        with pytest.raises(StoreError, match="no session"):
            store.set_status_sync("nope", "complete")


# ---------------------------------------------------------------------------------------------------- records
def test_submit_is_idempotent_and_the_first_write_wins(db_url):
    with Store(db_url) as store:
        row, _, _ = open_sync(store, "p1")
        assert store.submit_sync(row.id, [rec(1, {"answer": "anger"}), rec(2)], protocol_hash=H) == [1, 2]
        again = [rec(1, {"answer": "fear"}), rec(4, kind="survey", phase=None), rec(4, {"second": True})]
        assert store.submit_sync(row.id, again, protocol_hash=H) == [1, 4]
        assert store.recorded_nodes_sync(row.id) == [1, 2, 4]
        got = {r["node_index"]: r for r in store.iter_records(row.id)}
        assert got[1]["payload"] == {"answer": "anger"}, "a resubmission does not overwrite"
        assert got[4]["payload"] == {"node": 4} and got[4]["phase"] is None and got[4]["kind"] == "survey"
        assert got[2]["client_time"] == 1.7e12 + 2 and got[2]["protocol_hash"] == H
        assert count_records(store) == 3
        assert store.get_session_sync(row.id).updated_at >= got[4]["server_time"]


def test_unknown_session_is_refused_and_nothing_is_stored(db_url):
    with Store(db_url) as store:
        with pytest.raises(StoreError, match="no session 'nope'") as info:
            store.submit_sync("nope", [rec(1)], protocol_hash=H)
        assert store.url in str(info.value)
        assert count_records(store) == 0
        row, _, _ = open_sync(store, "p1")
        for bad, match in [([rec(-1)], "node_index -1"), ([RecordIn(1, "trial", None, {"x": float("nan")})],
                                                           "not JSON"), ([{"node_index": 1}], "not a RecordIn")]:
            with pytest.raises(StoreError, match=match):
                store.submit_sync(row.id, bad, protocol_hash=H)
        assert count_records(store) == 0


def test_records_survive_close_and_reopen(db_url):
    with Store(db_url) as store:
        row, key, _ = open_sync(store, "p1")
        store.submit_sync(row.id, [rec(1), rec(2)], protocol_hash=H)
    with Store(db_url) as store:
        assert store.recorded_nodes_sync(row.id) == [1, 2]
        assert store.get_session_sync(row.id).key_ok(key)
        assert open_sync(store, "p1")[1:] == (None, False)


def test_an_acknowledged_write_survives_a_killed_process(db_url):
    with Store(db_url) as store:
        row, _, _ = open_sync(store, "p1")
    child = (
        "import os, signal, sys\n"
        "from study.store import RecordIn, Store\n"
        "store = Store(sys.argv[1])\n"
        "store.submit_sync(sys.argv[2], [RecordIn(i, 'trial', None, {'i': i}) for i in range(1, 4)],"
        " protocol_hash=sys.argv[3])\n"
        "print('acknowledged', flush=True)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n")
    done = subprocess.run([sys.executable, "-c", child, db_url, row.id, H], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.stdout.strip() == "acknowledged", done.stderr
    assert done.returncode == -9
    with Store(db_url) as store:
        assert store.recorded_nodes_sync(row.id) == [1, 2, 3]


# ------------------------------------------------------------------------------------------------ group commit
def test_group_commit_batches_and_answers_after_the_commit(db_url):
    with Store(db_url) as store:
        ids = [open_sync(store, f"p{i}")[0].id for i in range(10)]
        commit_threads = []
        listener = lambda conn: commit_threads.append(threading.get_ident())  # noqa: E731
        event.listen(store.engine, "commit", listener)

        async def one(i):
            session_id, node = ids[i % 10], i // 10
            assert await store.submit(session_id, [rec(node)], protocol_hash=H) == [node]
            # Another connection sees the record the moment the await ends: its commit had returned.
            assert node in store.recorded_nodes_sync(session_id)

        async def main():
            await asyncio.gather(*(one(i) for i in range(200)))
            return threading.get_ident()

        loop_thread = asyncio.run(main())
        event.remove(store.engine, "commit", listener)
        assert count_records(store) == 200
        assert 1 <= len(commit_threads) <= 20, f"{len(commit_threads)} commits for 200 submits"
        assert loop_thread not in commit_threads, "commits run in the writer thread, not the event loop"
        assert store.stats["max_batch"] >= 10


def test_each_mode_commits_once_per_write(db_url):
    with Store(db_url, commit="each") as store:
        row, _, _ = open_sync(store, "p1")
        commits = []
        listener = lambda conn: commits.append(1)  # noqa: E731
        event.listen(store.engine, "commit", listener)

        async def main():
            await asyncio.gather(*(store.submit(row.id, [rec(i)], protocol_hash=H) for i in range(50)))

        asyncio.run(main())
        event.remove(store.engine, "commit", listener)
        assert len(commits) == 50 and store.stats["max_batch"] == 1
        assert store.recorded_nodes_sync(row.id) == list(range(50))


def test_a_failing_write_fails_alone_and_the_rest_of_its_batch_is_stored(db_url):
    with Store(db_url) as store:
        row, _, _ = open_sync(store, "p1")
        entered, gate = threading.Event(), threading.Event()

        def blocking(conn):
            entered.set()
            gate.wait(10)

        def broken_chooser(counts):
            raise ValueError("no plan for you")

        async def main():
            # The writer is held inside a first write, so the next ones queue up and form one batch.
            blocker = asyncio.ensure_future(store._write(blocking))
            assert await asyncio.to_thread(entered.wait, 10)
            tasks = [asyncio.ensure_future(store.submit("nope" if i == 7 else row.id, [rec(i)], protocol_hash=H))
                     for i in range(20)]
            tasks.append(asyncio.ensure_future(open_async(store, "p2", choose=broken_chooser)))
            tasks.append(asyncio.ensure_future(open_async(store, "p3")))
            await asyncio.sleep(0.05)  # each task queues its write in its first step
            gate.set()
            await blocker
            return await asyncio.gather(*tasks, return_exceptions=True)

        results = asyncio.run(main())
        assert isinstance(results[7], StoreError) and "no session 'nope'" in str(results[7])
        assert isinstance(results[20], ValueError) and str(results[20]) == "no plan for you"
        assert results[21][2] is True
        assert [r for i, r in enumerate(results[:20]) if i != 7] == [[i] for i in range(20) if i != 7]
        assert store.recorded_nodes_sync(row.id) == [i for i in range(20) if i != 7]
        assert store.find_session_sync("st", H, "p2") is None and store.find_session_sync("st", H, "p3")
        stats = store.stats
        assert stats["retried_batches"] == 1 and stats["failed_ops"] == 2 and stats["max_batch"] == 22


def test_close_runs_the_queued_writes_and_refuses_later_ones(db_url):
    store = Store(db_url)
    row, _, _ = open_sync(store, "p1")
    results, errors = [], []

    def worker(n):
        try:
            results.append(store.submit_sync(row.id, [rec(n)], protocol_hash=H))
        except StoreError as exc:
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(n,)) for n in range(30)]
    for t in threads:
        t.start()
    store.close()
    for t in threads:
        t.join()
    assert len(results) + len(errors) == 30 and all("closed" in str(e) for e in errors)
    with pytest.raises(StoreError, match="is closed"):
        store.submit_sync(row.id, [rec(99)], protocol_hash=H)
    store.close()  # idempotent
    with Store(db_url) as again:
        assert again.recorded_nodes_sync(row.id) == sorted(r[0] for r in results)


# ---------------------------------------------------------------------------------------------- assignment
def test_least_filled_assignment_under_concurrency(db_url):
    with Store(db_url) as store:
        async def main():
            return await asyncio.gather(*(open_async(store, f"p{i}") for i in range(40)))

        opened = asyncio.run(main())
        assert all(created for _, _, created in opened)
        assert len({row.id for row, _, _ in opened}) == 40
        assert store.condition_counts("st", H) == {"a": 20, "b": 20}


def test_two_stores_on_one_database_stay_balanced(db_url):
    """Two Store instances, like two server processes, each with its own writer, fill conditions evenly."""
    with Store(db_url) as one, Store(db_url) as two:
        async def main():
            return await asyncio.gather(*(open_async(one if i % 2 else two, f"p{i}") for i in range(40)))

        opened = asyncio.run(main())
        assert all(created for _, _, created in opened)
        assert one.condition_counts("st", H) == {"a": 20, "b": 20}
        async def again():  # the same participants, through the other store: the same sessions, no new keys
            return await asyncio.gather(*(open_async(two if i % 2 else one, f"p{i}") for i in range(40)))

        assert [(r.id, k, c) for r, k, c in asyncio.run(again())] == [(r.id, None, False) for r, _, _ in opened]


# ---------------------------------------------------------------------------------------------- experimenter
def test_summary_counts(db_url):
    with Store(db_url) as store:
        p = [open_sync(store, f"p{i}")[0] for i in range(4)]  # conditions a, b, a, b
        open_sync(store, "q1", study="other")
        store.submit_sync(p[0].id, [rec(1), rec(2)], protocol_hash=H)
        store.submit_sync(p[2].id, [rec(1)], protocol_hash=H)
        store.set_status_sync(p[0].id, "complete")
        store.set_status_sync(p[1].id, "declined")
        store._write_sync(lambda conn: conn.execute(
            update(sessions).where(sessions.c.id == p[3].id).values(updated_at=sessions.c.updated_at - 7200)))
        zero = dict(started=0, completed=0, declined=0, withdrawn=0, deleted=0, abandoned=0, active=0, records=0)
        assert store.summary("st") == [
            {"study": "st", "protocol_hash": H, "condition": "a", **zero, "started": 2, "completed": 1, "active": 1,
             "records": 3},
            {"study": "st", "protocol_hash": H, "condition": "b", **zero, "started": 2, "declined": 1,
             "abandoned": 1}]
        assert [s["study"] for s in store.summary()] == ["other", "st", "st"]
        assert store.summary("st", abandoned_after_s=10_000)[1]["active"] == 1


def test_iter_sessions_and_records_for_the_export(db_url):
    with Store(db_url) as store:
        rows = [open_sync(store, f"p{i}")[0] for i in range(3)]
        for row in rows:
            store.submit_sync(row.id, [rec(4, kind="survey"), rec(1)], protocol_hash=H)
        assert [s.id for s in store.iter_sessions()] == [r.id for r in rows]
        assert list(store.iter_sessions("nobody")) == []
        got = list(store.iter_records())
        assert [(r["session_id"], r["node_index"]) for r in got] == sorted((r.id, n) for r in rows for n in (1, 4))
        assert set(got[0]) == {"session_id", "node_index", "kind", "phase", "payload", "client_time", "server_time",
                               "protocol_hash"}
        assert got[0]["payload"] == {"node": 1}


def test_async_reads_and_writes(db_url):
    with Store(db_url) as store:
        async def main():
            row, key, _ = await open_async(store, "p1")
            await store.submit(row.id, [rec(2), rec(1)], protocol_hash=H)
            new_key = await store.rotate_key(row.id)
            done = await store.set_status(row.id, "complete")
            return (row, key, new_key, done, await store.get_session(row.id),
                    await store.find_session("st", H, "p1"), await store.recorded_nodes(row.id))

        row, key, new_key, done, got, found, nodes = asyncio.run(main())
        assert done == got == found and got.status == "complete" and got.key_ok(new_key) and not got.key_ok(key)
        assert nodes == [1, 2]


def test_meta_values(db_url):
    with Store(db_url) as store:
        assert store.get_meta("token_hash") is None and store.get_meta("store_version") == "1"
        store.set_meta("token_hash", "abc")
        store.set_meta("token_hash", "def")
        with pytest.raises(StoreError, match="belongs to the store"):
            store.set_meta("store_version", "2")
    with Store(db_url) as store:
        assert store.get_meta("token_hash") == "def"


def test_a_store_of_another_layout_version_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    with Store(url) as store:
        store._write_sync(lambda conn: conn.execute(update(meta).values(value="99")))
    with pytest.raises(StoreError, match="has layout version 99; this facsim reads version 1"):
        Store(url)


# --------------------------------------------------------------------------------------------- back ends
def test_sqlite_pragmas_are_in_effect(tmp_path):
    def pragmas(conn):
        return {name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()
                for name in ("journal_mode", "synchronous", "busy_timeout", "foreign_keys")}

    expected = {"journal_mode": "wal", "synchronous": 2, "busy_timeout": 10000, "foreign_keys": 1}  # 2: FULL
    with Store(f"sqlite:///{tmp_path / 'study.db'}") as store:
        with store.engine.connect() as conn:
            assert pragmas(conn) == expected
        assert store._write_sync(pragmas) == expected  # the writer's own connection


def test_the_writer_reconnects_after_its_connection_is_killed(pg_db, pg_admin_url):
    import psycopg

    with Store(pg_db) as store:
        row, _, _ = open_sync(store, "p1")
        pid = store._write_sync(lambda conn: conn.exec_driver_sql("SELECT pg_backend_pid()").scalar())
        with psycopg.connect(pg_admin_url, autocommit=True) as admin:
            assert admin.execute("SELECT pg_terminate_backend(%s)", [pid]).fetchone()[0]
            for _ in range(500):  # until it is gone
                if not admin.execute("SELECT 1 FROM pg_stat_activity WHERE pid = %s", [pid]).fetchone():
                    break
                time.sleep(0.01)
        # The write meets the dead connection, and is run again on a new one: the caller sees no error.
        assert store.submit_sync(row.id, [rec(1)], protocol_hash=H) == [1]
        assert store.recorded_nodes_sync(row.id) == [1]
        assert store.stats["connections"] == 2 and store.stats["failed_ops"] == 0


def test_bad_urls_name_the_url_with_the_password_masked(tmp_path):
    with pytest.raises(StoreError) as info:
        Store("postgresql://alice:s3cret@127.0.0.1:1/study")
    message = str(info.value)
    assert "postgresql://alice:***@127.0.0.1:1/study" in message and "s3cret" not in message
    assert "cannot open the study store" in message and "refused" in message.lower()

    with pytest.raises(StoreError, match=r"mysql://bob:\*\*\*@db/x: unsupported database 'mysql'; valid values: "
                                         "sqlite, postgresql") as info:
        Store("mysql://bob:hunter2@db/x")
    assert "hunter2" not in str(info.value)

    (tmp_path / "file").write_text("")
    with pytest.raises(StoreError, match="cannot open the study store sqlite:///.*file/sub/study.db"):
        Store(f"sqlite:///{tmp_path / 'file' / 'sub' / 'study.db'}")
    with pytest.raises(StoreError, match="in-memory SQLite"):
        Store("sqlite://")
    with pytest.raises(StoreError, match="valid values: group, each"):
        Store(f"sqlite:///{tmp_path / 'a.db'}", commit="never")


def test_url_forms_and_repr(tmp_path, monkeypatch, pg_url):
    monkeypatch.chdir(tmp_path)
    with Store("relative.db") as store:  # a bare path is a SQLite file
        assert store.backend == "sqlite" and (tmp_path / "relative.db").is_file()
        assert repr(store) == "Store('sqlite:///relative.db', commit='group')"
    with Store(pg_url.replace("postgresql://", "postgres://", 1), commit="each") as store:
        assert store.backend == "postgresql" and repr(store).startswith("Store('postgres://")
        password = make_url(pg_url).password
        if password:
            assert password not in store.url and password not in repr(store) and "***" in store.url


def test_the_store_error_is_a_facsim_error_and_the_statuses_and_version_are_fixed():
    assert issubclass(StoreError, FacsimError)
    assert study.store.STATUSES == ("active", "complete", "declined", "withdrawn", "deleted")
    assert study.store.ERASED == ("withdrawn", "deleted") and study.store.STORE_VERSION == 1


def test_a_strict_submit_refuses_a_differing_resubmission_and_stores_nothing_of_it(db_url):
    """``strict=True``: a record that differs from the stored one of its node, or from another of its node in
    the same call, raises RecordConflict naming the node, and nothing of that call is stored; ``status`` is set
    in the same transaction, and not when the call is refused."""
    from study.store import RecordConflict

    with Store(db_url) as store:
        row, _, _ = open_sync(store, "p1")
        assert store.submit_sync(row.id, [rec(1, {"answer": "anger"})], protocol_hash=H, strict=True) == [1]
        assert store.submit_sync(row.id, [rec(1, {"answer": "anger"}), rec(2)], protocol_hash=H, strict=True) == [1, 2]
        with pytest.raises(RecordConflict, match="node 1 ") as info:
            store.submit_sync(row.id, [rec(4, kind="survey", phase=None), rec(1, {"answer": "fear"})],
                              protocol_hash=H, strict=True, status="declined")
        assert info.value.node == 1
        with pytest.raises(RecordConflict) as info:
            store.submit_sync(row.id, [rec(4, {"a": 1}), rec(4, {"a": 2})], protocol_hash=H, strict=True)
        assert info.value.node == 4
        assert store.recorded_nodes_sync(row.id) == [1, 2] and store.get_session_sync(row.id).status == "active"

        async def together():  # queued together: one batch, the conflicting submission fails alone
            return await asyncio.gather(
                store.submit(row.id, [rec(4, kind="survey", phase=None)], protocol_hash=H, strict=True),
                store.submit(row.id, [rec(2, {"other": True})], protocol_hash=H, strict=True),
                return_exceptions=True)

        ok, refused = asyncio.run(together())
        assert ok == [4] and isinstance(refused, RecordConflict) and refused.node == 2
        assert store.submit_sync(row.id, [rec(1, {"answer": "anger"})], protocol_hash=H, strict=True,
                                 status="declined") == [1]
        assert store.get_session_sync(row.id).status == "declined"
        assert store.payloads_sync(row.id, [1, 3]) == {1: {"answer": "anger"}}
