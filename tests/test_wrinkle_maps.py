"""The baked wrinkle maps (stimuli.rig.build_wrinkles, stimuli.rig.wrinkle_maps): current, deterministic,
compact, anatomically placed, one fold per vertex and channel, only for rigs of the hm08 head."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stimuli.errors import RigError
from stimuli.facs.wrinkles import load_wrinkles
from stimuli.rig.build_wrinkles import BUILD_SCRIPT_VERSION, build
from stimuli.rig.wrinkle_maps import WRINKLE_MAPS_PATH, WrinkleMaps, wrinkle_maps_for


@pytest.fixture(scope="module")
def maps(rig):
    m = wrinkle_maps_for(rig)
    assert m is not None
    return m


def test_the_packaged_maps_are_current_and_compact(rig, maps):
    assert WRINKLE_MAPS_PATH.stat().st_size < 1_000_000
    prov = maps.provenance
    assert prov["rig_version"] == rig.version and prov["build_script_version"] == BUILD_SCRIPT_VERSION
    assert prov["geometry_sha256"] == load_wrinkles().geometry_hash()
    assert maps.geometry_names == load_wrinkles().geometries
    assert maps.heights.dtype == np.uint8 and maps.heights.shape[2] == 4


def test_a_rebuild_gives_the_same_arrays(rig):
    """The bake is deterministic: rebuilding from the rig and wrinkles.toml gives the packaged file's arrays
    (if this fails after a change of the geometry, rebuild: python -m stimuli.rig.build_wrinkles)."""
    fresh = build(rig)
    with np.load(WRINKLE_MAPS_PATH) as z:
        assert sorted(z.files) == sorted(fresh)
        for name in z.files:
            np.testing.assert_array_equal(z[name], fresh[name], err_msg=name)


def test_every_vertex_carries_at_most_one_fold_per_channel_and_every_fold_is_on_the_face(rig, maps):
    names = maps.geometry_names
    for k, name in enumerate(names):
        c = maps.geometry_channel[k]
        assert (maps.owners[:, c] == k + 1).sum() > 20, name
    # folds lie on the skin: the eyes, teeth and tongue (separate meshes) carry none
    apart = np.isin(rig.vertex_material, [rig.material_names.index(m) for m in ("eye", "teeth", "tongue")])
    assert (maps.owners[apart] == 0).all()
    # the heights are flat at the crop's border (clamp-to-edge sampling outside it reads "no fold")
    h = maps.heights
    for edge in (h[0], h[-1], h[:, 0], h[:, -1]):
        assert (edge == 128).all()


# where FACS 2002 places each fold, in units of half the eye distance from the point between the eyes
# (x: mean distance from the midline, y: mean height; the brow landmark is at y 0.83, nose tip -1.22, lip seam
# -2.2, chin -3.1)
PLACES = {
    "glabellar_furrows": ((0.0, 0.4), (0.0, 1.0)),        # between the brows, above the eyes
    "forehead_lines_medial": ((0.0, 0.8), (1.0, 2.6)),    # centre of the forehead
    "forehead_lines_lateral": ((1.0, 2.0), (0.9, 2.6)),   # lateral forehead
    "crows_feet": ((1.0, 2.0), (-0.7, 0.4)),              # beside and below the eye
    "nose_wrinkles": ((0.0, 0.45), (-0.9, 0.5)),          # root and sides of the nose
    "nasolabial_furrow": ((0.4, 1.2), (-2.6, -1.0)),      # from the nose wing past the lip corner
    "chin_wrinkling": ((0.0, 0.5), (-3.4, -2.5)),         # the chin boss
    "lip_press": ((0.0, 0.6), (-2.5, -1.6)),              # above and below the lips
    "dimple": ((0.6, 1.2), (-2.6, -1.8)),                 # lateral to the lip corners
}


@pytest.mark.parametrize("name", list(PLACES))
def test_folds_lie_where_facs_places_them(rig, maps, name):
    lm = rig.landmarks
    u = (lm["eye_l"][0] - lm["eye_r"][0]) / 2
    k = maps.geometry_names.index(name)
    verts = np.flatnonzero(maps.owners[:, maps.geometry_channel[k]] == k + 1)
    p = (rig.neutral[verts] - lm["eye_mid"]) / u
    (x0, x1), (y0, y1) = PLACES[name]
    assert x0 <= np.abs(p[:, 0]).mean() <= x1, (name, np.abs(p[:, 0]).mean())
    assert y0 <= p[:, 1].mean() <= y1, (name, p[:, 1].mean())
    # bilateral folds are mirror images: as many vertices on each side
    left, right = (p[:, 0] > 0.05).sum(), (p[:, 0] < -0.05).sum()
    assert abs(left - right) <= 0.15 * max(left, right) + 3, (name, left, right)


def test_maps_serve_the_hm08_head_and_its_identities_only(rig):
    from stimuli.identity import identity_rig

    assert wrinkle_maps_for(identity_rig(rig, "m-old-c")) is not None
    other = dataclasses.replace(rig, neutral=rig.neutral * np.float32(1.01))  # another head (its own version)
    assert wrinkle_maps_for(other) is None


def test_unreadable_or_stale_maps_are_refused(tmp_path, maps):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(RigError, match="not a readable wrinkle maps file"):
        WrinkleMaps.load(bad)
    with pytest.raises(RigError, match="not found"):
        WrinkleMaps.load(tmp_path / "missing.npz")
    stale = dataclasses.replace(maps, provenance={**maps.provenance, "geometry_sha256": "0" * 64})
    with pytest.raises(RigError, match="rebuild with python -m stimuli.rig.build_wrinkles"):
        stale.check_current(load_wrinkles())
