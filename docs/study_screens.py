"""Make docs/screenshots/*.png: every screen a participant of a facsim study sees, and the experimenter's dashboard.

    python docs/study_screens.py [-o docs/screenshots] [--window 1024x768] [--work DIR]

A small study based on the seed protocol (``protocols/alkawaz2015.toml``: its five expressions at full intensity,
rendered at 256 px) with the study tables filled in as a real online study would have them (consent, two pages
of instructions, demographics, one practice trial with feedback, an intensity slider and a 7-point naturalness
scale, a break, Prolific with a completion code; no fullscreen: a fullscreen prompt makes a poor picture) is
written to a temporary folder and rendered there; the real server (``python -m facsim serve``) serves it;
Debian's Chromium (Playwright, a 1024 x 768 window by default) clicks through it as a participant would, and one
PNG is saved per kind of screen:

    01-consent.png            04-practice-feedback.png   07-rating-likert.png   10-dashboard.png
    02-instructions.png       05-trial.png               08-break.png
    03-demographics.png       06-rating-slider.png       09-end.png

Two more participants (one who declines, one who stops half-way) give the dashboard something to count; it is
reached through its login form with the token the server was started with.

The server, the browser and the click-through driver are those of the browser tests (``tests/fixtures/``).
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.fixtures.browser import (_SCREEN, ClientHooks, Console, Driver, launch, missing_browser,  # noqa: E402
                                   missing_client)
from tests.fixtures.servers import TOKEN, StudyServer  # noqa: E402
from tests.fixtures.studies import StudyBuilder  # noqa: E402

SEED = REPO / "protocols" / "alkawaz2015.toml"
HOOKS = ClientHooks()
#: the study tables added to the seed protocol
STUDY_TABLES = '''
[presentation]
image_px = 256
fixation_ms = 500
fullscreen = false
break_every = 3
demographics = ["age", "gender"]
consent = """
You are invited to take part in a study of how people perceive facial expressions. It is run by the facsim \
project and takes about 10 minutes.

You will see a series of computer-generated faces. For each face you will choose the emotion it shows, then \
rate how intense the expression is and how natural the face looks. There are no right or wrong answers.

Taking part is voluntary. You may stop at any time by closing this page; answers given up to then are kept \
unless you ask for them to be deleted. Your answers are stored with your Prolific ID only, never with your name, \
and are analysed as a group.

By clicking \u201cI agree\u201d you confirm that you are 18 or older and agree to take part."""
instructions = [
  """On each trial a small cross appears in the middle of the screen, followed by a face.

Click the button for the emotion the face shows. Answer as quickly and as accurately as you can; if you are \
unsure, go with your first impression.""",
  """After each face you answer two questions about it: how intense the expression is (move the slider), and \
how natural the face looks (choose a point on the scale).

You will start with one practice face, which tells you whether your answer was right. There is a short break \
half-way through.""",
]
end_text = """Thank you for taking part. Your answers are saved.

