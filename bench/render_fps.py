#!/usr/bin/env python
"""Frames per second of facsim's offscreen renderer against pyrender on the same mesh, size and MSAA.

Usage::

    python bench/render_fps.py [--sizes 512 1024] [--frames 60] [--warmup 10] [--samples 4]
                               [--seed 0] [--peer-update rebuild|subdata|both] [--peer-no-cull]
                               [--schedule interleaved|sequential] [--json out.json]
                               [--save-frames DIR] [--synthetic]

For each image size, in one process and one run:

* **facsim**: ``FaceRenderer.render(weights)`` per frame with fresh random weights over the rig's K targets
  (seeded); that call blends the targets, recomputes normals, uploads, draws with MSAA and reads back. It is
  timed three ways: ``dtype='uint8'`` (sRGB bytes, the like-for-like row against pyrender's uint8 output),
  the default float32 linear RGBA, and float32 render followed by ``write_image(..., dtype='uint8')`` to a
  PNG in a temporary folder (images written per second).
* **pyrender** (``bench/peer_pyrender.py``): per frame, the same weights go through facsim's own
  ``blend(rig, w)`` and ``vertex_normals(v, rig.triangles)`` and then ``PyrenderPeer.render`` (upload, draw
  with pyrender's 4x MSAA, read back). The numpy blending is inside the peer's timer, as it is inside
  facsim's ``render``.

Every row renders the same seeded weight sequence. By default the rows are interleaved frame by frame (each
frame goes through every row, the starting row rotating), so a shared machine speeding up or slowing down
affects all rows alike and the ratio stays put; ``--schedule sequential`` runs row after row instead. Both
renderers' EGL contexts stay open for the size; facsim's moderngl context is made current around each of its
frames (pyrender makes its own current in every render), and facsim's renderer is closed before the last
pyrender peer, whose teardown terminates the process's EGL display.

Warm-up frames (shader compiles, first uploads) are excluded, as is context creation. Reported per row: median and
p95 ms per frame, fps = 1000 / median ms, and the ratio facsim fps / pyrender fps. ``OPENBLAS_NUM_THREADS=1``
is forced (before numpy is imported) so the numpy side does not fight llvmpipe's threads for the cores.

``--synthetic`` times only the peer, on an animated synthetic rig (a ~10k-triangle sphere with 86 smooth
random displacement targets blended in numpy), for use before facsim's renderer exists or to check the peer.
Without it, the script needs ``stimuli.FaceRig``/``FaceRenderer``, ``stimuli.blend`` and ``stimuli.output``
and stops with a clear message if they cannot be imported.
"""

from __future__ import annotations

import os
import sys

# Must precede the numpy and PyOpenGL imports.
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from importlib import metadata  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

_HERE = Path(__file__).resolve().parent
for _p in (str(_HERE), str(_HERE.parent)):  # peer_pyrender next to us; stimuli from the repo if not installed
    if _p not in sys.path:
        sys.path.append(_p)

from floor_frame import FloorFrame  # noqa: E402
from peer_pyrender import PYRENDER_MSAA_SAMPLES, PyrenderPeer  # noqa: E402


# ----------------------------------------------------------------------------------------------------------
# timing
# ----------------------------------------------------------------------------------------------------------

class Row:
    """One timed row: ``step(i, w)`` renders frame ``i`` with weights ``w``; ``ctx`` is made current around it."""

    def __init__(self, name: str, step, ctx=None):
        self.name, self.step, self.ctx = name, step, ctx
        self.times: list[float] = []

    def run(self, i: int, w: np.ndarray, timed: bool) -> None:
        # facsim's moderngl context must be current for its calls (pyrender makes its own current inside
        # every render); entering it is part of facsim's frame, as pyrender's make_current is of the peer's.
        t0 = time.perf_counter()
        if self.ctx is not None:
            with self.ctx:
                self.step(i, w)
        else:
            self.step(i, w)
        dt = time.perf_counter() - t0
        if timed:
            self.times.append(dt * 1e3)


