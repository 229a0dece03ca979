"""FaceRenderer.render_preview: the picture without multisampling, sRGB-encoded by GL (real Mesa, EGL)."""

from __future__ import annotations

import numpy as np

from stimuli.face import FaceSpec, resolve
from stimuli.render.renderer import FaceRenderer
from stimuli.rig import FaceRig


def test_a_preview_is_the_unsampled_picture_within_one_code_value():
    rig = FaceRig.default()
    face = resolve(FaceSpec.parse(expression="happiness:0.7"), rig)
    with FaceRenderer(rig, size=96, samples=0, background=(0.2, 0.3, 0.4, 1.0)) as r:
        exact = r.render(face.shape_weights, dtype="uint8", view="three-quarter-left", light="studio")
        preview = r.render_preview(face.shape_weights, view="three-quarter-left", light="studio")
        again = r.render(face.shape_weights, dtype="uint8", view="three-quarter-left", light="studio")
    assert preview.dtype == np.uint8 and preview.shape == (96, 96, 4) and preview.flags.c_contiguous
    assert np.abs(preview.astype(int) - exact.astype(int)).max() <= 1
    assert (preview[0, 0, :3] == exact[0, 0, :3]).all()  # the background too: GL encodes the clear colour
    assert (again == exact).all()  # the preview leaves the renderer's own frame as it was


def test_a_preview_on_a_multisampled_renderer_differs_only_at_edges():
    rig = FaceRig.default()
    w = resolve(FaceSpec.parse(map_point=(0.5, 0.5)), rig).shape_weights
    with FaceRenderer(rig, size=96, samples=4) as r:
        exact = r.render(w, dtype="uint8").astype(int)
        preview = r.render_preview(w).astype(int)
    diff = np.abs(preview - exact).max(axis=2)
    assert diff.max() > 0 and (diff > 8).mean() < 0.1
