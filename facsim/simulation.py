"""``facsim simulate``: simulated participants through a study, into the export format.

:func:`simulate_study` answers a protocol's study for ``n`` simulated participants drawn from an observer file
(:mod:`analysis.simulate.observer_file`) and writes what ``facsim export`` writes
(:func:`study.export.write_dataset`). Two ways, same data:

``direct``
    The sessions and records go straight into a real :class:`study.store.Store`: each participant's plan is
    :func:`study.plan.build_plan` of their seed, in the least-filled condition; every record is the data the
    client would send under ``?simulate=data-only``, checked by the server's own body models
    (:data:`study.server.bodies.RECORD_MODELS`, :func:`~study.server.bodies.check_against_node`) and stored
    as the server stores it; the session is then marked complete.

``browser``
    The real server (``facsim serve`` in a subprocess on a free port) and the real client in headless
    Chromium (Playwright), ``jobs`` pages at a time, each at ``/study?<participant parameter>=<id>&
    simulate=data-only``: jsPsych's own simulation runs the whole timeline, and the client takes each
    trial's answer from ``window.facsimObserver`` (exposed by Playwright, see ``study/web/client/boot.js``), so
    the stored records carry the observer's choices, RTs and ratings instead of jsPsych's random ones.

In both, the sessions are opened here, through the store, before any page is loaded (same participant ids,
the plan seeds of :func:`analysis.simulate.respond.plan_seed`, conditions by least-filled in participant
order): the server finds each participant's session when the page asks for it (as it does for a returning
participant) and serves its plan. That is what makes the two ways identical for the same seeds: the server
draws a new participant's seed with :mod:`secrets`, and pages arriving together would fill conditions in a
racy order. The answers are computed from the session's stored plan (private parts included), not guessed
from what the page shows; the browser's hook checks that the nodes the page got are the stored plan's, and
that each face's URL is the served copy of the plan's stimulus (:class:`study.catalogue.Catalogue`).

After the run, every stored trial record is compared with the observer's answer (choice, RT, ratings, free
text): a difference is an error, so the export holds exactly the observer's answers.
"""

from __future__ import annotations

import asyncio
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from urllib.parse import urlencode

from analysis.simulate.observer_file import ObserverFile, load_observer
from analysis.simulate.respond import Answer, Respondent, plan_seed
from stimuli.errors import FacsimError
from stimuli.output.files import check_parent
from stimuli.protocol import load_protocol
from stimuli.protocol.presentation import PLATFORM_PARAMETERS
from study.catalogue import Catalogue
from study.commands import wait_until_up
from study.export import write_dataset
from study.export.psychds import LAYOUT
from study.plan import OTHER_LABEL, build_plan, choose_condition, labels
from study.plan.conditions import blocks_shown
from study.server.bodies import RECORD_MODELS, NodeSpec, check_against_node
from study.store import RecordIn, Store

__all__ = ["simulate_study", "SimulationSetup", "SimulationReport", "SimulateError", "VIA", "CHROMIUM_ARGS",
           "participant_id", "open_sessions", "run_direct", "run_browser", "check_stored", "find_chromium"]

#: The ways to simulate.
VIA = ("browser", "direct")
#: Chromium's flags (as in the browser tests): no sandbox (containers), no GPU, nothing in the background.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
#: The window of a simulated participant.
WINDOW = (1280, 800)
#: Seconds a page may take for one participant before the run fails.
PAGE_TIMEOUT_S = 180.0


class SimulateError(FacsimError):
    """The simulation cannot run or did not store what the observer answered."""


def participant_id(i: int, n: int) -> str:
    """The id of simulated participant ``i`` of ``n`` (``sim-0001``...)."""
    return f"sim-{i:0{max(4, len(str(n)))}d}"


