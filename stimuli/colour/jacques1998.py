"""The skin model: melanin and blood -> diffuse reflectance 380-780 nm -> CIELAB and albedo, and back.

Named for S. L. Jacques's "Skin optics" summary (1998), which gives the model's layers and every optical
coefficient but haemoglobin's; the dermis's reflectance is Jensen et al.'s (2001) diffusion formula and the
haemoglobin spectra are Prahl's tabulation.

The model
=========

Skin is a pigmented epidermis over a semi-infinite, scattering dermis that holds the blood:

    R(lambda) = T_epi(lambda)**2 * R_derm(lambda)

* **Epidermis** (thickness ``d = 60 um``): a non-scattering absorbing filter crossed twice (in and out),
  ``T_epi = exp(-mu_a.epi * d)`` with ``mu_a.epi = f_mel * mu_a.mel + (1 - f_mel) * mu_a.base``. The melanosome
  absorption ``mu_a.mel = 6.6e11 * lambda**-3.33 cm^-1`` and the bloodless-skin baseline
  ``mu_a.base = 0.244 + 85.3 * exp(-(lambda - 154) / 66.2) cm^-1`` (lambda in nm) are S. L. Jacques,
  "Skin optics", Oregon Medical Laser Center News, January 1998 (omlc.org/news/jan98/skinoptics.html); the
  60 um epidermal thickness is the one Jacques assumes there.
* **Dermis**: absorption ``mu_a.derm = f_blood * mu_a.blood + (1 - f_blood) * mu_a.base`` with whole blood
  ``mu_a.blood = ln(10) * (S * e_HbO2 + (1 - S) * e_Hb) * c`` where ``e`` are the molar extinction coefficients
  of oxy- and deoxy-haemoglobin tabulated by S. Prahl (OMLC, omlc.org/spectra/hemoglobin/summary.html,
  compiled from W. B. Gratzer and N. Kollias; 2 nm steps, embedded below for 380-780 nm), ``c = 150 g/L /
  64,500 g/mol`` (Prahl's typical whole-blood haemoglobin and the molecular weight he uses for this table), and
  an oxygen saturation ``S = 0.75`` (an assumption: a mix of arterial and venous blood; not a measured value of
  facial skin). Reduced scattering ``mu_s' = 2e5 * lambda**-1.5 + 2e12 * lambda**-4 cm^-1`` (Mie + Rayleigh
  scattering by collagen, Jacques 1998, same page).
* **Dermal reflectance**: the total diffuse reflectance of a semi-infinite medium in the dipole diffusion
  approximation, H. W. Jensen, S. R. Marschner, M. Levoy & P. Hanrahan, "A practical model for subsurface light
  transport", SIGGRAPH 2001:

      R_d = (alpha' / 2) * (1 + exp(-(4/3) A sqrt(3 (1 - alpha')))) * exp(-sqrt(3 (1 - alpha')))

  with ``alpha' = mu_s' / (mu_s' + mu_a)``, ``A = (1 + F_dr) / (1 - F_dr)`` and the diffuse Fresnel
  reflectance ``F_dr = -1.440/eta**2 + 0.710/eta + 0.668 + 0.0636 eta`` (the fit Jensen et al. use), for a
  skin refractive index ``eta = 1.4``. (Integrating the dipole's R_d(r) over the plane gives exactly this
  expression, since the integral of ``z (sigma_tr d + 1) exp(-sigma_tr d) / d**3`` over the plane is
  ``2 pi exp(-sigma_tr z)``.)

The two parameters are the **melanin volume fraction of the epidermis** (``melanin``, 0..0.5) and the
**blood volume fraction of the dermis** (``haemoglobin``, 0..0.2; whole blood at 150 g/L of haemoglobin spread
uniformly through the dermis). Two-layer skin models of this kind are what Donner & Jensen (2006, "A spectral
BSSRDF for shading human skin", EGSR) and Jimenez et al. (2010, "A practical appearance model for dynamic facial
color", ACM TOG 29(6), doi:10.1145/1882261.1866167) build on; this one is the simplest member of the family
(an absorbing epidermis, no epidermal scattering, no carotene or bilirubin).

The spectrum is sampled every 5 nm from 380 to 780 nm (Prahl's 2 nm table linearly interpolated at the odd
5 nm points) and integrated with the CIE 1931 2-degree colour-matching functions under CIE illuminant D65
(colour-science's ``MSDS_CMFS`` and ``SDS_ILLUMINANTS``, method "Integration" on that 5 nm grid), giving XYZ,
then CIELAB (:mod:`stimuli.colour.cielab`) and a linear sRGB albedo.

How close it comes to measured skin
===================================

Monotonic as skin is: more melanin lowers L* and the ITA; more blood raises a* (and lowers L*; only at melanin
above ~0.45 does a* level off, at about 25, for blood above ~0.15). The model spans
the ITA categories from very light (ITA 74 deg at melanin 0.005, blood 0.002) to dark (-62 deg at 0.5, 0.08).
Fitted to measured skin colours it reaches intermediate and brown skins within CIEDE2000 < 1 (Han et al. 2006's
mean, 0.5; the brown facial cluster of the 2009 IADR shade-guide study, 0.7) but it deviates in two places:

* **Light skin is not yellow enough**: with no carotene, bilirubin or epidermal scattering in the model, b* at
  L* > 65 stays at 7-12 where measured light skin has b* 12-18 (the ColorChecker "light skin" patch under D65,
  L* 65.4, a* 14.8, b* 17.5, is fitted only within 4.5).
* **Dark skin is too saturated**: a pure melanin filter over the dermis gives a* 20-27 and b* 20-38 at L* 25-40,
  where measured dark skin has a* ~14-17 and b* ~15 (fit errors 4 for the IADR cluster at L* 37.7, 7 for the
  one at L* 26.7). Real dark skin has melanin throughout a scattering epidermis, which flattens the spectrum;
  the model has neither. The fit then explains a dark skin by little melanin and much blood (L* 37.7, a* 17.2,
  b* 14.7 -> melanin 0.07, blood 0.11): physiologically implausible parameters, so blood tints come out weak
  on dark skins and lips are made slightly darker than a dark skin where measurements find them lighter.

Those deviations matter little where the model is used for *changes* (a haemoglobin tint is the model's change
at the fitted parameters, added to the skin's own CIELAB) and are reported by :func:`fit_skin_parameters` as
the CIEDE2000 it achieved.
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import ColourError
from .cielab import colour_science, delta_e_2000, xyz_to_lab, xyz_to_linear_srgb

__all__ = [
    "WAVELENGTHS",
    "MELANIN_RANGE",
    "HAEMOGLOBIN_RANGE",
    "EPIDERMIS_THICKNESS_CM",
    "HAEMOGLOBIN_G_PER_L",
    "HAEMOGLOBIN_G_PER_MOL",
    "OXYGEN_SATURATION",
    "REFRACTIVE_INDEX",
    "melanin_absorption",
    "baseline_absorption",
    "blood_absorption",
    "dermis_reduced_scattering",
    "jensen2001_total_diffuse_reflectance",
    "reflectance_spectrum",
    "skin_reflectance",
    "skin_xyz",
    "skin_lab",
    "skin_albedo",
    "fit_skin_parameters",
]

#: Sample wavelengths (nm): 380-780 in 5 nm steps, 81 samples.
WAVELENGTHS = np.arange(380.0, 781.0, 5.0)

#: Closed range of the epidermal melanin volume fraction.
MELANIN_RANGE = (0.0, 0.5)
#: Closed range of the dermal blood volume fraction.
HAEMOGLOBIN_RANGE = (0.0, 0.2)

EPIDERMIS_THICKNESS_CM = 0.006  # 60 um, Jacques 1998
HAEMOGLOBIN_G_PER_L = 150.0  # whole blood, Prahl (OMLC)
HAEMOGLOBIN_G_PER_MOL = 64500.0  # gram molecular weight used with the Gratzer/Kollias table, Prahl (OMLC)
OXYGEN_SATURATION = 0.75  # assumption (mixed arterial/venous blood), see the module docstring
REFRACTIVE_INDEX = 1.4  # skin; the value Donner & Jensen (2006) use

# Molar extinction coefficients of haemoglobin in water, cm^-1 / (mol/L), 380-780 nm in 2 nm steps.
# S. Prahl, "Tabulated molar extinction coefficient for hemoglobin in water", OMLC, compiled from
# W. B. Gratzer (Med. Res. Council Labs, London) and N. Kollias (Wellman Laboratories, Boston).
_PRAHL_NM = np.arange(380.0, 781.0, 2.0)
_PRAHL_HBO2 = np.array([
    109564, 116968, 125420, 135132, 148100, 167748, 189740, 212060, 231612, 248404, 266232, 284224, 308716, 354208,
    422320, 466840, 500200, 524280, 521880, 515520, 480360, 431880, 376236, 326032, 283112, 246072, 214120, 165332,
    132820, 119140, 102580, 92780, 81444, 76324, 67044, 62816, 58864, 53552, 49496, 47496, 44480, 41320, 39807.2,
    37073.2, 34870.8, 33209.2, 31620, 30113.6, 28850.8, 27718, 26629.2, 25701.6, 25180.4, 24669.6, 24174.8,
    23684.4, 23086.8, 22457.6, 21850.4, 21260, 20932.8, 20596.4, 20418, 19946, 19996, 20035.2, 20150.4, 20429.2,
    21001.6, 22509.6, 24202.4, 26450.4, 29269.2, 32496.4, 35990, 39956.8, 43876, 46924, 49752, 51712, 53236, 53292,
    52096, 49868, 46660, 43016, 39675.2, 36815.2, 34476.8, 33456, 32613.2, 32620, 33915.6, 36495.2, 40172, 44496,
    49172, 53308, 55540, 54728, 50104, 43304, 34639.6, 26600.4, 19763.2, 14400.8, 10468.4, 7678.8, 5683.6, 4504.4,
    3200, 2664, 2128, 1789.2, 1647.6, 1506, 1364.4, 1222.8, 1110, 1026, 942, 858, 774, 707.6, 658.8, 610, 561.2,
    512.4, 478.8, 460.4, 442, 423.6, 405.2, 390.4, 379.2, 368, 356.8, 345.6, 335.2, 325.6, 319.6, 314, 308.4,
    302.8, 298, 294, 290, 285.6, 282, 279.2, 277.6, 276, 274.4, 272.8, 274.4, 276, 277.6, 279.2, 282, 286, 290,
    294, 298, 302.8, 308.4, 314, 319.6, 325.2, 332, 340, 348, 356, 364, 372.4, 381.2, 390, 398.8, 407.6, 418.8,
    432.4, 446, 459.6, 473.2, 487.6, 502.8, 518, 533.2, 548.4, 562, 574, 586, 598, 610, 622.8, 636.4, 650, 663.6,
    677.2, 689.2, 699.6, 710,
])
_PRAHL_HB = np.array([
    145232, 145232, 148668, 153908, 159544, 167780, 180004, 191540, 202124, 212712, 223296, 236188, 253368, 270548,
    287356, 303956, 321344, 342596, 363848, 385680, 407560, 429880, 461200, 481840, 500840, 528600, 552160, 552160,
    547040, 501560, 413280, 363240, 282724, 237224, 173320, 103292, 62640, 36170, 30698.8, 25886.4, 23388.8,
    20891.2, 19260.8, 18142.4, 17025.6, 16156.4, 15310, 15048.4, 14792.8, 14657.2, 14550, 14881.2, 15212.4,
    15543.6, 15898, 16684, 17469.6, 18255.6, 19041.2, 19891.2, 20862, 21832.8, 22803.6, 23774.4, 24745.2, 25773.6,
    26936.8, 28100, 29263.2, 30426.4, 31589.6, 32851.2, 34397.6, 35944, 37490, 39036.4, 40584, 42088, 43592, 45092,
    46592, 48148, 49708, 51268, 52496, 53412, 54080, 54520, 54540, 54164, 53788, 52276, 50572, 48828, 46948, 45072,
    43340, 41716, 40092, 38467.6, 37020, 35676.4, 34332.8, 32851.6, 31075.2, 28324.4, 25470, 22574.8, 19800,
    17058.4, 14677.2, 13622.4, 12567.6, 11513.2, 10477.6, 9443.6, 8591.2, 7762, 7344.8, 6927.2, 6509.6, 6193.2,
    5906.8, 5620, 5366.8, 5148.8, 4930.8, 4730.8, 4602.4, 4473.6, 4345.2, 4216.8, 4088.4, 3965.08, 3857.6, 3750.12,
    3642.64, 3535.16, 3427.68, 3320.2, 3226.56, 3140.28, 3053.96, 2967.68, 2881.4, 2795.12, 2708.84, 2627.64,
    2554.4, 2481.16, 2407.92, 2334.68, 2261.48, 2188.24, 2115, 2051.96, 2000.48, 1949.04, 1897.56, 1846.08,
    1794.28, 1741, 1687.76, 1634.48, 1583.52, 1540.48, 1497.4, 1454.36, 1411.32, 1368.28, 1325.88, 1285.16,
    1244.44, 1203.68, 1152.8, 1102.2, 1102.2, 1102.2, 1101.76, 1100.48, 1115.88, 1161.64, 1207.4, 1266.04, 1333.24,
    1405.24, 1515.32, 1541.76, 1560.48, 1560.48, 1548.52, 1508.44, 1459.56, 1410.52, 1361.32, 1311.88, 1262.44,
    1213, 1163.56, 1114.8, 1075.44,
])


def melanin_absorption(wavelength_nm) -> np.ndarray:
    """Absorption coefficient of the melanosome interior, cm^-1: ``6.6e11 * lambda**-3.33`` (Jacques 1998).

    ``wavelength_nm``: ``(...)`` nm, domain 380..780 (the fit's range) -> ``(...)`` cm^-1.

    >>> round(float(melanin_absorption(500.0)), 1)
    679.2
    """
    return 6.6e11 * np.asarray(wavelength_nm, np.float64) ** -3.33


def baseline_absorption(wavelength_nm) -> np.ndarray:
    """Absorption of bloodless, melanin-free skin, cm^-1: ``0.244 + 85.3 exp(-(lambda - 154)/66.2)``
    (Jacques 1998). ``(...)`` nm -> ``(...)`` cm^-1."""
    wl = np.asarray(wavelength_nm, np.float64)
    return 0.244 + 85.3 * np.exp(-(wl - 154.0) / 66.2)


def blood_absorption(wavelength_nm, saturation: float = OXYGEN_SATURATION) -> np.ndarray:
    """Absorption of whole blood (150 g/L haemoglobin), cm^-1, from Prahl's extinction table (linear
    interpolation between its 2 nm samples). ``wavelength_nm``: ``(...)`` in 380..780; ``saturation``: oxygen
    saturation 0..1.

    >>> round(float(blood_absorption(550.0, saturation=1.0)), 1)  # ln(10) * 43016 * 150 / 64500
    230.3
    """
    wl = np.asarray(wavelength_nm, np.float64)
    if np.any((wl < _PRAHL_NM[0]) | (wl > _PRAHL_NM[-1])):
        raise ColourError(f"blood_absorption: wavelengths must lie in {_PRAHL_NM[0]:g}..{_PRAHL_NM[-1]:g} nm")
    if not 0.0 <= float(saturation) <= 1.0:
        raise ColourError(f"blood_absorption: saturation must be in 0..1, got {saturation!r}")
    e_oxy = np.interp(wl, _PRAHL_NM, _PRAHL_HBO2)
    e_deoxy = np.interp(wl, _PRAHL_NM, _PRAHL_HB)
    molar = HAEMOGLOBIN_G_PER_L / HAEMOGLOBIN_G_PER_MOL
    return np.log(10.0) * (saturation * e_oxy + (1.0 - saturation) * e_deoxy) * molar


def dermis_reduced_scattering(wavelength_nm) -> np.ndarray:
    """Reduced scattering of dermis, cm^-1: ``2e5 lambda**-1.5 + 2e12 lambda**-4`` (Jacques 1998)."""
    wl = np.asarray(wavelength_nm, np.float64)
    return 2e5 * wl ** -1.5 + 2e12 * wl ** -4


def jensen2001_total_diffuse_reflectance(alpha_prime, eta: float = REFRACTIVE_INDEX) -> np.ndarray:
    """Total diffuse reflectance R_d of a semi-infinite medium (Jensen et al. 2001, dipole approximation).

    ``alpha_prime``: ``(...)`` reduced albedo ``mu_s' / (mu_s' + mu_a)`` in 0..1 -> ``(...)`` in 0..~0.5.

    >>> round(float(jensen2001_total_diffuse_reflectance(1.0)), 6)  # no absorption: alpha'/2 * 2
    1.0
    """
    ap = np.asarray(alpha_prime, np.float64)
    f_dr = -1.440 / eta ** 2 + 0.710 / eta + 0.668 + 0.0636 * eta
    a = (1.0 + f_dr) / (1.0 - f_dr)
    s = np.sqrt(3.0 * (1.0 - ap))
    return 0.5 * ap * (1.0 + np.exp(-(4.0 / 3.0) * a * s)) * np.exp(-s)


@functools.cache
def _optics() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-wavelength constants on :data:`WAVELENGTHS`: melanin, baseline, blood absorption and mu_s'."""
    wl = WAVELENGTHS
    return melanin_absorption(wl), baseline_absorption(wl), blood_absorption(wl), dermis_reduced_scattering(wl)


