"""CIE 1976 L*a*b* for images and region means: linear sRGB <-> CIE XYZ <-> CIELAB, CIEDE2000, and the ITA.

Conventions (the same as colour-science's defaults, against which the tests check every function):

* linear sRGB is IEC 61966-2-1:1999 RGB *before* the transfer curve (the renderer's linear light), primaries
  and D65 white of ITU-R BT.709; the forward matrix is the standard's four-digit matrix and the inverse is its
  exact matrix inverse (the standard also prints a rounded inverse; the two differ by < 5e-5 per entry), so
  ``lab_to_linear_srgb(linear_srgb_to_lab(x))`` returns ``x`` to rounding error;
* CIE XYZ is scaled so that Y = 1 for the perfect diffuser (colour-science's "reference" domain 0-1);
* CIELAB is relative to the CIE 1931 2-degree D65 white, xy = (0.3127, 0.3290) (CIE 15:2004), with the exact
  CIE constants epsilon = 216/24389 and kappa = 24389/27; L* is 0..100.

Every function takes ``(..., 3)`` arrays of any number of leading dimensions and returns float64 arrays of the
same shape (``(...)`` for the scalar results); NaN or infinite input raises :class:`ColourError` naming the
function and the count of bad values. Everything here is plain numpy (a 100,000-pixel image converts in a
few milliseconds), held to colour-science by the tests; colour-science itself does the spectral integration of
the skin model (:mod:`stimuli.colour.jacques1998`), imported on first use through :func:`colour_science` so that
its import-time matplotlib warning is silenced in exactly one place.

The Individual Typology Angle (ITA) is the dermatological skin-colour index of Chardon, Cretois & Hourseau
(1991, Int. J. Cosmet. Sci. 13:191-208), with the six categories of Del Bino et al. (2006, Pigment Cell Res.
19:606-614): very light > 55 deg, light 41..55, intermediate 28..41, tan 10..28, brown -30..10, dark < -30.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np

from ..errors import ColourError

__all__ = [
    "D65_WHITE_XY",
    "D65_WHITE_XYZ",
    "SRGB_TO_XYZ",
    "XYZ_TO_SRGB",
    "ITA_CATEGORIES",
    "colour_science",
    "linear_srgb_to_xyz",
    "xyz_to_linear_srgb",
    "xyz_to_lab",
    "lab_to_xyz",
    "linear_srgb_to_lab",
    "lab_to_linear_srgb",
    "delta_e_2000",
    "ita_degrees",
    "ita_category",
]

#: CIE 1931 2-degree chromaticity of D65 (CIE 15:2004, Table T.3; colour-science's default Lab white).
D65_WHITE_XY = (0.3127, 0.3290)
#: The same white as XYZ with Y = 1.
D65_WHITE_XYZ = np.array([D65_WHITE_XY[0] / D65_WHITE_XY[1], 1.0,
                          (1.0 - D65_WHITE_XY[0] - D65_WHITE_XY[1]) / D65_WHITE_XY[1]])

#: IEC 61966-2-1:1999 linear sRGB -> XYZ (Y of white = 1), the standard's printed matrix.
SRGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805],
                        [0.2126, 0.7152, 0.0722],
                        [0.0193, 0.1192, 0.9505]])
#: Its exact inverse (see the module docstring for why not the standard's rounded inverse).
XYZ_TO_SRGB = np.linalg.inv(SRGB_TO_XYZ)

_EPSILON = 216.0 / 24389.0  # CIE: (6/29)**3
_KAPPA = 24389.0 / 27.0  # CIE: (29/3)**3

#: ITA categories, lightest first, as (name, lower bound exclusive in degrees); each upper bound is inclusive
#: (a value exactly on a boundary belongs to the darker side's upper end: 55.0 is "light", 41.0 "intermediate").
ITA_CATEGORIES: tuple[tuple[str, float], ...] = (
    ("very light", 55.0),
    ("light", 41.0),
    ("intermediate", 28.0),
    ("tan", 10.0),
    ("brown", -30.0),
    ("dark", -np.inf),
)

_MATPLOTLIB_WARNING = r'.*"Matplotlib" related API features are not available.*'


@functools.cache
def colour_science():
    """The colour-science module, imported once with exactly its "matplotlib is missing" warning silenced.

    >>> colour_science().__name__
    'colour'
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_MATPLOTLIB_WARNING)
        import colour  # colour-science (heavy: scipy, its data tables): loaded on first use
    return colour