If Prolific does not open by itself, copy this completion code into Prolific:"""

[presentation.practice]
trials = 1
feedback = true
feedback_ms = 2500

[[responses.ratings]]
name = "intensity"
prompt = "How intense is the expression?"
scale = "slider"
anchors = ["not at all", "extremely"]
require_movement = true

[[responses.ratings]]
name = "naturalness"
prompt = "How natural does this face look?"
scale = "likert"
points = 7
anchors = ["very artificial", "very natural"]

[recruitment]
platform = "prolific"
completion_code = "C7F3K2QD"
'''

#: Prolific's study link parameters for the three participants (made-up ids in Prolific's format)
PARTICIPANTS = {
    "shown": "5f8d0c2a9e4b1c0012ab34cd",
    "declines": "60a1b2c3d4e5f60012345678",
    "stops": "6123abcdef01234567890abc",
}

SHOTS = {  # name -> file
    "consent": "01-consent.png",
    "instructions": "02-instructions.png",
    "demographics": "03-demographics.png",
    "feedback": "04-practice-feedback.png",
    "trial": "05-trial.png",
    "slider": "06-rating-slider.png",
    "likert": "07-rating-likert.png",
    "break": "08-break.png",
    "end": "09-end.png",
    "dashboard": "10-dashboard.png",
}


def protocol_text() -> str:
    """The seed protocol at 256 px, its expressions at full intensity only (five faces), with the study tables
    added."""
    text = _without_study_tables(SEED.read_text())
    text, n_size = re.subn(r"(?m)^size = \d+", "size = 256", text)
    text, n_int = re.subn(r"(?m)^intensities = .*$", "intensities = [1.0]", text)
    text, n_title = re.subn(r'(?m)^title = ".*"$', 'title = "Recognition of the Alkawaz et al. (2015) Table 2 '
                            'expressions"', text)  # the seed's title names the intensity series left out here
    if (n_size, n_int, n_title) != (1, 1, 1) or "[presentation]" in text:
        raise SystemExit(f"{SEED} no longer has one `size =`, `intensities =` and `title =` line each and no "
                         "study tables; update protocol_text() in docs/study_screens.py")
    return text.rstrip() + "\n" + STUDY_TABLES


def _without_study_tables(text: str) -> str:
    """The protocol text without its ``[presentation...]``, ``[[responses...]]`` and ``[recruitment]`` tables
    (each from its header to the next header): those given here replace them."""
    kept, skipping = [], False
    for line in text.splitlines():
        header = re.match(r"^\[\[?\s*([A-Za-z_]+)", line)
        if header:
            skipping = header.group(1) in ("presentation", "responses", "recruitment")
        if not skipping:
            kept.append(line)
    return "\n".join(kept) + "\n"


def study_link(server, pid: str) -> str:
    return f"{server.url}/study?PROLIFIC_PID={pid}&STUDY_ID=64f0aa11bb22cc33dd44ee55&SESSION_ID=s-{pid[-6:]}"


def settled(page) -> None:
    """Fonts loaded, every image decoded, two frames drawn, and the mouse off the buttons (no hover look)."""
    page.mouse.move(2, 2)
    page.evaluate("""() => document.fonts.ready
        .then(() => Promise.all([...document.images].map(i => i.decode().catch(() => null))))
        .then(() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r))))""")


class Screens:
    """Clicks through one participant's study with :class:`Driver`, saving the first screen of each kind."""

    def __init__(self, page, out: Path):
        self.page, self.out = page, out
        self.nodes = {}
        self.saved: dict[str, Path] = {}
        self.practice_choice = {}

        def choose(node):
            # the practice trial: a wrong answer, so that the feedback names the right one; else the first
            if node.get("phase") == "practice" and node.get("feedback"):
                right = node["feedback"]["correct"]
                return next(i for i, c in enumerate(node["choices"]) if c["label"] != right)
            return 0

        self.driver = Driver(page, choose=choose)

    def shoot(self, name: str) -> None:
        if name in self.saved:
            return
        settled(self.page)
        path = self.out / SHOTS[name]
        self.page.screenshot(path=str(path))
        self.saved[name] = path
        print(f"  {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")

    def which(self, s: dict) -> str | None:
        node = self.nodes.get(s["node"], {})
        kind, what, phase = node.get("kind"), s["what"], node.get("phase")
        if what == "buttons":
            return {"consent": "consent", "break": "break"}.get(kind)
        if what == "instructions" and kind == "instructions" and "instructions" not in self.saved:
            return "instructions"
        if what == "form":
            return "demographics"
        if phase == "test":
            return {"face": "trial", "slider": "slider", "likert": "likert"}.get(what)
        return None

    def next_screen(self, timeout: float = 30.0) -> dict | None:
        """Wait for a screen that can be answered (saving the practice feedback on the way); None at the end."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            s = self.page.evaluate(_SCREEN)
            if s["state"] != "running":
                return None
            if s["what"]:
                return s
            if "feedback" not in self.saved and self.page.locator(".facsim-feedback").count():
                self.shoot("feedback")
            time.sleep(0.03)
        raise AssertionError(f"no screen to answer within {timeout} s: {s}")

    def run(self) -> dict:
        HOOKS.wait_state(self.page, "running")
        self.nodes = {n["index"]: n for n in self.page.evaluate("() => window.facsim.nodes")}
        while (s := self.next_screen()) is not None:
            name = self.which(s)
            if name:
                self.shoot(name)
            self.driver.step()
        h = HOOKS.wait_done(self.page)
        if h["state"] != "complete":
            raise AssertionError(f"the session ended as {h['state']!r}, not complete")
        # the end screen says "taking you back" and goes to Prolific 1.5 s later (answered 204 here: no move)
        self.shoot("end")
        return h


def dashboard(browser, server, out: Path, viewport: dict) -> Path:
    """The experimenter's dashboard, reached through its login form."""
    context = browser.new_context(viewport=viewport)
    try:
        page = context.new_page()
        page.goto(server.url + "/experimenter")
        page.fill("input[name=token]", TOKEN)
        page.click("button[type=submit]")
        page.wait_for_selector("table")
        if "Wrong token" in page.content():
            raise AssertionError("the dashboard refused the token")
        page.mouse.move(2, 2)
        path = out / SHOTS["dashboard"]
        page.screenshot(path=str(path))
        print(f"  {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")
        return path
    finally:
        context.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("screenshots"))
    ap.add_argument("--window", default="1024x768", help="the browser window, WIDTHxHEIGHT (default 1024x768; "
                                                          "the study's smallest is 800x600)")
    ap.add_argument("--work", type=Path, help="keep the protocol, stimulus set and database here (default: a "
                                              "temporary folder, removed afterwards)")
    args = ap.parse_args()
    width, _, height = args.window.partition("x")
    viewport = {"width": int(width), "height": int(height)}
    why = missing_browser() or missing_client()
    if why:
        raise SystemExit(f"cannot make the screenshots: {why}")
    from playwright.sync_api import sync_playwright

    text = protocol_text()  # before anything is deleted: a seed this script no longer fits stops it here
    out = args.output.resolve()
    out.mkdir(parents=True, exist_ok=True)
    for name in SHOTS.values():
        (out / name).unlink(missing_ok=True)

    with tempfile.TemporaryDirectory(prefix="facsim-screens-") as tmp:
        work = (args.work or Path(tmp)).resolve()
        print(f"rendering the study in {work}")
        study = StudyBuilder(work / "study")(text=text)
        (work / "db").mkdir(parents=True, exist_ok=True)
        errors: list[str] = []
        with StudyServer(study, work / "db" / "study.db") as server, sync_playwright() as p:
            print(f"serving at {server.url}; screens:")
            browser = launch(p)
            try:
                context = browser.new_context(viewport=viewport)
                # Prolific's completion URL cannot be reached from here: answer it with 204 (the page stays)
                context.route("https://app.prolific.com/**", lambda route: route.fulfill(status=204))
                page = context.new_page()
                console = Console(page)
                page.goto(study_link(server, PARTICIPANTS["shown"]))
                screens = Screens(page, out)
                h = screens.run()
                errors += console.errors
                print(f"  (completion code {h['code']!r}, redirect {page.evaluate('() => window.facsim.redirect')})")
                context.close()

                # a participant who declines, and one who stops at the demographics
                for who in ("declines", "stops"):
                    context = browser.new_context(viewport=viewport)
                    page = context.new_page()
                    console = Console(page)
                    page.goto(study_link(server, PARTICIPANTS[who]))
                    HOOKS.wait_state(page, "running")
                    driver = Driver(page, decline=who == "declines")
                    if who == "declines":
                        driver.finish()
                        HOOKS.wait_done(page)
                    else:
                        form = next(n["index"] for n in page.evaluate("() => window.facsim.nodes")
                                    if n["kind"] == "demographics")
                        driver.until(form)
                        page.evaluate("() => window.facsim.flush()")
                    errors += console.errors
                    context.close()

                dashboard(browser, server, out, viewport)
            finally:
                browser.close()

    missing = [f for f in SHOTS.values() if not (out / f).exists()]
    total = sum((out / f).stat().st_size for f in SHOTS.values() if (out / f).exists())
    print(f"{len(SHOTS) - len(missing)} screenshots, {total / 1024:.0f} KiB in all")
    if missing:
        print(f"not shown in this study: {', '.join(missing)}")
    if errors:
        raise SystemExit("the browser reported errors:\n  " + "\n  ".join(errors))


if __name__ == "__main__":
    main()
