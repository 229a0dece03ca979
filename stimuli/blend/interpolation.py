"""Blend-shape interpolation (Alkawaz et al. 2015, Eq. 1) and per-frame normals.

Eq. 1 of the seed paper interpolates two shapes of the same topology vertex by vertex,
``value = a * value1 + (1 - a) * value2`` with ``0 < a < 1``. With every target stored as a delta from the
neutral face N, a face with weights w_k over K targets T_k is the delta sum

    V = N + sum_k w_k (T_k - N),

which reduces to Eq. 1 for one target (value1 = T, value2 = N, a = w). Weights are dimensionless, 0..1 for
a target at rest..at full strength (callers may pass other values for extrapolation; the FACS layer never
does: it clamps).
"""

from __future__ import annotations

import numpy as np

__all__ = ["interpolate", "blend", "blend_batch", "vertex_normals"]


def interpolate(value1: np.ndarray, value2: np.ndarray, a: float) -> np.ndarray:
    """Eq. 1: ``a * value1 + (1 - a) * value2`` for two same-shaped arrays (a in [0, 1]).

    Parameters
    ----------
    value1, value2 : array_like
        Two arrays of the same shape (for vertices ``(n, 3)``, decimetres), cast to float32.
    a : float
        The weight of ``value1``, in [0, 1].

    Returns
    -------
    numpy.ndarray
        float32, the shape of the inputs.

    Raises
    ------
    ValueError
        ``a`` outside [0, 1], or the two shapes differ.
    """
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"interpolation weight a must lie in [0, 1], got {a}")
    v1, v2 = np.asarray(value1, np.float32), np.asarray(value2, np.float32)
    if v1.shape != v2.shape:
        raise ValueError(f"shapes differ: {v1.shape} and {v2.shape} (Eq. 1 needs the same topology)")
    return np.float32(a) * v1 + np.float32(1.0 - a) * v2


def _weights(rig, weights, batch: bool) -> np.ndarray:
    w = np.asarray(weights, np.float32)
    want = 2 if batch else 1
    if w.ndim != want or w.shape[-1] != rig.n_targets:
        shape = "(B, K)" if batch else "(K,)"
        raise ValueError(f"weights must have shape {shape} with K={rig.n_targets}, got {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError("weights hold NaN or infinite values")
    return w


def blend(rig, weights) -> np.ndarray:
    """Blended vertices ``(n, 3) float32`` for one weight vector ``(K,)`` over ``rig.target_names``.

    Parameters
    ----------
    rig : FaceRig
        The face: neutral vertices and the K target deltas.
    weights : array_like
        ``(K,)`` shape weights in the order of ``rig.target_names``, cast to float32; 0..1 from rest to full
        strength (other finite values extrapolate).

    Returns
    -------
    numpy.ndarray
        ``(n, 3) float32`` vertices in rig units (decimetres), ``N + sum_k w_k (T_k - N)``; a copy of
        ``rig.neutral`` when every weight is zero.

    Raises
    ------
    ValueError
        ``weights`` is not of shape ``(K,)`` for the rig's K, or holds NaN or infinite values.

    >>> from stimuli import FaceRig
    >>> rig = FaceRig.default()
    >>> v = blend(rig, np.zeros(rig.n_targets))
    >>> bool(np.array_equal(v, rig.neutral))
    True
    """
    w = _weights(rig, weights, batch=False)
    nz = np.flatnonzero(w)
    if len(nz) == 0:
        return rig.neutral.copy()
    # only the active targets take part: most faces use a handful of the K shapes
    out = w[nz] @ rig.deltas_flat[nz]
    out += rig.neutral.reshape(-1)
    return out.reshape(-1, 3)


def blend_batch(rig, weights) -> np.ndarray:
    """Blended vertices ``(B, n, 3) float32`` for a batch of weight vectors ``(B, K)``.

    Parameters
    ----------
    rig : FaceRig
        The face: neutral vertices and the K target deltas.
    weights : array_like
        ``(B, K)`` shape weights, one row per face, columns in the order of ``rig.target_names``, cast to
        float32.

    Returns
    -------
    numpy.ndarray
        ``(B, n, 3) float32`` vertices in rig units (decimetres), row b the :func:`blend` of ``weights[b]``.

    Raises
    ------
    ValueError
        ``weights`` is not of shape ``(B, K)`` for the rig's K, or holds NaN or infinite values.
    """
    w = _weights(rig, weights, batch=True)
    out = w @ rig.deltas_flat
    out += rig.neutral.reshape(1, -1)
    return out.reshape(len(w), -1, 3)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3) float32`` of a triangle mesh (recomputed per face).

    A vertex with no area around it gets the normal (0, 0, 1).

    Parameters
    ----------
    vertices : array_like
        ``(n, 3)`` float vertex positions (any unit; cast to float32).
    triangles : array_like
        ``(m, 3)`` int vertex indices, counter-clockwise seen from outside.

    Returns
    -------
    numpy.ndarray
        ``(n, 3) float32`` unit normals, pointing outward.
    """
    v = np.asarray(vertices, np.float32)
    t = np.asarray(triangles)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])  # length = 2 * area
    n = np.zeros_like(v)
    for c in range(3):
        n[:, c] = np.bincount(t.ravel(), weights=np.repeat(fn[:, c], 3), minlength=len(v))
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.tile(np.float32([0, 0, 1]), (len(v), 1)), where=length > 1e-20)
    return n.astype(np.float32)
