"""Bake the expression-wrinkle height maps of the default head: ``python -m stimuli.rig.build_wrinkles``.

Input: the default rig (``data/default_rig.npz``) and the folds of :mod:`stimuli.facs.wrinkles`
(``stimuli/facs/data/wrinkles.toml``). Output: ``data/wrinkle_maps.npz`` (read by
:mod:`stimuli.rig.wrinkle_maps`), deterministic, recording this script's version, the rig's version and the
hash of the fold geometry it baked.

No artist wrinkle textures exist under a free licence, so the folds are generated procedurally, as
Jimenez et al. (2011, "Practical and realistic facial wrinkles animation") suggest for authored maps and Oat
(2007, "Animated wrinkle maps") for their blending: each mark of a fold (a furrow along a curve, a fan of
furrows, a bulge, a pit, an "orange peel" of pits) is placed on the rest-pose head from the rig's landmarks,
and its height is evaluated in rest space at every texel of the face's crop of the hm08 UV atlas through a
UV -> rest-position map (the rig's skin triangles rasterised in UV space). Heights are measured on the
surface (3D distance to the furrow's curve, which lies on the skin), so a furrow keeps its width where the
face turns away (crow's feet on the temple), and the same rest-space value lands on both sides of a UV seam.

Four channels hold the folds' heights; folds that share a channel lie apart, and each mesh vertex records,
per channel, which fold's marks it touches (``owners``): the renderer gives each vertex that fold's weight,
so one RGBA fetch per pixel serves every fold (Jimenez et al. use region masks in textures for the same
purpose; per-vertex ownership works here because the folds' weights change only between regions, never
inside one). The bake fails if a vertex would touch two folds of one channel.

Encoding: ``heights`` (H, W, 4) uint8, 128 = flat, ``(value - 128) / 127 * channel_scale[c]`` = the height in
rig units (outward positive) at full weight.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..facs.wrinkles import N_CHANNELS, WrinkleSet, load_wrinkles
from .build_default import save
from .facerig import DEFAULT_RIG_PATH, FaceRig

__all__ = ["BUILD_SCRIPT_VERSION", "TEXELS_PER_UV", "build", "main", "DEFAULT_OUT"]

BUILD_SCRIPT_VERSION = "1.0.0"
DEFAULT_OUT = DEFAULT_RIG_PATH.with_name("wrinkle_maps.npz")

#: Texel density: about 0.3 mm per texel on the face of the default head (about 1,000 mm per UV unit there).
TEXELS_PER_UV = 3200
MM = 0.01  # one millimetre in rig units (decimetres)
_PAD = 12  # texels of margin around the marks' support in the crop
_DILATE = 6  # texels: heights carried past the skin's edge in UV (so filtering never mixes in "no skin")
_STEP_MM = 0.08  # furrow curves sampled this finely


# ---------------------------------------------------------------------------------------------- UV islands


def _islands(rig: FaceRig) -> np.ndarray:
    """(m,) int: the UV island of each triangle (triangles sharing a (vertex, UV) corner are connected)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from .uv_vertices import split_at_uv_seams

    _, tris, _ = split_at_uv_seams(rig.triangles, rig.uv_corners)
    m = len(tris)
    rows = np.repeat(np.arange(m), 3)
    graph = coo_matrix((np.ones(3 * m), (rows, tris.reshape(-1).astype(np.int64))),
                       shape=(m, int(tris.max()) + 1)).tocsr()
    adjacency = graph @ graph.T
    _, labels = connected_components(adjacency, directed=False)
    return labels


# ---------------------------------------------------------------------------------------------- the UV map


