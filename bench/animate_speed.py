#!/usr/bin/env python
"""Frames rendered and encoded per second for a clip, against rendering the same frames as PNG images.

Usage::

    OPENBLAS_NUM_THREADS=1 python bench/animate_speed.py [--size 512] [--fps 30] [--rise 500 --apex 1000
        --offset 500] [--formats .webm .mp4 .mkv .apng .gif] [--rounds 3] [--json out.json]

One timeline (``fear:E``, 500 ms rise, 1000 ms apex, 500 ms offset: a 2 s clip, 61 frames at 30 fps) and one
:class:`~stimuli.render.renderer.FaceRenderer` (one GL context) for every row, in one run:

- ``render``: each frame's face resolved (:meth:`Timeline.face_at`) and drawn (:func:`render_pixels`), the
  pixels thrown away: the rendering time a clip cannot avoid;
- ``render+png``: the same, each frame written as ``facsim render`` writes a picture (``write_image``, PNG,
  with its record), the way frames were made before clips existed;
- ``clip EXT``: :func:`~stimuli.picture.clip.render_clip` to that format: the frames' records, the drawing,
  the sRGB encoding, the codec and the container, the sidecar.

``overhead`` is (row - render) / render: what encoding adds to the rendering time (the issue's budget is 25 %).
The machine is shared, and its load drifts by tens of percent within a minute, so every row is timed right
after a ``render`` run of its own, in ``--rounds`` rounds (default 3), and the overhead is the median of those
pairs (with their range). Last, ``encoding alone`` times each format's writer (no writer thread) on the same
frames drawn once and held in memory, against one more render run. Both wall time and the process's CPU time (which counts llvmpipe's and the
codecs' threads, and little of the other tenants' load) are reported. The load average is printed with the
results.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--rise", type=int, default=500)
    ap.add_argument("--apex", type=int, default=1000)
    ap.add_argument("--offset", type=int, default=500)
    ap.add_argument("--formats", nargs="+", default=[".webm", ".mp4", ".mkv", ".apng", ".gif"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import av

    from stimuli.face import FaceSpec
    from stimuli.motion import Phases, Timeline
    from stimuli.output.clips import ClipWriter
    from stimuli.output.images import write_image
    from stimuli.picture.clip import render_clip
    from stimuli.picture.image import render_pixels
    from stimuli.picture.options import RenderOptions
    from stimuli.render.renderer import FaceRenderer
    from stimuli.rig import FaceRig

    rig = FaceRig.default()
    tl = Timeline.expression(FaceSpec.parse("fear:E"), Phases(args.rise, args.apex, args.offset))
    options = RenderOptions(size=args.size)
    times = tl.frame_times(args.fps)
    pairs = {}
    with FaceRenderer(rig, size=args.size) as r, tempfile.TemporaryDirectory() as tmp:
        for t in times[:5]:  # warm-up: shader compilation, skin calibration, first uploads
            render_pixels(tl.face_at(t, rig), options, r)

        def seconds(run):
            wall, cpu = time.perf_counter(), time.process_time()
            run()
            return time.perf_counter() - wall, time.process_time() - cpu

        def render_only():
            for t in times:
                render_pixels(tl.face_at(t, rig), options, r)

        def render_png():
            for k, t in enumerate(times):
                img, _ = render_pixels(tl.face_at(t, rig), options, r)
                write_image(Path(tmp) / f"f{k:05d}.png", img, alpha=False, metadata={"frame": k})

        rows = {"render+png": render_png}
        for ext in args.formats:
            rows[f"clip {ext}"] = lambda ext=ext: render_clip(tl, Path(tmp) / f"clip{ext}", options, fps=args.fps,
                                                              renderer=r)
        for round_ in range(args.rounds):
            for name, run in rows.items():
                (base, base_cpu), (row, row_cpu) = seconds(render_only), seconds(run)
                pairs.setdefault(name, []).append((base, row, base_cpu, row_cpu))
                print(f"round {round_ + 1} {name:12s} render {base:5.2f} s ({base_cpu:5.2f} s CPU), this {row:5.2f} s "
                      f"({row_cpu:5.2f} s CPU): {100 * (row / base - 1):+6.1f} % wall, "
                      f"{100 * (row_cpu / base_cpu - 1):+6.1f} % CPU", flush=True)
        # the encoding alone, on the same frames drawn once and held (here only: clips never hold their frames),
        # without the writer thread: its CPU time is what encoding costs, whatever the load did to the rows above
        drawn = [render_pixels(tl.face_at(t, rig), options, r)[0] for t in times]
        base_wall, base_cpu = seconds(render_only)
        encode_only = []
        for ext in args.formats:
            def encode(ext=ext):
                with ClipWriter(Path(tmp) / f"only{ext}", args.fps, (args.size, args.size), threaded=False) as w:
                    for img in drawn:
                        w.write(img)
                    w.finish({})
            wall, cpu = seconds(encode)
            encode_only.append({"format": ext, "wall": wall, "cpu": cpu, "render_wall": base_wall,
                                "render_cpu": base_cpu})
    load = os.getloadavg()
    n = len(times)
    print(f"\n{'row':12s} {'frames/s':>9s} {'render':>7s} {'wall overhead: median (range)':>31s} "
          f"{'CPU overhead: median (range)':>30s}")
    summary = []
    for name, values in pairs.items():
        wall = sorted(row / base - 1 for base, row, _, _ in values)
        cpu = sorted(row / base - 1 for _, _, base, row in values)
        fps_row = statistics.median(n / v[1] for v in values)
        fps_base = statistics.median(n / v[0] for v in values)
        summary.append({"row": name, "fps": fps_row, "render_fps": fps_base,
                        "wall_overhead": [statistics.median(wall), wall[0], wall[-1]],
                        "cpu_overhead": [statistics.median(cpu), cpu[0], cpu[-1]], "pairs_seconds": values})
        print(f"{name:12s} {fps_row:9.1f} {fps_base:7.1f} {100 * statistics.median(wall):+12.1f} % "
              f"({100 * wall[0]:+.1f} .. {100 * wall[-1]:+.1f}) {100 * statistics.median(cpu):+12.1f} % "
              f"({100 * cpu[0]:+.1f} .. {100 * cpu[-1]:+.1f})")
    print(f"\nencoding alone (no writer thread), against one render run of {base_wall:.2f} s ({base_cpu:.2f} s CPU):")
    for row in encode_only:
        print(f"  {row['format']:6s} {1000 * row['wall'] / n:6.1f} ms a frame, {100 * row['wall'] / base_wall:5.1f} % "
              f"of the render wall time; {1000 * row['cpu'] / n:6.1f} ms CPU, {100 * row['cpu'] / base_cpu:5.1f} % of "
              f"its CPU time")
    print(f"\n{n} frames, {args.size}x{args.size}, {args.fps} fps, {args.rounds} rounds; PyAV {av.__version__}; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    if args.json:
        args.json.write_text(json.dumps({"rows": summary, "encode_only": encode_only, "size": args.size, "fps": args.fps, "frames": n,
                                         "rounds": args.rounds, "load_average": load, "cpus": os.cpu_count(),
                                         "python": platform.python_version(), "av": av.__version__}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
