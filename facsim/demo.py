"""``facsim demo -o DIR``: the whole pipeline on the seed paper's study, end to end, with real parts.

1. **Stimuli**: render ``protocols/alkawaz2015.toml`` (neutral and the four expressions of Alkawaz et al. 2015,
   Table 2, at five intensities) into ``DIR/stimuli`` (:func:`stimuli.sets.render_set.render_set`);
2. **Participants**: simulated observers with known recognition parameters (``protocols/observers/default.toml``)
   answer through the real study server and the real browser client in headless Chromium (jsPsych's simulate
   mode; :func:`facsim.simulation.simulate_study`), every record stored in ``DIR/study.db``;
3. **Export**: the Psych-DS dataset in ``DIR/export`` (:func:`study.export.write_dataset`);
4. **Analysis**: the report in ``DIR/report/report.html`` with every table as CSV and JSON
   (:func:`analysis.report.build.make_report`).

Each step's seconds are printed; the report's path is the last line. Re-running with the same folder reuses
the rendered stimuli (only what is missing is rendered) and replaces the rest.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from analysis.report.build import make_report
from stimuli.protocol import expand, load_protocol
from stimuli.sets.render_set import render_set

from .commands import DEMO_PARTICIPANTS
from .simulation import simulate_study

__all__ = ["DEMO_PROTOCOL", "DEMO_PARTICIPANTS", "run_demo"]

_ROOT = Path(__file__).resolve().parents[1]
#: The seed paper's replication protocol.
DEMO_PROTOCOL = _ROOT / "protocols" / "alkawaz2015.toml"


def _say(message: str) -> None:
    print(f"facsim demo: {message}", file=sys.stderr, flush=True)


def run_demo(out, *, participants: int = DEMO_PARTICIPANTS, seed: int = 0, protocol=DEMO_PROTOCOL,
             via: str = "browser", jobs: int = 4) -> Path:
    """Run the demo into folder ``out``; returns the report's path (``out/report/report.html``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    proto = load_protocol(protocol)  # a ProtocolError names the file and every problem
    started = time.perf_counter()

    t0 = time.perf_counter()
    result = render_set(expand(proto), out / "stimuli", protocol_hash=proto.hash, jobs=1, progress=False)
    _say(f"1/4 stimuli: {result.n_planned} images of {protocol.name} in {out / 'stimuli'} "
         f"({result.n_rendered} rendered, {result.n_kept} kept; {time.perf_counter() - t0:.1f} s)")

    t0 = time.perf_counter()
    db = out / "study.db"
    for stale in (db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")):
        stale.unlink(missing_ok=True)  # a fresh study: the same participants cannot take it twice
    shutil.rmtree(out / "export", ignore_errors=True)
    report = simulate_study(protocol, out / "stimuli", participants, out / "export", via=via, seed=seed,
                            db=f"sqlite:///{db}", jobs=jobs)
    _say(f"2/4 participants: {report.participants} simulated participants answered {report.trials} trials "
         f"through the real server and {'headless Chromium' if via == 'browser' else 'the store'}; records in "
         f"{db} ({time.perf_counter() - t0:.1f} s)")
    _say(f"3/4 export: Psych-DS dataset in {report.out}")

    t0 = time.perf_counter()
    shutil.rmtree(out / "report", ignore_errors=True)
    folder = make_report(proto, report.out, out / "stimuli", out / "report",
                         include_simulated="the demo, whose participants are all simulated")
    html = Path(folder) / "report.html" if Path(folder).is_dir() else Path(folder)
    _say(f"4/4 analysis: report with its tables in {html.parent} ({time.perf_counter() - t0:.1f} s)")
    _say(f"done in {time.perf_counter() - started:.0f} s")
    print(html.resolve())
    return html