def run_rows(rows: list, weights: np.ndarray, warmup: int, schedule: str) -> None:
    """Render every frame of ``weights`` in every row; frames before ``warmup`` are untimed.

    ``interleaved``: frame by frame, each frame through every row, the starting row rotating each frame, so a
    change in machine speed (a shared 2-core box) hits all rows alike. ``sequential``: row after row.
    """
    n = len(weights)
    if schedule == "sequential":
        for row in rows:
            for i in range(n):
                row.run(i, weights[i], timed=i >= warmup)
        return
    for i in range(n):
        k = i % len(rows)
        for row in rows[k:] + rows[:k]:
            row.run(i, weights[i], timed=i >= warmup)


def stats(ms: np.ndarray) -> dict:
    med = float(np.median(ms))
    return {
        "frames": int(ms.size),
        "median_ms": med,
        "p95_ms": float(np.percentile(ms, 95)),
        "mean_ms": float(ms.mean()),
        "min_ms": float(ms.min()),
        "fps": 1e3 / med,
    }


def coverage(img: np.ndarray) -> float:
    """Fraction of pixels the mesh touches (alpha > 0), to show both renderers fill a similar area."""
    a = np.asarray(img)[..., 3]
    return float((a > 0).mean())


# ----------------------------------------------------------------------------------------------------------
# synthetic rig (peer-only mode)
# ----------------------------------------------------------------------------------------------------------

class SyntheticRig:
    """A sphere of ~10k triangles with K dense, smooth random displacement targets (a stand-in face rig)."""

    def __init__(self, k: int = 86, seed: int = 0):
        import trimesh

        mesh = trimesh.creation.uv_sphere(radius=1.0, count=[36, 72])
        self.neutral = np.ascontiguousarray(mesh.vertices, dtype=np.float32)
        self.triangles = np.ascontiguousarray(mesh.faces, dtype=np.uint32)
        self.target_names = np.array([f"synthetic_{i:02d}" for i in range(k)])
        rng = np.random.default_rng(seed)
        p = self.neutral.astype(np.float64)
        deltas = np.empty((k, len(p), 3), np.float32)
        for i in range(k):  # low-frequency bumps along the normal, amplitude ~5% of the radius
            freq = rng.normal(size=(3, 3)) * 2.0
            phase = rng.uniform(0, 2 * np.pi, size=3)
            bump = np.sin(p @ freq + phase).sum(axis=1) / 3.0
            deltas[i] = (0.05 * bump)[:, None] * p
        self.deltas = deltas


def synthetic_blend(rig: SyntheticRig, w: np.ndarray) -> np.ndarray:
    return rig.neutral + np.tensordot(w, rig.deltas, axes=1)


