"""The renderer's triangle order: a permutation that reuses shaded vertices and changes no pixel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stimuli import FaceSpec, resolve
from stimuli.render.triangle_order import average_cache_miss_ratio, cache_friendly_order


def _grid(n: int) -> np.ndarray:
    """An n x n grid of quads, two counter-clockwise triangles each."""
    i = np.arange(n * n).reshape(n, n) + np.arange(n)[:, None]  # vertex (r, c) = r * (n + 1) + c
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 1, i.ravel() + n + 2
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def _is_permutation(order: np.ndarray, m: int) -> bool:
    return order.shape == (m,) and np.array_equal(np.sort(order), np.arange(m))


def test_default_face_order_reuses_vertices(rig):
    order = cache_friendly_order(rig.triangles)
    assert _is_permutation(order, len(rig.triangles))
    before = average_cache_miss_ratio(rig.triangles)
    after = average_cache_miss_ratio(rig.triangles[order])
    # (measured: 1.27 vertices shaded per triangle in the rig's own order, 0.61 in this one)
    assert after < 0.7 and after < 0.6 * before, (before, after)


def test_shuffled_grid_gets_its_locality_back():
    tris = _grid(30)
    rng = np.random.default_rng(3)
    shuffled = tris[rng.permutation(len(tris))]
    order = cache_friendly_order(shuffled)
    assert _is_permutation(order, len(tris))
    assert average_cache_miss_ratio(shuffled) > 2.0  # random order: almost no reuse
    assert average_cache_miss_ratio(shuffled[order]) < 0.8
    # each triangle keeps its corners in their order, so its winding (and back-face culling) is unchanged
    assert {tuple(t) for t in shuffled[order]} == {tuple(t) for t in tris}


def test_disconnected_pieces_and_unused_indices_are_all_emitted():
    tris = np.array([[0, 1, 2], [10, 11, 12], [2, 1, 3], [12, 11, 13], [20, 21, 22]])
    order = cache_friendly_order(tris)
    assert _is_permutation(order, len(tris))


def test_bad_shapes_and_empty_meshes():
    with pytest.raises(ValueError, match=r"shape \(m, 3\)"):
        cache_friendly_order(np.zeros((4, 4), int))
    assert cache_friendly_order(np.zeros((0, 3), int)).shape == (0,)


def test_orders_are_remembered_but_never_shared_mutably():
    tris = _grid(8)
    first = cache_friendly_order(tris)
    first[:] = 0
    again = cache_friendly_order(tris)
    assert _is_permutation(again, len(tris))


def test_renderer_draws_the_reordered_triangles_and_the_pixels_do_not_depend_on_order(make_renderer, rig):
    """The renderer's index buffer holds the skin's, the eyes' and the mouth's (teeth, tongue, cavity) triangles
    (over its render vertices, split at the UV seams), each in the cache-friendly order, then the lashes' (re-sorted farthest
    first every frame); a rig whose triangles come in another order (here, reversed) renders the same picture
    to the bit."""
    from stimuli.rig.uv_vertices import split_at_uv_seams

    r = make_renderer(size=128)
    with r.ctx:
        ibo = np.frombuffer(r.ibo.read(), np.uint32).reshape(-1, 3)
    gather, render_triangles, _ = split_at_uv_seams(rig.triangles, rig.uv_corners)
    names = rig.material_names
    skin = rig.triangle_material == names.index("skin")
    lash = rig.triangle_material == names.index("lash")
    eyes = rig.triangle_material == names.index("eye")
    assert r.order.parts == (r.order.eyes[0], r.order.eyes[1] + r.order.mouth[1]) and eyes.any()
    for part, mask in (("skin", skin), ("eyes", eyes), ("mouth", ~skin & ~lash & ~eyes)):
        first, count = getattr(r.order, part)
        tris = render_triangles[mask]
        order = cache_friendly_order(tris)
        np.testing.assert_array_equal(ibo[first:first + count], tris[order])
        np.testing.assert_array_equal(gather[ibo[first:first + count]], rig.triangles[mask][order])
    first, count = r.order.lashes
    assert count == lash.sum() and first + count == len(ibo)
    assert sorted(map(tuple, ibo[first:].tolist())) == sorted(map(tuple, render_triangles[lash].tolist()))
    flip = np.arange(len(rig.triangles))[::-1]
    reversed_rig = dataclasses.replace(rig, triangles=rig.triangles[flip], uv_corners=rig.uv_corners[flip],
                                       triangle_material=rig.triangle_material[flip])
    r2 = make_renderer(size=128, rig=reversed_rig)
    with r2.ctx:
        assert not np.array_equal(np.frombuffer(r2.ibo.read(), np.uint32).reshape(-1, 3), ibo)
    w = resolve(FaceSpec.parse(expression="happiness"), rig).shape_weights
    for view in ("frontal", "three-quarter-left"):
        np.testing.assert_array_equal(r.render(w, view=view), r2.render(w, view=view))