def _array3(x, what: str) -> np.ndarray:
    """``x`` as a float64 ``(..., 3)`` array of finite numbers, or a :class:`ColourError`."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiub":
        raise ColourError(f"{what}: expected real numbers, got an array of dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ColourError(f"{what}: expected an array of shape (..., 3), got shape {arr.shape}")
    _refuse_non_finite(arr, what)
    return arr


def _refuse_non_finite(arr: np.ndarray, what: str) -> None:
    with np.errstate(invalid="ignore", over="ignore"):
        total = float(np.add.reduce(arr, axis=None)) if arr.size else 0.0
    if not np.isfinite(total):  # the exact check runs only when the cheap one fails
        bad = ~np.isfinite(arr)
        if bad.any():
            n_nan, n_inf = int(np.isnan(arr).sum()), int(np.isinf(arr).sum())
            raise ColourError(f"{what}: input holds {n_nan} NaN and {n_inf} infinite value(s); "
                              "colour values must be finite numbers")


def linear_srgb_to_xyz(rgb) -> np.ndarray:
    """Linear sRGB ``(..., 3)`` (domain 0..1; values outside are converted as they are) -> CIE XYZ ``(..., 3)``
    (range 0..~1.09, Y = 1 for white).

    >>> linear_srgb_to_xyz([1.0, 1.0, 1.0]).round(4).tolist()
    [0.9505, 1.0, 1.089]
    """
    return _array3(rgb, "linear_srgb_to_xyz") @ SRGB_TO_XYZ.T


def xyz_to_linear_srgb(xyz) -> np.ndarray:
    """CIE XYZ ``(..., 3)`` (Y = 1 for white) -> linear sRGB ``(..., 3)``, not clipped (out-of-gamut colours
    give values outside 0..1)."""
    return _array3(xyz, "xyz_to_linear_srgb") @ XYZ_TO_SRGB.T


def _f(t: np.ndarray) -> np.ndarray:
    """The CIE 1976 companding function (in place on ``t``, a fresh array): the cube root, and the linear segment
    below epsilon, patched where needed (rare in images, so the mask pass is cheap)."""
    small = t <= _EPSILON
    any_small = bool(small.any())
    if any_small:
        linear = (_KAPPA * t[small] + 16.0) / 116.0
    np.cbrt(t, out=t)
    if any_small:
        t[small] = linear
    return t


def _f_inv(f: np.ndarray) -> np.ndarray:
    f3 = f * f * f
    small = f3 <= _EPSILON
    if small.any():
        f3[small] = (116.0 * f[small] - 16.0) / _KAPPA
    return f3


def _xyz_to_lab(xyz: np.ndarray) -> np.ndarray:
    f = _f(xyz / D65_WHITE_XYZ)
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    lab = np.empty_like(f)
    np.multiply(fy, 116.0, out=lab[..., 0])
    lab[..., 0] -= 16.0
    np.subtract(fx, fy, out=lab[..., 1])
    lab[..., 1] *= 500.0
    np.subtract(fy, fz, out=lab[..., 2])
    lab[..., 2] *= 200.0
    return lab


def _lab_to_xyz(lab: np.ndarray) -> np.ndarray:
    fy = (lab[..., 0] + 16.0) / 116.0
    f = np.stack([fy + lab[..., 1] / 500.0, fy, fy - lab[..., 2] / 200.0], axis=-1)
    return _f_inv(f) * D65_WHITE_XYZ  # for Y this is ((L*+16)/116)**3 above L* = 8 and L*/kappa below


def xyz_to_lab(xyz) -> np.ndarray:
    """CIE XYZ ``(..., 3)`` (Y = 1 for white; domain >= 0) -> CIELAB ``(..., 3)`` relative to D65 (2-degree):
    L* 0..100 for Y in 0..1, a* and b* roughly -128..128.

    >>> xyz_to_lab(D65_WHITE_XYZ).round(6).tolist()
    [100.0, 0.0, 0.0]
    """
    return _xyz_to_lab(_array3(xyz, "xyz_to_lab"))


def lab_to_xyz(lab) -> np.ndarray:
    """CIELAB ``(..., 3)`` (D65, L* 0..100) -> CIE XYZ ``(..., 3)`` with Y = 1 for white."""
    return _lab_to_xyz(_array3(lab, "lab_to_xyz"))


def linear_srgb_to_lab(rgb) -> np.ndarray:
    """Linear sRGB ``(..., 3)`` (domain 0..1) -> CIELAB ``(..., 3)`` (D65; L* 0..100).

    >>> linear_srgb_to_lab([0.18, 0.18, 0.18]).round(2).tolist()  # photographic mid-grey
    [49.5, 0.0, 0.0]
    """
    return _xyz_to_lab(_array3(rgb, "linear_srgb_to_lab") @ SRGB_TO_XYZ.T)


def lab_to_linear_srgb(lab) -> np.ndarray:
    """CIELAB ``(..., 3)`` (D65) -> linear sRGB ``(..., 3)``, not clipped: a colour outside the sRGB gamut gives
    components outside 0..1, which callers must check (see :func:`stimuli.colour.tints.apply_tint`)."""
    return _lab_to_xyz(_array3(lab, "lab_to_linear_srgb")) @ XYZ_TO_SRGB.T


def delta_e_2000(lab1, lab2) -> np.ndarray:
    """CIEDE2000 colour difference (CIE 142-2001; Sharma, Wu & Dalal 2005 implementation notes, kL = kC = kH = 1)
    between CIELAB arrays of broadcastable shapes ``(..., 3)`` -> ``(...)`` float64, >= 0.

    Plain numpy, written from the formulas of Sharma et al. (their equations 2-22). Where a chroma is zero
    their special cases (hue difference 0, mean hue the sum of the two hues) need no branch here: the hue term
    is then 0 (it carries the factor sqrt(C1' C2')), whatever the hue angles. The tests hold it to
    colour-science's ``delta_E(method="CIE 2000")`` within 1e-12 on Sharma's table and on random pairs; it is
    written here because the region measurement of every tinted frame needs a dozen differences, and
    colour-science's general entry point costs several times as much per call.

    >>> float(delta_e_2000([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485]).round(4))  # Sharma et al. pair 1
    2.0425
    """
    a, b = _array3(lab1, "delta_e_2000"), _array3(lab2, "delta_e_2000")
    l1, a1, b1 = a[..., 0], a[..., 1], a[..., 2]
    l2, a2, b2 = b[..., 0], b[..., 1], b[..., 2]
    c_mean7 = ((np.hypot(a1, b1) + np.hypot(a2, b2)) / 2.0) ** 7
    g = 0.5 * (1.0 - np.sqrt(c_mean7 / (c_mean7 + 25.0 ** 7)))
    a1p, a2p = (1.0 + g) * a1, (1.0 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    # hue angles in degrees, 0..360 (0 where the chroma is 0: atan2(0, 0) is 0)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360.0
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360.0
    dh = h2p - h1p
    dh = np.where(dh > 180.0, dh - 360.0, np.where(dh < -180.0, dh + 360.0, dh))
    d_lp, d_cp = l2 - l1, c2p - c1p
    d_hp = 2.0 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh / 2.0))
    l_mean, c_mean = (l1 + l2) / 2.0, (c1p + c2p) / 2.0
    h_sum = h1p + h2p
    h_mean = np.where(np.abs(h1p - h2p) <= 180.0, h_sum / 2.0,
                      np.where(h_sum < 360.0, (h_sum + 360.0) / 2.0, (h_sum - 360.0) / 2.0))
    t = (1.0 - 0.17 * np.cos(np.radians(h_mean - 30.0)) + 0.24 * np.cos(np.radians(2.0 * h_mean))
         + 0.32 * np.cos(np.radians(3.0 * h_mean + 6.0)) - 0.20 * np.cos(np.radians(4.0 * h_mean - 63.0)))
    d_theta = 30.0 * np.exp(-(((h_mean - 275.0) / 25.0) ** 2))
    c_mean7p = c_mean ** 7
    r_c = 2.0 * np.sqrt(c_mean7p / (c_mean7p + 25.0 ** 7))
    l50 = (l_mean - 50.0) ** 2
    s_l = 1.0 + 0.015 * l50 / np.sqrt(20.0 + l50)
    s_c = 1.0 + 0.045 * c_mean
    s_h = 1.0 + 0.015 * c_mean * t
    r_t = -np.sin(np.radians(2.0 * d_theta)) * r_c
    tl, tc, th = d_lp / s_l, d_cp / s_c, d_hp / s_h
    return np.sqrt(tl * tl + tc * tc + th * th + r_t * tc * th)


def ita_degrees(lab) -> np.ndarray:
    """Individual Typology Angle in degrees from CIELAB ``(..., 3)`` -> ``(...)``, range -90..90 for b* > 0.

    ITA = atan2(L* - 50, b*) * 180 / pi. The dermatology literature writes ``atan((L* - 50) / b*)``, which is
    the same angle for b* > 0 (every skin colour has b* > 0); ``atan2`` is also defined at b* = 0 (+-90 deg)
    and for b* < 0, where it leaves the -90..90 range and no longer describes skin.

    >>> float(ita_degrees([60.0, 10.0, 10.0]))
    45.0
    """
    lab = _array3(lab, "ita_degrees")
    return np.degrees(np.arctan2(lab[..., 0] - 50.0, lab[..., 2]))


def ita_category(ita):
    """The skin-colour category of an ITA in degrees: a ``str`` for a scalar, an array of ``str`` otherwise.

    Categories (Del Bino et al. 2006): "very light" > 55, "light" 41 < ITA <= 55, "intermediate" 28 < ITA <= 41,
    "tan" 10 < ITA <= 28, "brown" -30 < ITA <= 10, "dark" <= -30.

    >>> ita_category(55.0), ita_category(55.01), ita_category(-30.0)
    ('light', 'very light', 'dark')
    """
    arr = np.asarray(ita)
    if arr.dtype.kind not in "fiu":
        raise ColourError(f"ita_category: expected real numbers, got an array of dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if np.isnan(arr).any():
        raise ColourError(f"ita_category: input holds {int(np.isnan(arr).sum())} NaN value(s)")
    names = np.array([name for name, _ in ITA_CATEGORIES], dtype=object)
    bounds = np.array([lo for _, lo in ITA_CATEGORIES])
    above = arr[..., None] > bounds
    # the first category whose (exclusive) lower bound lies below the value; -inf itself is "dark"
    index = np.where(above.any(axis=-1), np.argmax(above, axis=-1), len(bounds) - 1)
    out = names[index]
    return str(out) if isinstance(out, str) else out.astype(str)