@dataclass
class SimulationSetup:
    """What both ways share: the protocol, its stimulus catalogue, the respondent, the participants."""

    protocol: object
    protocol_path: Path
    stimuli_dir: Path
    catalogue: object
    spec: ObserverFile
    respondent: Respondent
    labels: tuple
    seed: int
    participants: list  # (number, id, plan seed, params)

    @classmethod
    def make(cls, protocol_path, stimuli_dir, n: int, *, observer=None, seed: int = 0,
             cache_dir=None) -> "SimulationSetup":

        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SimulateError(f"--participants must be a whole number >= 1, got {n!r}")
        protocol_path, stimuli_dir = Path(protocol_path), Path(stimuli_dir)
        protocol = load_protocol(protocol_path)
        spec = observer if isinstance(observer, ObserverFile) else load_observer(observer)
        if cache_dir is None:
            cache_dir = Path(tempfile.mkdtemp(prefix="facsim-simulate-cache-"))
        catalogue = Catalogue.build(stimuli_dir, cache_dir)
        if catalogue.protocol_hash != protocol.hash:
            raise SimulateError(
                f"the stimulus set in {stimuli_dir} was made from protocol {catalogue.protocol_hash[:12]}, not from "
                f"{protocol_path} ({protocol.hash[:12]}): run `facsim stimuli {protocol_path} -o {stimuli_dir}` first")
        model = protocol.model
        names = list(labels(model, catalogue.manifest))
        if model.responses.other:
            names.append(OTHER_LABEL)
        shown = _emotions_shown(catalogue.manifest, blocks_shown(model))
        respondent = Respondent(spec, names, seed=seed, shown=[e for e in shown if e in names])
        platform = model.recruitment.platform
        keys = PLATFORM_PARAMETERS[platform]
        people = []
        for i in range(1, n + 1):
            pid = participant_id(i, n)
            params = {keys[0]: pid}
            for extra in keys[1:]:
                params[extra] = f"sim-{extra.lower()}" if extra != "SESSION_ID" else f"{pid}-session"
            people.append((i, pid, plan_seed(seed, i), params))
        return cls(protocol, protocol_path, stimuli_dir, catalogue, spec, respondent, tuple(names), int(seed), people)


def _emotions_shown(manifest, blocks: Sequence[str]) -> list[str]:
    rows = manifest[manifest["factor.block"].isin(list(blocks))] if "factor.block" in manifest else manifest
    found: list[str] = []
    for col in ("factor.expression", "factor.morph_from", "factor.morph_to", "factor.poles"):
        if col not in rows:
            continue
        for value in rows[col].dropna().unique():
            parts = str(value).split(",") if col == "factor.poles" else [str(value)]
            for p in parts:
                if p.strip() and p.strip() not in found:
                    found.append(p.strip())
    return found


@dataclass
class SimulationReport:
    """What a run did: the export folder, the way, participants, trial rows, seconds per stage."""

    out: Path
    via: str
    participants: int
    trials: int
    seconds: dict = field(default_factory=dict)
    db: str = ""

    def summary(self) -> str:
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in self.seconds.items())
        return (f"facsim simulate: {self.participants} participants, {self.trials} trial records via {self.via} "
                f"({stages}); export in {self.out}")


# ------------------------------------------------------------------------------------------------ sessions

def _client_info(via: str) -> dict:
    w, h = WINDOW
    return {"user_agent": f"facsim simulate --via {via}", "screen_width": w, "screen_height": h,
            "window_width": w, "window_height": h, "device_pixel_ratio": 1, "language": "en", "timezone": "UTC"}


def open_sessions(store, setup: SimulationSetup, via: str) -> list:
    """Open every participant's session in ``store`` (in participant order, each in the least-filled
    condition, with its plan seed); returns their :class:`~study.store.SessionRow`\\ s. A participant who
    already has a session of this study is an error (use a fresh database)."""

    protocol, catalogue = setup.protocol, setup.catalogue
    platform = protocol.model.recruitment.platform
    rows = []
    for _, pid, seed, params in setup.participants:
        if store.find_session_sync(protocol.name, protocol.hash, pid) is not None:
            raise SimulateError(f"the database {store.url} already has a session of participant {pid} in study "
                                f"{protocol.name!r}: simulate into a fresh database (leave out --db)")

        def choose(counts, seed=seed):
            condition = choose_condition(protocol, counts)
            if condition is None:
                return None
            plan = build_plan(protocol, catalogue, seed=seed, condition=condition)
            return condition, seed, plan.to_json()

        row, _key, created = store.open_session_sync(study=protocol.name, protocol_hash=protocol.hash,
                                                     participant=pid, platform=platform, params=dict(params),
                                                     client=_client_info(via), choose=choose)
        if row is None:
            target = protocol.model.recruitment.target
            raise SimulateError(f"the study is full after {len(rows)} participants ([recruitment] target = {target} "
                                "per condition): ask for fewer participants, or raise the target")
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------------ records

def _trial_data(node: Mapping, answer: Answer) -> dict:
    """The data the client sends for a trial node answered under ``?simulate=data-only`` with ``answer``."""
    ratings = {}
    for r in node.get("ratings") or ():
        value = answer.ratings[r["name"]]
        rt = answer.rating_rts.get(r["name"])
        if r.get("scale") == "likert":
            ratings[r["name"]] = {"value": value, "start": None, "moved": None, "rt": rt}
        else:
            start = r.get("start")
            ratings[r["name"]] = {"value": value, "start": start, "moved": value != start, "rt": rt}
    return {"choice": answer.choice, "rt": answer.rt, "onset": None, "offset": None, "duration": None,
            "frame_interval": None, "ratings": ratings,
            "free_text": answer.free_text if node.get("free_text") else None, "fullscreen_exits": 0,
            "simulated": True}


