"""The baked expression-wrinkle maps of a rig: :class:`WrinkleMaps` and :func:`wrinkle_maps_for`.

``data/wrinkle_maps.npz`` is made by :mod:`stimuli.rig.build_wrinkles` from the default head and the folds of
``stimuli/facs/data/wrinkles.toml``. The maps live in the hm08 UV layout, so they serve the default head and
every identity made from it (same triangles and UVs, another neutral shape); a rig of another topology (an
imported one) has none and is drawn without wrinkles.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RigError
from ..facs.wrinkles import N_CHANNELS, WrinkleSet, combine_weights, load_wrinkles
from .asset_file import read_arrays
from .facerig import DEFAULT_RIG_PATH, FaceRig

__all__ = ["WrinkleMaps", "wrinkle_maps_for", "WRINKLE_MAPS_PATH", "REBUILD_COMMAND"]

WRINKLE_MAPS_PATH = DEFAULT_RIG_PATH.with_name("wrinkle_maps.npz")
REBUILD_COMMAND = "python -m stimuli.rig.build_wrinkles"


@dataclass(frozen=True, eq=False)
class WrinkleMaps:
    """Height maps of the folds in a crop of the UV atlas, and which fold each vertex carries per channel.

    Attributes
    ----------
    heights : (H, W, 4) uint8
        Row 0 at ``uv_origin``'s v; 128 = flat; ``(value - 128) / 127 * channel_scale`` = outward height in rig
        units at full weight.
    uv_origin : (2,) float
        UV of the crop's corner (texel (0, 0)'s outer corner).
    texels_per_uv : int
    channel_scale : (4,) float32
        Rig units per full code of each channel.
    geometry_names : tuple of str
        The folds with marks of their own (:attr:`stimuli.facs.wrinkles.WrinkleSet.geometries`).
    geometry_channel : (k,) int
    owners : (n, 4) uint8
        Per rig vertex and channel: 1 + the index into ``geometry_names`` of the fold whose marks reach it, or 0.
    provenance : dict
    """

    heights: np.ndarray
    uv_origin: np.ndarray
    texels_per_uv: int
    channel_scale: np.ndarray
    geometry_names: tuple
    geometry_channel: np.ndarray
    owners: np.ndarray
    provenance: dict = field(repr=False)
    source: str = "?"

    @classmethod
    def load(cls, path: "str | Path" = WRINKLE_MAPS_PATH) -> "WrinkleMaps":
        """Read and check a maps file; raises :class:`~stimuli.errors.RigError` naming the array at fault."""
        path = Path(path)
        a = read_arrays(path, "wrinkle maps", missing=f"not found (build them with {REBUILD_COMMAND})",
                        need=("heights", "uv_origin", "texels_per_uv", "channel_scale", "geometry_names",
                              "geometry_channel", "owners", "provenance_json"))
        h = a["heights"]
        if h.dtype != np.uint8 or h.ndim != 3 or h.shape[2] != N_CHANNELS:
            raise RigError(f"{path}: array 'heights' must be (H, W, {N_CHANNELS}) uint8, got {h.shape} {h.dtype}")
        names = tuple(str(s) for s in a["geometry_names"])
        if a["geometry_channel"].shape != (len(names),) or a["owners"].ndim != 2 or a["owners"].shape[1] != N_CHANNELS:
            raise RigError(f"{path}: arrays 'geometry_channel' and 'owners' do not match 'geometry_names'")
        if a["owners"].max(initial=0) > len(names):
            raise RigError(f"{path}: array 'owners' names fold {int(a['owners'].max())}, there are {len(names)}")
        return cls(h, a["uv_origin"].astype(np.float64), int(a["texels_per_uv"]),
                   a["channel_scale"].astype(np.float32), names, a["geometry_channel"].astype(np.int64),
                   a["owners"].astype(np.uint8), json.loads(str(a["provenance_json"])), str(path))

    @property
    def version(self) -> str:
        """The hash of the fold geometry baked into these maps (recorded with every picture)."""
        return str(self.provenance.get("geometry_sha256", "?"))[:16]

    def check_current(self, folds: WrinkleSet) -> None:
        """Raise :class:`~stimuli.errors.RigError` when ``folds``' geometry is not what was baked."""
        if self.provenance.get("geometry_sha256") != folds.geometry_hash() or \
                self.geometry_names != folds.geometries:
            raise RigError(f"{self.source}: baked from other fold geometry than {folds.origin} "
                           f"(rebuild with {REBUILD_COMMAND})")

    def crop(self) -> tuple[float, float, float, float]:
        """``(u0, v0, su, sv)``: texture coordinate = (uv - (u0, v0)) * (su, sv)."""
        h, w = self.heights.shape[:2]
        t = float(self.texels_per_uv)
        return float(self.uv_origin[0]), float(self.uv_origin[1]), t / w, t / h

    def vertex_weights(self, weights: dict, folds: WrinkleSet) -> tuple[np.ndarray, np.ndarray]:
        """Per geometry fold, its ``(left, right)`` weight times its channel's scale: two ``(k + 1,)``
        float32 arrays (entry 0 is the "no fold" owner, always 0), from fold weights ``{name: (L, R)}``
        (folds drawn with another's marks combine with it, :func:`~stimuli.facs.wrinkles.combine_weights`)."""
        left = np.zeros(len(self.geometry_names) + 1, np.float32)
        right = np.zeros_like(left)
        for k, name in enumerate(self.geometry_names):
            users = [n for n, f in folds.folds.items() if f.geometry == name]
            lw = combine_weights(weights.get(n, (0.0, 0.0))[0] for n in users)
            rw = combine_weights(weights.get(n, (0.0, 0.0))[1] for n in users)
            s = float(self.channel_scale[self.geometry_channel[k]])
            left[k + 1], right[k + 1] = lw * s, rw * s
        return left, right


_CACHE: dict[str, WrinkleMaps] = {}


def wrinkle_maps_for(rig: FaceRig) -> "WrinkleMaps | None":
    """The maps that fit ``rig``: the packaged ones for the default head and the identities built on it, None
    for any other rig (it is drawn without wrinkles).

    Raises
    ------
    stimuli.errors.RigError
        The packaged maps are unreadable, or were baked from other fold geometry than the packaged
        ``wrinkles.toml`` (a stale bake: rebuild them).
    """
    key = str(WRINKLE_MAPS_PATH)
    if key not in _CACHE:
        maps = WrinkleMaps.load(WRINKLE_MAPS_PATH)
        maps.check_current(load_wrinkles())
        maps.heights.setflags(write=False)
        _CACHE[key] = maps
    maps = _CACHE[key]
    baked_for = maps.provenance.get("rig_version")
    base = (rig.provenance.get("identity") or {}).get("base_rig_version")
    if rig.n_vertices != len(maps.owners) or baked_for not in (rig.version, base):
        return None
    return maps
