#!/usr/bin/env python
"""Seconds from starting ``facsim serve`` to its first ``/healthz`` 200, for two source trees in one run.

Usage::

    git worktree add /tmp/serve-base 79dd2f4        # the tree to compare with (ln -s its study/web/node_modules)
    python bench/serve_start.py --base /tmp/serve-base [--images 2000] [--repeats 5] [--workers 2]
                                [--json out.json]

A stimulus set of ``--images`` images (4 expressions x N intensities, 128 px; rendered once with ``facsim
stimuli`` into ``--work``, default ``/tmp/facsim-serve-start``, and reused) is served by each tree in turn:
``python -m facsim serve PROTOCOL --stimuli SET`` in a fresh process with the tree first on ``PYTHONPATH``
(its own ``study``, ``stimuli`` and ``facsim``), its own new SQLite file and a free port. Each tree is started
once untimed first (the first start after a new set does the work a tree does once: copies, notes), then the
rows alternate between the trees ``--repeats`` times, so a busy machine's drift hits both alike. A row is the
time from ``Popen`` to the first 200 of ``/healthz`` (polled every 10 ms), the process then killed. Printed:
median, min and max per tree, the CPU count and the load average before and after (the machine is shared).
``--workers N`` adds the rows of this tree started with ``facsim serve --workers N`` (the first ``/healthz``
200 comes from the first worker ready; the whole process group is killed after each row).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def protocol_text(n_images: int) -> str:
    per = max(1, n_images // 4)
    ints = ", ".join(f"{(k + 1) / per:.3f}" for k in range(per))
    return f"""facsim_protocol = 1
[study]
name = "bench-serve-start"
title = "Serve start bench"
[stimuli]
size = 128
[[stimuli.blocks]]
name = "faces"
design = "factorial"
expressions = ["anger", "happiness", "sadness", "fear"]
intensities = [{ints}]
[presentation]
fixation_ms = 0
fullscreen = false
min_width = 0
min_height = 0
[[responses.ratings]]
name = "intensity"
prompt = "How intense is the expression?"
[recruitment]
completion_code = "BENCH"
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_set(work: Path, n_images: int) -> tuple[Path, Path]:
    work.mkdir(parents=True, exist_ok=True)
    protocol = work / f"protocol-{n_images}.toml"
    folder = work / f"set-{n_images}"
    if not protocol.is_file() or protocol.read_text() != protocol_text(n_images):
        protocol.write_text(protocol_text(n_images))
    if not (folder / "manifest.csv").is_file():
        print(f"rendering {n_images} images into {folder} (once)...", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "facsim", "stimuli", str(protocol), "-o", str(folder), "--jobs", "1"],
                       cwd=HERE, check=True, env=dict(os.environ, PYTHONPATH=str(HERE)))
    return protocol, folder


def start_once(tree: Path, protocol: Path, folder: Path, db: Path, timeout: float = 120.0,
               extra: tuple[str, ...] = ()) -> float:
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(tree), FACSIM_TOKEN="bench-token-0123456789abcdef",
               OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "facsim", "serve", str(protocol), "--stimuli", str(folder),
                             "--db", f"sqlite:///{db}", "--port", str(port), *extra], cwd=tree, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"facsim serve of {tree} exited: {proc.stderr.read().decode()[-2000:]}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                    if r.status == 200:
                        return time.perf_counter() - t0
            except OSError:
                pass
            if time.perf_counter() - t0 > timeout:
                raise RuntimeError(f"facsim serve of {tree} did not answer within {timeout} s")
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the server and any workers of its
        proc.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, required=True, help="the tree to compare with (a git worktree)")
    ap.add_argument("--tree", type=Path, default=HERE, help="the tree measured (default: this one)")
    ap.add_argument("--images", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--work", type=Path, default=Path("/tmp/facsim-serve-start"))
    ap.add_argument("--workers", type=int, default=1, help="also time this tree with facsim serve --workers N")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    protocol, folder = make_set(args.work, args.images)
    trees = {"base": args.base.resolve(), "this": args.tree.resolve()}
    extra = {name: () for name in trees}
    if args.workers > 1:
        name = f"this --workers {args.workers}"
        trees[name], extra[name] = trees["this"], ("--workers", str(args.workers))
    for name, tree in trees.items():
        if not (tree / "study" / "web" / "node_modules").exists():
            print(f"{name}: {tree}/study/web/node_modules is missing (ln -s it from a tree that has it)",
                  file=sys.stderr)
            return 2
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {name: [] for name in trees}
    first: dict[str, float] = {}
    for name, tree in trees.items():  # untimed: what a tree does once per set
        first[name] = start_once(tree, protocol, folder, args.work / f"{name.replace(' ', '')}-first.db",
                                 extra=extra[name])
    for i in range(args.repeats):
        for name, tree in trees.items():
            times[name].append(start_once(tree, protocol, folder, args.work / f"{name.replace(' ', '')}-{i}.db",
                                          extra=extra[name]))
    load_after = os.getloadavg()
    out = {"images": args.images, "repeats": args.repeats, "cpus": os.cpu_count(),
           "load_before": load_before, "load_after": load_after, "first_start_s": first,
           "trees": {k: str(v) for k, v in trees.items()},
           "seconds": {k: {"median": statistics.median(v), "min": min(v), "max": max(v), "all": v}
                       for k, v in times.items()}}
    print(f"facsim serve, {args.images} images: seconds from process start to the first /healthz 200 "
          f"({args.repeats} starts each, interleaved; {os.cpu_count()} CPUs, load average "
          f"{load_before[0]:.2f} before, {load_after[0]:.2f} after)")
    for name, row in out["seconds"].items():
        print(f"  {name:17s} median {row['median']:.2f}  min {row['min']:.2f}  max {row['max']:.2f}   "
              f"(first start after a new set: {first[name]:.2f})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