class UVMap:
    """Rest position, normal and triangle of every texel of a UV crop (``origin`` the UV of texel (0, 0)'s
    corner, ``shape`` (H, W) = (v, u) texels at ``tpu`` texels per UV unit)."""

    def __init__(self, rig: FaceRig, triangles: np.ndarray, origin: np.ndarray, shape: tuple[int, int], tpu: int):
        from scipy.ndimage import distance_transform_edt

        self.origin, self.shape, self.tpu = origin, shape, tpu
        h, w = shape
        tri_id = np.full((h, w), -1, np.int64)
        bary = np.zeros((h, w, 3))
        uv = rig.uv_corners
        for t in triangles:
            q = (uv[t].astype(np.float64) - origin) * tpu - 0.5  # texel-centre coordinates
            lo = np.floor(q.min(0)).astype(int)
            hi = np.ceil(q.max(0)).astype(int)
            x0, y0 = max(lo[0], 0), max(lo[1], 0)
            x1, y1 = min(hi[0], w - 1), min(hi[1], h - 1)
            if x1 < x0 or y1 < y0:
                continue
            xs, ys = np.meshgrid(np.arange(x0, x1 + 1, dtype=np.float64), np.arange(y0, y1 + 1, dtype=np.float64))
            a, b, c = q
            det = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
            if abs(det) < 1e-12:
                continue
            l0 = ((b[1] - c[1]) * (xs - c[0]) + (c[0] - b[0]) * (ys - c[1])) / det
            l1 = ((c[1] - a[1]) * (xs - c[0]) + (a[0] - c[0]) * (ys - c[1])) / det
            l2 = 1.0 - l0 - l1
            inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
            yy, xx = ys[inside].astype(int), xs[inside].astype(int)
            tri_id[yy, xx] = t
            bary[yy, xx] = np.column_stack([l0[inside], l1[inside], l2[inside]])
        covered = tri_id >= 0
        if not covered.any():
            raise ValueError("no skin triangle falls inside the wrinkle crop")
        # texels past the skin's edge take their nearest covered texel's surface point
        dist, (iy, ix) = distance_transform_edt(~covered, return_indices=True)
        self.covered = covered
        self.valid = dist <= _DILATE
        self.tri = np.where(self.valid, tri_id[iy, ix], -1)
        b = bary[iy, ix]
        corners = rig.triangles[np.maximum(self.tri, 0)]
        p = rig.neutral.astype(np.float64)
        self.pos = np.einsum("hwk,hwkc->hwc", b, p[corners])
        normals = _vertex_normals(p, rig.triangles)
        n = np.einsum("hwk,hwkc->hwc", b, normals[corners])
        self.normal = n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)
        self.pos[~self.valid] = np.nan


def _vertex_normals(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    face = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, tri[:, k], face)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


# ------------------------------------------------------------------------------------------ placing marks


class Frame:
    """Landmark-relative placement: ``point(anchor, [x, y])`` = the landmark plus (x, y) * u in the frontal
    plane, u = half the distance between the eye centres."""

    def __init__(self, rig: FaceRig):
        lm = rig.landmarks
        self.landmarks = {k: np.asarray(v, np.float64) for k, v in lm.items()}
        self.u = float(lm["eye_l"][0] - lm["eye_r"][0]) / 2.0
        self.mid_x = float(lm["eye_l"][0] + lm["eye_r"][0]) / 2.0

    def xy(self, anchor: str, offset, mirror: bool = False) -> np.ndarray:
        if anchor not in self.landmarks:
            raise ValueError(f"unknown landmark {anchor!r}; valid: {', '.join(sorted(self.landmarks))}")
        a = self.landmarks[anchor]
        x = float(offset[0]) * self.u
        x = (a[0] - self.mid_x) + x
        if mirror:
            x = -x
        return np.array([self.mid_x + x, a[1] + float(offset[1]) * self.u])


def _smooth_curve(points: np.ndarray, step: float) -> np.ndarray:
    """A centripetal-free Catmull-Rom curve through ``points`` (k, 2), sampled about every ``step``."""
    if len(points) == 2:
        n = max(2, int(np.linalg.norm(points[1] - points[0]) / step) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return points[0] * (1 - t) + points[1] * t
    ext = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    out = []
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1], ext[i], ext[i + 1], ext[i + 2]
        n = max(2, int(np.linalg.norm(p2 - p1) / step) + 1)
        t = np.linspace(0.0, 1.0, n, endpoint=(i == len(ext) - 3))[:, None]
        out.append(0.5 * (2 * p1 + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                          + (-p0 + 3 * p1 - 3 * p2 + p3) * t ** 3))
    return np.vstack(out)


