"""The identity asset (stimuli/identity/data/hm08_identity.npz): contents, provenance, and a bit-identical
rebuild from the makehuman wheel (downloaded into the wheel cache when missing, never installed)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from stimuli.identity.build import ADULT_AGES, BUILD_SCRIPT_VERSION, build
from stimuli.identity.identities import IDENTITY_ASSET_PATH, face_modifiers, load_asset
from stimuli.identity.macro import macro_weights
from stimuli.rig import FaceRig


@pytest.fixture(scope="module")
def wheel(wheel_cache) -> Path:
    """The CC0 makehuman wheel: downloaded (pip download --no-deps, never installed) into the cache as the rig's
    rebuild test does, so this comparison runs on a fresh machine too."""
    from stimuli.rig.build_default import fetch_wheels

    return fetch_wheels(wheel_cache)["makehuman"]


def _arrays() -> dict:
    with np.load(IDENTITY_ASSET_PATH, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_asset_is_small_sparse_and_on_the_rig():
    assert IDENTITY_ASSET_PATH.stat().st_size < 3_000_000
    a = _arrays()
    assert a["target_indices"].dtype == np.uint16 and a["target_deltas_milli"].dtype == np.int16
    assert int(a["target_indices"].max()) < FaceRig.default().n_vertices
    assert (np.abs(a["target_deltas_milli"]).sum(axis=1) > 0).all()  # only real moves are stored


def test_every_adult_macro_target_is_there():
    names = set(load_asset().names)
    for age in (0.5, 0.7, 1.0):
        for name in macro_weights(gender=0.3, age=age, muscle=0.2, weight=0.9, nonzero=True):
            assert "macro/" + name in names
    assert any(n.endswith(f"-{ADULT_AGES[0]}") for n in names)


def test_provenance_and_licence():
    a = _arrays()
    p = json.loads(str(a["provenance_json"]))
    assert p["build_script_version"] == BUILD_SCRIPT_VERSION
    (wheel, info), = p["wheel"].items()
    assert wheel.startswith("makehuman-1.3.2") and len(info["sha256"]) == 64
    assert "CC0" in p["licence"] and "CC0" in str(a["cc0_notice"])
    assert p["rig_version"] == FaceRig.default().version
    for k, arr in a.items():
        if k in p["array_sha256"]:
            assert hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest() == p["array_sha256"][k], k


def test_face_modifiers_pair_decr_and_incr():
    mods = face_modifiers()
    assert mods["nose-scale-horiz"] == (("nose/nose-scale-horiz-incr",), ("nose/nose-scale-horiz-decr",))
    assert mods["head-oval"] == (("head/head-oval",), ())
    assert set(mods["cheek-bones"][0]) == {"cheek/l-cheek-bones-incr", "cheek/r-cheek-bones-incr"}


def test_rebuild_from_the_wheel_gives_the_same_arrays(wheel, assert_same_arrays):
    assert_same_arrays(build({"makehuman": wheel}), _arrays())
