"""Small vectorised building blocks shared by the tables: safe division, intervals, the participant bootstrap.

Private: the public tables say in their docstrings which of these they use.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator, Sequence

import numpy as np
from scipy import stats

from .errors import AnalysisError

__all__ = ["choose", "holm", "divide", "wilson", "t_interval", "percentile_interval", "rng_for", "resample_sums",
           "participant_weights"]


def divide(a, b) -> np.ndarray:
    """``a / b`` elementwise, NaN where ``b == 0`` (no warning, nothing computed there)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a, b = np.broadcast_arrays(a, b)
    out = np.full(a.shape, np.nan)
    np.divide(a, b, out=out, where=b != 0)
    return out


def wilson(count, n, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Wilson (1927) score interval of the proportion ``count / n`` (statsmodels ``proportion_confint``,
    ``method="wilson"``); NaN where ``n == 0``."""
    from statsmodels.stats.proportion import proportion_confint  # statsmodels is heavy to import: loaded on first use

    count = np.asarray(count, dtype=float)
    n = np.asarray(n, dtype=float)
    lo = np.full(count.shape, np.nan)
    hi = np.full(count.shape, np.nan)
    ok = n > 0
    if ok.any():
        lo[ok], hi[ok] = proportion_confint(count[ok], n[ok], alpha=alpha, method="wilson")
    return lo, hi


def t_interval(mean, sd, n, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """``mean -/+ t(1 - alpha/2, n - 1) * sd / sqrt(n)``; NaN where ``n < 2``."""
    mean, sd, n = (np.asarray(v, dtype=float) for v in (mean, sd, n))
    half = np.full(np.broadcast(mean, sd, n).shape, np.nan)
    ok = n >= 2
    if np.any(ok):
        q = stats.t.ppf(1 - alpha / 2, np.where(ok, n - 1, 1))
        half = np.where(ok, q * sd / np.sqrt(np.where(ok, n, 1)), np.nan)
    return mean - half, mean + half


def percentile_interval(boot: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Percentile bootstrap interval over axis 0 of ``boot`` (replicates x cells), ignoring NaN replicates.

    Returns ``(low, high, n_valid)``; NaN where a cell has fewer than 2 valid replicates.
    """
    boot = np.asarray(boot, dtype=float)
    if boot.ndim == 1:
        boot = boot[:, None]
    valid = np.isfinite(boot)
    n_valid = valid.sum(0)
    lo = np.full(boot.shape[1:], np.nan)
    hi = np.full(boot.shape[1:], np.nan)
    full = n_valid == boot.shape[0]
    if full.any():  # the common case, in one call
        q = np.quantile(boot[:, full], [alpha / 2, 1 - alpha / 2], axis=0)
        lo[full], hi[full] = q[0], q[1]
    for j in np.flatnonzero(~full & (n_valid >= 2)):
        q = np.quantile(boot[valid[:, j], j], [alpha / 2, 1 - alpha / 2])
        lo[j], hi[j] = q[0], q[1]
    return lo, hi, n_valid


def rng_for(seed: "int | None", name: str) -> np.random.Generator:
    """A generator for one table: its own stream from ``seed`` and the table's name (so two tables asked
    for with the same seed do not share resamples, and each is reproducible on its own)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


def participant_weights(n_participants: int, n_boot: int, rng: np.random.Generator,
                        max_cells: int = 4_000_000) -> Iterator[np.ndarray]:
    """Chunks of the participant bootstrap: ``(b, P)`` float arrays, row r holding how often each of the
    ``P`` participants was drawn (with replacement, ``P`` draws) in resample r; ``n_boot`` rows in all."""
    p = int(n_participants)
    chunk = max(1, max_cells // max(p, 1))
    for start in range(0, n_boot, chunk):
        b = min(chunk, n_boot - start)
        idx = rng.integers(0, p, size=(b, p)) + (np.arange(b) * p)[:, None]
        yield np.bincount(idx.ravel(), minlength=b * p).reshape(b, p).astype(float)


def resample_sums(arrays: Sequence[np.ndarray], n_boot: int, rng: np.random.Generator) -> list[np.ndarray]:
    """For per-participant arrays ``(P, ...)``, their sums over the participants of each bootstrap resample:
    one ``(n_boot, ...)`` array per input, all from the same resamples (a matrix product per chunk)."""
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    p = arrays[0].shape[0]
    flat = np.concatenate([a.reshape(p, -1) for a in arrays], axis=1)
    out = np.empty((n_boot, flat.shape[1]))
    row = 0
    for w in participant_weights(p, n_boot, rng):
        out[row:row + w.shape[0]] = w @ flat
        row += w.shape[0]
    parts, start = [], 0
    for a in arrays:
        size = int(np.prod(a.shape[1:], dtype=int))
        parts.append(out[:, start:start + size].reshape((n_boot,) + a.shape[1:]))
        start += size
    return parts


def holm(p: np.ndarray) -> np.ndarray:
    """Holm (1979) step-down adjusted p values of the finite entries of ``p`` (statsmodels
    ``multipletests(method="holm")``); NaN stays NaN and is not part of the family."""
    from statsmodels.stats.multitest import multipletests  # statsmodels is heavy to import: loaded on first use

    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method="holm")[1]
    return out


def choose(kind: str, name: str, valid: Sequence[str]) -> str:
    """``name`` if (case-insensitively) one of ``valid``, else :class:`AnalysisError` listing them."""
    low = str(name).lower()
    for v in valid:
        if v.lower() == low:
            return v
    raise AnalysisError(f"unknown {kind} {name!r}; valid values: {', '.join(valid)}")
