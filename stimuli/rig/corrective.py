"""Where the shipped shape targets fall short of the FACS manual: targets authored on the hm08 mesh procedurally.

The ARKit and MakeHuman targets of the default head move some action units too little or not as the manual
describes (``stimuli/facs/data/appearance.toml``): the brow targets compress the brow hair into a line instead
of moving the brow, none draws the brows together (AU4), presses the lips (AU24), raises the chin boss (AU17) or
dimples the lip corners (AU14), and the one-sided targets move the other side of the mouth too. Each target here
is a smooth displacement field over the neutral mesh, placed by the rig's landmarks and feature curves
(:mod:`stimuli.rig.features`) and sized by real-face magnitudes where they were found; the default-rig build
(:mod:`stimuli.rig.build_default`) appends them as ``fx/...`` targets, stored like the others (exact
thousandths), and ``stimuli/facs/data/hm08.toml`` maps AUs onto them.

The fields are built from a few primitives: smooth steps and compact bumps in rest space, a side mask that fades
across the midline, a projection onto the surface's tangent plane for the brows (skin slides over the skull), and
bulges along the normal of forward-facing skin. The lips' fields are not projected: at the seam the two lips'
surfaces face each other, and a projected move would push them through one another. Every target moves skin (and, for the lips, the inner lip surface) only; the eyes,
teeth and tongue never move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..blend.interpolation import vertex_normals
from .features import BrowShape, LipShape, brow_shape, lip_shape

__all__ = ["CORRECTIVE_VERSION", "STRICT_PREFIX", "STRICTLY_ONE_SIDED", "Mesh", "corrective_targets", "one_sided",
           "strict_targets"]

#: Changes whenever a field below changes (recorded in the rig's provenance).
CORRECTIVE_VERSION = "1.0.0"
#: Half the width of the band across the midline over which a one-sided field fades out.
MIDLINE_TAPER = 0.02
#: The name prefix of a shipped one-sided target kept strictly on its side.
STRICT_PREFIX = "fx/strict/"
#: The shipped one-sided targets that also move the other side of the face (by up to 1-8 mm: the smile, the
#: blink, the upper-lip raise...); their strict copies are what one-sided AUs (``L12``, ``R14``...) use, so a
#: unilateral action stays on its side. Bilateral AUs keep the originals.
STRICTLY_ONE_SIDED = tuple(f"{n}{s}" for n in (
    "browDown", "eyeBlink", "eyeSquint", "eyeWide", "cheekSquint", "noseSneer", "mouthDimple", "mouthFrown",
    "mouthLowerDown", "mouthPress", "mouthSmile", "mouthStretch", "mouthUpperUp") for s in ("Left", "Right"))


def smoothstep(a: float, b: float, x):
    """0 below ``a``, 1 above ``b``, cubic in between (``a > b`` runs the other way)."""
    t = np.clip((np.asarray(x, float) - a) / (b - a), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def bump(p: np.ndarray, centre, radii) -> np.ndarray:
    """A compact bump: 1 at ``centre``, 0 outside the ellipsoid of ``radii``, ``(1 - s^2)^3`` between."""
    s2 = (((p - np.asarray(centre, float)) / np.asarray(radii, float)) ** 2).sum(axis=1)
    return np.where(s2 < 1.0, (1.0 - np.minimum(s2, 1.0)) ** 3, 0.0)


def side_mask(x: np.ndarray, side: str) -> np.ndarray:
    """1 on the subject's ``side`` ('left' = +x), 0 on the other, fading over :data:`MIDLINE_TAPER`."""
    sign = 1.0 if side == "left" else -1.0
    return smoothstep(-MIDLINE_TAPER, MIDLINE_TAPER, sign * x)