def _smoothstep(a: float, b: float, x):
    if b <= a:
        return (np.asarray(x) >= a).astype(np.float64)
    t = np.clip((np.asarray(x) - a) / (b - a), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class Baker:
    """Evaluates marks over a :class:`UVMap` (heights in rig units, outward positive) at its valid texels:
    ``idx`` (k,) their flat indices, ``pos`` (k, 3) their rest positions; marks add into a (k,) array."""

    def __init__(self, uvmap: UVMap, frame: Frame):
        from scipy.spatial import cKDTree

        self.map, self.frame = uvmap, frame
        front = uvmap.covered & (uvmap.normal[..., 2] > 0.05)
        self._front_pos = uvmap.pos[front]
        self._front_tree = cKDTree(self._front_pos[:, :2])
        ok = uvmap.valid
        self.idx = np.flatnonzero(ok.reshape(-1))
        self.pos = uvmap.pos.reshape(-1, 3)[self.idx]

    def surface(self, xy: np.ndarray) -> np.ndarray:
        """Points on the skin in front of frontal-plane points ``xy`` (k, 2)."""
        _, i = self._front_tree.query(xy, k=4)
        z = self._front_pos[i, 2].max(axis=1)
        return np.column_stack([xy, z])

    def _near(self, lo: np.ndarray, hi: np.ndarray):
        """The valid texels in a frontal-plane box that lie on the front skin (not the back of the head or a
        fold of skin behind the front one)."""
        p = self.pos
        sel = np.flatnonzero((p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1]))
        front = self.surface(p[sel, :2])[:, 2]
        sel = sel[p[sel, 2] > front - 3.0 * MM]
        return sel, p[sel]

    def _window(self, mark: dict, x: np.ndarray) -> np.ndarray:
        if "window_x" not in mark:
            return 1.0
        a, b, c, d = (v * self.frame.u for v in mark["window_x"])
        ax = np.abs(x - self.frame.mid_x)
        return _smoothstep(a, b, ax) * (1.0 - _smoothstep(c, d, ax))

    def groove(self, out: np.ndarray, mark: dict, xy_points: np.ndarray, depth_scale: float = 1.0,
               seed: int = 0) -> None:
        """A furrow along the curve through ``xy_points`` (k, 2) (frontal plane; put on the skin here)."""
        from scipy.spatial import cKDTree

        sigma = mark["width_mm"] * MM / 2.0
        depth = mark["depth_mm"] * MM * depth_scale
        ridge = float(mark.get("ridge", 0.15))
        bulge = mark.get("bulge_mm", 0.0) * MM
        b_w = mark.get("bulge_width_mm", 3.0) * MM
        b_off = mark.get("bulge_offset_mm", 3.0) * MM
        reach = max(4.2 * sigma, b_off + 2.5 * b_w if bulge else 0.0)
        xy = _smooth_curve(xy_points, _STEP_MM * MM)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        irregular = float(mark.get("irregular", 0.0))
        if irregular:
            # a real furrow wanders and comes and goes: a smooth random sideways wobble (up to 0.8 mm) and
            # depth (up to +-45 %) along its length, at wavelengths of 12-40 and 8-25 mm
            rng = np.random.default_rng(seed)
            waves = np.vstack([rng.uniform(12.0, 40.0, 3), rng.uniform(8.0, 25.0, 3)]) * MM
            phase = rng.uniform(0.0, 2 * np.pi, (2, 3))
            wob = np.sin(2 * np.pi * arc[:, None] / waves[0] + phase[0]).sum(axis=1) / 3.0
            var = np.sin(2 * np.pi * arc[:, None] / waves[1] + phase[1]).sum(axis=1) / 3.0
            tangent = np.gradient(xy, axis=0)
            tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
            xy = xy + np.column_stack([-tangent[:, 1], tangent[:, 0]]) * (irregular * 0.8 * MM * wob)[:, None]
            along = np.clip(1.0 + irregular * 0.45 * var, 0.2, None)
        else:
            along = np.ones(len(xy))
        curve = self.surface(xy)
        seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        length = arc[-1]
        lo, hi = curve[:, :2].min(0) - reach, curve[:, :2].max(0) + reach
        sel, p = self._near(lo, hi)
        if not len(sel):
            return
        d, i = cKDTree(curve).query(p, distance_upper_bound=reach)
        hit = np.isfinite(d)
        sel, p, d, i = sel[hit], p[hit], d[hit], i[hit]
        s = d / sigma
        h = depth * (-np.exp(-s * s) + ridge * (s * s / 4.0) * np.exp(1.0 - s * s / 4.0))
        h *= 1.0 - _smoothstep(3.2, 4.2, s)
        if bulge:
            tangent = np.gradient(curve[:, :2], axis=0)
            tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
            normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
            side = mark.get("bulge_side", "lateral")
            ref = {"lateral": np.column_stack([np.sign(curve[:, 0] - self.frame.mid_x), np.zeros(len(curve))]),
                   "medial": np.column_stack([-np.sign(curve[:, 0] - self.frame.mid_x), np.zeros(len(curve))]),
                   "above": np.tile([0.0, 1.0], (len(curve), 1)),
                   "below": np.tile([0.0, -1.0], (len(curve), 1))}[side]
            normal *= np.sign(np.sum(normal * ref, axis=1, keepdims=True) + 1e-12)
            signed = np.sign(np.sum((p[:, :2] - curve[i, :2]) * normal[i], axis=1)) * d
            h += bulge * np.exp(-((signed - b_off) / b_w) ** 2) * (1.0 - _smoothstep(b_off + 1.5 * b_w,
                                                                                      b_off + 2.5 * b_w, signed))
        h *= along[i]
        t = arc[i] / max(length, 1e-12)
        t0, t1 = mark.get("taper", (0.25, 0.25))
        h *= _smoothstep(0.0, t0, t) * _smoothstep(0.0, t1, 1.0 - t) if (t0 or t1) else 1.0
        h *= self._window(mark, p[:, 0])
        out[sel] += h

    def blob(self, out: np.ndarray, mark: dict, center: np.ndarray, mirror: bool) -> None:
        rx, ry = (r * self.frame.u for r in mark["radii"])
        ang = math.radians(mark.get("angle_deg", 0.0)) * (-1.0 if mirror else 1.0)
        r = max(rx, ry)
        sel, p = self._near(center - r, center + r)
        dx, dy = p[:, 0] - center[0], p[:, 1] - center[1]
        c, s = math.cos(ang), math.sin(ang)
        q2 = ((c * dx + s * dy) / rx) ** 2 + ((-s * dx + c * dy) / ry) ** 2
        inside = q2 < 1.0
        h = mark["height_mm"] * MM * (1.0 - q2) ** 2
        out[sel[inside]] += (h * self._window(mark, p[:, 0]))[inside] if "window_x" in mark else h[inside]

    def stipple(self, out: np.ndarray, mark: dict, center: np.ndarray, seed: int) -> None:
        rx, ry = (r * self.frame.u for r in mark["radii"])
        cell = mark["cell_mm"] * MM
        rng = np.random.default_rng(seed)
        # pits scattered without a grid: random candidates kept when at least 0.7 cells from every kept one
        # (dart throwing: a blue-noise spread, about one pit per cell area)
        n = int(12 * rx * ry / cell ** 2) + 8
        cand = center + (rng.uniform(-1.0, 1.0, (n, 2)) * [rx + cell, ry + cell])
        kept: list = []
        for c in cand:
            if all((c[0] - k[0]) ** 2 + (c[1] - k[1]) ** 2 >= (0.7 * cell) ** 2 for k in kept):
                kept.append(c)
        pts = np.asarray(kept)
        radius = rng.uniform(0.45, 0.7, len(pts)) * cell
        depth = rng.uniform(0.5, 1.0, len(pts)) * mark["depth_mm"] * MM
        sel, p = self._near(center - [rx, ry], center + [rx, ry])
        q = np.sqrt(((p[:, 0] - center[0]) / rx) ** 2 + ((p[:, 1] - center[1]) / ry) ** 2)
        env = 1.0 - _smoothstep(0.55, 1.0, q)  # even over the middle, fading out at the rim
        from scipy.spatial import cKDTree

        tree = cKDTree(pts)
        h = np.zeros(len(p))
        for k in range(3):  # the nearest few pits (their discs barely overlap)
            d, j = tree.query(p[:, :2], k=k + 1)
            d, j = (d[:, k], j[:, k]) if k else (d.ravel(), j.ravel())
            q2 = (d / radius[j]) ** 2
            h += np.where(q2 < 1.0, -depth[j] * (1.0 - q2) ** 2, 0.0)
        out[sel] += h * env

    def mark(self, out: np.ndarray, kind: str, mark: dict, seed: int) -> None:
        """Add one mark (and its mirror image unless ``mirror = false``) to ``out`` (one value per valid texel)."""
        anchor = mark.get("anchor", "eye_mid")
        sides = (False, True) if mark.get("mirror", True) else (False,)
        for mirror in sides:
            f = lambda off: self.frame.xy(anchor, off, mirror)  # noqa: E731
            side_seed = seed + (7919 if mirror else 0)
            if kind == "groove":
                self.groove(out, mark, np.array([f(p) for p in mark["points"]]), seed=side_seed)
            elif kind == "lines":
                depths = mark.get("depths", [1.0] * len(mark["offsets"]))
                for j, (off, scale) in enumerate(zip(mark["offsets"], depths)):
                    self.groove(out, mark, np.array([f((p[0], p[1] + off)) for p in mark["points"]]), scale,
                                seed=side_seed + 101 * (j + 1))
            elif kind == "fan":
                o = np.asarray(mark["origin"], np.float64)
                bend = math.radians(mark.get("bend_deg", 0.0))
                for j, a in enumerate(mark["angles_deg"]):
                    a = math.radians(a)
                    rs = np.linspace(mark["r0"], mark["r1"], 5)
                    ang = a + bend * (rs - rs[0]) / (rs[-1] - rs[0])
                    pts = o + np.column_stack([np.cos(ang), np.sin(ang)]) * rs[:, None]
                    self.groove(out, mark, np.array([f(p) for p in pts]), seed=side_seed + 101 * (j + 1))
            elif kind == "blob":
                self.blob(out, mark, f(mark["center"]), mirror)
            elif kind == "stipple":
                self.stipple(out, mark, f(mark["center"]), side_seed)
            else:  # pragma: no cover - load_wrinkles validates the kinds
                raise ValueError(kind)


