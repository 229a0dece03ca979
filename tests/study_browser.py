"""Helpers for the real-browser tests of the study app: a small stimulus set rendered by the real renderer, the
real study server (``python -m facsim serve``) as a subprocess, Debian's Chromium through Playwright, a
reader of the study database, and a driver that answers whatever screen the client shows by clicking it.

The client's test hooks (``window.facsim``) are documented at the top of ``study/web/client/boot.js``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WEB = REPO / "study" / "web"

#: The browser: Debian's Chromium (never a downloaded one).
CHROMIUM = os.environ.get("FACSIM_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]

#: A study with everything a participant clicks through: consent, browser check, fullscreen, instructions,
#: demographics, one practice trial with feedback, a slider that must be moved, a break, a completion code.
RICH = """
facsim_protocol = 1
[study]
name = "browser-rich"
title = "Faces in the browser"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["neutral", "anger", "happiness"]
intensities = [1.0]
[presentation]
fixation_ms = 100
image_px = 240
break_every = 2
demographics = ["age", "gender"]
[presentation.practice]
trials = 1
feedback_ms = 300
[[responses.ratings]]
name = "intensity"
prompt = "How intense is the expression?"
anchors = ["not at all", "extremely"]
require_movement = true
[recruitment]
completion_code = "FACSIM-TEST-1"
"""

#: A study of briefly shown faces: each face for 150 ms, then a mask with the buttons; a Likert rating and a
#: free-text answer per face; no fullscreen, no browser check, no practice.
TIMED = """
facsim_protocol = 1
[study]
name = "browser-timed"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["anger", "happiness"]
intensities = [1.0]
[presentation]
fixation_ms = 200
stimulus_ms = 150
after_stimulus = "mask"
image_px = 200
fullscreen = false
min_width = 0
min_height = 0
[responses]
free_text = true
[[responses.ratings]]
name = "confidence"
prompt = "How sure are you?"
scale = "likert"
points = 5
anchors = ["not at all", "completely"]
"""

#: Faces shown for 100 ms, then a blank screen with the buttons still there; nothing else asked.
BRIEF = """
facsim_protocol = 1
[study]
name = "browser-brief"
[stimuli]
size = 32
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["anger", "happiness"]
intensities = [1.0]
[presentation]
fixation_ms = 0
stimulus_ms = 100
image_px = 200
fullscreen = false
min_width = 0
min_height = 0
repetitions = 2
"""

#: A lab study: the experimenter types the participant's id at /lab.
LAB = """
facsim_protocol = 1
[study]
name = "browser-lab"
title = "Faces in the lab"
[stimuli]
size = 32
[[stimuli.blocks]]
design = "factorial"
expressions = ["anger", "happiness"]
intensities = [1.0]
[presentation]
fullscreen = false
[recruitment]
platform = "lab"
"""


_rendered: dict[str, "Study"] = {}


def require_browser():
    """Skip (with the reason) where the real parts are missing: Playwright, Chromium, the npm client."""
    pytest.importorskip("playwright.sync_api", reason="the browser tests need Playwright (pip install playwright)")
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium, or set FACSIM_CHROMIUM)")
    if not (WEB / "node_modules" / "jspsych" / "package.json").is_file():
        pytest.skip(f"the study client is not installed: run `npm ci --prefix {WEB}`")


@dataclass(frozen=True)
class Study:
    protocol: Path
    stimuli: Path


def make_study(root: Path, text: str) -> Study:
    """The protocol ``text`` written under ``root`` and its stimulus set rendered (once per test run)."""
    if text in _rendered:
        return _rendered[text]
    from stimuli.protocol import expand, load_protocol
    from stimuli.sets.render_set import render_set

    root.mkdir(parents=True, exist_ok=True)
    protocol = root / "protocol.toml"
    protocol.write_text(text)
    loaded = load_protocol(protocol)
    render_set(expand(loaded), root / "set", protocol_hash=loaded.hash, jobs=1, progress=False)
    _rendered[text] = study = Study(protocol, root / "set")
    return study


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class StudyServer:
    """``facsim serve`` in a subprocess on 127.0.0.1; ``kill()`` is ``kill -9``; ``start()`` again reuses the
    port and the database."""

    def __init__(self, study: Study, db: Path, port: int | None = None, args: tuple[str, ...] = ()):
        self.study, self.db, self.port = study, Path(db), port or free_port()
        self.args = tuple(args)
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log = self.db.with_suffix(".log")

    def start(self, timeout: float = 60.0) -> "StudyServer":
        env = dict(os.environ, FACSIM_TOKEN="browser-tests-token-0123456789", PYTHONUNBUFFERED="1")
        cmd = [sys.executable, "-m", "facsim", "serve", str(self.study.protocol), "--stimuli",
               str(self.study.stimuli), "--db", f"sqlite:///{self.db}", "--port", str(self.port), "--host",
               "127.0.0.1", *self.args]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
        from study.commands import wait_until_up

        state = wait_until_up(self.url, timeout, self.proc)
        if state == "up":
            return self
        if state == "exited":
            self.proc.wait()
            raise RuntimeError(f"the study server exited with {self.proc.returncode}:\n{self.log_text()}")
        self.stop()
        raise RuntimeError(f"the study server did not answer within {timeout} s:\n{self.log_text()}")

    def kill(self) -> None:
        """``kill -9``: no shutdown, no flush."""
        if self.proc and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        if self.proc:
            self.proc.wait()
        self.proc = None

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.proc:
            self.proc.wait()
        self.proc = None

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")[-4000:] if self.log.exists() else ""

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


# ---------------------------------------------------------------------------------------------- the database

def _connect(db: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)


def stored(db: Path, session: str) -> list[tuple[int, str, dict]]:
    """``(node_index, kind, payload)`` of every stored record of ``session``, in node order (duplicates kept)."""
    con = _connect(db)
    try:
        rows = con.execute("SELECT node_index, kind, payload FROM records WHERE session_id = ? ORDER BY node_index",
                           (session,)).fetchall()
    finally:
        con.close()
    return [(n, kind, json.loads(payload)) for n, kind, payload in rows]


def session_row(db: Path, session: str) -> dict:
    """The session's status and its full (server-side) plan."""
    con = _connect(db)
    try:
        status, plan = con.execute("SELECT status, plan FROM sessions JOIN plans ON plans.session_id = sessions.id "
                                   "WHERE id = ?", (session,)).fetchone()
    finally:
        con.close()
    return {"status": status, "plan": json.loads(plan)}