@dataclass
class Mesh:
    """The neutral mesh as the fields see it.

    Attributes
    ----------
    p : (n, 3) float64
        Rest positions.
    normals : (n, 3) float64
        Unit vertex normals.
    skin : (n,) bool
        Skin and mouth-cavity vertices (the ones a field may move).
    jaw : (n,) float64
        How far ``jawOpen`` moves each vertex, 0..1 of its largest move (the lower lip, the chin and the lower
        teeth move, the upper lip does not).
    regions : dict
        Region name -> ``(n,)`` soft weight.
    brow : BrowShape
    lips : LipShape
    landmarks : dict
    corner : (3,) float64
        The subject's left lip corner (the commissure): the outermost point of the inner lip surface
        (``lips_inner`` region); the right one is its mirror.
    """

    p: np.ndarray
    normals: np.ndarray
    skin: np.ndarray
    jaw: np.ndarray
    regions: dict
    brow: BrowShape
    lips: LipShape
    landmarks: dict
    corner: np.ndarray

    @classmethod
    def from_arrays(cls, arrays: dict, landmarks: dict, jaw: np.ndarray) -> "Mesh":
        """From the default-rig build's arrays (neutral, triangles, materials, regions) and landmarks."""
        p = arrays["neutral"].astype(np.float64)
        normals = vertex_normals(arrays["neutral"].astype(np.float32), arrays["triangles"]).astype(np.float64)
        names = [str(n) for n in arrays["material_names"]]
        mat = arrays["vertex_material"]
        skin = (mat == names.index("skin")) | (mat == names.index("mouth"))
        regions = {str(n): arrays["region_weights"][i].astype(np.float64)
                   for i, n in enumerate(arrays["region_names"])}
        jaw = np.asarray(jaw, float)
        jaw = jaw / max(jaw.max(), 1e-12)
        inner = (regions["lips_inner"] > 0.5) & (p[:, 0] > 0)
        corner = p[np.flatnonzero(inner)[np.argmax(p[inner, 0])]].copy()
        return cls(p, normals, skin, jaw, regions, brow_shape(landmarks), lip_shape(landmarks), landmarks, corner)

    def bulge(self, amount: np.ndarray) -> np.ndarray:
        """A displacement of ``amount`` along each vertex normal, on skin that faces forward only: the inner
        lip surfaces and the mouth cavity face each other, and pushing them along their normals would press
        them through one another."""
        facing = smoothstep(0.0, 0.4, self.normals[:, 2]) * (1.0 - self.regions["lips_inner"])
        return self.normals * (amount * facing)[:, None]

    def tangential(self, d: np.ndarray) -> np.ndarray:
        """``d`` with its component along each vertex normal removed (the skin slides over the surface)."""
        return d - (d * self.normals).sum(axis=1, keepdims=True) * self.normals

    def finish(self, d: np.ndarray) -> np.ndarray:
        """A field ready to store: zero off the skin and where it is below a hundredth of a millimetre."""
        d = np.where(self.skin[:, None], d, 0.0)
        d[np.linalg.norm(d, axis=1) < 1e-4] = 0.0
        return d