def numpy_vertex_normals(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, unit length, float32."""
    p0, p1, p2 = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    fn = np.cross(p1 - p0, p2 - p0)
    n = np.zeros(v.shape, np.float64)
    for corner in range(3):
        idx = tri[:, corner]
        for axis in range(3):
            n[:, axis] += np.bincount(idx, weights=fn[:, axis], minlength=len(v))
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n.astype(np.float32)


# ----------------------------------------------------------------------------------------------------------
# the two sides
# ----------------------------------------------------------------------------------------------------------

def load_facsim():
    """Import the facsim API the benchmark is written against, or exit with a message saying what is missing.

    ``from stimuli import FaceRig, FaceRenderer`` is the public spelling; while the package does not export
    them yet, the modules that define them (``stimuli.rig``, ``stimuli.render.renderer``) are used instead,
    with a note. ``stimuli.output.write_image`` is optional: without it the PNG row is skipped, with a note.
    """
    notes = []
    try:
        from stimuli import FaceRenderer, FaceRig
    except ImportError as exc:
        try:
            from stimuli.render.renderer import FaceRenderer
            from stimuli.rig import FaceRig
        except ImportError:
            sys.exit(
                "render_fps.py: facsim's renderer API is not importable yet "
                f"({type(exc).__name__}: {exc}).\n"
                "It needs: from stimuli import FaceRig, FaceRenderer; from stimuli.blend import blend, "
                "vertex_normals; from stimuli.output import write_image.\n"
                "Install the project (pip install -e '.[bench]'), or run with --synthetic to time only the "
                "pyrender peer on a synthetic mesh."
            )
        notes.append("stimuli does not export FaceRig/FaceRenderer yet; used stimuli.rig and "
                     "stimuli.render.renderer")
    try:
        from stimuli.blend import blend, vertex_normals
    except ImportError as exc:
        sys.exit(f"render_fps.py: stimuli.blend.blend / vertex_normals are not importable ({exc})")
    try:
        from stimuli.output import write_image
    except ImportError as exc:
        write_image = None
        notes.append(f"stimuli.output.write_image is not importable ({exc}); PNG row skipped")
    return FaceRig, FaceRenderer, blend, vertex_normals, write_image, notes


def facsim_camera_for_peer(renderer) -> dict:
    """facsim's camera as PyrenderPeer arguments (pose, yfov, near, far), or {} if it cannot be read.

    facsim draws its frontal view with an identity model matrix, so its world-to-camera ``view`` matrix
    inverted is the pyrender camera pose; near and far come from the GL projection matrix.
    """
    cam = getattr(renderer, "camera", None)
    try:
        view = np.asarray(cam.view, dtype=np.float64)
        proj = np.asarray(cam.proj, dtype=np.float64)
        fov = float(cam.fov_y_deg)
        model = np.asarray(renderer.model_matrix(), dtype=np.float64)
    except (AttributeError, TypeError, ValueError):
        return {}
    a, b = proj[2, 2], proj[2, 3]
    return {"camera_pose": np.linalg.inv(view @ model), "yfov": np.radians(fov),
            "znear": b / (a - 1.0), "zfar": b / (a + 1.0)}


def make_face_renderer(FaceRenderer, rig, size, samples):
    """FaceRenderer at ``size``/``samples``, with a transparent background where supported (so coverage can be
    measured from alpha; the background colour does not change the work done)."""
    try:
        return FaceRenderer(rig, size=size, samples=samples, background=(0.5, 0.5, 0.5, 0.0))
    except TypeError:
        return FaceRenderer(rig, size=size, samples=samples)


def facsim_rows(r, write_image, tmp: Path, last: dict) -> list:
    """facsim's rows on an open FaceRenderer ``r``; the last image of each goes into ``last``."""
    ctx = getattr(r, "ctx", None)

    def step_u8(i, w):
        last["facsim_uint8"] = r.render(w, dtype="uint8")

    def step_f32(i, w):
        last["facsim_float32"] = r.render(w)

    rows = [Row("facsim_uint8", step_u8, ctx), Row("facsim_float32", step_f32, ctx)]
    if write_image is not None:
        def step_png(i, w):
            write_image(tmp / f"frame_{i:05d}.png", r.render(w), dtype="uint8")

        rows.append(Row("facsim_render+png", step_png, ctx))
    return rows


def peer_row(name, peer, rig, blend_fn, normals_fn, last: dict) -> Row:
    def step(i, w):
        v = blend_fn(rig, w)
        last[name] = peer.render(v, normals_fn(v, rig.triangles))

    return Row(name, step)


def _save_png(path: Path, rgba8: np.ndarray) -> None:
    from PIL import Image  # a pyrender dependency

    Image.fromarray(np.ascontiguousarray(rgba8)).save(path)


def bench_size(size, args, rig, blend_fn, normals_fn, FaceRenderer, write_image, updates, weights) -> dict:
    """All rows at one image size, in one process, sharing one weight sequence."""
    last: dict = {}
    extras: dict = {}
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="facsim-bench-")))
        # Contexts: peers first, facsim last, so facsim's context is released first on the way out.
        # facsim culls back faces, so the like-for-like peer does too (pyrender's own default)
        peer_specs = [(f"pyrender_{u}", u, True) for u in updates]
        if args.peer_no_cull:
            peer_specs.append((f"pyrender_{updates[0]}_both_sides", updates[0], False))
        camera: dict = {}
        r = None
        if FaceRenderer is not None:
            # facsim's camera is read before the peers are made; facsim's context is created after theirs.
            probe = make_face_renderer(FaceRenderer, rig, 16, args.samples)
            camera = facsim_camera_for_peer(probe)
            probe.close()
        peers = {}
        for name, upd, cull in peer_specs:
            peer = stack.enter_context(PyrenderPeer(rig.triangles, size, samples=args.samples, update=upd,
                                                    cull_faces=cull, **camera))
            if not camera:
                peer.frame(rig.neutral)
            peers[name] = peer
        rows = []
        if FaceRenderer is not None:
            r = stack.enter_context(make_face_renderer(FaceRenderer, rig, size, args.samples))
            rows += facsim_rows(r, write_image, tmp, last)
            extras["facsim_uint8"] = {"msaa_samples": getattr(r, "samples", None)}
            if args.floor and hasattr(r, "camera"):
                for name, dtype in (("floor_flat", "f1"), ("floor_flat_f32", "f4")):
                    floor = FloorFrame(r, blend_fn, dtype)
                    stack.callback(floor.close)

                    def step_floor(i, w, floor=floor, name=name):
                        last[name] = floor.render(w)

                    rows.append(Row(name, step_floor, r.ctx))
        for name, peer in peers.items():
            rows.append(peer_row(name, peer, rig, blend_fn, normals_fn, last))

        run_rows(rows, weights, args.warmup, args.schedule)

        out = {}
        for row in rows:
            st = stats(np.asarray(row.times))
            if row.name == "facsim_render+png":
                st["images_per_s"] = st.pop("fps")
            out[row.name] = st
        for name, peer in peers.items():
            out[name].update({
                "msaa_samples_allocated": peer.samples_in_use(), "gl": peer.gl_info(),
                "camera": "facsim's" if camera else "framed on the neutral bounding box",
                "cull_faces": peer_specs[[p[0] for p in peer_specs].index(name)][2],
            })
        for name, extra in extras.items():
            out[name].update(extra)
        for name, img in last.items():
            if name in ("facsim_uint8", "facsim_float32") or name.startswith(("pyrender_", "floor_")):
                out[name]["coverage"] = coverage(img)
            if args.save_frames is not None and img.dtype == np.uint8:
                _save_png(args.save_frames / f"{name}_{size}.png", img)
    if "facsim_uint8" in out:
        for name, row in out.items():
            if name.startswith("pyrender_"):
                row["ratio_facsim_uint8"] = out["facsim_uint8"]["fps"] / row["fps"]
                row["ratio_facsim_float32"] = out["facsim_float32"]["fps"] / row["fps"]
                for floor in ("floor_flat", "floor_flat_f32"):
                    if floor in out:
                        row[f"ratio_{floor}"] = out[floor]["fps"] / row["fps"]
    return out