def expected_nodes(db: Path, session: str) -> list[int]:
    return [n["index"] for n in session_row(db, session)["plan"] if n["record"]]


# ---------------------------------------------------------------------------------------------- the browser

def launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


class Console:
    """What a page said: console errors and uncaught exceptions."""

    def __init__(self, page):
        self.errors: list[str] = []
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))

    def _console(self, msg):
        # a request that fails while offline or while the server is down is expected; a 404 is not
        if msg.type == "error" and "Failed to load resource: net::ERR_" not in msg.text:
            self.errors.append(msg.text[:500])


def hooks(page) -> dict:
    """The client's state (``window.facsim``) as plain data."""
    return page.evaluate("""() => { const f = window.facsim; return f && {
        state: f.state, done: f.done, session: f.session, participant: f.participant, start: f.start,
        node: f.node, kind: f.kind, screen: f.screen, ran: f.ran, recorded: f.recorded,
        acknowledged: f.acknowledged, rejected: f.rejected, code: f.code, outbox: f.outboxSize(),
        nodes: f.nodes.map(n => ({index: n.index, kind: n.kind, record: n.record, rerun: n.rerun,
                                  choices: n.choices, ratings: n.ratings, phase: n.phase})) }; }""")


def wait_state(page, *states, timeout: float = 30.0) -> dict:
    page.wait_for_function("(states) => window.facsim && states.includes(window.facsim.state)", arg=list(states),
                           timeout=timeout * 1000)
    return hooks(page)


def wait_done(page, timeout: float = 60.0) -> dict:
    page.wait_for_function("() => window.facsim && window.facsim.done", timeout=timeout * 1000)
    return hooks(page)


def wait_node(page, index: int, timeout: float = 30.0) -> None:
    """Until the client runs node ``index`` (or a later one), or has finished."""
    page.wait_for_function("(i) => window.facsim && (window.facsim.node >= i || window.facsim.state !== 'running')",
                           arg=index, timeout=timeout * 1000)


# ---------------------------------------------------------------------------------------------- the driver

_SCREEN = """() => {
  const f = window.facsim, q = (s) => document.querySelector(s);
  if (!f || f.state !== 'running') return {state: f ? f.state : null};
  const find = [
    ['fullscreen', '#jspsych-fullscreen-btn'], ['instructions', '#jspsych-instructions-next'],
    ['form', '#jspsych-survey-html-form'], ['slider', '#jspsych-image-slider-response-response'],
    ['likert', '#jspsych-survey-likert-form'], ['text', '#jspsych-survey-text-form'],
    ['face', '#jspsych-image-button-response-btngroup button:not([disabled])'],
    ['buttons', '#jspsych-html-button-response-btngroup button'], ['resize', '#browser-check-max-size-btn']];
  for (const [name, sel] of find) if (q(sel)) return {state: f.state, screen: f.screen, node: f.node, what: name};
  return {state: f.state, screen: f.screen, node: f.node, what: null};
}"""


