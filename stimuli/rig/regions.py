"""Landmarks and named regions of the default head, derived from its neutral geometry.

The hm08 body mesh has no face groups, so regions are computed once at build time from landmarks found on
the mesh itself (eye centres from the eye helpers' spheres, the mouth line from the teeth helpers, the nose tip and
the chin as the most forward midline points in their height bands). Each region is a soft per-vertex weight
in 0..1 (1 inside, a smoothstep falloff at the edge) so that later tints blend without seams.

Coordinates are base-mesh units (decimetres): +y up, +z out of the face, +x the subject's left.
"""

from __future__ import annotations

import numpy as np

from .eyeballs import sphere_fit

REGION_NAMES = (
    "brows", "upper_lids", "lower_lids", "eyes", "lips", "cheeks", "forehead", "nose", "chin", "jaw", "neck",
    "face", "lips_inner",
)


def _surface_point(p: np.ndarray, skin: np.ndarray, x: float, y: float, r: float = 0.06) -> np.ndarray:
    """The most forward skin vertex within ``r`` of (x, y) in the frontal projection."""
    near = skin & (np.hypot(p[:, 0] - x, p[:, 1] - y) < r)
    if not near.any():
        raise ValueError(f"no skin vertex near x={x:.2f}, y={y:.2f}")
    i = np.flatnonzero(near)[np.argmax(p[near, 2])]
    return p[i].astype(np.float64)


def landmarks_from_mesh(arrays: dict) -> dict[str, np.ndarray]:
    """Find the landmarks used for regions, checks and camera framing (each a 3-vector)."""
    p = arrays["neutral"].astype(np.float64)
    mat = arrays["vertex_material"]
    names = [str(n) for n in arrays["material_names"]]
    skin = mat == names.index("skin")
    eye = mat == names.index("eye")
    teeth = mat == names.index("teeth")
    m = {}
    m["eye_l"] = sphere_fit(p[eye & (p[:, 0] > 0)])[0]
    m["eye_r"] = sphere_fit(p[eye & (p[:, 0] < 0)])[0]
    m["eye_mid"] = (m["eye_l"] + m["eye_r"]) / 2
    upper = teeth & (p[:, 1] > p[teeth, 1].mean())
    lower = teeth & ~upper
    mouth_y = (p[upper, 1].min() + p[lower, 1].max()) / 2
    mid = skin & (np.abs(p[:, 0]) < 0.06)
    band = mid & (p[:, 1] > mouth_y + 0.15) & (p[:, 1] < m["eye_mid"][1])
    m["nose_tip"] = p[np.flatnonzero(band)[np.argmax(p[band, 2])]]
    m["mouth_center"] = _surface_point(p, skin, 0.0, mouth_y, 0.08)
    # the lip seam on the midline: between the lowest upper-lip and the highest lower-lip vertex, told apart
    # by how far the jaw-open target moves them
    jaw = _target_motion(arrays, "jawOpen")
    if jaw is not None:
        front = mid & (p[:, 2] > m["mouth_center"][2] - 0.12) & (np.abs(p[:, 1] - mouth_y) < 0.2)
        moving = jaw > 0.5 * jaw[front].max()
        seam_y = (p[front & ~moving & (p[:, 1] < mouth_y + 0.05), 1].min() + p[front & moving, 1].max()) / 2
        m["lip_seam"] = np.array([0.0, seam_y, m["mouth_center"][2]])
    band = mid & (p[:, 1] < mouth_y - 0.2) & (p[:, 1] > mouth_y - 0.7)
    m["chin"] = p[np.flatnonzero(band)[np.argmax(p[band, 2])]]
    eye_dx = m["eye_l"][0]
    for s, sign in (("l", 1.0), ("r", -1.0)):
        e = m[f"eye_{s}"]
        m[f"brow_{s}"] = _surface_point(p, skin, e[0] + 0.02 * sign, e[1] + 0.26)
        m[f"cheek_{s}"] = _surface_point(p, skin, sign * (eye_dx + 0.08), (e[1] + m["nose_tip"][1]) / 2 - 0.12)
    m["brow_mid"] = (m["brow_l"] + m["brow_r"]) / 2
    m["cheek_mid"] = (m["cheek_l"] + m["cheek_r"]) / 2
    m["neck"] = _surface_point(p, skin, 0.0, m["chin"][1] - 0.35, 0.12)
    m["head_top"] = p[np.argmax(np.where(skin, p[:, 1], -np.inf))]
    return m


def _target_motion(arrays: dict, name: str):
    """Per-vertex displacement length of one stored target (None if the rig lacks it)."""
    names = [str(n) for n in arrays["target_names"]]
    if name not in names:
        return None
    k = names.index(name)
    sl = slice(arrays["target_offsets"][k], arrays["target_offsets"][k + 1])
    out = np.zeros(len(arrays["neutral"]))
    out[arrays["target_indices"][sl]] = np.linalg.norm(arrays["target_deltas_milli"][sl] * 1e-3, axis=1)
    return out


