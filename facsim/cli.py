"""The ``facsim`` command line: every package's sub-commands under one entry point.

Each package registers its own sub-commands (a ``register(subparsers)`` in its ``commands`` module); this
module composes them. Registration is lazy: :data:`COMMANDS` names each sub-command, the module that registers
it and its one-line help, so ``facsim --help`` lists them all without importing any of those modules, and a run
imports only the module of the command it runs (numpy, pydantic, pandas, scipy and OpenGL come with the
command that needs them). Every error facsim raises on bad input ends the command with exit status 2 and one
line that names the bad value (and the valid ones, where there is a closed set); nothing is written then.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import NamedTuple

__all__ = ["main", "build_parser", "COMMANDS", "ALL", "version"]


class Command(NamedTuple):
    """A sub-command as ``facsim --help`` lists it: its name, the module whose ``register(subparsers)`` adds
    it, and the module's help line for it (a test checks that they agree)."""

    name: str
    module: str
    help: str


#: Every sub-command, in the order ``facsim --help`` lists them.
COMMANDS = (
    Command("render", "stimuli.commands", "render one face to an image file (.png, .tif, .exr)"),
    Command("animate", "stimuli.commands",
            "a dynamic expression to a clip (.webm, .mp4, .mkv, .apng, .gif, PNG frames)"),
    Command("mesh", "stimuli.commands", "export the blended face mesh (.obj, .ply, .glb)"),
    Command("au", "stimuli.commands", "the action units"),
    Command("expressions", "stimuli.commands", "the expression recipes"),
    Command("skin", "stimuli.commands", "skin colour presets"),
    Command("stimuli", "stimuli.sets.commands",
            "render a protocol's stimulus set into a folder with its manifest (resumable)"),
    Command("manifest", "stimuli.sets.commands", "stimulus-set manifests"),
    Command("preview", "stimuli.sets.commands",
            "a contact sheet of a stimulus set (PNG or HTML), grouped by factors, with the ids"),
    Command("validate", "stimuli.protocol.commands", "check protocol files: every problem with its file, line and key"),
    Command("identities", "stimuli.identity.commands", "the face identities (MakeHuman sex, age, build, ethnic mix)"),
    Command("serve", "study.commands",
            "serve a study to participants' browsers (jsPsych), storing every record durably"),
    Command("export", "study.commands", "export a study's records: the tidy table, raw JSONL, Psych-DS layout"),
    Command("design", "study.commands",
            "the expression designer: the domain control map and AU sliders, live in the browser"),
    Command("data", "study.commands",
            "a study's data: delete one participant's, the audit log, pause or close recruitment"),
    Command("simulate", "facsim.commands",
            "simulated participants with known parameters through a study, into the export format"),
    Command("demo", "facsim.commands", "the main job: the seed paper's study end to end (render, simulated "
                                       "participants in the browser, export, analysis, report)"),
    Command("analyse", "analysis.commands",
            "score a study's export and write the report (HTML, tables as CSV and JSON)"),
    Command("rig", "stimuli.rig.commands", "import your own rig (OBJ folder, glTF) or export one as glTF"),
)

#: ``build_parser(ALL)``: the whole parser, every command module imported (for tests and documentation).
ALL = "*"


def version() -> str:
    """facsim's installed version, read as :func:`stimuli.versions.facsim_version` reads it, without importing
    the ``stimuli`` package (whose ``__init__`` imports numpy) for ``facsim --help``."""
    from importlib import metadata

    try:
        return metadata.version("facsim")
    except metadata.PackageNotFoundError:
        return "not installed"


def build_parser(command: str | None = ALL) -> argparse.ArgumentParser:
    """The command line's parser with the full options of ``command`` (a name in :data:`COMMANDS`; its module
    is imported and registers its commands); every other command gets a stand-in with its help line only.
    ``None``: stand-ins only (what ``facsim --help`` needs); :data:`ALL` (the default): every module."""
    ap = argparse.ArgumentParser(
        prog="facsim", description=f"facsim {version()}: FACS-controlled avatar faces for perception studies.")
    ap.add_argument("--version", action="version", version=f"facsim {version()}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = {c.module for c in COMMANDS if command == ALL or c.name == command}
    registered: set[str] = set()
    for c in COMMANDS:
        if c.module not in chosen:
            sub.add_parser(c.name, help=c.help)
        elif c.module not in registered:
            importlib.import_module(c.module).register(sub)
            registered.add(c.module)
    return ap


def _command_of(argv: list[str]) -> str | None:
    """The sub-command ``argv`` names: its first word that is not an option (the top level's only options,
    ``--help`` and ``--version``, take no value); None when it names none that exists."""
    names = {c.name for c in COMMANDS}
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in names else None


def main(argv: list[str] | None = None) -> int:
    """Run ``facsim`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command_of(argv)).parse_args(argv)
    from stimuli.errors import FacsimError  # after parsing: the stimuli package imports numpy

    try:
        status = args.func(args)
        sys.stdout.flush()  # here, not at exit, so that a reader that went away is seen below
        return status
    except (FacsimError, ValueError) as exc:  # ValueError: option values checked by the library (size, view...)
        print(f"facsim: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of the output went away (facsim au list | head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
        return 141  # 128 + SIGPIPE, as a shell reports a command stopped by a closed pipe


if __name__ == "__main__":
    raise SystemExit(main())
