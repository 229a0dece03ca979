"""The ``facsim`` command line: every package's sub-commands under one entry point.

Each package registers its own sub-commands (a ``register(subparsers)`` in its ``commands`` module); this
module composes them. Every error facsim raises on bad input ends the command with exit status 2 and one line
that names the bad value (and the valid ones, where there is a closed set); nothing is written then.
"""

from __future__ import annotations

import argparse
import sys

import analysis.commands
import stimuli.commands
import stimuli.identity.commands
import stimuli.protocol.commands
import stimuli.rig.commands
import stimuli.sets.commands
import study.commands
from stimuli.errors import FacsimError

from . import commands

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: The modules whose ``register(subparsers)`` add sub-commands, in the order ``facsim --help`` lists them.
COMMAND_MODULES = (stimuli.commands, stimuli.sets.commands, stimuli.protocol.commands, stimuli.identity.commands,
                   study.commands, commands, analysis.commands, stimuli.rig.commands)


def build_parser() -> argparse.ArgumentParser:
    """The whole command line's parser."""
    ap = argparse.ArgumentParser(prog="facsim", description="FACS-controlled avatar faces for perception studies.")
    sub = ap.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run ``facsim`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (FacsimError, ValueError) as exc:  # ValueError: option values checked by the library (size, view...)
        print(f"facsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
