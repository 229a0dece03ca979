"""Named identities of the default head, and the rig of an identity (base mesh + MakeHuman identity deltas).

An :class:`Identity` is a point of MakeHuman's macro space (gender, age, muscle, weight, ethnic mix; see
:mod:`stimuli.identity.macro`) plus optional face-shape modifiers. The shipped ones live in
``data/identities.toml`` (names by description: sex, age band, the dominant component of MakeHuman's
ethnic mix; the file's header explains them). :data:`BASE` is the rig's own neutral: the raw hm08 base mesh,
no identity target applied. It is *not* MakeHuman's default human (gender, age, muscle, weight 0.5 and
1/3 of each ethnic set), which adds 1/6 of each ``{race}-{gender}-young`` target; it is the face every
picture made before identities existed shows, and it keeps their stimulus ids.

:func:`identity_rig` builds the rig of an identity: neutral = base + sum of the weighted identity deltas,
then translated so that the face sits where the base face sits (the midpoint of the eye centres on the same
x and z, the crown-to-chin midpoint at the same height); the landmarks are found again on the new neutral,
so the camera (:func:`stimuli.render.camera.frame_camera`) frames every identity from crown to chin: face
height is normalised across identities, as is usual for face stimuli. Expression targets are deltas on the
same topology and apply unchanged on top. The neck's cut ring is kept flat (its vertices share one height
change). The base's lip seal (the build's move that closes the default head's lips at rest,
:mod:`stimuli.rig.mouth`) is taken back first; lips that the identity then presses through each other at rest
are parted by the smallest needed touch of the jaw-open target (recorded as ``lip_contact_jaw_open``), and an
identity that needs none gets the seal again where it leaves its lips clear of each other (``lip_seal``). The new rig's ``version`` (a content hash of the
neutral, triangles and deltas) differs for every identity, so stimulus ids do too; its provenance records the identity and its parameters.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import RigError, UnknownNameError
from ..rig.asset_file import read_arrays
from ..rig.facerig import FaceRig
from ..rig.mesh_check import self_intersections
from ..rig.regions import landmarks_from_mesh
from .macro import MACRO_PARAMETERS, RACES, age_value, age_years, macro_weights

__all__ = ["Identity", "BASE", "IDENTITY_ASSET_PATH", "IDENTITIES_PATH", "identities", "get_identity",
           "identity_names", "identity_rig", "identity_delta", "face_modifiers", "IdentityAsset", "load_asset"]

IDENTITY_ASSET_PATH = Path(str(resources.files("stimuli.identity") / "data" / "hm08_identity.npz"))
IDENTITIES_PATH = Path(str(resources.files("stimuli.identity") / "data" / "identities.toml"))
BASE = "base"
_SIDES = ("l-", "r-")


@dataclass(frozen=True)
class Identity:
    """A named face: MakeHuman macro parameters (each 0..1, ``None`` for :data:`BASE`) and face-shape modifiers.

    parameters : dict str -> float
        ``gender`` (0 female .. 1 male), ``age`` (MakeHuman's value: 0.5 = 25 years, 1 = 90), ``muscle``,
        ``weight`` (0.5 average), ``african``, ``asian``, ``caucasian`` (normalised to sum 1).
    modifiers : dict str -> float
        Face-shape modifier -> value (-1..1 for a decr/incr pair, 0..1 for a single shape; see
        :func:`face_modifiers`).
    """

    name: str
    parameters: dict | None = None
    modifiers: dict = field(default_factory=dict)
    description: str = ""

    @property
    def is_base(self) -> bool:
        return self.parameters is None

    @property
    def age_years(self) -> float | None:
        return None if self.parameters is None else round(age_years(self.parameters["age"]), 1)

    @property
    def sex(self) -> str:
        if self.parameters is None:
            return "-"
        g = self.parameters["gender"]
        return "female" if g < 0.5 else "male" if g > 0.5 else "androgynous"

    @property
    def mix(self) -> dict[str, float]:
        """The ethnic mix normalised to sum 1 (empty for the base)."""
        if self.parameters is None:
            return {}
        total = sum(self.parameters[r] for r in RACES)
        return {r: self.parameters[r] / total for r in RACES}

    def record(self) -> dict:
        """JSON-ready: name, parameters (mix normalised), modifiers."""
        params = None if self.parameters is None else {
            **{k: self.parameters[k] for k in ("gender", "age", "muscle", "weight")},
            **{k: round(v, 6) for k, v in self.mix.items()}}
        return {"name": self.name, "parameters": params, "modifiers": dict(sorted(self.modifiers.items()))}


_BASE_IDENTITY = Identity(BASE, None, {},
                          "the rig's own neutral: the raw MakeHuman hm08 base mesh, no identity targets")


# ------------------------------------------------------------------------------------------------ the asset


@dataclass(frozen=True, eq=False)
class IdentityAsset:
    """The identity targets restricted to one rig's vertices (``data/hm08_identity.npz``)."""

    names: tuple[str, ...]
    offsets: np.ndarray      # (K+1,) int64
    indices: np.ndarray      # (M,) uint16, rig vertex indices
    deltas_milli: np.ndarray  # (M, 3) int16 thousandths of a base-mesh unit
    neck_ring: np.ndarray    # (r,) uint16
    provenance: dict

    def target(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(indices (k,) int64, deltas (k, 3) float64 in mesh units)`` of one stored target."""
        k = self.names.index(name)
        sl = slice(int(self.offsets[k]), int(self.offsets[k + 1]))
        return self.indices[sl].astype(np.int64), self.deltas_milli[sl].astype(np.float64) * 1e-3


@lru_cache(maxsize=4)
def load_asset(path: str = str(IDENTITY_ASSET_PATH)) -> IdentityAsset:
    """Load and check the identity asset; raises :class:`RigError` naming the array at fault."""
    a = read_arrays(path, "identity asset", missing="not found (build it with python -m stimuli.identity.build)",
                    need=("target_names", "target_offsets", "target_indices", "target_deltas_milli", "neck_ring",
                          "provenance_json"))
    names = tuple(str(s) for s in a["target_names"])
    off = a["target_offsets"]
    if len(off) != len(names) + 1 or off[0] != 0 or off[-1] != len(a["target_indices"]):
        raise RigError(f"{path}: array 'target_offsets' does not match 'target_names' and 'target_indices'")
    return IdentityAsset(names, off, a["target_indices"], a["target_deltas_milli"], a["neck_ring"],
                         json.loads(str(a["provenance_json"])))


def face_modifiers(asset: IdentityAsset | None = None) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    """Modifier name -> (targets applied for a positive value, targets applied for a negative value).

    Names are the stored face-shape targets without their folder, ``l-``/``r-`` side (a modifier moves both
    sides) and ``-decr``/``-incr`` ending: ``nose-scale-horiz`` (-1..1), ``cheek-bones`` (-1..1),
    ``head-oval`` (0..1: no negative targets).
    """
    asset = asset or load_asset()
    out: dict[str, tuple[list, list]] = {}
    for t in asset.names:
        if t.startswith("macro/"):
            continue
        stem = t.split("/", 1)[1]
        if stem[:2] in _SIDES:
            stem = stem[2:]
        sign = 1 if stem.endswith("-incr") else -1 if stem.endswith("-decr") else 1
        if stem.endswith(("-incr", "-decr")):
            stem = stem[:-5]
        pos, neg = out.setdefault(stem, ([], []))
        (pos if sign > 0 else neg).append(t)
    return {k: (tuple(p), tuple(n)) for k, (p, n) in sorted(out.items())}


def identity_delta(identity: Identity, rig: FaceRig | None = None, asset: IdentityAsset | None = None) -> np.ndarray:
    """``(n, 3) float32``: the identity's displacement of the rig's neutral (before re-centring), mesh units.

    ``sum_k w_k D_k`` over the macro targets (weights of :func:`~stimuli.identity.macro.macro_weights`) and
    the modifiers' targets (weight ``|value|``); the neck's cut ring moves by its mean height change only, so
    the neck end stays a flat cut.
    """
    asset = asset or load_asset()
    n = rig.n_vertices if rig is not None else int(asset.provenance["n_rig_vertices"])
    out = np.zeros((n, 3), np.float64)
    if identity.is_base:
        return out.astype(np.float32)
    weights = {f"macro/{k}": w for k, w in macro_weights(**identity.parameters, nonzero=True).items()}
    missing = sorted(k for k in weights if k not in asset.names)
    if missing:
        raise RigError(f"identity {identity.name!r}: the identity asset lacks {missing[0]} (age must be 25..90 "
                       "years: only adult macro targets are shipped)")
    mods = face_modifiers(asset)
    for name, value in sorted(identity.modifiers.items()):
        pos, neg = mods[name]
        for t in (pos if value > 0 else neg):
            weights[t] = weights.get(t, 0.0) + abs(float(value))
    for t, w in sorted(weights.items()):
        idx, d = asset.target(t)
        if len(idx):
            np.add.at(out, idx, w * d)
    ring = asset.neck_ring.astype(np.int64)
    if len(ring):
        out[ring, 0] = 0.0
        out[ring, 2] = 0.0
        out[ring, 1] = out[ring, 1].mean()
    return out.astype(np.float32)


# ------------------------------------------------------------------------------------------------ the identities


def _parse_identity(name: str, entry: dict, where: str, modifiers: dict) -> Identity:
    allowed = {"description", "gender", "age_years", "muscle", "weight", "mix", "modifiers"}
    extra = sorted(set(entry) - allowed)
    if extra:
        raise RigError(f"{where}: identity {name!r}: unknown key {extra[0]!r}; "
                       f"valid keys: {', '.join(sorted(allowed))}")
    try:
        mix = entry.get("mix", {})
        bad = sorted(set(mix) - set(RACES))
        if bad:
            raise ValueError(f"mix key {bad[0]!r} is not one of {', '.join(RACES)}")
        params = {"gender": entry.get("gender", 0.5), "age": age_value(entry.get("age_years", 25)),
                  "muscle": entry.get("muscle", 0.5), "weight": entry.get("weight", 0.5),
                  **{r: float(mix.get(r, 1 / 3 if not mix else 0.0)) for r in RACES}}
        macro_weights(**params)  # domain checks, naming the parameter
        mods = {}
        for m, v in entry.get("modifiers", {}).items():
            if m not in modifiers:
                raise UnknownNameError("face-shape modifier", m, list(modifiers))
            lo = -1.0 if modifiers[m][1] else 0.0
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= 1.0):
                raise ValueError(f"modifier {m!r} must be a number in {lo:g}..1, got {v!r}")
            mods[m] = float(v)
    except ValueError as exc:
        raise RigError(f"{where}: identity {name!r}: {exc}") from None
    return Identity(name, {k: float(params[k]) for k in MACRO_PARAMETERS}, mods, str(entry.get("description", "")))


@lru_cache(maxsize=4)
def _load(path: str) -> dict[str, Identity]:
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    modifiers = face_modifiers()
    out = {BASE: _BASE_IDENTITY}
    for name, entry in data.items():
        if name in out:
            raise RigError(f"{path}: identity name {name!r} is reserved")
        out[name] = _parse_identity(name, entry, path, modifiers)
    return out


def identities(path: "str | Path" = IDENTITIES_PATH) -> dict[str, Identity]:
    """Name -> :class:`Identity`: :data:`BASE` first, then the file's identities in file order."""
    return dict(_load(str(path)))


def identity_names() -> tuple[str, ...]:
    return tuple(identities())


def get_identity(name: "str | Identity") -> Identity:
    """The shipped identity ``name`` (case-insensitive), or :class:`~stimuli.errors.UnknownNameError` listing
    the valid names."""
    if isinstance(name, Identity):
        return name
    table = identities()
    key = str(name).strip().lower()
    if key not in table:
        raise UnknownNameError("identity", name, list(table))
    return table[key]


_RIGS: dict[tuple, FaceRig] = {}


def identity_rig(rig: FaceRig, identity: "str | Identity") -> FaceRig:
    """A new :class:`FaceRig` whose neutral is ``rig``'s base plus the identity (see the module docstring).

    Cached per (rig version, identity): identities are reused for thousands of pictures. The base identity
    gives ``rig`` itself. Intensity calibration is separate
    (:func:`stimuli.identity.calibration.calibration_factors`).

    Parameters
    ----------
    rig : FaceRig
        The base rig (the packaged head, or a rig with the same vertices and ``source_index``).
    identity : str or Identity
        A shipped identity's name (case-insensitive, e.g. ``m-old-c``) or an :class:`Identity`.

    Returns
    -------
    FaceRig
        The identity's rig, the same targets and topology as ``rig``, vertices in mesh units (decimetres);
        ``rig`` itself for the base identity. Shared through the cache: do not change its arrays.

    Raises
    ------
    stimuli.errors.UnknownNameError
        An identity name that is not shipped (the message lists the valid ones).
    stimuli.errors.RigError
        A rig the identity asset was not built for.
    """
    ident = get_identity(identity)
    if ident.is_base:
        return rig
    key = (rig.version, ident.name, json.dumps(ident.record(), sort_keys=True))
    if key in _RIGS:
        return _RIGS[key]
    if rig.source_index is None:
        raise RigError(f"{rig.source}: identities need a rig with 'source_index' (the default head has one)")
    asset = load_asset()
    if asset.provenance.get("n_rig_vertices") != rig.n_vertices:
        raise RigError(f"{rig.source}: the identity asset was built for a rig of "
                       f"{asset.provenance.get('n_rig_vertices')} vertices, this one has {rig.n_vertices}")
    delta = identity_delta(ident, rig, asset)
    seal = np.zeros(rig.n_vertices) if rig.lip_seal is None else rig.lip_seal.astype(np.float64)
    unsealed = rig.neutral.astype(np.float64) + delta
    unsealed[:, 1] -= seal
    neutral, jaw = _part_pressed_lips(rig, unsealed)
    sealed = False
    if jaw == 0.0 and seal.any():
        # the base's lip seal (stimuli.rig.mouth), where it leaves the identity's lips clear of each other
        trial = neutral.copy()
        trial[:, 1] += seal
        if not len(self_intersections(trial, _lip_triangles(rig))):
            neutral, sealed = trial, True
    base_marks = rig.landmarks
    marks = _landmarks(rig, neutral)
    shift = np.array([
        (base_marks["eye_l"][0] + base_marks["eye_r"][0]) / 2 - (marks["eye_l"][0] + marks["eye_r"][0]) / 2,
        (base_marks["head_top"][1] + base_marks["chin"][1]) / 2 - (marks["head_top"][1] + marks["chin"][1]) / 2,
        (base_marks["eye_l"][2] + base_marks["eye_r"][2]) / 2 - (marks["eye_l"][2] + marks["eye_r"][2]) / 2,
    ])
    neutral = (neutral + shift).astype(np.float32)
    landmarks = {k: (v + shift).astype(np.float32) for k, v in marks.items()}
    provenance = {**rig.provenance, "identity": {**ident.record(), "base_rig_version": rig.version,
                                                 "translation": [round(float(c), 6) for c in shift],
                                                 "lip_contact_jaw_open": jaw, "lip_seal": sealed,
                                                 "asset": {k: asset.provenance.get(k) for k in
                                                           ("builder", "build_script_version", "wheel")}}}
    new = dataclasses.replace(rig, neutral=neutral, landmarks=landmarks, provenance=provenance,
                              source=f"{rig.source}#identity={ident.name}")
    new.neutral.setflags(write=False)
    _RIGS[key] = new
    return new


LIP_CONTACT_STEP, LIP_CONTACT_MAX = 0.01, 0.1


def _lip_triangles(rig: FaceRig) -> np.ndarray:
    skin = rig.triangle_material == rig.material_names.index("skin")
    names = [n for n in ("lips", "lips_inner") if n in rig.region_names]
    if not names:
        return np.zeros((0, 3), np.int64)
    w = np.max([rig.region(n) for n in names], axis=0)
    return rig.triangles[skin & (w[rig.triangles] > 0.2).any(axis=1)]


def _part_pressed_lips(rig: FaceRig, neutral: np.ndarray) -> tuple[np.ndarray, float]:
    """Lips that an identity thickens can press through each other at rest (MakeHuman's fuller-lip targets on a
    base mesh whose lips nearly touch: up to 0.7 mm deep). The smallest multiple of :data:`LIP_CONTACT_STEP` of
    the ``jawOpen`` target (at most :data:`LIP_CONTACT_MAX`, 0.39 mm per step at the lips) that parts them is
    added to the neutral; returns the new neutral and that weight (0 when the lips were clear)."""
    tri = _lip_triangles(rig)
    if not len(tri) or "jawOpen" not in rig.target_names or not len(self_intersections(neutral, tri)):
        return neutral, 0.0
    jaw = rig.deltas[rig.target_index("jawOpen")].astype(np.float64)
    for k in range(1, int(round(LIP_CONTACT_MAX / LIP_CONTACT_STEP)) + 1):
        weight = round(k * LIP_CONTACT_STEP, 6)
        if not len(self_intersections(neutral + weight * jaw, tri)):
            return neutral + weight * jaw, weight
    return neutral, 0.0


def _landmarks(rig: FaceRig, neutral: np.ndarray) -> dict[str, np.ndarray]:
    """The rig's landmarks found again on another neutral of the same topology."""
    arrays = {"neutral": neutral.astype(np.float32), "vertex_material": rig.vertex_material,
              "material_names": np.asarray(rig.material_names)}
    if "jawOpen" in rig.target_names:  # the lip seam is found from how far the jaw-open target moves the lips
        d = rig.deltas[rig.target_index("jawOpen")]
        idx = np.flatnonzero(np.abs(d).sum(axis=1))
        arrays.update(target_names=np.asarray(["jawOpen"]), target_offsets=np.asarray([0, len(idx)]),
                      target_indices=idx, target_deltas_milli=np.rint(d[idx] * 1000).astype(np.int16))
    else:
        arrays.update(target_names=np.asarray([], str), target_offsets=np.zeros(1, np.int64),
                      target_indices=np.zeros(0, np.int64), target_deltas_milli=np.zeros((0, 3), np.int16))
    marks = {k: np.asarray(v, np.float64) for k, v in landmarks_from_mesh(arrays).items()}
    pair = _seam_pair(rig)
    if pair is not None and "lip_seam" in marks:
        # the lips meet between the same two vertices on every identity; finding the seam again from the
        # teeth and the jaw-open motion goes wrong when an identity moves the teeth against the lips (the
        # renderer measures how open the mouth is across the seam, so a wrong seam darkens an open mouth)
        marks["lip_seam"][1] = (neutral[pair[0], 1] + neutral[pair[1], 1]) / 2
    return marks


def _seam_pair(rig: FaceRig) -> tuple[int, int] | None:
    """The midline skin vertices just above and just below the base rig's lip seam."""
    seam = rig.landmarks.get("lip_seam")
    if seam is None:
        return None
    p = rig.neutral
    near = rig.material_mask("skin") & (np.abs(p[:, 0]) < 0.012) & (np.abs(p[:, 1] - seam[1]) < 0.04) & (
        p[:, 2] > seam[2] - 0.12)
    idx = np.flatnonzero(near)
    above, below = idx[p[idx, 1] > seam[1]], idx[p[idx, 1] <= seam[1]]
    if not len(above) or not len(below):
        return None
    return int(above[np.argmin(p[above, 1])]), int(below[np.argmax(p[below, 1])])
