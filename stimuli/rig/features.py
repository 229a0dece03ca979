"""Where the brows and lips sit on a rig: the curves of the procedural brow hair and lip red, from its landmarks.

The renderer draws the brows and the red of the lips procedurally in rest-pose space (so they stay on the skin as
it moves); the corrective shape targets (:mod:`stimuli.rig.corrective`) move the skin along the same curves. Both
read them here, so a brow that moves is the brow that is drawn.

All lengths in rest-pose units (the default head's are decimetres); +x is the subject's left, +y up, +z forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BrowShape", "LipShape", "brow_shape", "lip_shape"]


@dataclass(frozen=True)
class BrowShape:
    """One brow (mirrored for the other side) as a curve over ``|x|``.

    Attributes
    ----------
    inner_x, outer_x : float
        ``|x|`` of the brow's head (over the inner eye corner) and of its tail (past the outer corner).
    eye_y : float
        The eye centres' height.
    base : float
        The brow head's height above ``eye_y``.
    arch : float
        The arch's height above the line from head to tail.
    thickness : float
        At the head (the tail tapers to a third of it).
    eye_z : float
        The eye centres' depth; the brow hair is drawn only in front of ``eye_z - 0.1``.
    """

    inner_x: float
    outer_x: float
    eye_y: float
    base: float
    arch: float
    thickness: float
    eye_z: float

    def along(self, x: np.ndarray) -> np.ndarray:
        """Position along the brow, 0 at the head and 1 at the tail, of points at ``x`` (either side)."""
        return (np.abs(x) - self.inner_x) / (self.outer_x - self.inner_x)

    def centre_y(self, u: np.ndarray) -> np.ndarray:
        """The brow's centre line: height at position ``u`` (clamped to the brow's length)."""
        uc = np.clip(u, 0.0, 1.0)
        return self.eye_y + self.base + self.arch * np.sin(np.pi * uc ** 0.75) - 0.03 * uc * uc

    def half_thickness(self, u: np.ndarray) -> np.ndarray:
        """Half the brow's thickness at position ``u``."""
        return self.thickness * (1.0 - 0.67 * np.clip(u, 0.0, 1.0)) * 0.5

    def uniforms(self) -> dict:
        """The renderer's uniforms for the brow hair (``u_brow_l``, ``u_brow_thickness``)."""
        return {"u_brow_l": (self.inner_x, self.outer_x, self.base, self.arch), "u_brow_thickness": self.thickness}


@dataclass(frozen=True)
class LipShape:
    """The red of the lips (the vermilion): a band over the lip seam.

    Attributes
    ----------
    seam_y : float
        The lip seam's height on the midline.
    half_width : float
        Half the mouth's width, corner to corner.
    upper, lower : float
        The red's height above and below the seam on the midline.
    front_z : float
        The lips' front; the red fades behind it.
    """

    seam_y: float
    half_width: float
    upper: float
    lower: float
    front_z: float

    def uniforms(self) -> dict:
        """The renderer's uniforms for the lip red (``u_mouth``, ``u_mouth_z``)."""
        return {"u_mouth": (self.seam_y, self.half_width, self.upper, self.lower), "u_mouth_z": self.front_z}


def brow_shape(landmarks: dict) -> BrowShape:
    """The brows of a rig with the default head's landmarks (``eye_l``): the head over the inner eye corner,
    the tail past the outer corner, the head 0.175 above the eye centre, on the default head's scale."""
    eye = np.asarray(landmarks["eye_l"], float)
    return BrowShape(inner_x=float(eye[0]) * 0.28, outer_x=float(eye[0]) * 1.95, eye_y=float(eye[1]), base=0.175,
                     arch=0.075, thickness=0.085, eye_z=float(eye[2]))


def lip_shape(landmarks: dict) -> LipShape:
    """The lip red of a rig from its ``lip_seam`` (or ``mouth_center``) landmark."""
    seam = np.asarray(landmarks.get("lip_seam", landmarks["mouth_center"]), float)
    return LipShape(seam_y=float(seam[1]), half_width=0.235, upper=0.105, lower=0.10,
                    front_z=float(np.asarray(landmarks["mouth_center"], float)[2]))
