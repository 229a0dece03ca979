#!/usr/bin/env python
"""Durable trial submissions per second through the real study server, on SQLite and PostgreSQL, with group
commit against one commit per request.

Usage::

    python bench/study_throughput.py [--seconds 20] [--warmup 5] [--participants 200] [--repeats 2]
                                     [--backends sqlite postgres] [--modes group each]
                                     [--loads saturate paced] [--rate 1000] [--workers 1 2] [--pin]
                                     [--quick]
                                     [--profile DIR] [--json out.json]

For every backend x commit mode x load x worker count (interleaved, the order rotating from repeat to repeat):

1. a fresh database: SQLite, a new file in a new folder under ``--workdir`` (default: the system temp folder,
   which must be on a real disk: the script says which file system it is); PostgreSQL, a new database on the
   server of ``$FACSIM_BENCH_POSTGRES`` (its user must be allowed to create databases) or, when that is unset,
   on a throwaway cluster this script makes with ``initdb`` in a temp folder (``fsync = on``, the default
   ``synchronous_commit``), started once and stopped at the end;
2. the real server as a subprocess (``FACSIM_TOKEN`` set), waited for on ``/healthz``: for group commit
   ``python -m facsim serve PROTOCOL --stimuli DIR --db URL --port P``, the server as shipped; for one
   commit per request ``python bench/study_server.py PROTOCOL ... --commit each``, the same app and server
   settings with the store opened as ``Store(URL, commit="each")`` (``facsim serve`` has no such switch);
   ``--workers 2`` adds ``--workers 2`` to ``facsim serve`` (group commit only): that many server processes on
   one port, each with its own writer on the shared database;
3. the load generator in a separate process (``python bench/study_throughput.py --generator CONFIG``; asyncio,
   uvloop when installed, one aiohttp client with keep-alive connections): ``--participants`` simulated
   participants. Each first opens its session (``POST /api/sessions``) and answers its gates (the consent,
   a browser check: one request; the server stores a trial only after them); the clock starts once all have one
   (opening 200 sessions at once takes the server 10-20 s: reported as ``open_sessions_s``, not measured as
   load). Then each posts its trial nodes one record per request (``POST /api/sessions/{id}/records``), each
   node once, in plan order; a participant that has posted every trial opens a new session as a new
   participant. Loads:

   * ``saturate``: back to back (think time 0). A closed loop: the server's queue is then always
     ``--participants`` deep, so by Little's law the mean latency is participants / throughput (200 / 1,000 per
     second = 200 ms): this measures the most the server can store, not the latency a study sees;
   * ``paced``: each participant sends at a fixed rate, ``--rate`` / participants per second (1,000 / 200 = one
     record every 200 ms), from a random phase; latency counts from the moment the record was due, so a
     server that falls behind is charged for the wait (no coordinated omission). This is the test of the
     latency target: does the server keep up with 1,000/s and answer within 100 ms at p99?

   The first ``--warmup`` seconds are not measured; then a window of ``--seconds``: throughput is the
   submissions acknowledged (200 with the node in ``stored``) in the window over its length, latencies are
   those of the submissions answered in it. At the end every participant finishes the request it has in
   flight, so every record sent has been answered;
4. the check: every acknowledged record is in the database exactly once, and nothing else is (the
   ``(session_id, node_index)`` pairs of ``records`` equal the set acknowledged, warm-up included, with no
   duplicates); any other answer than 200 is an error, and the run must have none (exit status 1 otherwise).

CPU is measured over the window from ``/proc``: the server process (all its threads, and its worker
processes), the generator process,
PostgreSQL's processes, the whole machine (busy share of all cores) and what is left, ``other`` (processes not
part of the benchmark, and kernel work no process is charged for): on a shared machine that column says how
quiet it was. The generator shares the machine's cores with the server: its own share is reported so the
figures can be judged. ``--pin`` puts the server on CPU 0 and the generator on CPU 1 (PostgreSQL is never
pinned); without it nothing is pinned. For PostgreSQL the WAL fsyncs per second of the window
(``pg_stat_wal.wal_sync``) show how many submissions each durable commit carried. Before the rows, 200 appends
of 4 KiB with ``fsync`` in ``--workdir`` give what one durable commit costs this disk.

``--profile DIR`` runs py-spy (``py-spy record --nonblocking``, from ``$PY_SPY`` or ``PATH``) on the server
through each window and writes collapsed stacks per row into DIR, with a summary of where the server's time
goes (JSON, pydantic, the store, SQLAlchemy, SQLite/psycopg, uvicorn/httptools, Starlette, the event loop).
With ``--profile-mode gil`` (the default) only the thread holding the GIL is sampled: one Python process
runs Python on one core at a time, so that is where its throughput goes.

``--server-wrapper FILE`` is for experiments: the server is started as ``python FILE serve ...`` instead of
``python -m facsim serve ...``, so a script can patch something (a cache lifetime, say) and then call
``facsim.cli.main()``; nothing in the repository is changed. It starts the group-commit rows only
(``--modes group``).

The protocol (``PROTOCOL`` below: 31 faces at 32 px, each shown 10 times: 310 trials per participant) is
rendered once with ``facsim stimuli`` into ``--cache`` (default ``~/.cache/facsim/bench-study``) and reused.
Nothing is written into the repository; ``--json`` writes every figure (and the machine, versions, commands).
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import gc
import json
import os
import platform
import random
import shutil
import signal
import statistics
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

PROTOCOL = """\
facsim_protocol = 1
[study]
name = "bench-study"
title = "Throughput benchmark"
[stimuli]
recipes = "emfacs"
size = 32
[[stimuli.blocks]]
name = "main"
design = "factorial"
expressions = ["neutral", "happiness", "sadness", "surprise", "fear", "anger", "disgust"]
intensities = [0.2, 0.4, 0.6, 0.8, 1.0]
[presentation]
repetitions = 10
"""

TOKEN = "bench-token-0123456789abcdef"
TRIAL_DATA = {"choice": 0, "rt": 812.5, "onset": 1000.0, "offset": None, "duration": None, "frame_interval": 16.7,
              "ratings": {}, "free_text": None, "fullscreen_exits": 0, "simulated": True}
#: The records that open a session's gates (study.plan.nodes.GATES): consent given, browser check passed.
GATE_DATA = {"consent": {"consent": True}, "browser-check": {"width": 1280, "height": 800, "passed": True}}
CLK_TCK = os.sysconf("SC_CLK_TCK")


# ------------------------------------------------------------------------------------------------ generator
def percentile(sorted_values: list[float], q: float) -> float | None:
    if not sorted_values:
        return None
    k = min(len(sorted_values) - 1, max(0, int(round(q / 100 * (len(sorted_values) - 1)))))
    return sorted_values[k]


async def generate(cfg: dict) -> dict:
    """The load: ``cfg['participants']`` participants against ``cfg['url']`` (see the module docstring)."""
    import aiohttp

    base = cfg["url"]
    n = cfg["participants"]
    rate = cfg.get("rate")  # None: back to back
    interval = n / rate if rate else 0.0
    warmup, seconds = cfg["warmup"], cfg["seconds"]
    rng = random.Random(cfg.get("seed", 0))
    # the clock starts once every participant has its first session (opening 200 sessions, each with a plan of
    # some 300 nodes, takes the server several seconds: that is set-up, not the load being measured)
    w0 = w1 = float("inf")
    opened = 0
    all_open = asyncio.Event()
    go = asyncio.Event()
    stop = asyncio.Event()
    acked: list[tuple[str, int]] = []
    lat: list[float] = []        # answered in the window: from due time (paced) or send time
    service: list[float] = []    # answered in the window: from send time
    open_lat: list[float] = []
    in_window = 0
    sent = 0
    errors: list[dict] = []
    n_errors = collections.Counter()
    sessions = 0
    behind = 0
    prefix = cfg.get("prefix", "p")

    def error(kind: str, detail: dict) -> None:
        n_errors[kind] += 1
        if len(errors) < 10:
            errors.append({"kind": kind, **detail})

    connector = aiohttp.TCPConnector(limit=n + 8, limit_per_host=n + 8, keepalive_timeout=60, ttl_dns_cache=None)
    timeout = aiohttp.ClientTimeout(total=60)
    async with aiohttp.ClientSession(connector=connector, timeout=timeout, json_serialize=json.dumps) as http:

        async def open_session(pid: str):
            nonlocal sessions
            body = json.dumps({"params": {"participant": pid}, "client": {}, "resume": None}).encode()
            t = time.perf_counter()
            try:
                async with http.post(base + "/api/sessions", data=body,
                                     headers={"Content-Type": "application/json"}) as r:
                    text = await r.read()
                    status = r.status
            except (aiohttp.ClientError, asyncio.TimeoutError) as exc:
                error("transport", {"request": "POST /api/sessions " + body.decode(), "exception": repr(exc)})
                return None
            done = time.perf_counter()
            if status != 200:
                error("session", {"request": "POST /api/sessions " + body.decode(), "status": status,
                                  "response": text[:500].decode("utf-8", "replace")})
                return None
            open_lat.append(done - t)
            sessions += 1
            s = json.loads(text)
            gates = [{"node": node["index"], "data": GATE_DATA[node["kind"]]} for node in s["nodes"]
                     if node.get("gate") and node.get("record")]
            if gates:  # trials are stored only after the consent (and a browser check): not measured
                try:
                    async with http.post(f"{base}/api/sessions/{s['session']}/records",
                                         data=json.dumps({"records": gates}).encode(),
                                         headers={"Content-Type": "application/json", "X-Write-Key": s["key"]}) as r:
                        await r.read()
                        status = r.status
                except (aiohttp.ClientError, asyncio.TimeoutError) as exc:
                    error("transport", {"request": "POST gates", "exception": repr(exc)})
                    return None
                if status != 200:
                    error("gates", {"status": status})
                    return None
                acked.extend((s["session"], g["node"]) for g in gates)  # stored too: part of the check
            return s

        async def participant(k: int) -> None:
            nonlocal in_window, sent, behind
            nonlocal opened
            generation = 0
            first = True
            while not stop.is_set():
                s = await open_session(f"{prefix}-{k}-{generation}")
                generation += 1
                if first and s is not None:
                    first = False
                    opened += 1
                    if opened == n:
                        all_open.set()
                    await go.wait()
                    due = time.perf_counter() + (rng.random() * interval if rate else 0.0)
                if s is None:
                    await asyncio.sleep(0.5)
                    continue
                url = f"{base}/api/sessions/{s['session']}/records"
                headers = {"Content-Type": "application/json", "X-Write-Key": s["key"]}
                trials = [node["index"] for node in s["nodes"] if node.get("kind") == "trial" and node.get("record")]
                if not trials:
                    error("plan", {"detail": "a session without trial nodes"})
                    return
                for index in trials:
                    if stop.is_set():
                        return
                    if rate:
                        now = time.perf_counter()
                        if due > now:
                            await asyncio.sleep(due - now)
                            if stop.is_set():
                                return
                        else:
                            behind += 1
                    body = json.dumps({"records": [{"node": index, "data": TRIAL_DATA,
                                                    "client_time": time.time() * 1000.0}]}).encode()
                    t = time.perf_counter()
                    start = due if rate else t
                    sent += 1
                    try:
                        async with http.post(url, data=body, headers=headers) as r:
                            text = await r.read()
                            status = r.status
                    except (aiohttp.ClientError, asyncio.TimeoutError) as exc:
                        error("transport", {"request": f"POST /api/sessions/{s['session']}/records node {index}",
                                            "exception": repr(exc)})
                        due = max(due + interval, time.perf_counter()) if rate else due
                        continue
                    done = time.perf_counter()
                    if rate:
                        due += interval
                    if status != 200:
                        error("status", {"request": f"POST /api/sessions/{s['session']}/records "
                                                    + body.decode(), "status": status,
                                         "response": text[:500].decode("utf-8", "replace")})
                        continue
                    try:
                        answer = json.loads(text)
                        ok = index in answer["stored"]
                    except (ValueError, KeyError, TypeError):
                        ok = False
                    if not ok:
                        error("not-stored", {"request": f"node {index}", "status": status,
                                             "response": text[:500].decode("utf-8", "replace")})
                        continue
                    acked.append((s["session"], index))
                    if w0 <= done < w1:
                        in_window += 1
                        lat.append(done - start)
                        service.append(done - t)

        tasks = [asyncio.create_task(participant(k)) for k in range(n)]
        s0 = time.perf_counter()
        await asyncio.wait_for(all_open.wait(), timeout=300)
        setup_s = time.perf_counter() - s0
        t0 = time.perf_counter()
        w0, w1 = t0 + warmup, t0 + warmup + seconds
        go.set()
        await asyncio.sleep(max(0.0, w0 - time.perf_counter()))
        cpu0 = time.process_time()
        print("WINDOW-START", flush=True)
        await asyncio.sleep(max(0.0, w1 - time.perf_counter()))
        cpu1 = time.process_time()
        print("WINDOW-END", flush=True)
        stop.set()
        drain0 = time.perf_counter()
        results = await asyncio.gather(*tasks, return_exceptions=True)
        drain = time.perf_counter() - drain0
        for res in results:
            if isinstance(res, BaseException):
                error("task", {"exception": repr(res)})
    lat.sort()
    service.sort()
    open_lat.sort()
    return {
        "window_s": seconds, "submissions": in_window, "per_s": in_window / seconds,
        "sent_total": sent, "acked_total": len(acked), "sessions_opened": sessions,
        "latency_ms": {q: (None if percentile(lat, v) is None else 1000 * percentile(lat, v))
                       for q, v in (("p50", 50), ("p95", 95), ("p99", 99), ("max", 100))},
        "mean_ms": 1000 * sum(lat) / len(lat) if lat else None,
        "service_ms": {q: (None if percentile(service, v) is None else 1000 * percentile(service, v))
                       for q, v in (("p50", 50), ("p99", 99))},
        "open_session_ms": {"p50": None if not open_lat else 1000 * percentile(open_lat, 50),
                            "max": None if not open_lat else 1000 * open_lat[-1]},
        "open_sessions_s": setup_s,
        "behind_schedule": behind, "errors": sum(n_errors.values()), "error_kinds": dict(n_errors),
        "error_samples": errors, "generator_cpu_s": cpu1 - cpu0, "drain_s": drain, "acked": acked,
    }


def generator_main(config_path: str) -> None:
    cfg = json.loads(Path(config_path).read_text())
    try:
        import uvloop
        uvloop.install()
        loop_name = "uvloop"
    except ImportError:
        loop_name = "asyncio"
    # the load generator's own garbage collections (its heap holds every participant's plan) would pause its
    # event loop and be charged to the server as latency: it collects nothing during a run
    gc.disable()
    result = asyncio.run(generate(cfg))
    result["loop"] = loop_name
    Path(cfg["out"]).write_text(json.dumps(result))


# ------------------------------------------------------------------------------------------------ /proc
def proc_cpu(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (all its threads); 0 when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def tree_cpu(pid: int) -> float:
    """:func:`proc_cpu` of ``pid`` and of every process below it (a server's workers)."""
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        total += proc_cpu(p)
        try:
            for task in os.scandir(f"/proc/{p}/task"):
                todo.extend(int(c) for c in Path(task.path, "children").read_text().split())
        except OSError:
            pass
    return total


def postgres_cpu() -> float:
    """CPU seconds of every process named ``postgres`` (the clusters' server processes)."""
    total = 0.0
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        if "(postgres)" in stat[:40]:
            fields = stat.rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / CLK_TCK
    return total


def machine_cpu() -> tuple[float, float]:
    """(busy, total) jiffies of all cores."""
    values = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = values[3] + values[4]
    total = sum(values[:8])
    return total - idle, total


def filesystem_of(path: Path) -> str:
    best, fstype = "", "?"
    target = str(path.resolve())
    for line in Path("/proc/mounts").read_text().splitlines():
        parts = line.split()
        if len(parts) >= 3 and (target == parts[1] or target.startswith(parts[1].rstrip("/") + "/")) \
                and len(parts[1]) >= len(best):
            best, fstype = parts[1], parts[2]
    return f"{fstype} ({best})"


# ------------------------------------------------------------------------------------------------ set-up
def fsync_probe(folder: Path, n: int = 200) -> dict:
    """What one durable commit costs the disk under ``folder``: ``n`` times, 4 KiB appended and ``fsync``-ed."""
    path = Path(tempfile.mkstemp(prefix="facsim-fsync-", dir=folder)[1])
    times = []
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        try:
            block = os.urandom(4096)
            for _ in range(n):
                t = time.perf_counter()
                os.write(fd, block)
                os.fsync(fd)
                times.append(time.perf_counter() - t)
        finally:
            os.close(fd)
    finally:
        path.unlink()
    times.sort()
    return {"n": n, "p50_ms": 1000 * percentile(times, 50), "p99_ms": 1000 * percentile(times, 99)}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def prepare_study(cache: Path) -> tuple[Path, Path]:
    """The protocol and its stimulus set in ``cache`` (rendered on the first run; ``facsim stimuli`` resumes)."""
    cache.mkdir(parents=True, exist_ok=True)
    protocol = cache / "bench-study.toml"
    if not protocol.exists() or protocol.read_text() != PROTOCOL:
        protocol.write_text(PROTOCOL)
    folder = cache / "set"
    cmd = [sys.executable, "-m", "facsim", "stimuli", str(protocol), "-o", str(folder), "--yes"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:  # made from an older protocol (or facsim): render afresh
        shutil.rmtree(folder, ignore_errors=True)
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"facsim stimuli failed:\n{p.stdout}\n{p.stderr}")
    return protocol, folder


def _pg_bin(name: str) -> str:
    found = shutil.which(name)
    if found:
        return found
    for candidate in sorted(Path("/usr/lib/postgresql").glob(f"*/bin/{name}"), reverse=True):
        return str(candidate)
    raise SystemExit(f"PostgreSQL's {name} was not found: install postgresql or set FACSIM_BENCH_POSTGRES")


class Postgres:
    """A PostgreSQL server to make fresh databases on: ``$FACSIM_BENCH_POSTGRES`` or a throwaway cluster."""

    def __init__(self, workdir: Path):
        self.given = os.environ.get("FACSIM_BENCH_POSTGRES", "").strip() or None
        self.dir = None
        self.counter = 0
        if self.given:
            self.admin_url = self.given
            self.describe = "FACSIM_BENCH_POSTGRES"
            return
        self.dir = Path(tempfile.mkdtemp(prefix="facsim-bench-pg-", dir=workdir))
        data, sock = self.dir / "data", self.dir / "sock"
        sock.mkdir()
        self.port = free_port()
        as_postgres = os.geteuid() == 0
        prefix = ["runuser", "-u", "postgres", "--"] if as_postgres else []
        if as_postgres:
            shutil.chown(self.dir, "postgres")
            shutil.chown(sock, "postgres")
            os.chmod(self.dir, 0o700)
        user = "postgres" if as_postgres else os.environ.get("USER", "postgres")
        run = lambda cmd: subprocess.run(prefix + cmd, check=True, capture_output=True, text=True)  # noqa: E731
        run([_pg_bin("initdb"), "-D", str(data), "--auth=trust", "-U", user, "-E", "UTF8"])
        opts = (f"-c port={self.port} -c listen_addresses=127.0.0.1 -c unix_socket_directories={sock} "
                f"-c fsync=on -c max_connections=200")
        run([_pg_bin("pg_ctl"), "-D", str(data), "-l", str(self.dir / "log"), "-o", opts, "-w", "start"])
        self._prefix, self._data = prefix, data
        self.admin_url = f"postgresql://{user}@127.0.0.1:{self.port}/postgres"
        self.describe = "a throwaway cluster made by initdb"

    def _connect(self, url: str):
        import psycopg

        return psycopg.connect(url, autocommit=True)

    def version(self) -> str:
        with self._connect(self.admin_url) as c:
            v = c.execute("SHOW server_version").fetchone()[0]
            f = c.execute("SHOW fsync").fetchone()[0]
            sc = c.execute("SHOW synchronous_commit").fetchone()[0]
        return f"PostgreSQL {v}, fsync={f}, synchronous_commit={sc}"

    def fresh(self) -> str:
        """A new empty database; its URL."""
        from urllib.parse import urlsplit, urlunsplit

        self.counter += 1
        name = f"facsim_bench_{os.getpid()}_{self.counter}"
        with self._connect(self.admin_url) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}"')
            c.execute(f'CREATE DATABASE "{name}"')
        parts = urlsplit(self.admin_url)
        return urlunsplit((parts.scheme, parts.netloc, "/" + name, parts.query, parts.fragment))

    def wal_syncs(self) -> int:
        """WAL fsyncs of the whole cluster so far (``pg_stat_wal.wal_sync``; a read-only transaction makes none,
        a durable commit one, a group of commits flushed together one). The statistics lag by up to 1 s."""
        with self._connect(self.admin_url) as c:
            return int(c.execute("SELECT wal_sync FROM pg_stat_wal").fetchone()[0])

    def drop(self, url: str) -> None:
        name = url.rsplit("/", 1)[1].split("?")[0]
        with contextlib.suppress(Exception), self._connect(self.admin_url) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def close(self) -> None:
        if self.dir is None:
            return
        subprocess.run(self._prefix + [_pg_bin("pg_ctl"), "-D", str(self._data), "-m", "fast", "-w", "stop"],
                       capture_output=True)
        shutil.rmtree(self.dir, ignore_errors=True)


