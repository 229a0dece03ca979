"""The domain control map of Alkawaz et al. (2015), Algorithm 1.

A square control domain [-1, 1]^2 holds the neutral face N at (0, 0) and four poles, each the absolute
(maximum) expression built from its AU recipe: E1 at +y, E2 at -y, E3 at +x, E4 at -x (defaults: E1 happy,
E2 anger, E3 sad, E4 fear, as in the paper). For a cursor (x, y), step 6 of the algorithm sets

    x >= 0: wE3 = x, wE4 = 0        x <= 0: wE3 = 0, wE4 = |x|
    y >= 0: wE1 = y, wE2 = 0        y <= 0: wE1 = 0, wE2 = |y|

and steps 7-9 move the neutral values toward the (at most two) expressions with positive weight by Eq. 1.
With two active poles we take the delta form of Eq. 1, V = N + wA (EA - N) + wB (EB - N): on an axis it is
exactly Eq. 1 between the pole and N, and it is the only reading that keeps the map continuous across the
axes (the paper's text does not say how the two are combined).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DomainMap", "DEFAULT_POLES", "map_weights", "grid"]

# pole order: E1 (+y), E2 (-y), E3 (+x), E4 (-x)
DEFAULT_POLES = ("happiness", "anger", "sadness", "fear")


def map_weights(x: float, y: float) -> tuple[float, float, float, float]:
    """Algorithm 1 step 6: the weights (wE1, wE2, wE3, wE4) of the four poles for a cursor (x, y).

    Parameters
    ----------
    x, y : float
        The cursor, each in [-1, 1] (the control domain).

    Returns
    -------
    tuple of float
        ``(wE1, wE2, wE3, wE4)``, each in [0, 1]; at most two are non-zero.

    Raises
    ------
    ValueError
        ``x`` or ``y`` is not finite or lies outside [-1, 1] (the message names the coordinate).
    """
    for name, c in (("x", x), ("y", y)):
        if not np.isfinite(c) or not -1.0 <= c <= 1.0:
            raise ValueError(f"domain-map {name} must lie in [-1, 1], got {c}")
    w3, w4 = (x, 0.0) if x >= 0 else (0.0, abs(x))
    w1, w2 = (y, 0.0) if y >= 0 else (0.0, abs(y))
    return float(w1), float(w2), float(w3), float(w4)


def grid(n: int) -> np.ndarray:
    """An ``(n*n, 2)`` grid of cursor points spanning the control domain (n >= 2), row-major in y then x.

    Parameters
    ----------
    n : int
        Points per axis, at least 2; both axes run from -1 to 1 inclusive.

    Returns
    -------
    numpy.ndarray
        ``(n*n, 2) float64`` columns (x, y); y is constant over each run of n rows.

    Raises
    ------
    ValueError
        ``n`` is less than 2.
    """
    if n < 2:
        raise ValueError(f"grid size must be at least 2, got {n}")
    c = np.linspace(-1.0, 1.0, n)
    yy, xx = np.meshgrid(c, c, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel()])


@dataclass(frozen=True)
class DomainMap:
    """Algorithm 1 over shape weights.

    ``pole_weights`` is a ``(4, K) float32`` array: the shape weights of the absolute expressions at E1..E4
    (in the order of :data:`DEFAULT_POLES`). Because blending is linear in the shape weights, the face at a
    cursor is ``blend(rig, map.shape_weights(x, y))``. :func:`stimuli.domain_map` builds one for a rig.

    Parameters
    ----------
    poles : tuple of str
        The four pole expressions, E1 (+y), E2 (-y), E3 (+x), E4 (-x).
    pole_weights : numpy.ndarray
        ``(4, K) float32`` shape weights of the four poles, rows in the order of ``poles``.
    """

    poles: tuple[str, str, str, str]
    pole_weights: np.ndarray

    def expression_weights(self, x: float, y: float) -> dict[str, float]:
        """The weight of each pole expression at (x, y) (zeros included).

        Parameters
        ----------
        x, y : float
            The cursor, each in [-1, 1].

        Returns
        -------
        dict of str to float
            Pole name to its weight in [0, 1] (:func:`map_weights`), all four poles.

        Raises
        ------
        ValueError
            ``x`` or ``y`` outside [-1, 1] or not finite.
        """
        return dict(zip(self.poles, map_weights(x, y)))

    def shape_weights(self, x: float, y: float) -> np.ndarray:
        """``(K,) float32`` shape weights of the face at (x, y).

        Parameters
        ----------
        x, y : float
            The cursor, each in [-1, 1].

        Returns
        -------
        numpy.ndarray
            ``(K,) float32``, the pole weights of :func:`map_weights` applied to ``pole_weights``.

        Raises
        ------
        ValueError
            ``x`` or ``y`` outside [-1, 1] or not finite.
        """
        w = np.asarray(map_weights(x, y), np.float32)
        return w @ self.pole_weights

    def shape_weights_grid(self, points: np.ndarray) -> np.ndarray:
        """``(P, K) float32`` shape weights for ``(P, 2)`` cursor points (a batch for :func:`blend_batch`).

        Parameters
        ----------
        points : array_like
            ``(P, 2)`` cursor points (x, y), each coordinate in [-1, 1] (for instance :func:`grid`).

        Returns
        -------
        numpy.ndarray
            ``(P, K) float32``, row p the :meth:`shape_weights` of ``points[p]``.

        Raises
        ------
        ValueError
            A coordinate outside [-1, 1] or not finite.
        """
        w = np.array([map_weights(float(x), float(y)) for x, y in np.asarray(points)], np.float32)
        return w @ self.pole_weights
