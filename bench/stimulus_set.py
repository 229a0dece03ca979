#!/usr/bin/env python
"""Images per second of ``facsim stimuli`` with 1 and 2 workers, and what its machinery costs over a bare loop.

Usage::

    python bench/stimulus_set.py [--sizes 512 1024] [--images 96 48] [--repeats 3] [--jobs 1 2] [--json out.json]

For each image size one design is rendered (EMFACS prototypes: neutral and six expressions at several
intensities, three views; PNG uint8, 4x MSAA, the default skin: the shipped protocols' defaults), each row
in a fresh process (cold, as a researcher runs it) into a fresh folder:

* **bare**: the loop a script would write (``python bench/stimulus_set.py --bare PROTOCOL DIR``): load and
  expand the protocol, one ``FaceRenderer``, ``render_image(face, path, options, renderer=r)`` per request,
  in request order sorted as ``render_set`` sorts it; no validation pass, no sidecars, no hashing, no
  manifest, no progress bar, no lock.
* **set, 1 worker**: ``facsim stimuli PROTOCOL -o DIR --jobs 1``: the real command (validation of every
  stimulus, ids, the sidecar per image, SHA-256 of each file, the manifest (CSV + Parquet) rewritten
  atomically every 5 s and at the end, the progress bar, the folder lock), rendering in its own process.
* **set, 2 workers**: the same with ``--jobs 2`` (two spawned processes, each with its own EGL context).

Timed per row: wall seconds of the whole process (start-up included: interpreter, imports, EGL contexts,
the first skin calibration); CPU seconds of the process and its children (llvmpipe's threads included);
and the **steady** rate, from the image files' modification times: images per second after each process's
first image, i.e. without start-up. Then, in this process and warm, the **machinery share**: ``render_set`` with
1 worker, with ``render_image`` and renderer creation timed; what is left of the wall time is what the set
machinery costs (its overhead over a bare loop, without the rendering's run-to-run noise; best of
``--repeats``). Rows are interleaved per repeat (bare, 1, 2, bare, 1, 2, ...) and the
best of ``--repeats`` is kept per row, so a shared machine's drift affects rows alike. "Overhead" =
set-with-1-worker / bare - 1 (wall and CPU); "speed-up" = 2-worker rate / 1-worker rate (whole run, and
steady).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROTOCOL = """
facsim_protocol = 1
[study]
name = "bench-stimulus-set"
[stimuli]
recipes = "emfacs"
size = {size}
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "happiness", "sadness", "surprise", "fear", "anger", "disgust"]
intensities = {intensities}
views = ["frontal", "three-quarter-left", "three-quarter-right"]
"""


def write_protocol(folder: Path, size: int, n: int) -> Path:
    """A protocol of exactly ``n`` images (n = 3 * (6k + 1)) at ``size``, written into ``folder``."""
    k, rest = divmod(n // 3 - 1, 6)
    if n % 3 or rest or k < 1:
        raise SystemExit(f"--images takes 3 * (6k + 1) images (21, 39, 57, 75, 93, ...), got {n}")
    intensities = [round((i + 1) / k, 4) for i in range(k)]
    path = folder / f"bench-{size}.toml"
    path.write_text(PROTOCOL.format(size=size, intensities=json.dumps(intensities)))
    return path


def bare_main(protocol: Path, folder: Path) -> None:
    """The bare loop (run in a fresh process by :func:`run_row`)."""
    from stimuli.picture.image import render_image
    from stimuli.protocol import expand, load_protocol
    from stimuli.render.renderer import FaceRenderer
    from stimuli.rig import FaceRig
    from stimuli.sets.render_set import _renderer_key, facsim_version

    requests = expand(load_protocol(protocol))
    (folder / "images").mkdir(parents=True)
    rig = FaceRig.default()
    version = facsim_version()
    order = sorted(range(len(requests)), key=lambda i: (_renderer_key(requests[i].options), i))
    o = requests[0].options
    with FaceRenderer(rig, size=o.size, samples=o.samples, background=o.background) as r:
        for i in order:
            req = requests[i]
            name = req.stimulus_id(rig.version, version)
            render_image(req.face, folder / "images" / f"{name}.{req.image_format}", req.options, renderer=r)


def machinery_share(protocol: Path, folder: Path) -> dict:
    """In this (warm) process: ``render_set(jobs=1)`` with ``render_image`` and renderer creation timed, so
    that what the machinery adds (planning, validation, ids, sidecars, hashing, manifest writes, the progress
    bar redrawn as on a terminal) is the wall time left over. Immune to the rendering's own noise."""
    import stimuli.picture as picture
    from stimuli.protocol import expand, load_protocol
    from stimuli.render.renderer import FaceRenderer
    from stimuli.sets.progress import Progress
    from stimuli.sets.render_set import render_set

    proto = load_protocol(protocol)
    requests = expand(proto)
    spent = {"render": 0.0}
    original, init = picture.render_image, FaceRenderer.__init__

    def timed_render(*a, **k):
        t = time.perf_counter()
        try:
            return original(*a, **k)
        finally:
            spent["render"] += time.perf_counter() - t

    def timed_init(self, *a, **k):
        t = time.perf_counter()
        try:
            init(self, *a, **k)
        finally:
            spent["render"] += time.perf_counter() - t

    render_set(requests[:2], folder / "warm", protocol_hash=proto.hash, progress=False)  # imports, calibration
    picture.render_image, FaceRenderer.__init__ = timed_render, timed_init
    try:
        with open(os.devnull, "w") as sink:
            t0 = time.perf_counter()
            render_set(requests, folder / "set", protocol_hash=proto.hash, jobs=1,
                       progress=Progress(len(requests), stream=sink, tty=True))
            wall = time.perf_counter() - t0
    finally:
        picture.render_image, FaceRenderer.__init__ = original, init
    return {"wall": wall, "render": spent["render"], "machinery": wall - spent["render"]}


