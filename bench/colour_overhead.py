"""What tinting and measuring add to a frame: facsim's FaceRenderer at 512 px with 4x MSAA, same run.

    python bench/colour_overhead.py [--size 512] [--frames 300] [--json out.json]

Rows, interleaved frame by frame (every frame goes through every row, so a machine that speeds up or slows
down affects all alike), each with a fresh expression weight vector per frame:
  plain     render(w)                                   the default skin, no tint, no measurement
  measured  render(w, measure=True)                     + the region pass and every region's CIELAB
  tinted    set tints once; render(w, measure=True)     + two regional tints (anger flush, a cheek da* shift)
                                                          and the untinted CIEDE2000 of every region
Target (issue: skin and colour): tinted / plain - 1 <= 10 % at 512 px. Printed twice: the ratio of the rows'
medians, and the median of per-frame paired ratios (each frame's row against that frame's plain row), which
drifts less on a shared machine. 300 frames by default: with 100 a run scatters by about 3 points.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from stimuli import FaceRig, FaceSpec, resolve  # noqa: E402
from stimuli.picture.look import resolve_look  # noqa: E402
from stimuli.render.renderer import FaceRenderer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--json")
    args = ap.parse_args()
    rig = FaceRig.default()
    rng = np.random.default_rng(0)
    bases = [resolve(FaceSpec.parse(expression=e, recipes="emfacs"), rig).shape_weights
             for e in ("happiness", "fear", "anger", "surprise", "sadness")]
    look = resolve_look(None, ("anger-flush:0.8", "cheeks:da=+4"), rig, resolve(FaceSpec.parse(expression="anger"), rig))
    times = {"plain": [], "measured": [], "tinted": []}
    with FaceRenderer(rig, size=args.size, samples=4) as r:
        for i in range(args.warmup + args.frames):
            w = bases[i % len(bases)] * np.float32(rng.uniform(0.5, 1.0))
            order = list(times)[i % 3:] + list(times)[:i % 3]
            for row in order:
                r.set_tints(look.tints if row == "tinted" else ())
                t0 = time.perf_counter()
                r.render(w, measure=row != "plain")
                dt = time.perf_counter() - t0
                if i >= args.warmup:
                    times[row].append(dt)
    med = {k: float(np.median(v)) * 1000 for k, v in times.items()}
    plain = np.asarray(times["plain"])
    # paired: each frame's row against the same frame's plain row (drawn within a tenth of a second of it, so a
    # machine that slows down for a while affects both); the median of those ratios
    paired = {k: float(np.median(np.asarray(times[k]) / plain)) - 1 for k in ("measured", "tinted")}
    report = {"size": args.size, "samples": 4, "frames": args.frames, "median_ms": med,
              "p95_ms": {k: float(np.percentile(v, 95)) * 1000 for k, v in times.items()},
              "overhead_measured": med["measured"] / med["plain"] - 1,
              "overhead_tinted": med["tinted"] / med["plain"] - 1,
              "paired_overhead_measured": paired["measured"], "paired_overhead_tinted": paired["tinted"]}
    for k in times:
        print(f"{k:>9}: median {med[k]:6.2f} ms  p95 {report['p95_ms'][k]:6.2f} ms")
    print(f"measuring adds {report['overhead_measured']:+.1%}; tinting + measuring adds {report['overhead_tinted']:+.1%}"
          f" (ratio of medians; target <= +10 %)")
    print(f"per frame (median of paired ratios): measuring {paired['measured']:+.1%}; "
          f"tinting + measuring {paired['tinted']:+.1%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
