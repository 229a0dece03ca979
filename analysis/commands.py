"""``facsim analyse PROTOCOL --data EXPORT_DIR --stimuli DIR -o REPORT_DIR``: score a study and write its report.

Reads the study's tidy table from the export folder (``facsim export``), joins it with the stimulus set's
manifest, applies the protocol's ``[analysis.exclusions]``, runs every analysis that applies with the
protocol's ``[analysis]`` settings and writes the report folder (:mod:`analysis.report.build`). On success it
prints the report's path and a one-line summary; data it cannot use stop it with exit status 2 and one line
naming the file and the column or value at fault, and nothing is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``analyse`` to the ``facsim`` sub-commands."""
    p = subparsers.add_parser(
        "analyse", help="score a study's export and write the report (HTML, tables as CSV and JSON)",
        description="Score the study of PROTOCOL from its export (facsim export) and its stimulus set (facsim "
                    "stimuli): exclusions, hit rates, confusion, Wagner's Hu against chance, d', kappas, "
                    "psychometric functions, factor effects, domain maps, per-stimulus screening. Writes "
                    "REPORT_DIR/report.html (self-contained), REPORT_DIR/tables/*.csv and *.json, "
                    "REPORT_DIR/figures/*.png and REPORT_DIR/results.json.")
    p.add_argument("protocol", type=Path, metavar="PROTOCOL", help="the protocol file (.toml)")
    p.add_argument("--data", required=True, type=Path, metavar="EXPORT_DIR",
                   help="the export folder written by 'facsim export' (Psych-DS: data/study-<name>_data.csv)")
    p.add_argument("--stimuli", required=True, type=Path, metavar="DIR",
                   help="the stimulus-set folder (its manifest.parquet or manifest.csv)")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="REPORT_DIR", help="the report folder")
    p.add_argument("--include-simulated", action="store_true",
                   help="keep simulated participants (rows with simulated true) whatever the protocol says; the "
                        "report says so")
    p.add_argument("--accept-hash", action="append", default=[], metavar="SHA256",
                   help="also analyse rows collected under this protocol hash (an earlier version of the "
                        "protocol, e.g. before [analysis] was edited); repeatable; the report says so")
    p.set_defaults(func=_cmd_analyse)


def _cmd_analyse(args: argparse.Namespace) -> int:
    from .report import make_report  # pandas, scipy, statsmodels and matplotlib: only when the command runs

    out = make_report(args.protocol, args.data, args.stimuli, args.output, include_simulated=args.include_simulated,
                      accept_hashes=args.accept_hash)
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    prov = results["provenance"]
    print(out / "report.html")
    print(f"facsim analyse: {prov['n_participants']} participant(s) analysed of {prov['n_participants_recorded']} "
          f"({prov['n_participants_excluded']} excluded), {prov['n_test_rows']} test trials, "
          f"{len(results['tables'])} tables, {len(results['skipped'])} not applicable", file=sys.stderr)
    return 0