def children_cpu() -> float:
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return kids.ru_utime + kids.ru_stime


def run_row(protocol: Path, folder: Path, jobs: int | None) -> dict:
    if jobs is None:
        cmd = [sys.executable, __file__, "--bare", str(protocol), str(folder)]
    else:
        cmd = [sys.executable, "-m", "facsim", "stimuli", str(protocol), "-o", str(folder), "--jobs", str(jobs),
               "--yes"]
    c0, t0 = children_cpu(), time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    seconds, cpu = time.perf_counter() - t0, children_cpu() - c0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr}")
    stamps = sorted(f.stat().st_mtime_ns / 1e9 for f in (folder / "images").iterdir() if f.suffix == ".png")
    skip = jobs or 1
    steady = (len(stamps) - skip) / (stamps[-1] - stamps[skip - 1]) if len(stamps) > skip else float("nan")
    return {"n": len(stamps), "seconds": seconds, "cpu": cpu, "steady": steady}


def main(argv=None) -> int:
    if argv is None and len(sys.argv) == 4 and sys.argv[1] == "--bare":
        bare_main(Path(sys.argv[2]), Path(sys.argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--images", type=int, nargs="+", default=[93, 57], help="images per size (one per size)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if len(args.images) != len(args.sizes):
        ap.error("--images takes one count per --sizes entry")
    from stimuli.versions import software_versions

    print(f"# {platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"{software_versions()}", flush=True)
    rows = []
    scratch = Path(tempfile.mkdtemp(prefix="facsim-bench-set-"))
    try:
        for size, n in zip(args.sizes, args.images):
            protocol = write_protocol(scratch, size, n)
            labels = [("bare", None)] + [(f"set, {j} worker{'s' if j > 1 else ''}", j) for j in args.jobs]
            best: dict[str, dict] = {}
            for rep in range(args.repeats):
                for label, jobs in labels:
                    folder = scratch / f"{size}-{rep}-{jobs or 0}"
                    r = run_row(protocol, folder, jobs)
                    shutil.rmtree(folder)
                    assert r["n"] == n, r
                    b = best.setdefault(label, {"seconds": float("inf"), "cpu": float("inf"), "steady": 0.0})
                    b.update(seconds=min(b["seconds"], r["seconds"]), cpu=min(b["cpu"], r["cpu"]),
                             steady=max(b["steady"], r["steady"]))
                    print(f"  {size}px {label:15s} repeat {rep}: {r['seconds']:6.2f} s  {n / r['seconds']:6.2f} img/s"
                          f"  steady {r['steady']:6.2f} img/s  CPU {r['cpu']:6.2f} s", flush=True)
            for label, b in best.items():
                rows.append({"size": size, "images": n, "row": label, "seconds": round(b["seconds"], 3),
                             "images_per_s": round(n / b["seconds"], 2), "steady_images_per_s": round(b["steady"], 2),
                             "cpu_seconds": round(b["cpu"], 3)})
            summary = [f"{size}px, {n} images:"]
            one, two, bare = best.get("set, 1 worker"), best.get("set, 2 workers"), best["bare"]
            if one:
                summary.append(f"overhead {100 * (one['seconds'] / bare['seconds'] - 1):+.1f} % wall, "
                               f"{100 * (one['cpu'] / bare['cpu'] - 1):+.1f} % CPU")
            if one and two:
                summary.append(f"speed-up {one['seconds'] / two['seconds']:.2f}x whole run, "
                               f"{two['steady'] / one['steady']:.2f}x steady")
            share = min((machinery_share(protocol, scratch / f"share-{size}-{i}") for i in range(args.repeats)),
                        key=lambda m: m["machinery"] / m["render"])
            summary.append(f"machinery {share['machinery']:.2f} s over {share['render']:.2f} s of rendering "
                           f"({100 * share['machinery'] / share['render']:.1f} %)")
            rows.append({"size": size, "images": n, "row": "machinery share (in-process, 1 worker)",
                         "machinery_seconds": round(share["machinery"], 3), "render_seconds": round(share["render"], 3),
                         "percent": round(100 * share["machinery"] / share["render"], 2)})
            print("  ".join(summary), flush=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print("\n| size | images | row | seconds | images/s | steady images/s | CPU s |\n"
          "| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        if "seconds" in r:
            print(f"| {r['size']}² | {r['images']} | {r['row']} | {r['seconds']:.2f} | {r['images_per_s']:.2f} "
                  f"| {r['steady_images_per_s']:.2f} | {r['cpu_seconds']:.2f} |")
    for r in rows:
        if "percent" in r:
            print(f"{r['size']}²: the set machinery took {r['machinery_seconds']:.2f} s beside "
                  f"{r['render_seconds']:.2f} s of render_image calls ({r['percent']:.1f} %)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