def versions() -> dict:
    out = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()}
    for pkg in ("numpy", "moderngl", "pyrender", "PyOpenGL", "trimesh", "facsim"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


# ----------------------------------------------------------------------------------------------------------
# main
# ----------------------------------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024], help="square image sizes (pixels)")
    ap.add_argument("--frames", type=int, default=60, help="timed frames per row (after warm-up)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed frames first, per row")
    ap.add_argument("--samples", type=int, default=4, help="MSAA samples (pyrender can only do 4)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random weights")
    ap.add_argument("--peer-update", choices=("rebuild", "subdata", "both"), default="subdata",
                    help="how the peer re-uploads the mesh each frame (see bench/peer_pyrender.py)")
    ap.add_argument("--peer-no-cull", action="store_true",
                    help="add a row where pyrender draws both sides of every triangle; facsim culls back "
                         "faces, so this row is not like-for-like")
    ap.add_argument("--schedule", choices=("interleaved", "sequential"), default="interleaved",
                    help="interleaved: every frame goes through every row in turn (robust to the machine "
                         "slowing down or speeding up); sequential: row after row")
    ap.add_argument("--no-floor", dest="floor", action="store_false",
                    help="leave out the floor_flat row (the cheapest frame of this mesh: bench/floor_frame.py)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--save-frames", type=Path, help="write one PNG per renderer and size into this folder")
    ap.add_argument("--synthetic", action="store_true",
                    help="time only the pyrender peer, on a synthetic animated ~10k-triangle mesh")
    args = ap.parse_args(argv)

    if args.samples != PYRENDER_MSAA_SAMPLES:
        ap.error(f"pyrender renders offscreen with {PYRENDER_MSAA_SAMPLES}x MSAA only; "
                 f"--samples {args.samples} has no pyrender counterpart")
    if args.frames < 1 or args.warmup < 0:
        ap.error("--frames must be >= 1 and --warmup >= 0")
    if args.save_frames is not None:
        args.save_frames.mkdir(parents=True, exist_ok=True)
    updates = ["rebuild", "subdata"] if args.peer_update == "both" else [args.peer_update]

    if args.synthetic:
        rig = SyntheticRig(seed=args.seed)
        blend_fn, normals_fn = synthetic_blend, numpy_vertex_normals
        FaceRenderer = write_image = None
        notes = []
    else:
        FaceRig, FaceRenderer, blend_fn, normals_fn, write_image, notes = load_facsim()
        rig = FaceRig.default()
    for note in notes:
        print(f"note: {note}")

    k = len(rig.target_names)
    rng = np.random.default_rng(args.seed)
    n_total = args.warmup + args.frames
    report = {
        "mode": "synthetic (peer only)" if args.synthetic else "facsim vs pyrender",
        "args": {"sizes": args.sizes, "frames": args.frames, "warmup": args.warmup, "samples": args.samples,
                 "seed": args.seed, "peer_update": updates, "peer_no_cull": args.peer_no_cull,
                 "schedule": args.schedule},
        "env": {"OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"],
                "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM"),
                "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS")},
        "versions": versions(),
        "mesh": {"vertices": int(len(rig.neutral)), "triangles": int(len(rig.triangles)), "targets": k},
        "notes": notes,
        "sizes": {},
    }

    for size in args.sizes:
        weights = rng.uniform(0.0, 1.0, size=(n_total, k)).astype(np.float32)
        report["sizes"][str(size)] = bench_size(size, args, rig, blend_fn, normals_fn, FaceRenderer, write_image,
                                                updates, weights)

    print_table(report)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def print_table(report: dict) -> None:
    m = report["mesh"]
    print(f"{report['mode']}: {m['vertices']} vertices, {m['triangles']} triangles, {m['targets']} targets; "
          f"{report['args']['samples']}x MSAA; {report['args']['frames']} timed frames after "
          f"{report['args']['warmup']} warm-up; OPENBLAS_NUM_THREADS={report['env']['OPENBLAS_NUM_THREADS']}")
    gl = next((r["gl"]["renderer"] for rows in report["sizes"].values() for r in rows.values() if "gl" in r), "?")
    print(f"GL: {gl}")
    head = f"{'size':>6}  {'row':<24} {'median ms':>10} {'p95 ms':>8} {'fps':>7} {'coverage':>9}  ratio / note"
    print(head)
    print("-" * len(head))
    for size, rows in report["sizes"].items():
        for name, r in rows.items():
            fps = r.get("fps", r.get("images_per_s"))
            cov = f"{r['coverage']:.3f}" if "coverage" in r else ""
            note = "fps = PNG images written per second" if "images_per_s" in r else ""
            if "ratio_facsim_uint8" in r:
                note = (f"facsim/pyrender = {r['ratio_facsim_uint8']:.2f} (uint8), "
                        f"{r['ratio_facsim_float32']:.2f} (float32)")
                if "ratio_floor_flat" in r:
                    note += (f"; floor/pyrender = {r['ratio_floor_flat']:.2f} (RGBA8), "
                             f"{r['ratio_floor_flat_f32']:.2f} (float32)")
            if r.get("cull_faces") is False:
                note += "  [both sides drawn: not like-for-like]"
            print(f"{size:>6}  {name:<24} {r['median_ms']:>10.2f} {r['p95_ms']:>8.2f} {fps:>7.1f} {cov:>9}  {note}")

if __name__ == "__main__":
    sys.exit(main())
