"""The surface colours the renderer draws with: :class:`Appearance`, a plain value.

Which albedos make a requested skin colour *seen* is decided above the renderer
(:mod:`stimuli.picture.look` calibrates them); the renderer only draws what it is given.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["Appearance", "SURFACES"]

#: The surfaces with an albedo, in the order of :class:`Appearance`'s fields.
SURFACES = ("skin", "lip", "brow", "iris", "lid", "sclera")

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class Appearance:
    """Surface albedos in linear sRGB (each channel 0..1) and the skin grain's strength.

    Parameters
    ----------
    skin, lip, brow, iris, sclera : (3,) floats in 0..1
        Albedos of the skin, the lips' vermilion, brow hair, the iris and the sclera.
    lid : (3,) floats in 0..1, optional
        The upper eyelids' skin; default the skin's albedo.
    grain : float in 0..4
        Strength of the skin grain (pores and fine normal variation; 0 = smooth, 1 = default).

    The defaults are an uncalibrated light-to-intermediate skin: a neutral starting point that the picture
    layer replaces with calibrated colours (:func:`stimuli.picture.look.resolve_look`).

    Raises
    ------
    ValueError
        A colour that is not three numbers in 0..1, or a grain outside 0..4.
    """

    skin: Colour = (0.52, 0.33, 0.25)
    lip: Colour = (0.42, 0.16, 0.14)
    brow: Colour = (0.035, 0.022, 0.015)
    iris: Colour = (0.16, 0.085, 0.04)
    lid: Colour | None = None
    sclera: Colour = (0.78, 0.74, 0.70)
    grain: float = 1.0

    def __post_init__(self) -> None:
        if self.lid is None:
            object.__setattr__(self, "lid", self.skin)
        for name in SURFACES:
            value = getattr(self, name)
            c = tuple(float(x) for x in value)
            if len(c) != 3 or not all(0.0 <= x <= 1.0 for x in c):
                raise ValueError(f"appearance {name} must be 3 linear sRGB values in 0..1, got {value!r}")
            object.__setattr__(self, name, c)
        if not 0.0 <= float(self.grain) <= 4.0:
            raise ValueError(f"appearance grain must lie in 0..4, got {self.grain!r}")
        object.__setattr__(self, "grain", float(self.grain))

    def as_dict(self) -> dict:
        """``{surface: (r, g, b), ..., "grain": g}``."""
        return asdict(self)