# ------------------------------------------------------------------------------------------------ the brows
def _brow_frame(m: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex: position along the brow ``u``, height above the brow's centre line ``s``, and a mask of the
    front of the face above the eyes (where brow fields act)."""
    b = m.brow
    u = b.along(m.p[:, 0])
    s = m.p[:, 1] - b.centre_y(u)
    front = smoothstep(b.eye_z - 0.25, b.eye_z - 0.05, m.p[:, 2])
    above_eye = smoothstep(b.eye_y + 0.05, b.eye_y + 0.09, m.p[:, 1])
    return u, s, front * above_eye


def _band(m: Mesh, s: np.ndarray, u: np.ndarray, above: float, below_to: float) -> np.ndarray:
    """1 on the brow hair, fading to 0 over ``above`` up the forehead and down to height ``below_to``: the
    brow moves as a whole, the forehead above it gathers, the lid skin below stretches."""
    h = m.brow.half_thickness(u) + 0.01
    up = 1.0 - smoothstep(h, h + above, s)
    centre = m.brow.centre_y(u)
    down = smoothstep(below_to, centre - h, m.p[:, 1])
    return np.where(s >= 0.0, up, down)


def brow_inner_up(m: Mesh, side: str) -> np.ndarray:
    """AU1: the brow's inner half raised about 10 mm, the centre of the forehead with it (fading up), the skin
    between the brows following (facs2002; gross1996 brow-raise magnitudes)."""
    u, s, where = _brow_frame(m)
    along = 1.0 - smoothstep(0.05, 0.65, u)
    band = _band(m, s, u, above=0.30, below_to=m.brow.eye_y + 0.075)
    d = np.zeros_like(m.p)
    d[:, 1] = 0.10 * along * band * where
    return m.finish(m.tangential(d) * side_mask(m.p[:, 0], side)[:, None])


def brow_outer_up(m: Mesh, side: str) -> np.ndarray:
    """AU2: the brow's outer part raised about 10 mm into an arch; the lateral forehead gathers above it."""
    u, s, where = _brow_frame(m)
    along = smoothstep(0.25, 0.8, u) * (1.0 - smoothstep(1.15, 1.45, u))
    band = _band(m, s, u, above=0.26, below_to=m.brow.eye_y + 0.07)
    d = np.zeros_like(m.p)
    d[:, 1] = 0.10 * along * band * where
    return m.finish(m.tangential(d) * side_mask(m.p[:, 0], side)[:, None])


def brow_lower(m: Mesh, side: str) -> np.ndarray:
    """AU4: the brow lowered (about 8.5 mm at its head, a quarter of that at the tail, so it slants down toward
    the nose) and drawn toward the midline (about 6 mm at the head); the skin between the brows bunches into a bulge and the root of the nose is
    pulled down a little (procerus); the eye-cover fold comes down, the lid margin stays (facs2002)."""
    u, s, where = _brow_frame(m)
    b, p = m.brow, m.p
    sign = 1.0 if side == "left" else -1.0
    down_along = (1.0 - 0.75 * smoothstep(0.0, 0.85, u)) * (1.0 - smoothstep(1.1, 1.4, u))
    band = _band(m, s, u, above=0.22, below_to=b.eye_y + 0.05)
    d = np.zeros_like(p)
    d[:, 1] = -0.085 * down_along * band * where
    # the knit: toward the midline, most at the brow's head, the glabella compressed (no lateral move on the
    # midline itself)
    medial = (1.0 - smoothstep(0.15, 0.8, u)) * np.clip(np.abs(p[:, 0]) / b.inner_x, 0.0, 1.0)
    d[:, 0] = -sign * 0.06 * medial * band * where
    # the bulge between the brows: forward, along the normal
    glabella = bump(p, (sign * 0.035, b.eye_y + b.base - 0.01, p[:, 2].max()), (0.085, 0.09, 1.0))
    glabella *= where
    out = m.tangential(d) + m.bulge(0.012 * glabella)
    # the nose root pulled down
    root = bump(p, (0.0, b.eye_y + 0.02, 0.0), (0.07, 0.09, 10.0)) * smoothstep(b.eye_z, b.eye_z + 0.15, p[:, 2])
    out[:, 1] += -0.015 * root
    return m.finish(out * side_mask(p[:, 0], side)[:, None])


# ------------------------------------------------------------------------------------------------ the cheeks
def cheek_raise(m: Mesh, side: str) -> np.ndarray:
    """AU6, added to the shipped cheek squint: the lower lid and the skin below it pushed up together (about
    2 mm at the lid, fading over 3 cm down the cheek, so nothing folds between them), narrowing the eye from
    below, and the skin under the lid gathered into a bag (about 1.2 mm forward) (facs2002)."""
    p = m.p
    sign = 1.0 if side == "left" else -1.0
    eye = np.asarray(m.landmarks["eye_l"], float)
    front = smoothstep(eye[2] - 0.15, eye[2] + 0.05, p[:, 2])
    # the lower lid (up to its margin, never the upper lid) and the cheek below it
    below_eye = 1.0 - smoothstep(eye[1] - 0.02, eye[1] + 0.005, p[:, 1])
    around = bump(p, (sign * (eye[0] + 0.02), eye[1] - 0.08, 0.0), (0.22, 0.32, 10.0)) * front * below_eye
    d = np.zeros_like(p)
    d[:, 1] = 0.02 * around
    below_margin = 1.0 - smoothstep(eye[1] - 0.09, eye[1] - 0.05, p[:, 1])
    bag = bump(p, (sign * (eye[0] + 0.01), eye[1] - 0.12, 0.0), (0.14, 0.055, 10.0)) * front * below_margin
    out = d + m.bulge(0.012 * bag)  # the lid slides up with the skin beneath it, not over the eyeball's surface
    return m.finish(one_sided(m, out, side))


# ------------------------------------------------------------------------------------------------ the nose
def nose_wrinkle(m: Mesh, side: str) -> np.ndarray:
    """AU9: the skin along the side of the nose pulled up: the nostril wing about 5 mm up (and a little out),
    the nasal sidewall and the infraorbital skin beside it about 4 mm up (narrowing the eye from below), the root of the nose bunched (pulled
    down 2 mm and bulging), the upper lip's centre raised 2 mm with the wing, the medial brow lowered 2 mm
    (facs2002)."""
    p, b = m.p, m.brow
    sign = 1.0 if side == "left" else -1.0
    tip = np.asarray(m.landmarks["nose_tip"], float)
    eye = np.asarray(m.landmarks["eye_l"], float)
    front = smoothstep(tip[2] - 0.45, tip[2] - 0.25, p[:, 2])
    d = np.zeros_like(p)
    ala = bump(p, (sign * 0.16, tip[1] - 0.02, tip[2] - 0.2), (0.09, 0.09, 0.2))
    d[:, 1] += 0.05 * ala
    d[:, 0] += sign * 0.008 * ala
    # below the lower lid only: the lids themselves are moved by AU6/AU7, not here
    below_lid = 1.0 - smoothstep(eye[1] - 0.12, eye[1] - 0.05, p[:, 1])
    wall = bump(p, (sign * 0.12, tip[1] + 0.15, 0.0), (0.08, 0.16, 10.0)) * front
    cheek = bump(p, (sign * 0.22, (tip[1] + eye[1]) / 2, 0.0), (0.10, 0.12, 10.0)) * front
    d[:, 1] += 0.04 * np.maximum(wall, cheek) * below_lid
    root = bump(p, (sign * 0.02, eye[1] + 0.02, 0.0), (0.06, 0.10, 10.0)) * front
    d[:, 1] += -0.02 * root
    lip = bump(p, (sign * 0.06, m.lips.seam_y + m.lips.upper, 0.0), (0.10, 0.07, 10.0)) * front * (m.jaw < 0.5)
    d[:, 1] += 0.02 * lip
    u, s_, where = _brow_frame(m)
    medial = (1.0 - smoothstep(0.0, 0.5, u)) * _band(m, s_, u, above=0.15, below_to=b.eye_y + 0.05) * where
    d[:, 1] += -0.02 * medial
    out = m.tangential(d) + m.bulge(0.008 * root)
    return m.finish(one_sided(m, out, side))


# ------------------------------------------------------------------------------------------------ the mouth
def _mouth_frame(m: Mesh) -> dict:
    """Per-vertex quantities of the lips: height above the seam, which lip (the jaw carries the lower one),
    how far along the mouth toward the corner, the red band, and the front of the face."""
    lp, p = m.lips, m.p
    half = float(m.corner[0])
    h = p[:, 1] - lp.seam_y
    lower = m.jaw > 0.5
    across = np.abs(p[:, 0]) / half  # 0 on the midline, 1 at the corner
    front = smoothstep(lp.front_z - 0.30, lp.front_z - 0.12, p[:, 2])
    red = np.where(lower, smoothstep(-lp.lower - 0.015, -lp.lower + 0.015, h),
                   1.0 - smoothstep(lp.upper - 0.015, lp.upper + 0.015, h)) * (1.0 - smoothstep(0.95, 1.2, across))
    return {"h": h, "lower": lower, "across": across, "front": front, "red": red, "half": half}


def _corner(m: Mesh, side: str) -> np.ndarray:
    c = m.corner.copy()
    if side == "right":
        c[0] = -c[0]
    return c


def lip_press(m: Mesh, side: str) -> np.ndarray:
    """AU24: the lips pressed together: each lip's red is squeezed toward the seam and turned in a little, so
    less red shows (the borders about 4.5 mm nearer the seam); the skin above the upper lip and below the lower
    lip bulges forward about 1.5 mm (facs2002)."""
    f, p, lp = _mouth_frame(m), m.p, m.lips
    h, across = f["h"], f["across"]
    width = 1.0 - smoothstep(0.75, 1.15, across)
    d = np.zeros_like(p)
    # squeeze: the red moves toward the seam in proportion to its distance from it (the seam stays)
    red = f["red"] * f["front"] * width
    d[:, 1] = -0.45 * h * red
    d[:, 2] = -0.35 * np.abs(h) * red
    # the skin beyond the red follows part of the way
    up = (~f["lower"]) & (h > lp.upper)
    down = f["lower"] & (h < -lp.lower)
    fade_up = 1.0 - smoothstep(lp.upper, lp.upper + 0.10, h)
    fade_down = 1.0 - smoothstep(lp.lower, lp.lower + 0.10, -h)
    d[up, 1] += -0.45 * lp.upper * (fade_up * width * f["front"])[up]
    d[down, 1] += 0.45 * lp.lower * (fade_down * width * f["front"])[down]
    out = d  # the lips move as a whole, not projected (at the seam their surfaces face each other)
    # the bulges above and below the lips
    bulge = (bump(p, (0.0, lp.seam_y + lp.upper + 0.045, 0.0), (0.22, 0.05, 10.0))
             + bump(p, (0.0, lp.seam_y - lp.lower - 0.04, 0.0), (0.20, 0.045, 10.0))) * f["front"]
    out += m.bulge(0.015 * bulge)
    return m.finish(one_sided(m, out, side))


def lip_tighten(m: Mesh, side: str) -> np.ndarray:
    """AU23: the lips tightened: the red narrows and its margins roll in (about 2.5 mm down, 4.5 mm back), the lip borders stand out
    as a ridge, and the mouth narrows a little (the corners about 1.5 mm toward the midline) (facs2002)."""
    f, p, lp = _mouth_frame(m), m.p, m.lips
    h, across = f["h"], f["across"]
    width = 1.0 - smoothstep(0.8, 1.2, across)
    red = f["red"] * f["front"] * width
    d = np.zeros_like(p)
    d[:, 1] = -0.25 * h * red
    d[:, 2] = -0.45 * np.abs(h) * red
    # the mouth narrows: toward the midline, most at the corners
    sign = np.sign(p[:, 0])
    near_mouth = bump(p, (0.0, lp.seam_y, 0.0), (f["half"] * 1.5, 0.16, 10.0)) * f["front"]
    d[:, 0] += -sign * 0.015 * np.clip(across, 0.0, 1.0) * near_mouth
    out = d  # not projected, as for the press
    # the vermilion borders as a ridge
    ridge = (bump(p, (0.0, lp.seam_y + lp.upper, 0.0), (f["half"] * 1.05, 0.025, 10.0))
             + bump(p, (0.0, lp.seam_y - lp.lower, 0.0), (f["half"] * 0.95, 0.025, 10.0))) * f["front"]
    out += m.bulge(0.006 * ridge)
    return m.finish(one_sided(m, out, side))


def chin_raise(m: Mesh, side: str) -> np.ndarray:
    """AU17: the chin boss pushed up about 8 mm and forward 2 mm, bulging; the lower lip pushed up about
    4 mm and out 3 mm, the upper lip's centre with it (it protrudes, the mouth takes an inverted-U shape); the furrow between lower lip and chin
    deepens (facs2002)."""
    f, p, lp = _mouth_frame(m), m.p, m.lips
    chin = np.asarray(m.landmarks["chin"], float)
    d = np.zeros_like(p)
    boss = bump(p, (0.0, chin[1] + 0.02, 0.0), (0.24, 0.17, 10.0)) * f["front"] * f["lower"]
    d[:, 1] += 0.08 * boss
    d[:, 2] += 0.02 * boss
    lower_red = f["red"] * f["lower"] * f["front"] * (1.0 - smoothstep(0.4, 1.0, f["across"]))
    d[:, 1] += 0.04 * lower_red
    d[:, 2] += 0.03 * lower_red
    # the upper lip's centre is pushed up by the lower one, as much at the seam, less at its border
    upper_red = f["red"] * (~f["lower"]) * f["front"] * (1.0 - smoothstep(0.3, 0.9, f["across"]))
    d[:, 1] += (0.04 - 0.025 * smoothstep(0.0, lp.upper, f["h"])) * upper_red
    d[:, 2] += 0.015 * upper_red
    out = d + m.bulge(0.015 * boss)  # not projected, as for the press
    # the mentolabial furrow: the skin just below the lower lip's red goes in
    furrow = bump(p, (0.0, lp.seam_y - lp.lower - 0.05, 0.0), (0.16, 0.035, 10.0)) * f["front"]
    out += m.bulge(-0.008 * furrow)
    return m.finish(one_sided(m, out, side))


def dimple(m: Mesh, side: str) -> np.ndarray:
    """AU14: the lip corner tightened and pulled in (about 3 mm toward the midline and 3 mm back; the lips
    shorten along their length rather than fold); a bulge forms at and beyond the corner and a dimple about
    12 mm lateral to it (facs2002)."""
    p, f = m.p, _mouth_frame(m)
    c = _corner(m, side)
    sign = 1.0 if side == "left" else -1.0
    front = smoothstep(m.lips.front_z - 0.45, m.lips.front_z - 0.2, p[:, 2])
    across = f["across"]
    along = np.where(across <= 1.0, smoothstep(0.2, 1.0, across), 1.0 - smoothstep(1.0, 1.7, across))
    height = 1.0 - smoothstep(0.05, 0.14, np.abs(p[:, 1] - c[1]))
    pull = along * height * front * (sign * p[:, 0] > 0)
    d = np.zeros_like(p)
    d[:, 0] = -sign * 0.03 * pull
    d[:, 2] = -0.03 * pull
    # not projected onto the surface: at the seam the lips' surfaces face each other, and a projected pull
    # would move them into one another; the lips move together
    out = d
    bulge = bump(p, c + np.array([sign * 0.06, 0.0, 0.0]), (0.07, 0.07, 10.0)) * front
    pit = bump(p, c + np.array([sign * 0.12, -0.01, 0.0]), (0.05, 0.055, 10.0)) * front
    out += m.bulge(0.02 * bulge - 0.03 * pit)
    return m.finish(one_sided(m, out, side))


def corner_depress(m: Mesh, side: str) -> np.ndarray:
    """AU15, added to the shipped frown: the corner pulled down a further 4.5 mm, the lower lip stretched down
    at the corner, a bulge of skin below and lateral to the corner (facs2002)."""
    p = m.p
    c = _corner(m, side)
    sign = 1.0 if side == "left" else -1.0
    front = smoothstep(m.lips.front_z - 0.45, m.lips.front_z - 0.2, p[:, 2])
    # the same pull on both lips at one distance from the corner (a difference would open the lips), fading
    # away from the seam only beyond the lips
    flat = 1.0 - smoothstep(0.10, 0.20, np.abs(p[:, 1] - c[1]))
    pull = bump(p * np.array([1.0, 0.0, 0.0]), c * np.array([1.0, 0.0, 0.0]), (0.12, 1.0, 1.0)) * flat * front
    d = np.zeros_like(p)
    d[:, 1] = -0.045 * pull
    d[:, 0] = sign * 0.008 * pull
    out = d  # not projected, as for the dimple: the lips at the corner move together
    pouch = bump(p, c + np.array([sign * 0.03, -0.09, 0.0]), (0.07, 0.07, 10.0)) * front
    out += m.bulge(0.010 * pouch)
    return m.finish(one_sided(m, out, side))


# ------------------------------------------------------------------------------------------------ the assembly
def one_sided(m: Mesh, d: np.ndarray, side: str) -> np.ndarray:
    """A target's field kept on the subject's ``side`` only (fading across the midline)."""
    return d * side_mask(m.p[:, 0], side)[:, None]


_FIELDS = {
    "fx/brow-inner-up": brow_inner_up,
    "fx/brow-outer-up": brow_outer_up,
    "fx/brow-lower": brow_lower,
    "fx/nose-wrinkle": nose_wrinkle,
    "fx/cheek-raise": cheek_raise,
    "fx/lip-press": lip_press,
    "fx/lip-tighten": lip_tighten,
    "fx/chin-raise": chin_raise,
    "fx/dimple": dimple,
    "fx/corner-depress": corner_depress,
}


def strict_targets(m: Mesh, deltas: dict) -> list[tuple[str, np.ndarray]]:
    """Strictly one-sided copies of the shipped targets of :data:`STRICTLY_ONE_SIDED` present in ``deltas``
    (name -> ``(n, 3)``): ``fx/strict/NAME``, the field kept on the target's own side."""
    out = []
    for name in STRICTLY_ONE_SIDED:
        if name in deltas:
            side = "left" if name.endswith("Left") else "right"
            out.append((STRICT_PREFIX + name, one_sided(m, np.asarray(deltas[name], float), side)))
    return out


def corrective_targets(m: Mesh) -> list[tuple[str, np.ndarray]]:
    """Every corrective target, ``(name, (n, 3) float64 displacement)``, in a fixed order; one-sided fields come
    as ``NAME-left`` and ``NAME-right`` (the subject's sides)."""
    out = []
    for name, field in _FIELDS.items():
        for side in ("left", "right"):
            out.append((f"{name}-{side}", field(m, side)))
    return out