def _records(row, trial: Mapping[int, Answer], other: Mapping[int, dict], now_ms: float) -> list:

    out = []
    for node in row.plan:
        if not node.get("record"):
            continue
        i = int(node["index"])
        data = _trial_data(node, trial[i]) if node["kind"] == "trial" else other.get(i)
        if data is None:
            raise SimulateError(f"no simulated answer for node {i} ({node['kind']}) of participant {row.participant}")
        model = RECORD_MODELS[node["kind"]].model_validate(json.loads(json.dumps(data)))
        why = check_against_node(model, NodeSpec.of(node))
        if why is not None:
            raise SimulateError(f"participant {row.participant}: the simulated record of node {i} does not fit: {why}")
        out.append(RecordIn(node_index=i, kind=node["kind"], phase=node.get("phase"), payload=model.model_dump(),
                            client_time=now_ms + 1000.0 * len(out)))
    return out


def run_direct(store, setup: SimulationSetup, progress: "Callable[[str], None] | None" = None) -> list:
    """Open the sessions and write every participant's records through ``store``; sessions end complete.
    Returns the session rows."""
    rows = open_sessions(store, setup, "direct")
    resp = setup.respondent
    for (number, pid, _, _), row in zip(setup.participants, rows):
        trial = resp.trial_answers(row.plan, number)
        other = resp.other_answers(row.plan, number)
        records = _records(row, trial, other, time.time() * 1000.0)
        stored = set(store.submit_sync(row.id, records, protocol_hash=row.protocol_hash))
        missing = [n["index"] for n in row.plan if n.get("record") and n["index"] not in stored]
        if missing:
            raise SimulateError(f"participant {pid}: records of nodes {missing} were not stored")
        store.set_status_sync(row.id, "complete")
        if progress:
            progress(pid)
    return rows


def check_stored(store, setup: SimulationSetup, rows: Sequence) -> int:
    """Compare every stored trial record with the observer's answer (choice, RT, ratings, free text) and check
    that each session is complete; returns the number of trial records. :class:`SimulateError` on the first
    difference."""
    resp = setup.respondent
    n = 0
    for (number, pid, _, _), row in zip(setup.participants, rows):
        fresh = store.get_session_sync(row.id)
        if fresh is None or fresh.status != "complete":
            raise SimulateError(f"participant {pid}: the session is {fresh.status if fresh else 'gone'}, not complete")
        answers = resp.trial_answers(fresh.plan, number)
        got = {rec["node_index"]: rec["payload"] for rec in store.iter_records(session_id=row.id)}
        for i, ans in answers.items():
            data = got.get(i)
            if data is None:
                raise SimulateError(f"participant {pid}: no record of trial node {i}")
            expected = _trial_data(fresh.plan[i], ans)
            for key in ("choice", "rt", "free_text"):
                if data.get(key) != expected[key]:
                    raise SimulateError(f"participant {pid}, node {i}: stored {key} {data.get(key)!r}, the observer "
                                        f"answered {expected[key]!r}")
            for name, want in expected["ratings"].items():
                have = (data.get("ratings") or {}).get(name) or {}
                if have.get("value") != want["value"] or have.get("rt") != want["rt"]:
                    raise SimulateError(f"participant {pid}, node {i}: stored rating {name} {have!r}, the observer "
                                        f"answered {want!r}")
            n += 1
    return n


# ------------------------------------------------------------------------------------------------ browser