def stored_pairs(url: str) -> list[tuple[str, int]]:
    query = "SELECT session_id, node_index FROM records"
    if url.startswith("sqlite:///"):
        import sqlite3

        with contextlib.closing(sqlite3.connect(url[len("sqlite:///"):])) as c:
            return [tuple(r) for r in c.execute(query)]
    import psycopg

    with psycopg.connect(url) as c:
        return [tuple(r) for r in c.execute(query)]


def sqlite_settings(url: str) -> str:
    import sqlite3

    with contextlib.closing(sqlite3.connect(url[len("sqlite:///"):])) as c:
        return f"journal_mode={c.execute('PRAGMA journal_mode').fetchone()[0]}"


# ------------------------------------------------------------------------------------------------ one row
def start_server(protocol: Path, stimuli: Path, db: str, mode: str, port: int, log: Path, pin: bool,
                 wrapper: Path | None = None, workers: int = 1):
    env = dict(os.environ, FACSIM_TOKEN=TOKEN, PYTHONUNBUFFERED="1")
    env.pop("FACSIM_DB", None)
    where = [str(protocol), "--stimuli", str(stimuli), "--db", db, "--port", str(port)]
    if workers > 1:
        where += ["--workers", str(workers)]
    if mode == "group":  # facsim serve as shipped
        cmd = [sys.executable, *([str(wrapper)] if wrapper else ["-m", "facsim"]), "serve", *where]
    else:
        cmd = [sys.executable, str(Path(__file__).resolve().parent / "study_server.py"), *where, "--commit", mode]
    preexec = (lambda: os.sched_setaffinity(0, {0})) if pin else None
    proc = subprocess.Popen(cmd, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            preexec_fn=preexec)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with status {proc.returncode}:\n{log.read_text()[-3000:]}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                if r.status == 200:
                    return proc, cmd
        except (OSError, urllib.error.URLError):
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"the server did not answer /healthz within 60 s:\n{log.read_text()[-3000:]}")


