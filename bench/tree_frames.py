#!/usr/bin/env python
"""Frame time of this checkout against another one (a git worktree of an earlier commit), frame by frame.

Usage::

    git worktree add /tmp/base f509dca
    python bench/tree_frames.py /tmp/base [--size 512] [--frames 200] [--preview] [--json out.json]

Two worker processes, one per checkout (each imports ``stimuli`` from its own tree), each with a
``FaceRenderer`` of the default rig at ``--size`` with 4x MSAA (``--preview``: ``render_preview``, the
designer's quick frames, no MSAA). The driver asks them for frames in turn, one at a time, the order
alternating from frame to frame, with the same fresh random weights (seeded); each worker times its own
``render`` (blend, normals, upload, draw, resolve, read back). Frames of the two trees are thus drawn within
a tenth of a second of each other: a shared machine that slows down for a while slows both alike, which runs
of a whole benchmark one after the other (``bench/render_fps.py``) do not give. Where this tree's renderer
has expression wrinkles, every fold is set to weight 0.5 (the shading costs the same at any weight).

Reported: each tree's median ms per frame, the ratio of the medians (this tree / the other), and the median
of the per-frame paired ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_WORKER = r"""
import os, sys, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
import numpy as np
from stimuli import FaceRig
from stimuli.render.renderer import FaceRenderer
size, preview = int(sys.argv[1]), sys.argv[2] == "1"
rig = FaceRig.default()
r = FaceRenderer(rig, size=size, samples=0 if preview else 4)
if hasattr(r, "set_wrinkles"):
    from stimuli.facs.wrinkles import load_wrinkles
    r.set_wrinkles({name: (0.5, 0.5) for name in load_wrinkles().names})
draw = r.render_preview if preview else r.render
print("ready", flush=True)
for line in sys.stdin:
    seed = int(line)
    w = np.random.default_rng(seed).uniform(0.0, 1.0, rig.n_targets).astype(np.float32)
    t0 = time.perf_counter()
    draw(w)
    print(f"{(time.perf_counter() - t0) * 1000.0:.4f}", flush=True)
r.close()
"""


def _worker(root: Path, size: int, preview: bool) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.Popen([sys.executable, "-c", _WORKER, str(size), "1" if preview else "0"], cwd=root, env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if p.stdout.readline().strip() != "ready":
        raise SystemExit(f"the worker for {root} did not start")
    return p


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="the other checkout's root (a folder holding its stimuli/)")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--preview", action="store_true", help="time render_preview (no MSAA) instead of render")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    here = Path(__file__).resolve().parent.parent
    workers = {"this": _worker(here, args.size, args.preview), "other": _worker(args.other.resolve(), args.size,
                                                                                args.preview)}
    times: dict[str, list[float]] = {"this": [], "other": []}
    try:
        for i in range(args.warmup + args.frames):
            order = ("this", "other") if i % 2 == 0 else ("other", "this")
            for name in order:
                p = workers[name]
                p.stdin.write(f"{i}\n")
                p.stdin.flush()
                ms = float(p.stdout.readline())
                if i >= args.warmup:
                    times[name].append(ms)
    finally:
        for p in workers.values():
            p.stdin.close()
            p.wait()
    this, other = np.asarray(times["this"]), np.asarray(times["other"])
    result = {"size": args.size, "frames": args.frames, "mode": "render_preview" if args.preview else "render, 4x MSAA",
              "other": str(args.other), "this_median_ms": float(np.median(this)),
              "other_median_ms": float(np.median(other)), "ratio_of_medians": float(np.median(this) / np.median(other)),
              "median_paired_ratio": float(np.median(this / other))}
    print(f"{result['mode']}, {args.size} px, {args.frames} frames: this tree {result['this_median_ms']:.1f} ms, "
          f"{args.other} {result['other_median_ms']:.1f} ms; ratio of medians {result['ratio_of_medians']:.3f}, "
          f"median paired ratio {result['median_paired_ratio']:.3f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