def find_chromium() -> str:
    """Debian's Chromium (``$FACSIM_CHROMIUM``, else ``chromium`` on PATH, else ``/usr/bin/chromium``)."""
    for candidate in (os.environ.get("FACSIM_CHROMIUM"), shutil.which("chromium"),
                      shutil.which("chromium-browser"), "/usr/bin/chromium"):
        if candidate and Path(candidate).exists():
            return candidate
    raise SimulateError("--via browser needs Chromium: install Debian's 'chromium' package (or set FACSIM_CHROMIUM), "
                        "or use --via direct")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server:
    """``facsim serve`` in a subprocess on 127.0.0.1."""

    def __init__(self, setup: SimulationSetup, db_url: str, log: Path):
        self.setup, self.db_url, self.log = setup, db_url, log
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = None

    def __enter__(self):
        env = dict(os.environ, FACSIM_TOKEN=secrets.token_urlsafe(24), PYTHONUNBUFFERED="1")
        cmd = [sys.executable, "-m", "facsim", "serve", str(self.setup.protocol_path.resolve()), "--stimuli",
               str(self.setup.stimuli_dir.resolve()), "--db", self.db_url, "--port", str(self.port), "--host",
               "127.0.0.1"]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)

        state = wait_until_up(self.url, 60, self.proc)
        if state == "up":
            return self
        if state == "exited":
            raise SimulateError(f"the study server exited with status {self.proc.returncode}: {self.tail()}")
        self.__exit__()
        raise SimulateError(f"the study server did not answer within 60 s: {self.tail()}")

    def tail(self) -> str:
        try:
            text = self.log.read_text(errors="replace").strip()
        except OSError:
            return "(no log)"
        return " | ".join(text.splitlines()[-6:]) or "(no output)"

    def __exit__(self, *exc):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None


def _public(node: Mapping) -> dict:
    return {k: v for k, v in node.items() if k != "private"}


def _check_page_nodes(row, nodes, urls: Mapping[str, set]) -> None:
    """The nodes a page got must be the public part of the stored plan, and each face the plan's stimulus."""
    if not isinstance(nodes, list) or len(nodes) != len(row.plan):
        raise SimulateError(f"participant {row.participant}: the page got {len(nodes) if isinstance(nodes, list) else nodes!r} "
                            f"nodes, the stored plan has {len(row.plan)}")
    for got, node in zip(nodes, row.plan):
        if json.dumps(got, sort_keys=True) != json.dumps(_public(node), sort_keys=True):
            raise SimulateError(f"participant {row.participant}: node {node['index']} on the page differs from the "
                                "stored plan")
        if node["kind"] == "trial":
            stimulus = (node.get("private") or {}).get("stimulus")
            if stimulus not in urls.get(got.get("image"), ()):
                raise SimulateError(f"participant {row.participant}: node {node['index']} shows {got.get('image')}, "
                                    f"which is not the served copy of stimulus {stimulus}")


async def _browse(base: str, setup: SimulationSetup, rows: Sequence, jobs: int,
                  progress: "Callable[[str], None] | None") -> None:

    from playwright.async_api import async_playwright  # Playwright's driver: only for the browser way

    urls: dict[str, set] = {}
    for sid in setup.catalogue.ids:
        urls.setdefault(setup.catalogue.url(sid), set()).add(sid)
    resp = setup.respondent
    width, height = WINDOW
    model = setup.protocol.model.presentation
    viewport = {"width": max(width, model.min_width), "height": max(height, model.min_height)}
    semaphore = asyncio.Semaphore(max(1, jobs))

    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=find_chromium(), args=CHROMIUM_ARGS, headless=True)
        try:
            async def one(person, row):
                number, pid, _, params = person
                async with semaphore:
                    context = await browser.new_context(viewport=viewport)
                    called = []
                    errors: list[str] = []
                    try:
                        page = await context.new_page()
                        page.on("pageerror", lambda e: errors.append(str(e)))

                        def observer(nodes):
                            _check_page_nodes(row, nodes, urls)
                            called.append(True)
                            return resp.hook_answers(row.plan, number)

                        await page.expose_function("facsimObserver", observer)
                        query = urlencode({**params, "simulate": "data-only"})
                        await page.goto(f"{base}/study?{query}")
                        try:
                            await page.wait_for_function(
                                "() => window.facsim && (window.facsim.done || window.facsim.state === 'error')",
                                timeout=PAGE_TIMEOUT_S * 1000, polling=100)
                        except Exception as exc:  # noqa: BLE001 - Playwright's timeout: say where the page was
                            state = await page.evaluate("() => window.facsim && [window.facsim.state, window.facsim.node]")
                            raise SimulateError(f"participant {pid}: the page did not finish within "
                                                f"{PAGE_TIMEOUT_S:g} s (state, node: {state})") from exc
                        state = await page.evaluate(
                            "() => ({state: window.facsim.state, error: window.facsim.error, "
                            "rejected: window.facsim.rejected.length, observed: window.facsim.observed})")
                    finally:
                        await context.close()
                    if state["state"] != "complete":
                        raise SimulateError(f"participant {pid}: the page ended in state {state['state']!r}"
                                            f"{': ' + str(state['error']) if state.get('error') else ''}"
                                            f"{' (' + '; '.join(errors[:3]) + ')' if errors else ''}")
                    if state["rejected"]:
                        raise SimulateError(f"participant {pid}: the server refused {state['rejected']} record(s)")
                    if not called or not state.get("observed"):
                        raise SimulateError(f"participant {pid}: the client did not ask window.facsimObserver for the "
                                            "answers (is study/web/client/boot.js up to date?)")
                    if progress:
                        progress(pid)

            await asyncio.gather(*(one(person, row) for person, row in zip(setup.participants, rows)))
        finally:
            await browser.close()


