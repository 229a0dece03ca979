#!/usr/bin/env python
"""What a ``facsim`` command costs before it does any work: ``--help``, the list commands, a command's help.

Usage::

    git worktree add /tmp/cli-base 79dd2f4       # the tree to compare with (any checkout of facsim)
    python bench/cli_start.py --base /tmp/cli-base [--repeats 7] [--json out.json]

Each command runs as a researcher runs it, ``python -m facsim ARGS`` in a fresh process, once from the base
tree and once from this one (``PYTHONPATH`` and the working folder set to the tree, so each imports its own
code; the same interpreter and installed libraries for both), alternating, ``--repeats`` times each. Timed per
run: wall seconds of the process and its CPU seconds (user + system, from ``wait4``); the median over the
repeats is reported, and the ratio base / this tree. A command the base does not have (``--version``) is
timed for this tree only. The machine's load average at the start and end is printed with the table: on a
shared machine, other work inflates both trees' figures alike, not their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

#: The commands timed: the top-level help, every list command, and the help of a light and a heavy command.
COMMANDS = (("--help",), ("--version",), ("au", "list"), ("expressions", "list"), ("skin", "list"),
            ("identities", "list"), ("render", "--help"), ("analyse", "--help"), ("export", "--help"))


def run_once(tree: Path, args: tuple[str, ...]) -> tuple[float, float, int]:
    """``(wall s, CPU s, exit status)`` of ``python -m facsim ARGS`` run from ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "facsim", *args], cwd=tree, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_utime + usage.ru_stime, proc.returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the tree to compare with (a facsim checkout)")
    ap.add_argument("--tree", type=Path, default=HERE, help="this tree (default: the one holding this script)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    trees = {"base": args.base.resolve(), "this": args.tree.resolve()}
    load_start = os.getloadavg()
    runs: dict[tuple[str, str], list[tuple[float, float, int]]] = {}
    for command in COMMANDS:
        run_once(trees["this"], command)  # one untimed run each: the page cache warm for both trees alike
        run_once(trees["base"], command)
        for _ in range(args.repeats):
            for name, tree in trees.items():
                runs.setdefault((" ".join(command), name), []).append(run_once(tree, command))
    load_end = os.getloadavg()

    rows = []
    for command in COMMANDS:
        key = " ".join(command)
        row = {"command": f"facsim {key}"}
        for name in trees:
            results = runs[(key, name)]
            ok = all(rc == 0 for _, _, rc in results)
            row[name] = ({"wall_s": statistics.median(w for w, _, _ in results),
                          "cpu_s": statistics.median(c for _, c, _ in results)} if ok else None)
        if row["base"] and row["this"]:
            row["ratio_wall"] = row["base"]["wall_s"] / row["this"]["wall_s"]
            row["ratio_cpu"] = row["base"]["cpu_s"] / row["this"]["cpu_s"]
        rows.append(row)

    print(f"python {platform.python_version()}, {os.cpu_count()} CPUs, {args.repeats} runs per tree and command "
          f"(median), load average {load_start[0]:.2f} at the start, {load_end[0]:.2f} at the end")
    print(f"base {trees['base']}\nthis {trees['this']}\n")
    print(f"{'command':<28} {'base wall':>9} {'base CPU':>9} {'this wall':>9} {'this CPU':>9} "
          f"{'wall x':>7} {'CPU x':>7}")
    for row in rows:
        def cell(part, field):
            return f"{row[part][field]:9.3f}" if row[part] else f"{'-':>9}"

        ratios = (f"{row['ratio_wall']:7.1f} {row['ratio_cpu']:7.1f}" if "ratio_wall" in row else f"{'-':>7} {'-':>7}")
        print(f"{row['command']:<28} {cell('base', 'wall_s')} {cell('base', 'cpu_s')} {cell('this', 'wall_s')} "
              f"{cell('this', 'cpu_s')} {ratios}")
    if args.json:
        args.json.write_text(json.dumps({"trees": {k: str(v) for k, v in trees.items()}, "repeats": args.repeats,
                                         "load": [load_start, load_end], "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