# -------------------------------------------------------------------------------------------------- bake


def _support_xy(folds: WrinkleSet, frame: Frame) -> np.ndarray:
    """Frontal-plane points of every mark (and their mirror images), for the crop."""
    pts = []
    for name in folds.geometries:
        for kind, m in folds.folds[name].marks:
            anchor = m.get("anchor", "eye_mid")
            sides = (False, True) if m.get("mirror", True) else (False,)
            for mirror in sides:
                if kind in ("groove", "lines"):
                    offs = m.get("offsets", [0.0])
                    pts += [frame.xy(anchor, (p[0], p[1] + o), mirror) for p in m["points"] for o in offs]
                elif kind == "fan":
                    for a in m["angles_deg"]:
                        for r in (m["r0"], m["r1"]):
                            a_r = math.radians(a)
                            pts.append(frame.xy(anchor, (m["origin"][0] + r * math.cos(a_r),
                                                         m["origin"][1] + r * math.sin(a_r)), mirror))
                else:
                    c, (rx, ry) = m["center"], m["radii"]
                    pts += [frame.xy(anchor, (c[0] + sx * rx, c[1] + sy * ry), mirror)
                            for sx in (-1, 1) for sy in (-1, 1)]
    return np.asarray(pts)


def _seed(name: str, index: int) -> int:
    return int.from_bytes(hashlib.sha256(f"{name}/{index}".encode()).digest()[:4], "little")


