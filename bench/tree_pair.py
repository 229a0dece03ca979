#!/usr/bin/env python
"""Frame time of ``FaceRenderer`` in two source trees, interleaved frame by frame (one worker process per tree).

Usage::

    python bench/tree_pair.py BASE_TREE [NEW_TREE] [--frames 150] [--warmup 10] [--size 512] [--samples 4]
                              [--dtype uint8|float] [--preview]

Each tree is put first on its worker's ``PYTHONPATH`` (e.g. ``git worktree add /tmp/base f509dca`` for the tree
to compare against; ``NEW_TREE`` defaults to this repository). Frame *i* renders the same seeded random weights
over all of the rig's targets in both workers, the order of the two alternating from frame to frame, so a shared
machine speeding up or slowing down affects both alike. Each worker times its own ``render`` (or
``render_preview``) call, context current, including blending, upload, draw, read-back and encoding. Reported:
both medians, their ratio and the median of the per-frame ratios (new / base).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

_WORKER = r"""
import os, sys, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
import numpy as np
from stimuli import FaceRig
from stimuli.render.renderer import FaceRenderer
size, samples, dtype, preview = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
rig = FaceRig.default()
r = FaceRenderer(rig, size=size, samples=samples, background=(0.5, 0.5, 0.5, 0.0))
print(rig.n_vertices, len(rig.triangles), flush=True)
for line in sys.stdin:
    w = np.random.default_rng(int(line)).uniform(0, 1, rig.n_targets).astype(np.float32)
    t = time.perf_counter()
    with r.ctx:
        r.render_preview(w) if preview else r.render(w, dtype=dtype)
    print((time.perf_counter() - t) * 1e3, flush=True)
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parent.parent)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--dtype", choices=("uint8", "float"), default="uint8")
    ap.add_argument("--preview", action="store_true", help="time render_preview (no MSAA) instead of render")
    args = ap.parse_args(argv)
    workers = {}
    for name, tree in (("base", args.base), ("new", args.new)):
        env = dict(os.environ, PYTHONPATH=str(tree.resolve()), OPENBLAS_NUM_THREADS="1")
        workers[name] = subprocess.Popen(
            [sys.executable, "-c", _WORKER, str(args.size), str(args.samples), args.dtype, "1" if args.preview else "0"],
            cwd=tree, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    for name, p in workers.items():
        n, m = p.stdout.readline().split()
        print(f"{name}: {tree_of(args, name)} ({n} vertices, {m} triangles)")
    times: dict[str, list[float]] = {k: [] for k in workers}
    order = list(workers)
    for i in range(args.warmup + args.frames):
        for name in order if i % 2 == 0 else order[::-1]:
            workers[name].stdin.write(f"{i}\n")
            workers[name].stdin.flush()
            ms = float(workers[name].stdout.readline())
            if i >= args.warmup:
                times[name].append(ms)
    for p in workers.values():
        p.stdin.close()
        p.wait()
    base, new = np.asarray(times["base"]), np.asarray(times["new"])
    what = "render_preview" if args.preview else f"render {args.samples}x MSAA {args.dtype}"
    print(f"{what}, {args.size} px, {args.frames} frames: base median {np.median(base):.1f} ms, new median "
          f"{np.median(new):.1f} ms; ratio of medians {np.median(new) / np.median(base):.3f}, median of per-frame "
          f"ratios {np.median(new / base):.3f}")
    return 0


def tree_of(args, name) -> Path:
    return (args.base if name == "base" else args.new).resolve()


if __name__ == "__main__":
    sys.exit(main())