def run_browser(setup: SimulationSetup, db_url: str, *, jobs: int = 4, workdir: Path,
                progress: "Callable[[str], None] | None" = None, timings: "dict | None" = None) -> list:
    """Open the sessions in the database at ``db_url``, start the server on it and run every participant's
    page; returns the session rows."""
    try:
        import playwright.async_api  # noqa: F401 - only to say what is missing
    except ImportError:
        raise SimulateError("--via browser needs Playwright (pip install playwright), or use --via direct") from None

    find_chromium()
    timings = {} if timings is None else timings
    t0 = time.perf_counter()
    with Store(db_url) as store:
        rows = open_sessions(store, setup, "browser")
    timings["sessions"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    with _Server(setup, db_url, workdir / "server.log") as server:
        timings["server start"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        try:
            asyncio.run(_browse(server.url, setup, rows, jobs, progress))
        except SimulateError:
            raise
        except Exception as exc:  # Playwright's own errors, a page that crashed
            raise SimulateError(f"the browser run failed: {exc} (server log: {server.tail()})") from exc
        timings["browser"] = time.perf_counter() - t0
    return rows


# ------------------------------------------------------------------------------------------------ the command

def simulate_study(protocol, stimuli, participants: int, out, *, observer=None, via: str = "browser", seed: int = 0,
                   db: "str | None" = None, jobs: int = 4,
                   progress: "Callable[[str], None] | None" = None) -> SimulationReport:
    """Simulate ``participants`` participants of ``protocol``'s study (its stimulus set in ``stimuli``) answering
    as the observer file ``observer`` (default: ``protocols/observers/default.toml``) says, ``via`` the browser
    or directly, and write the export to ``out`` (as ``facsim export``). ``db``: the database (default: a
    SQLite file in a temporary folder beside ``out``, removed afterwards). Same arguments, same answers."""

    if via not in VIA:
        raise SimulateError(f"unknown --via {via!r}; valid values: {', '.join(VIA)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SimulateError(f"--jobs must be a whole number >= 1, got {jobs!r}")
    if isinstance(participants, bool) or not isinstance(participants, int) or participants < 1:
        raise SimulateError(f"--participants must be a whole number >= 1, got {participants!r}")
    out = Path(out)

    if out.exists() and (not out.is_dir() or any(entry.name not in LAYOUT for entry in out.iterdir())):
        raise SimulateError(f"{out} exists and holds other files than an earlier export: give an empty or new "
                            "folder (an earlier export there is replaced)")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    parent = out.resolve().parent
    check_parent(out, SimulateError, "cannot write the export")
    try:  # the scratch folder (its database, the server's log) stays private: mkdtemp's 0700 is meant here
        parent.mkdir(parents=True, exist_ok=True)
        workdir = Path(tempfile.mkdtemp(prefix=".facsim-simulate-", dir=parent))
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        raise SimulateError(f"cannot write the export to {str(out)!r}: {exc.strerror or exc}{where}") from exc
    ok = False
    try:
        setup = SimulationSetup.make(protocol, stimuli, participants, observer=observer, seed=seed,
                                     cache_dir=workdir / "served")
        timings["setup"] = time.perf_counter() - t0
        db_url = db or f"sqlite:///{workdir / 'simulate.db'}"
        if via == "direct":
            t0 = time.perf_counter()
            with Store(db_url) as store:
                rows = run_direct(store, setup, progress)
            timings["store"] = time.perf_counter() - t0
        else:
            rows = run_browser(setup, db_url, jobs=jobs, workdir=workdir, progress=progress, timings=timings)
        t0 = time.perf_counter()
        with Store(db_url) as store:
            n = check_stored(store, setup, rows)
            timings["check"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            folder = write_dataset(store, out)
        timings["export"] = time.perf_counter() - t0
        ok = True
        return SimulationReport(out=Path(folder), via=via, participants=len(rows), trials=n, seconds=timings,
                                db=db or "")
    finally:
        log = workdir / "server.log"
        if ok or db is not None or not log.exists():
            shutil.rmtree(workdir, ignore_errors=True)
        elif progress:  # a failed browser run: keep its database and the server's log to look at
            progress(f"(the failed run's database and server log are kept in {workdir})")