def build(rig: FaceRig | None = None, folds: WrinkleSet | None = None, tpu: int = TEXELS_PER_UV) -> dict:
    """Bake the maps; returns the arrays of ``wrinkle_maps.npz``.

    Raises
    ------
    ValueError
        A mark outside the face, or two folds of one channel touching the same mesh vertex.
    """
    rig = rig or FaceRig.default()
    folds = folds or load_wrinkles()
    frame = Frame(rig)
    skin = rig.triangle_material == rig.material_names.index("skin")
    islands = _islands(rig)
    head = np.bincount(islands[skin]).argmax()
    tris = np.flatnonzero(skin & (islands == head))
    # the crop: the UVs of the head island's front-facing triangles near any mark
    support = _support_xy(folds, frame)
    p = rig.neutral.astype(np.float64)
    centre = p[rig.triangles[tris]].mean(axis=1)
    normal = np.cross(p[rig.triangles[tris, 1]] - p[rig.triangles[tris, 0]],
                      p[rig.triangles[tris, 2]] - p[rig.triangles[tris, 0]])
    lo, hi = support.min(0) - 12 * MM, support.max(0) + 12 * MM
    near = (centre[:, 0] >= lo[0]) & (centre[:, 0] <= hi[0]) & (centre[:, 1] >= lo[1]) & (centre[:, 1] <= hi[1]) & (
        normal[:, 2] > 0)
    uv = rig.uv_corners[tris[near]].reshape(-1, 2).astype(np.float64)
    origin = np.floor(uv.min(0) * tpu - _PAD) / tpu
    top = np.ceil(uv.max(0) * tpu + _PAD) / tpu
    shape = (int(round((top[1] - origin[1]) * tpu)), int(round((top[0] - origin[0]) * tpu)))
    uvmap = UVMap(rig, tris, origin, shape, tpu)
    baker = Baker(uvmap, frame)
    h, w = shape
    names = folds.geometries
    per_fold = []
    for name in names:
        field = np.zeros(len(baker.idx))
        for i, (kind, mark) in enumerate(folds.folds[name].marks):
            baker.mark(field, kind, mark, _seed(name, i))
        per_fold.append(field)
    channel = np.array([folds.folds[n].channel for n in names], np.int8)
    heights = np.zeros((h * w, N_CHANNELS))
    for k, field in enumerate(per_fold):
        heights[baker.idx, channel[k]] += field
    scale = np.abs(heights).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    code = np.clip(np.rint(heights / scale * 127.0), -127, 127).astype(np.int16)
    owners = _owners(rig, uvmap, baker.idx, per_fold, channel, names, code, (h, w))
    encoded = (code + 128).astype(np.uint8).reshape(h, w, N_CHANNELS)
    # trim the crop to the marks' trace plus a margin (texel (0, 0) keeps its place on the texel grid)
    rows = np.flatnonzero((encoded != 128).any(axis=(1, 2)))
    cols = np.flatnonzero((encoded != 128).any(axis=(0, 2)))
    if not len(rows):
        raise ValueError("the folds leave no trace on the face (are the marks placed on it?)")
    r0, r1 = max(rows[0] - _PAD, 0), min(rows[-1] + _PAD + 1, h)
    c0, c1 = max(cols[0] - _PAD, 0), min(cols[-1] + _PAD + 1, w)
    encoded = np.ascontiguousarray(encoded[r0:r1, c0:c1])
    origin = origin + np.array([c0, r0]) / tpu
    h, w = encoded.shape[:2]
    arrays = {
        "heights": encoded,
        "uv_origin": origin.astype(np.float64),
        "texels_per_uv": np.asarray(tpu, np.int64),
        "channel_scale": scale.astype(np.float32),
        "geometry_names": np.asarray(names),
        "geometry_channel": channel,
        "owners": owners,
    }
    provenance = {
        "builder": "stimuli.rig.build_wrinkles",
        "build_script_version": BUILD_SCRIPT_VERSION,
        "rig_version": rig.version,
        "rig_source": Path(rig.source).name,
        "geometry_sha256": folds.geometry_hash(),
        "wrinkle_file": Path(folds.origin).name,
        "texels_per_uv": tpu,
        "shape": [h, w],
        "mm_per_unit": 1.0 / MM,
        "eye_half_distance": round(frame.u, 6),
        "array_sha256": {k: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
                         for k, a in sorted(arrays.items())},
        "licence": "CC0 1.0 Universal (generated from the CC0 MakeHuman hm08 head's geometry and UVs)",
    }
    arrays["provenance_json"] = np.asarray(json.dumps(provenance, sort_keys=True))
    return arrays


