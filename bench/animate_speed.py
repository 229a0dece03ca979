#!/usr/bin/env python
"""Frames rendered and encoded per second for a clip, against rendering the same frames as PNG images.

Usage::

    OPENBLAS_NUM_THREADS=1 python bench/animate_speed.py [--size 512] [--fps 30] [--rise 500 --apex 1000
        --offset 500] [--formats .webm .mp4 .mkv .apng .gif] [--json out.json]

One timeline (``fear:E``, 500 ms rise, 1000 ms apex, 500 ms offset: a 2 s clip, 61 frames at 30 fps) and one
:class:`~stimuli.render.renderer.FaceRenderer` (one GL context) for every row, in one run:

- ``render``: each frame's face resolved (:meth:`Timeline.face_at`) and drawn (:func:`render_pixels`), the
  pixels thrown away: the rendering time a clip cannot avoid;
- ``render+png``: the same, each frame written as ``facsim render`` writes a picture (``write_image``, PNG,
  with its record), the way frames were made before clips existed;
- ``clip EXT``: :func:`~stimuli.picture.clip.render_clip` to that format: the frames' records, the drawing,
  the sRGB encoding, the codec and the container, the sidecar.

``overhead`` is (row - render) / render: what encoding adds to the rendering time (the issue's budget is 25 %).
The ``render`` row runs first and again last; both are printed, and the overhead uses their mean, so a change
in the machine's load during the run shows. The load average is printed with the results.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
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
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import av

    from stimuli.face import FaceSpec
    from stimuli.motion import Phases, Timeline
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
    rows = []
    with FaceRenderer(rig, size=args.size) as r, tempfile.TemporaryDirectory() as tmp:
        for t in times[:5]:  # warm-up: shader compilation, skin calibration, first uploads
            render_pixels(tl.face_at(t, rig), options, r)

        def timed(name, run):
            start = time.perf_counter()
            run()
            seconds = time.perf_counter() - start
            rows.append({"row": name, "frames": len(times), "seconds": seconds, "fps": len(times) / seconds})
            print(f"{name:14s} {seconds:7.2f} s  {len(times) / seconds:6.1f} frames/s", flush=True)

        def render_only():
            for t in times:
                render_pixels(tl.face_at(t, rig), options, r)

        def render_png():
            for k, t in enumerate(times):
                img, _ = render_pixels(tl.face_at(t, rig), options, r)
                write_image(Path(tmp) / f"f{k:05d}.png", img, alpha=False, metadata={"frame": k})

        timed("render", render_only)
        timed("render+png", render_png)
        for ext in args.formats:
            timed(f"clip {ext}", lambda ext=ext: render_clip(tl, Path(tmp) / f"clip{ext}", options, fps=args.fps,
                                                             renderer=r))
        timed("render (again)", render_only)
    base = (rows[0]["seconds"] + rows[-1]["seconds"]) / 2
    for row in rows:
        row["overhead"] = (row["seconds"] - base) / base
    load = os.getloadavg()
    print(f"\n{'row':14s} {'frames/s':>9s} {'overhead':>9s}   (render = mean of the two render rows, {base:.2f} s)")
    for row in rows:
        print(f"{row['row']:14s} {row['fps']:9.1f} {100 * row['overhead']:8.1f} %")
    print(f"\n{len(times)} frames, {args.size}x{args.size}, {args.fps} fps; PyAV {av.__version__}; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "render_seconds": base, "size": args.size, "fps": args.fps,
                                         "frames": len(times), "load_average": load, "cpus": os.cpu_count(),
                                         "python": platform.python_version(), "av": av.__version__}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
