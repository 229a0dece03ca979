"""The commands that span the packages.

* ``facsim simulate PROTOCOL --stimuli DIR --participants N -o EXPORT_DIR``: simulated participants into the
  export format, through the real server and browser (``--via browser``, the default) or straight into a
  store (``--via direct``); see :mod:`facsim.simulation` and, for the observer file,
  :mod:`analysis.simulate.observer_file`;
* ``facsim demo -o DIR``: the whole pipeline on the seed paper's study (:mod:`facsim.demo`).
"""

from __future__ import annotations

import sys
from pathlib import Path

#: Simulated participants in the demo.
DEMO_PARTICIPANTS = 30

__all__ = ["register", "DEMO_PARTICIPANTS"]


def register(subparsers) -> None:
    """Add ``simulate`` and ``demo`` to the ``facsim`` command line."""
    p = subparsers.add_parser(
        "simulate", help="simulated participants with known parameters through a study, into the export format",
        description="Simulate N participants of PROTOCOL's study answering as an observer model says (recognition "
                    "per emotion as a psychometric function of intensity, a confusion structure for errors, RTs, "
                    "ratings, per-participant variation, attention checks: an observer file, default "
                    "protocols/observers/default.toml), and write the dataset 'facsim export' writes. --via browser "
                    "runs the real server and each participant's page in headless Chromium (jsPsych's simulation, "
                    "answers from the observer); --via direct writes the same sessions and records straight into "
                    "the store. Same seed, same answers either way.")
    p.add_argument("protocol", type=Path, metavar="PROTOCOL", help="the protocol file (.toml)")
    p.add_argument("--stimuli", required=True, type=Path, metavar="DIR",
                   help="the stimulus set rendered from PROTOCOL (facsim stimuli PROTOCOL -o DIR)")
    p.add_argument("--participants", "-n", required=True, type=int, metavar="N", help="how many participants")
    p.add_argument("--observer", type=Path, metavar="FILE",
                   help="the observer file (TOML; default protocols/observers/default.toml)")
    p.add_argument("--via", choices=("browser", "direct"), default="browser",
                   help="browser: the real server and client in headless Chromium (default); direct: the store")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="EXPORT_DIR",
                   help="the export folder (Psych-DS, as facsim export writes it)")
    p.add_argument("--seed", type=int, default=0, help="the run's seed: plans and answers follow from it (default 0)")
    p.add_argument("--db", metavar="URL",
                   help="keep the sessions in this database (sqlite:///FILE or postgresql://...; it must not hold "
                        "these participants yet); default: a temporary SQLite file beside EXPORT_DIR, removed after")
    p.add_argument("--jobs", "-j", type=int, default=4, metavar="J", help="browser pages at a time (default 4)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_simulate)
    _register_demo(subparsers)


def _cmd_simulate(args) -> int:
    from .simulation import simulate_study  # the server, the store and Playwright: only for this command

    done = [0]

    def progress(what: str) -> None:
        if what.startswith("("):
            print(f"facsim simulate: {what}", file=sys.stderr)
            return
        done[0] += 1
        if not args.quiet:
            print(f"facsim simulate: {done[0]}/{args.participants} {what}", file=sys.stderr)

    report = simulate_study(args.protocol, args.stimuli, args.participants, args.output, observer=args.observer,
                            via=args.via, seed=args.seed, db=args.db, jobs=args.jobs, progress=progress)
    print(report.summary(), file=sys.stderr)
    print(report.out)
    return 0


def _register_demo(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job: the seed paper's study end to end (render, simulated participants in the "
                     "browser, export, analysis, report)",
        description="Render protocols/alkawaz2015.toml, run simulated participants through the real study server "
                    "and headless Chromium, export the records, analyse them and print the report's path.")
    p.add_argument("-o", "--output", type=Path, default=Path("demo-out"), metavar="DIR",
                   help="the demo's folder (default demo-out)")
    p.add_argument("--participants", type=int, default=DEMO_PARTICIPANTS, metavar="N",
                   help=f"simulated participants (default {DEMO_PARTICIPANTS})")
    p.add_argument("--seed", type=int, default=0, help="the simulation's seed (default 0)")
    p.add_argument("--via", choices=("browser", "direct"), default="browser",
                   help="browser: through the real server and Chromium (default); direct: into the store")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args) -> int:
    from .demo import run_demo  # the whole pipeline (renderer, server, browser, analysis): only for the demo

    run_demo(args.output, participants=args.participants, seed=args.seed, via=args.via)
    return 0