def _owners(rig: FaceRig, uvmap: UVMap, idx: np.ndarray, per_fold: list, channel: np.ndarray, names, code,
            shape) -> np.ndarray:
    """(n, 4) uint8: per vertex and channel, 1 + the index of the fold whose marks its triangles carry (0 none)."""
    from scipy.ndimage import binary_dilation

    h, w = shape
    owners = np.zeros((rig.n_vertices, N_CHANNELS), np.uint8)
    tri_flat = uvmap.tri.reshape(-1)
    for k, field in enumerate(per_fold):
        c = channel[k]
        mark = np.zeros(h * w, bool)
        mark[idx] = field != 0.0
        mark &= code[:, c] != 0  # only where it leaves a trace in the quantised channel
        mark = binary_dilation(mark.reshape(h, w), iterations=2).reshape(-1) & (tri_flat >= 0)
        verts = np.unique(rig.triangles[np.unique(tri_flat[mark])])
        clash = verts[(owners[verts, c] != 0) & (owners[verts, c] != k + 1)]
        if len(clash):
            other = names[owners[clash[0], c] - 1]
            raise ValueError(f"folds {other!r} and {names[k]!r} share channel {c} but both reach vertex "
                             f"{int(clash[0])} (rest {np.round(rig.neutral[clash[0]], 3).tolist()}) and "
                             f"{len(clash) - 1} more: move them apart or give one another channel")
        owners[verts, c] = k + 1
    return owners


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    arrays = build()
    save(arrays, args.out)
    h, w, _ = arrays["heights"].shape
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB): {len(arrays['geometry_names'])} folds, "
          f"{w} x {h} texels", file=sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
