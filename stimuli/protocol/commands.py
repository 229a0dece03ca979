"""``facsim validate PROTOCOL...``: check protocol files and report every problem at once.

Each problem is one line, ``FILE:LINE: key.path: message`` (``FILE: key.path: message`` where no line can be
named), on standard error; the exit status is 2 when any file has a problem. A valid file gets one line on
standard output: its protocol hash, its number of stimuli and its study name. Nothing is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``validate`` to the ``facsim`` sub-commands."""
    p = subparsers.add_parser(
        "validate", help="check protocol files: every problem with its file, line and key",
        description="Check protocol files against the schema, the recipe sets and the rig, and report every "
                    "problem at once (FILE:LINE: key.path: message). Exit status 2 when any file has a problem.")
    p.add_argument("protocol", nargs="+", type=Path, help="protocol TOML file(s)")
    p.set_defaults(func=_cmd_validate)


def _cmd_validate(args: argparse.Namespace) -> int:
    from .loader import check_file  # pydantic and the schema: only when the command runs, not for --help

    status = 0
    for path in args.protocol:
        protocol, problems, requests = check_file(path)
        if problems:
            status = 2
            for problem in problems:
                print(problem, file=sys.stderr)
            n = len(problems)
            print(f"{path}: {n} problem{'s' if n != 1 else ''}", file=sys.stderr)
        else:
            print(f"{path}: valid; protocol sha256 {protocol.hash}; {len(requests)} stimuli "
                  f"(study {protocol.name!r})")
    return status
