"""``facsim demo -o DIR``: the whole pipeline on the seed paper's study, end to end, with real parts.

1. **Stimuli**: render ``protocols/alkawaz2015.toml`` (neutral and the four expressions of Alkawaz et al. 2015,
   Table 2, at five intensities) into ``DIR/stimuli`` (:func:`stimuli.sets.render_set.render_set`);
2. **Participants**: simulated observers with known recognition parameters (``protocols/observers/default.toml``)
   answer through the real study server and the real browser client in headless Chromium (jsPsych's simulate
   mode; :func:`facsim.simulation.simulate_study`), every record stored in ``DIR/study.db``;
3. **Export**: the Psych-DS dataset in ``DIR/export`` (:func:`study.export.write_dataset`);
4. **Analysis**: the report in ``DIR/report/report.html`` with every table as CSV and JSON
   (:func:`analysis.report.build.make_report`).

Each step says when it starts and prints its seconds when done; the rendering and the participants show a
progress bar (:class:`stimuli.sets.progress.Progress`: redrawn in place on a terminal, a line every few seconds
in a log). The report's path is the last line. Re-running with the same folder reuses
the rendered stimuli (only what is missing is rendered) and replaces the rest.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from analysis.report.build import make_report
from stimuli.protocol import expand, load_protocol
from stimuli.sets.progress import Progress
from stimuli.sets.render_set import render_set

from .commands import DEMO_PARTICIPANTS
from .simulation import simulate_study

__all__ = ["DEMO_PROTOCOL", "DEMO_PARTICIPANTS", "run_demo"]

_ROOT = Path(__file__).resolve().parents[1]
#: The seed paper's replication protocol.
DEMO_PROTOCOL = _ROOT / "protocols" / "alkawaz2015.toml"
#: Seconds between the progress lines of a step when stderr is not a terminal (a log, CI).
LOG_EVERY = 5.0


def _say(message: str) -> None:
    print(f"facsim demo: {message}", file=sys.stderr, flush=True)


def run_demo(out, *, participants: int = DEMO_PARTICIPANTS, seed: int = 0, protocol=DEMO_PROTOCOL,
             via: str = "browser", jobs: int = 4, stream=None) -> Path:
    """Run the demo into folder ``out``; returns the report's path (``out/report/report.html``). Each step
    says when it starts; the rendering has ``facsim stimuli``'s progress bar and the participants one of their
    own on ``stream`` (stderr)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    proto = load_protocol(protocol)  # a ProtocolError names the file and every problem
    started = time.perf_counter()

    t0 = time.perf_counter()
    requests = expand(proto)
    _say(f"1/4 stimuli: rendering the {len(requests)} images of {protocol.name} (those already there are kept)")
    result = render_set(requests, out / "stimuli", protocol_hash=proto.hash, jobs=1, progress=True)  # its bar
    _say(f"1/4 stimuli: {result.n_planned} images of {protocol.name} in {out / 'stimuli'} "
         f"({result.n_rendered} rendered, {result.n_kept} kept; {time.perf_counter() - t0:.1f} s)")

    t0 = time.perf_counter()
    db = out / "study.db"
    for stale in (db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")):
        stale.unlink(missing_ok=True)  # a fresh study: the same participants cannot take it twice
    shutil.rmtree(out / "export", ignore_errors=True)
    how = "through the real server and headless Chromium" if via == "browser" else "straight into the store"
    _say(f"2/4 participants: {participants} simulated participants {how}")
    bar = Progress(participants, label="facsim demo: 2/4 participants", unit="participants", verb="finished",
                   stream=stream, every=LOG_EVERY)

    def progress(what: str) -> None:
        if what.startswith("("):  # a note (a failed run's kept files), not a participant
            bar.message(f"facsim demo: {what}")
        else:
            bar.advance()

    try:
        report = simulate_study(protocol, out / "stimuli", participants, out / "export", via=via, seed=seed,
                                db=f"sqlite:///{db}", jobs=jobs, progress=progress)
    finally:
        bar.finish()
    _say(f"2/4 participants: {report.participants} simulated participants answered {report.trials} trials "
         f"{how}; records in {db} ({time.perf_counter() - t0:.1f} s)")
    _say(f"3/4 export: Psych-DS dataset in {report.out}")

    t0 = time.perf_counter()
    _say("4/4 analysis: scoring the export and writing the report (bootstrap intervals take a few seconds)")
    shutil.rmtree(out / "report", ignore_errors=True)
    folder = make_report(proto, report.out, out / "stimuli", out / "report",
                         include_simulated="the demo, whose participants are all simulated")
    html = Path(folder) / "report.html" if Path(folder).is_dir() else Path(folder)
    _say(f"4/4 analysis: report with its tables in {html.parent} ({time.perf_counter() - t0:.1f} s)")
    _say(f"done in {time.perf_counter() - started:.0f} s")
    print(html.resolve())
    return html
