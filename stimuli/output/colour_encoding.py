"""Linear light to stored code values: the sRGB transfer curve (IEC 61966-2-1:1999) and the output encodings.

The renderer works in linear light; this module is the one place where colour is encoded, once, at output.

    V = 12.92 L                      for L <= 0.0031308
    V = 1.055 L ** (1 / 2.4) - 0.055 otherwise

with the inverse breakpoint at V = 0.04045. ``L`` and ``V`` are both in the domain 0..1 (values outside it
are clipped; NaN is refused).

Integer encodings are *correctly rounded*: the code for a float32 value ``x`` is
``round(V(x) * (2**bits - 1))`` evaluated in float64, the value colour-science gives. To reach that at
speed, ``encode`` counts the code-value thresholds at or below ``x`` with two look-up tables (a base code
per bucket and the one threshold a bucket can hold), built once from the inverse curve in float64, and
works through the frame in cache-sized chunks. That is exact by construction, where the same formula in
float32 misrounds about 1 value in 10**5 at 8 bits and 3 in 10**3 at 16 bits.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["linear_to_srgb", "srgb_to_linear", "encode", "ENCODINGS"]

#: The encodings :func:`encode` knows: sRGB 8- and 16-bit integer code values, linear float32 and half.
ENCODINGS: tuple[str, ...] = ("uint8", "uint16", "float", "half")

_LINEAR_BREAK = 0.0031308  # IEC 61966-2-1 encoding breakpoint (linear side)
_CODE_BREAK = 0.04045  # decoding breakpoint (encoded side)
_HALF_MAX = 65504.0  # largest finite IEEE half


def _refuse_nan(x: np.ndarray, what: str) -> None:
    # a sum is one cheap pass; only a non-finite sum needs the exact (and rarer) per-element check
    with np.errstate(invalid="ignore"):  # inf + -inf is NaN here, a false alarm the exact check settles
        total = np.add.reduce(x, axis=None, dtype=np.float64) if x.size else 0.0
    if not np.isfinite(total) and np.isnan(x).any():
        n = int(np.count_nonzero(np.isnan(x)))
        raise ValueError(f"{what}: input holds {n} NaN value(s); colour values must be numbers in 0..1")


def _float_array(x, what: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{what}: expected real numbers, got an array of dtype {arr.dtype}")
    return arr.astype(np.float32, copy=False) if arr.dtype != np.float32 else arr


def _encode64(linear: np.ndarray) -> np.ndarray:
    """The sRGB curve in float64 on 0..1 (input already clipped)."""
    return np.where(linear <= _LINEAR_BREAK, 12.92 * linear, 1.055 * np.power(linear, 1.0 / 2.4) - 0.055)


def _decode64(code: np.ndarray) -> np.ndarray:
    """The inverse sRGB curve in float64 on 0..1 (input already clipped)."""
    return np.where(code <= _CODE_BREAK, code / 12.92, np.power((code + 0.055) / 1.055, 2.4))


def linear_to_srgb(x):
    """sRGB-encode linear light: ``(...)`` float, domain 0..1 -> ``(...)`` float32, range 0..1.

    Values outside 0..1 are clipped first; NaN raises :class:`ValueError`.

    >>> round(float(linear_to_srgb(0.003)), 5)  # linear segment: 12.92 * 0.003
    0.03876
    >>> round(float(linear_to_srgb(0.18)), 4)  # photographic mid-grey
    0.4614
    """
    arr = _float_array(x, "linear_to_srgb")
    _refuse_nan(arr, "linear_to_srgb")
    out = _encode64(np.clip(arr, 0.0, 1.0).astype(np.float64)).astype(np.float32)
    return out[()] if out.ndim == 0 else out


def srgb_to_linear(x):
    """Decode sRGB values to linear light: ``(...)`` float, domain 0..1 -> ``(...)`` float32, range 0..1.

    Values outside 0..1 are clipped first; NaN raises :class:`ValueError`.

    >>> round(float(srgb_to_linear(0.04)), 6)  # linear segment: 0.04 / 12.92
    0.003096
    >>> round(float(srgb_to_linear(0.5)), 4)
    0.214
    """
    arr = _float_array(x, "srgb_to_linear")
    _refuse_nan(arr, "srgb_to_linear")
    out = _decode64(np.clip(arr, 0.0, 1.0).astype(np.float64)).astype(np.float32)
    return out[()] if out.ndim == 0 else out


# --------------------------------------------------------------------------------------------- look-up tables


def _thresholds(scale: int) -> np.ndarray:
    """float32 ``t_k``, k = 0..scale-1: for float32 x, ``code(x) > k`` exactly when ``x >= t_k``.

    ``t_k`` is the linear value whose encoding times ``scale`` is ``k + 0.5``, rounded *up* to float32 so that
    a float32 comparison agrees with the float64 one.
    """
    t64 = _decode64((np.arange(scale, dtype=np.float64) + 0.5) / scale)
    t32 = t64.astype(np.float32)
    below = t32.astype(np.float64) < t64
    t32[below] = np.nextafter(t32[below], np.float32(np.inf))
    return t32


@functools.lru_cache(maxsize=None)
def _tables_uint8() -> tuple[np.ndarray, np.ndarray]:
    """Tables indexed by the top 17 bits of the float32 bit pattern (sign, exponent, 8 mantissa bits).

    A bucket then spans 2**-8 of its value, narrower than the gap between two 8-bit thresholds anywhere in
    0..1 (the tightest, near 1, is about 0.9 %), so it holds at most one threshold. Every bit pattern has a
    bucket: negative numbers (sign bit set) give code 0, numbers above 1 and +inf give 255. A bucket with no
    threshold stores NaN, which no comparison passes (so +inf cannot step past the top code).
    """
    shift, scale = 15, 255
    n = 1 << (32 - shift)
    t = _thresholds(scale)
    lo_bits = np.arange(n, dtype=np.uint64) << np.uint64(shift)
    lo = lo_bits.astype(np.uint32).view(np.float32)
    positive = np.arange(n) < (n >> 1)
    finite = positive & np.isfinite(lo)
    base = np.zeros(n, np.int64)
    base[finite] = np.searchsorted(t, lo[finite], side="left")
    base[positive & ~np.isfinite(lo)] = scale  # +inf and NaN patterns; NaN is refused before lookup
    thr = np.full(n, np.nan, np.float32)
    buckets = t.view(np.uint32) >> np.uint32(shift)
    if np.bincount(buckets).max() > 1:  # pragma: no cover - a property of the curve, checked once
        raise AssertionError("uint8 sRGB table: a bucket holds two thresholds")
    thr[buckets] = t
    return base.astype(np.uint8), thr


@functools.lru_cache(maxsize=None)
def _tables_uint16() -> tuple[np.ndarray, np.ndarray]:
    """Tables over 2**20 equal linear buckets of 0..1 (a bucket, 9.5e-7 wide, is narrower than the
    tightest 16-bit threshold gap, 1 / (65535 * 12.92) = 1.18e-6, so it holds at most one threshold).
    """
    n, scale = 1 << 20, 65535
    t = _thresholds(scale)
    lo = (np.arange(n, dtype=np.float64) / n).astype(np.float32)  # exact: n is a power of two
    base = np.searchsorted(t, lo, side="left").astype(np.uint16)
    thr = np.full(n, np.nan, np.float32)
    buckets = np.floor(t.astype(np.float64) * n).astype(np.int64)
    if np.bincount(buckets).max() > 1:  # pragma: no cover - a property of the curve, checked once
        raise AssertionError("uint16 sRGB table: a bucket holds two thresholds")
    thr[buckets] = t
    return base, thr


_CHUNK = 1 << 16  # elements per pass: the temporaries stay in cache and are reused, not page-faulted anew


def _codes(flat: np.ndarray, dtype: str) -> np.ndarray:
    """Correctly rounded sRGB code values for a flat C-contiguous float32 array (NaN already refused)."""
    if dtype == "uint8":
        base, thr = _tables_uint8()
        bits = flat.view(np.uint32)
    else:
        base, thr = _tables_uint16()
        n_buckets = thr.shape[0]
        top = np.float32((n_buckets - 1) / n_buckets)  # last bucket's start: keeps * n exact and in range
        scaled = np.empty(min(_CHUNK, flat.size), np.float32)
    out = np.empty(flat.shape, base.dtype)
    size = min(_CHUNK, flat.size)
    index = np.empty(size, np.intp)
    found = np.empty(size, np.float32)
    above = np.empty(size, np.bool_)
    for start in range(0, flat.size, _CHUNK):
        stop = min(start + _CHUNK, flat.size)
        n = stop - start
        i = index[:n]
        if dtype == "uint8":
            np.right_shift(bits[start:stop], np.uint32(15), out=i)
        else:
            f = scaled[:n]
            np.clip(flat[start:stop], 0.0, top, out=f)
            f *= np.float32(n_buckets)
            i[...] = f  # truncating cast = floor, f >= 0
        np.take(base, i, out=out[start:stop])
        np.take(thr, i, out=found[:n])
        np.less_equal(found[:n], flat[start:stop], out=above[:n])
        out[start:stop] += above[:n]
    return out


def encode(rgba_linear, dtype: str = "uint8") -> np.ndarray:
    """Encode linear-light colour for storage: ``(..., C)`` float, C = 3 (RGB) or 4 (RGBA).

    ``dtype``:

    - ``'uint8'`` / ``'uint16'``: colour channels sRGB-encoded (domain 0..1, clipped) to correctly rounded
      code values 0..255 / 0..65535; alpha (channel 4) stays linear, ``round(a * 255)``, because PNG and TIFF
      store straight (unassociated) alpha as a plain coverage fraction.
    - ``'float'``: linear float32, unchanged (no clipping: EXR and float TIFF keep values above 1).
    - ``'half'``: linear float16; magnitudes above 65504 are clipped to the largest finite half.

    NaN anywhere raises :class:`ValueError`. Returns a new C-contiguous array (for ``'float'`` the input
    itself when it already is C-contiguous float32).

    >>> encode(np.array([[0.0, 0.0031308, 0.5, 1.0]], np.float32), 'uint8').tolist()
    [[0, 10, 188, 255]]
    """
    name = str(dtype).lower()
    if name not in ENCODINGS:
        raise ValueError(f"unknown encoding dtype {dtype!r}; valid values: {', '.join(ENCODINGS)}")
    arr = _float_array(rgba_linear, "encode")
    if arr.ndim < 1 or arr.shape[-1] not in (3, 4):
        raise ValueError(f"encode: expected an (..., 3) RGB or (..., 4) RGBA array, got shape {arr.shape}")
    _refuse_nan(arr, "encode")
    if name == "float":
        return np.ascontiguousarray(arr)
    if name == "half":
        return np.clip(arr, -_HALF_MAX, _HALF_MAX).astype(np.float16)
    arr = np.ascontiguousarray(arr)
    codes = _codes(arr.reshape(-1), name).reshape(arr.shape)
    scale = 255 if name == "uint8" else 65535
    if arr.shape[-1] == 4:  # every channel went through the curve (one contiguous pass is cheaper); redo alpha
        alpha = np.clip(arr[..., 3], 0.0, 1.0) * np.float32(scale)
        codes[..., 3] = np.rint(alpha, out=alpha)
    return codes