def _check_parameter(value, name: str, bounds: tuple[float, float], meaning: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise ColourError(f"{name} must be a number in {bounds[0]:g}..{bounds[1]:g} ({meaning}), got {value!r}")
    arr = arr.astype(np.float64, copy=False)
    lo, hi = bounds
    bad = ~np.isfinite(arr) | (arr < lo) | (arr > hi)
    if bad.any():
        shown = arr[bad].ravel()[0]
        raise ColourError(f"{name} must be a number in {lo:g}..{hi:g} ({meaning}), got {shown!r}")
    return arr


def _melanin(value) -> np.ndarray:
    return _check_parameter(value, "melanin", MELANIN_RANGE, "volume fraction of melanosomes in the epidermis")


def _haemoglobin(value) -> np.ndarray:
    return _check_parameter(value, "haemoglobin", HAEMOGLOBIN_RANGE, "volume fraction of blood in the dermis")


def _spectra(melanin: np.ndarray, haemoglobin: np.ndarray) -> np.ndarray:
    """Reflectance ``(..., 81)`` for broadcastable, already validated parameter arrays."""
    mel, base, blood, musp = _optics()
    m = np.asarray(melanin)[..., None]
    h = np.asarray(haemoglobin)[..., None]
    mua_epi = m * mel + (1.0 - m) * base
    mua_derm = h * blood + (1.0 - h) * base
    t_epi = np.exp(-mua_epi * EPIDERMIS_THICKNESS_CM)
    return t_epi * t_epi * jensen2001_total_diffuse_reflectance(musp / (musp + mua_derm))


def reflectance_spectrum(melanin, haemoglobin) -> np.ndarray:
    """Diffuse reflectance on :data:`WAVELENGTHS`: broadcastable ``(...)`` parameters -> ``(..., 81)`` in 0..1.

    ``melanin``: epidermal melanin volume fraction, 0..0.5; ``haemoglobin``: dermal blood volume fraction, 0..0.2.
    """
    return _spectra(_melanin(melanin), _haemoglobin(haemoglobin))


def skin_reflectance(melanin: float, haemoglobin: float):
    """The model's spectral diffuse reflectance as a ``colour.SpectralDistribution`` (380-780 nm, 5 nm, 0..1).

    >>> sd = skin_reflectance(0.05, 0.01)
    >>> sd.shape.start, sd.shape.end, sd.shape.interval
    (380.0, 780.0, 5.0)
    """
    m_arr, h_arr = _melanin(melanin), _haemoglobin(haemoglobin)
    if m_arr.size != 1 or h_arr.size != 1:
        raise ColourError("skin_reflectance takes one melanin and one haemoglobin value; for arrays use "
                          "reflectance_spectrum")
    m, h = float(m_arr.reshape(())), float(h_arr.reshape(()))
    values = _spectra(np.float64(m), np.float64(h))
    colour = colour_science()
    return colour.SpectralDistribution(values, WAVELENGTHS, name=f"skin (melanin {m:g}, haemoglobin {h:g})")


@functools.cache
def _xyz_weights() -> np.ndarray:
    """``(81, 3)`` weights with XYZ (Y = 1 for the perfect diffuser) = reflectance @ weights: colour-science's
    "Integration" tristimulus computation (CIE 1931 2-degree, D65) applied to the unit basis, which is exact
    because the integration is linear in the reflectance."""
    colour = colour_science()
    shape = colour.SpectralShape(float(WAVELENGTHS[0]), float(WAVELENGTHS[-1]), 5.0)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    illuminant = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    from colour.colorimetry import sd_to_XYZ_integration  # colour-science, loaded on first use (above)

    basis = np.eye(WAVELENGTHS.size)
    return np.asarray(sd_to_XYZ_integration(basis, cmfs, illuminant, shape=shape), np.float64) / 100.0


def _lab_of(melanin: np.ndarray, haemoglobin: np.ndarray) -> np.ndarray:
    return xyz_to_lab(_spectra(melanin, haemoglobin) @ _xyz_weights())


def skin_xyz(melanin, haemoglobin) -> np.ndarray:
    """CIE XYZ (D65, 2-degree; Y = 1 for the perfect diffuser) of the model skin: ``(...)`` -> ``(..., 3)``."""
    return reflectance_spectrum(melanin, haemoglobin) @ _xyz_weights()


def skin_lab(melanin, haemoglobin) -> np.ndarray:
    """CIELAB (D65, 2-degree) of the model skin: ``(...)`` parameters -> ``(..., 3)``, L* 0..100.

    >>> lab = skin_lab(0.05, 0.01)
    >>> bool(lab[0] > 55 and lab[1] > 5 and lab[2] > 10)
    True
    """
    return xyz_to_lab(skin_xyz(melanin, haemoglobin))


def skin_albedo(melanin, haemoglobin) -> np.ndarray:
    """Linear sRGB albedo of the model skin: ``(...)`` parameters -> ``(..., 3)`` in 0..1.

    The model's colours lie inside the sRGB gamut except the darkest, most saturated corner (melanin above
    ~0.39, where the blue component falls to -0.002); components are clipped to 0..1 (a change of at most
    0.002, checked by the tests).
    """
    return np.clip(xyz_to_linear_srgb(skin_xyz(melanin, haemoglobin)), 0.0, 1.0)


# --- fitting ---------------------------------------------------------------------------------------------------

@functools.cache
def _fit_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coarse search grid: melanin in 0.005 steps, blood on a square-root scale (denser near 0)."""
    m = np.linspace(MELANIN_RANGE[0], MELANIN_RANGE[1], 101)
    h = HAEMOGLOBIN_RANGE[1] * np.linspace(0.0, 1.0, 81) ** 2
    mm, hh = np.meshgrid(m, h, indexing="ij")
    return mm.ravel(), hh.ravel(), _lab_of(mm.ravel(), hh.ravel())


def fit_skin_parameters(lab) -> tuple[float, float, float]:
    """The model parameters whose colour is nearest a CIELAB target: ``(3,)`` -> ``(melanin, haemoglobin,
    delta_e)``, with ``delta_e`` the CIEDE2000 between the target and the fitted model colour.

    Minimises CIEDE2000 over the closed parameter box: a grid search (101 x 81 points), then a pattern search
    that halves its step around the best point down to 1e-7. ``delta_e`` tells how well the model can make the
    target: below ~1 the colour is reproduced, several units means a colour the model cannot make (see the
    module docstring for where that happens).

    >>> m, h, de = fit_skin_parameters(skin_lab(0.08, 0.02))
    >>> round(m, 3), round(h, 3), de < 0.01
    (0.08, 0.02, True)
    """
    target = np.asarray(lab, dtype=np.float64)
    if target.shape != (3,):
        raise ColourError(f"fit_skin_parameters: expected one CIELAB colour of shape (3,), got shape {target.shape}")
    if not np.isfinite(target).all():
        raise ColourError(f"fit_skin_parameters: the target {target.tolist()} holds NaN or infinite values")
    grid_m, grid_h, grid_lab = _fit_grid()
    de = delta_e_2000(grid_lab, target)
    i = int(np.argmin(de))
    best = np.array([grid_m[i], grid_h[i]])
    best_de = float(de[i])
    lo = np.array([MELANIN_RANGE[0], HAEMOGLOBIN_RANGE[0]])
    hi = np.array([MELANIN_RANGE[1], HAEMOGLOBIN_RANGE[1]])
    step = np.array([0.005, 0.005])
    offsets = np.array([[dx, dy] for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy], dtype=np.float64)
    while step.max() > 1e-7:
        candidates = np.clip(best + offsets * step, lo, hi)
        de = delta_e_2000(_lab_of(candidates[:, 0], candidates[:, 1]), target)
        j = int(np.argmin(de))
        if de[j] < best_de - 1e-12:
            best, best_de = candidates[j], float(de[j])
        else:
            step = step / 2.0
    return float(best[0]), float(best[1]), best_de