class Driver:
    """Answers the client's screens by real clicks and key presses, as a participant would.

    ``choose(node)`` picks the button index for a trial node (default: the first); every answer given is kept
    in ``answers`` (node index -> what was done) so a test can compare it with what was stored."""

    def __init__(self, page, choose=None, decline: bool = False):
        self.page = page
        self.choose = choose or (lambda node: 0)
        self.decline = decline
        self.answers: dict[int, dict] = {}
        self.nodes: dict[int, dict] = {}

    def _node(self, index):
        if not self.nodes:
            self.nodes = {n["index"]: n for n in self.page.evaluate("() => window.facsim.nodes")}
        return self.nodes[index]

    def step(self, timeout: float = 20.0, stop_at: int | None = None) -> bool:
        """Answer the current screen; False once the timeline is over. Waits for a screen that can be answered
        (or, with ``stop_at``, until the client reaches that node: then nothing is answered)."""
        page = self.page
        deadline = time.monotonic() + timeout
        while True:
            s = page.evaluate(_SCREEN)
            if s["state"] != "running":
                return False
            if stop_at is not None and s["node"] is not None and s["node"] >= stop_at:
                return True
            if s["what"]:
                break
            if time.monotonic() > deadline:
                raise AssertionError(f"no screen to answer within {timeout} s: {s}")
            time.sleep(0.05)
        what, node, screen = s["what"], s["node"], s["screen"]
        if what == "fullscreen":
            page.click("#jspsych-fullscreen-btn")
        elif what == "instructions":
            page.click("#jspsych-instructions-next")
        elif what == "form":
            answers = {}
            for q in self._node(node)["questions"]:
                if q["type"] == "number":
                    page.fill(f"[name={q['name']}]", "41")
                    answers[q["name"]] = 41
                elif q["type"] == "choice":
                    page.select_option(f"[name={q['name']}]", q["choices"][0])
                    answers[q["name"]] = q["choices"][0]
                else:
                    page.fill(f"[name={q['name']}]", "Testland")
                    answers[q["name"]] = "Testland"
            self.answers[node] = {"responses": answers}
            page.click("#jspsych-survey-html-form-next")
        elif what == "face":
            k = self.choose(self._node(node))
            self.answers.setdefault(node, {})["choice"] = k
            page.click(f"#jspsych-image-button-response-btngroup [data-choice='{k}']")
        elif what == "slider":
            slider = page.locator("#jspsych-image-slider-response-response")
            box = slider.bounding_box()
            page.mouse.click(box["x"] + box["width"] * 0.8, box["y"] + box["height"] / 2)  # a real move
            self.answers.setdefault(node, {}).setdefault("sliders", []).append(
                int(slider.evaluate("(el) => el.valueAsNumber")))
            page.click("#jspsych-image-slider-response-next")
        elif what == "likert":
            page.locator("#jspsych-survey-likert-form input[type=radio]").nth(1).check()
            self.answers.setdefault(node, {})["likert"] = 2  # the second point (points count from 1)
            page.click("#jspsych-survey-likert-next")
        elif what == "text":
            box = page.locator("#jspsych-survey-text-form textarea, #jspsych-survey-text-form input[type=text]")
            box.first.fill("looks cross")
            self.answers.setdefault(node, {})["free_text"] = "looks cross"
            page.click("#jspsych-survey-text-next")
        elif what == "buttons":
            k = 1 if self.decline and self._node(node)["kind"] == "consent" else 0
            page.click(f"#jspsych-html-button-response-btngroup [data-choice='{k}']")
        elif what == "resize":
            page.click("#browser-check-max-size-btn")
        # until the screen changes (or, for a page of instructions or a slider, the same screen moves on)
        try:
            page.wait_for_function(
                "(n) => !window.facsim || window.facsim.state !== 'running' || window.facsim.screen !== n",
                arg=screen, timeout=3000)
        except Exception:  # noqa: BLE001 - a multi-page screen: the next step answers its next page
            pass
        return True

    def until(self, node: int, timeout: float = 60.0) -> None:
        """Answer screens until the client reaches node ``node`` (not answering it)."""
        deadline = time.monotonic() + timeout
        while True:
            h = self.page.evaluate("() => [window.facsim.node, window.facsim.state]")
            if h[1] != "running" or (h[0] is not None and h[0] >= node):
                return
            if time.monotonic() > deadline:
                raise AssertionError(f"node {node} not reached within {timeout} s (at {h})")
            self.step(stop_at=node)

    def finish(self, timeout: float = 90.0) -> None:
        deadline = time.monotonic() + timeout
        while self.step():
            if time.monotonic() > deadline:
                raise AssertionError(f"the session did not end within {timeout} s")


# ---------------------------------------------------------------------------------------------- fixtures
# (imported by the test modules: ``from .study_browser import browser, new_page``)

@pytest.fixture(scope="module")
def browser():
    require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = launch(p)
        yield chromium
        chromium.close()


@pytest.fixture
def new_page(browser):
    """``new_page(width, height)``: a page in a fresh browser context (its own localStorage, so its own
    participant), and the page's :class:`Console`."""
    contexts = []

    def make(width: int = 1000, height: int = 700):
        context = browser.new_context(viewport={"width": width, "height": height})
        contexts.append(context)
        page = context.new_page()
        return page, Console(page)

    yield make
    for context in contexts:
        context.close()