def stop_server(proc) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return proc.returncode


def run_row(args, backend: str, mode: str, load: str, study, pg: Postgres | None, tag: str,
            workers: int = 1) -> dict:
    protocol, stimuli = study
    workdir = Path(tempfile.mkdtemp(prefix=f"facsim-bench-{backend}-{mode}-", dir=args.workdir))
    if backend == "sqlite":
        db = f"sqlite:///{workdir / 'study.db'}"
    else:
        db = pg.fresh()
    port = free_port()
    log = workdir / "server.log"
    row = {"backend": backend, "mode": mode, "load": load, "workers": workers, "participants": args.participants,
           "rate": args.rate if load == "paced" else None, "loadavg_before": os.getloadavg()[0]}
    proc = None
    try:
        proc, cmd = start_server(protocol, stimuli, db, mode, port, log, args.pin, args.server_wrapper, workers)
        row["server_command"] = " ".join(cmd)
        cfg = {"url": f"http://127.0.0.1:{port}", "participants": args.participants,
               "rate": args.rate if load == "paced" else None, "warmup": args.warmup, "seconds": args.seconds,
               "seed": hash(tag) & 0xFFFF, "prefix": tag, "out": str(workdir / "generator.json")}
        (workdir / "generator-config.json").write_text(json.dumps(cfg))
        preexec = (lambda: os.sched_setaffinity(0, {1})) if args.pin else None
        gen = subprocess.Popen([sys.executable, __file__, "--generator", str(workdir / "generator-config.json")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
        spy = None
        samples = {}
        pg_counters = {}
        for line in gen.stdout:
            line = line.strip()
            if line in ("WINDOW-START", "WINDOW-END"):
                samples[line] = (time.perf_counter(), tree_cpu(proc.pid), proc_cpu(gen.pid), postgres_cpu(),
                                 machine_cpu())
                if backend == "postgres":
                    pg_counters[line] = pg.wal_syncs()
                if line == "WINDOW-START" and args.profile:
                    spy = start_profile(args, proc.pid, tag)
                if line == "WINDOW-END" and spy is not None:
                    finish_profile(spy)
        err = gen.stderr.read()
        if gen.wait() != 0:
            raise RuntimeError(f"the load generator failed:\n{err[-3000:]}")
        result = json.loads(Path(cfg["out"]).read_text())
        acked = [tuple(a) for a in result.pop("acked")]
        row["server_exit"] = stop_server(proc)
        (t0, s0, g0, p0, (b0, m0)), (t1, s1, g1, p1, (b1, m1)) = samples["WINDOW-START"], samples["WINDOW-END"]
        wall = t1 - t0
        row.update(result)
        row["cpu_cores"] = {"server": (s1 - s0) / wall, "generator": (g1 - g0) / wall,
                            "postgres": (p1 - p0) / wall if backend == "postgres" else 0.0,
                            "machine_busy_share": (b1 - b0) / max(1, m1 - m0)}
        cores = os.cpu_count() or 1
        c = row["cpu_cores"]
        c["generator_share_of_machine"] = c["generator"] / cores
        c["other"] = max(0.0, c["machine_busy_share"] * cores - c["server"] - c["generator"] - c["postgres"])
        if pg_counters:
            f0, f1 = pg_counters["WINDOW-START"], pg_counters["WINDOW-END"]
            row["postgres_window"] = {"wal_fsyncs_per_s": (f1 - f0) / wall,
                                      "submissions_per_wal_fsync": row["submissions"] / max(1, f1 - f0)}
        try:
            stored = stored_pairs(db)
        except Exception as exc:  # noqa: BLE001 - no table (a --server-wrapper that stores nothing), no database
            stored = []
            row["check_error"] = repr(exc)
        row["rows"] = len(stored)
        row["distinct_rows"] = len(set(stored))
        row["acked_distinct"] = len(set(acked))
        row["durable_check"] = (len(stored) == len(set(stored)) == len(acked) == len(set(acked))
                                and set(stored) == set(acked))
        if backend == "sqlite" and not row.get("check_error"):
            row["sqlite"] = sqlite_settings(db)
        if row["errors"] or not row["durable_check"]:
            row["server_log_tail"] = log.read_text()[-3000:]
    finally:
        if proc is not None and proc.poll() is None:
            stop_server(proc)
        if backend == "postgres":
            pg.drop(db)
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    return row


# ------------------------------------------------------------------------------------------------ profile
PROFILE_RATE = 200  # py-spy samples per second
CATEGORIES = [  # first match wins; matched against one frame "function (file:line)"
    ("json", ("json/decoder", "json/encoder", "json/__init__", "_json")),
    ("pydantic", ("pydantic", "model_validate", "model_dump")),
    ("sqlite3 (C, fsync)", ("sqlite3/", "_sqlite3")),
    ("psycopg", ("psycopg",)),
    ("sqlalchemy", ("sqlalchemy",)),
    ("study store", ("study/store",)),
    ("study server", ("study/server",)),
    ("starlette", ("starlette",)),
    ("uvicorn/httptools", ("uvicorn", "httptools", "h11")),
    ("asyncio/uvloop", ("asyncio", "uvloop")),
    ("threading/queue", ("threading.py", "queue.py", "concurrent/futures")),
]


def start_profile(args, pid: int, tag: str):
    spy = os.environ.get("PY_SPY") or shutil.which("py-spy")
    if not spy:
        raise SystemExit("--profile needs py-spy (pip install py-spy; or set PY_SPY to its path)")
    out = Path(args.profile) / f"{tag}.txt"
    out.parent.mkdir(parents=True, exist_ok=True)
    mode = ["--gil"] if args.profile_mode == "gil" else []
    return subprocess.Popen([spy, "record", "--pid", str(pid), "--nonblocking", "--threads", *mode,
                             "--format", "raw", "--rate", str(PROFILE_RATE), "--output", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), out


def finish_profile(spy) -> None:
    proc, _ = spy
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()


def summarise_profile(path: Path, seconds: float, rate: int = PROFILE_RATE) -> dict:
    """Where the sampled time went, over all threads: ``held`` is the share of the window in which a sample
    was taken (with ``--profile-mode gil``: the share of time the GIL was held); ``categories`` splits the
    samples by the innermost frame that matches :data:`CATEGORIES` (so JSON decoding called from the store
    counts as ``json``); ``study`` lists facsim's own functions by inclusive share; ``threads`` the samples
    per thread."""
    import re

    total = 0
    threads = collections.Counter()
    cat = collections.Counter()
    incl = collections.Counter()
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not count.isdigit():
            continue
        n = int(count)
        frames = stack.split(";")
        total += n
        threads[re.sub(r"^thread \(\d+\): ", "", frames[0])] += n
        chosen = "other"
        for frame in reversed(frames[1:]):
            hit = next((name for name, keys in CATEGORIES if any(k in frame for k in keys)), None)
            if hit:
                chosen = hit
                break
        cat[chosen] += n
        seen = set()
        for frame in frames[1:]:
            if "study/" in frame:
                name = re.sub(r":\d+\)", ")", frame)
                if name not in seen:
                    seen.add(name)
                    incl[name] += n
    share = (lambda v: round(100 * v / total, 1)) if total else (lambda v: 0.0)
    return {"samples": total, "held": round(total / max(1.0, seconds * rate), 3),
            "categories": {c: share(v) for c, v in cat.most_common()},
            "study": [(f, share(v)) for f, v in incl.most_common(15)],
            "threads": {t: share(v) for t, v in threads.most_common(12)}}


# ------------------------------------------------------------------------------------------------ report
def fmt(v, digits=0):
    return "-" if v is None else f"{v:,.{digits}f}"


def print_table(rows: list[dict]) -> None:
    head = ("backend", "commit", "load", "workers", "subm/s", "p50 ms", "p95 ms", "p99 ms", "max ms", "errors",
            "stored==acked", "server cores", "gen cores", "pg cores", "other cores", "machine busy")
    lines = [head]
    for r in rows:
        lat, cpu = r["latency_ms"], r["cpu_cores"]
        load = "saturate" if r["load"] == "saturate" else f"paced {r['rate']:g}/s"
        lines.append((r["backend"], r["mode"], load, str(r.get("workers", 1)), fmt(r["per_s"]), fmt(lat["p50"], 1),
                      fmt(lat["p95"], 1), fmt(lat["p99"], 1), fmt(lat["max"], 1), str(r["errors"]),
                      f"{'yes' if r['durable_check'] else 'NO'} ({r['rows']:,})", fmt(cpu["server"], 2),
                      fmt(cpu["generator"], 2), fmt(cpu["postgres"], 2), fmt(cpu["other"], 2),
                      f"{100 * cpu['machine_busy_share']:.0f} %"))
    widths = [max(len(str(line[i])) for line in lines) for i in range(len(head))]
    for k, line in enumerate(lines):
        print("| " + " | ".join(str(c).ljust(w) for c, w in zip(line, widths)) + " |")
        if k == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def summary(rows: list[dict]) -> dict:
    """Median (and range) per (backend, mode, load) over repeats; ratio of the medians group / each per backend
    and load."""
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r["backend"], r["mode"], r["load"], f"{r.get('workers', 1)}w")].append(r)
    med = {}
    for key, rs in groups.items():
        per_s = [r["per_s"] for r in rs]
        p99 = [r["latency_ms"]["p99"] or 0.0 for r in rs]
        med[key] = {"per_s": statistics.median(per_s), "per_s_range": [min(per_s), max(per_s)],
                    "p99_ms": statistics.median(p99), "p99_ms_range": [min(p99), max(p99)], "n": len(rs),
                    "errors": sum(r["errors"] for r in rs), "durable": all(r["durable_check"] for r in rs)}
    ratios = {}
    for (backend, mode, load, workers), m in med.items():
        if mode == "group" and (backend, "each", load, workers) in med:
            ratios[f"{backend} {load} {workers}"] = m["per_s"] / med[(backend, "each", load, workers)]["per_s"]
    return {"median": {" ".join(k): v for k, v in med.items()}, "group_over_each": ratios}


def versions() -> dict:
    out = {"python": platform.python_version(), "machine": platform.machine(), "cores": os.cpu_count(),
           "kernel": platform.release()}
    try:
        out["cpu"] = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                          if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    from importlib.metadata import PackageNotFoundError, version

    for name in ("uvicorn", "starlette", "pydantic", "sqlalchemy", "psycopg", "httptools", "uvloop", "aiohttp"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    import sqlite3

    out["sqlite"] = sqlite3.sqlite_version
    return out


def main(argv=None) -> int:
    if argv is None and len(sys.argv) == 3 and sys.argv[1] == "--generator":
        generator_main(sys.argv[2])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured window per row (default 20)")
    ap.add_argument("--warmup", type=float, default=5.0, help="unmeasured seconds before it (default 5)")
    ap.add_argument("--participants", type=int, default=200, help="concurrent participants (default 200)")
    ap.add_argument("--backends", nargs="+", choices=("sqlite", "postgres"), default=["sqlite", "postgres"])
    ap.add_argument("--modes", nargs="+", choices=("group", "each"), default=["group", "each"])
    ap.add_argument("--loads", nargs="+", choices=("saturate", "paced"), default=["saturate", "paced"])
    ap.add_argument("--rate", type=float, default=1000.0, help="offered submissions/s of the paced load (all "
                                                                "participants together; default 1000)")
    ap.add_argument("--workers", nargs="+", type=int, default=[1], metavar="N",
                    help="server processes (facsim serve --workers N; group commit only); several values: a row "
                         "for each (default 1)")
    ap.add_argument("--repeats", type=int, default=2, help="rounds of every row, interleaved (default 2)")
    ap.add_argument("--quick", action="store_true", help="a short check: 1 round, 2 s warm-up, 5 s window")
    ap.add_argument("--pin", action="store_true", help="server on CPU 0, generator on CPU 1 (default: unpinned)")
    ap.add_argument("--profile", metavar="DIR", help="py-spy the server through each window; stacks into DIR")
    ap.add_argument("--profile-mode", choices=("gil", "cpu"), default="gil",
                    help="gil: sample only the thread holding the GIL (where the one Python core goes; default); "
                         "cpu: every thread that is running")
    ap.add_argument("--server-wrapper", type=Path, metavar="FILE",
                    help="for experiments: run `python FILE serve ...` instead of `python -m facsim serve ...` "
                         "(a script that patches something, then calls facsim.cli.main()); with --modes group")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "facsim" / "bench-study",
                    help="where the protocol and its stimulus set are kept between runs (default "
                         "~/.cache/facsim/bench-study)")
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()),
                    help="where the SQLite files and the throwaway PostgreSQL cluster go (a real disk)")
    ap.add_argument("--keep", action="store_true", help="keep each row's folder (database, server log)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="write every figure here")
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats, args.warmup, args.seconds = 1, 2.0, 5.0
    if args.server_wrapper and set(args.modes) != {"group"}:
        ap.error("--server-wrapper runs `facsim serve`, which stores with group commit only: add --modes group")
    if any(n > 1 for n in args.workers) and "each" in args.modes:
        ap.error("--workers above 1 runs `facsim serve --workers`, which stores with group commit only: add "
                 "--modes group")
    if args.pin and (os.cpu_count() or 1) < 2:
        ap.error("--pin needs two cores")
    args.workdir.mkdir(parents=True, exist_ok=True)

    study = prepare_study(args.cache)
    pg = Postgres(args.workdir) if "postgres" in args.backends else None
    info = {"versions": versions(), "workdir_filesystem": filesystem_of(args.workdir),
            "fsync": fsync_probe(args.workdir),
            "postgres": pg.version() + f" ({pg.describe})" if pg else None, "pinned": args.pin,
            "protocol": str(study[0]), "argv": sys.argv,
            "server_wrapper": str(args.server_wrapper) if args.server_wrapper else None}
    print(f"machine: {info['versions'].get('cpu', '?')}, {info['versions']['cores']} cores; SQLite files on "
          f"{info['workdir_filesystem']} (4 KiB write + fsync: p50 {info['fsync']['p50_ms']:.2f} ms, p99 "
          f"{info['fsync']['p99_ms']:.2f} ms); {'pinned: server CPU 0, generator CPU 1' if args.pin else 'unpinned'}")
    if pg:
        print(f"postgres: {info['postgres']}")
    combos = [(b, m, load, w) for b in args.backends for m in args.modes for load in args.loads for w in args.workers]
    rows = []
    failed: list[dict] = []
    try:
        for rep in range(args.repeats):
            order = combos[rep % len(combos):] + combos[:rep % len(combos)]
            for i, (backend, mode, load, workers) in enumerate(order):
                tag = f"r{rep}-{backend}-{mode}-{load}-{workers}w"
                print(f"[{rep + 1}/{args.repeats}] {backend} {mode} {load} {workers} worker(s) ...", end=" ",
                      flush=True)
                try:
                    row = run_row(args, backend, mode, load, study, pg, tag, workers)
                except Exception as exc:  # noqa: BLE001 - report the row as failed, go on with the others
                    print(f"FAILED: {exc}")
                    failed.append({"backend": backend, "mode": mode, "load": load, "workers": workers, "repeat": rep,
                                   "error": str(exc)})
                    continue
                row["repeat"] = rep
                if args.profile:
                    row["profile"] = summarise_profile(Path(args.profile) / f"{tag}.txt", args.seconds)
                rows.append(row)
                lat = row["latency_ms"]
                extra = ""
                if "postgres_window" in row:
                    w = row["postgres_window"]
                    extra = (f", {w['wal_fsyncs_per_s']:,.0f} WAL fsyncs/s ({w['submissions_per_wal_fsync']:.1f} "
                             f"submissions each)")
                print(f"{row['per_s']:,.0f}/s p99 {fmt(lat['p99'], 1)} ms, errors {row['errors']}, "
                      f"load average before {row['loadavg_before']:.2f}, "
                      f"stored==acked {row['durable_check']}, generator {row['cpu_cores']['generator']:.2f} cores, "
                      f"other {row['cpu_cores']['other']:.2f} cores{extra}")
                for e in row["error_samples"][:3]:
                    print("   error:", json.dumps(e)[:600])
    finally:
        if pg:
            pg.close()
    print()
    print_table(rows)
    s = summary(rows)
    print()
    for key, m in sorted(s["median"].items()):
        print(f"median {key}: {m['per_s']:,.0f}/s ({m['per_s_range'][0]:,.0f}-{m['per_s_range'][1]:,.0f}), p99 "
              f"{m['p99_ms']:,.1f} ms ({m['p99_ms_range'][0]:,.1f}-{m['p99_ms_range'][1]:,.1f}) over {m['n']} run(s)")
    for key, ratio in sorted(s["group_over_each"].items()):
        print(f"group / each, {key}: {ratio:.2f}x")
    if args.profile:
        for r in rows:
            p = r["profile"]
            what = "GIL held" if args.profile_mode == "gil" else "running"
            print(f"\nprofile {r['backend']} {r['mode']} {r['load']}: {what} {100 * p['held']:.0f} % of the window; "
                  + ", ".join(f"{c} {v} %" for c, v in p["categories"].items() if v >= 1))
            print("  facsim (inclusive): " + ", ".join(f"{f.split(' (')[0]} {v} %" for f, v in p["study"][:8]))
            print("  threads: " + ", ".join(f"{t} {v} %" for t, v in p["threads"].items()))
    if args.json:
        args.json.write_text(json.dumps({"info": info, "rows": rows, "failed": failed, "summary": s}, indent=1,
                                        default=str))
    bad = [r for r in rows if r["errors"] or not r["durable_check"]]
    return 1 if bad or failed else 0


if __name__ == "__main__":
    sys.exit(main())