def _soft_ellipse(p, centre, rx, ry, edge=0.35):
    r = np.hypot((p[:, 0] - centre[0]) / rx, (p[:, 1] - centre[1]) / ry)
    return 1.0 - _smoothstep(1.0 - edge, 1.0, r)


def _smoothstep(a, b, x):
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def compute_regions(arrays: dict, m: dict) -> tuple[tuple[str, ...], np.ndarray]:
    """Soft region weights ``(R, n) uint8`` (0..255) for :data:`REGION_NAMES`."""
    p = arrays["neutral"].astype(np.float64)
    names = [str(n) for n in arrays["material_names"]]
    mat = arrays["vertex_material"]
    skin = (mat == names.index("skin")).astype(np.float64)
    # the front of the face: ahead of the ears
    front = _smoothstep(m["eye_mid"][2] - 0.75, m["eye_mid"][2] - 0.45, p[:, 2])
    w = {}
    w["eyes"] = (mat == names.index("eye")).astype(np.float64)
    brows = np.zeros(len(p))
    upper = np.zeros(len(p))
    lower = np.zeros(len(p))
    cheeks = np.zeros(len(p))
    for s in ("l", "r"):
        e, b = m[f"eye_{s}"], m[f"brow_{s}"]
        brows = np.maximum(brows, _soft_ellipse(p, b, 0.36, 0.11))
        upper = np.maximum(upper, _soft_ellipse(p, (e[0], e[1] + 0.07), 0.27, 0.12)
                           * _smoothstep(e[1] - 0.01, e[1] + 0.03, p[:, 1]))
        lower = np.maximum(lower, _soft_ellipse(p, (e[0], e[1] - 0.08), 0.27, 0.12)
                           * (1 - _smoothstep(e[1] - 0.03, e[1] + 0.01, p[:, 1])))
        cheeks = np.maximum(cheeks, _soft_ellipse(p, m[f"cheek_{s}"], 0.3, 0.25))
    w["brows"], w["upper_lids"], w["lower_lids"], w["cheeks"] = brows, upper, lower, cheeks
    mc = m["mouth_center"]
    w["lips"] = _soft_ellipse(p, mc, 0.27, 0.14, edge=0.25) * _smoothstep(mc[2] - 0.3, mc[2] - 0.15, p[:, 2])
    top = m["brow_mid"][1] + 0.12
    w["forehead"] = _smoothstep(top, top + 0.08, p[:, 1]) * (1 - _smoothstep(0.55, 0.75, np.abs(p[:, 0]))) * (
        1 - _smoothstep(m["head_top"][1] - 0.55, m["head_top"][1] - 0.35, p[:, 1]))
    nt = m["nose_tip"]
    w["nose"] = (1 - _smoothstep(0.14, 0.22, np.abs(p[:, 0]))) * _smoothstep(nt[1] - 0.16, nt[1] - 0.1, p[:, 1]) * (
        1 - _smoothstep(m["eye_mid"][1] - 0.05, m["eye_mid"][1] + 0.05, p[:, 1])) * _smoothstep(
        nt[2] - 0.45, nt[2] - 0.3, p[:, 2])
    w["chin"] = _soft_ellipse(p, m["chin"], 0.26, 0.2) * (1 - w["lips"])
    w["jaw"] = _smoothstep(0.3, 0.45, np.abs(p[:, 0])) * (1 - _smoothstep(mc[1] + 0.05, mc[1] + 0.2, p[:, 1])) * (
        _smoothstep(m["chin"][1] - 0.25, m["chin"][1] - 0.1, p[:, 1]))
    w["neck"] = 1 - _smoothstep(m["chin"][1] - 0.3, m["chin"][1] - 0.1, p[:, 1])
    # the inner faces of the lips (behind the local lip front, near the seam): light reaches them only
    # when the mouth opens, so the renderer darkens them by how open the mouth is
    seam = m.get("lip_seam", mc)
    inner = np.zeros(len(p))
    near = np.flatnonzero((mat == names.index("skin")) & (np.abs(p[:, 0]) < 0.22) & (np.abs(p[:, 1] - seam[1]) < 0.05))
    for i in near:
        col = near[np.abs(p[near, 0] - p[i, 0]) < 0.025]
        depth = p[col, 2].max() - p[i, 2]
        inner[i] = _smoothstep(0.02, 0.06, depth)
    w["lips_inner"] = inner
    w["face"] = front * (1 - w["neck"]) * (1 - _smoothstep(top + 0.45, top + 0.6, p[:, 1]))
    for k in w:
        if k != "eyes":
            w[k] = w[k] * skin * (front if k != "neck" else 1.0)
    out = np.stack([w[k] for k in REGION_NAMES])
    return REGION_NAMES, np.rint(np.clip(out, 0, 1) * 255).astype(np.uint8)
