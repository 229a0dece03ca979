"""The renderer on Mesa llvmpipe through EGL: golden images, visible brows, fixed framing, output, lifetime."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.output.colour_encoding import encode

from stimuli import FaceSpec, RenderOptions, render_image, resolve
from stimuli.errors import RenderError
from stimuli.output import read_image
from stimuli.render.context import check_gl
from stimuli.render.renderer import FaceRenderer


def _luma(img):
    return img[..., :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)


def test_golden_images(make_renderer, rig, golden_faces, golden_face):
    """Tolerance: mean |difference| <= 0.5/255 and 99.5 % of samples within 3/255 (uint8 sRGB).

    llvmpipe frames were bit-identical across runs and thread counts; the tolerance absorbs a Mesa or
    compiler update that changes rounding, not a change in the face.
    """
    recipes, expression = golden_face
    r = make_renderer(size=golden_faces.size)
    img = encode(golden_faces.frame(r, recipes, expression), "uint8")
    golden, _ = read_image(golden_faces.path(recipes, expression))
    diff = np.abs(img[..., :3].astype(np.int16) - golden[..., :3].astype(np.int16))
    assert diff.mean() <= 0.5, f"mean difference {diff.mean():.3f}/255"
    assert np.quantile(diff, 0.995) <= 3, f"99.5% quantile {np.quantile(diff, 0.995)}/255"


def test_recipes_differ_from_neutral(make_renderer, rig, golden_faces):
    r = make_renderer(size=golden_faces.size)
    neutral = r.render(resolve(FaceSpec.parse(expression="neutral"), rig).shape_weights)
    for recipes, expression in golden_faces.faces:
        if expression == "neutral":
            continue
        img = r.render(resolve(FaceSpec.parse(expression=expression, recipes=recipes), rig).shape_weights)
        # at least 0.5 % of the pixels change visibly (contempt, R12A+R14A, is at trace intensity: the smallest)
        changed = (np.abs(img - neutral)[..., :3].max(axis=2) > 0.01).mean()
        assert changed > 0.005, (recipes, expression, changed)


def _brow_rows(img, rig_side_cols):
    """Mean image row of the dark brow hair in a column band (in the upper face)."""
    y0, y1 = 150, 300
    luma = _luma(img[y0:y1])
    c0, c1 = rig_side_cols
    band = luma[:, c0:c1]
    skin = np.median(band)
    dark = band < 0.45 * skin
    rows = np.nonzero(dark)[0]
    assert len(rows) > 30, "no brow hair found"
    return y0 + rows.mean()


# column bands at 512 px, frontal: the image's left is the subject's right
INNER = [(200, 240), (272, 312)]
OUTER = [(130, 175), (337, 382)]


@pytest.mark.parametrize("au, part, direction", [("1E", INNER, -1), ("2E", OUTER, -1), ("4E", INNER, +1)])
def test_brow_aus_are_plainly_visible_at_512(make_renderer, rig, au, part, direction):
    r = make_renderer(size=512)
    neutral = r.render(resolve(FaceSpec(), rig).shape_weights)
    moved = r.render(resolve(FaceSpec.parse(aus=(au,)), rig).shape_weights)
    for cols in part:
        shift = _brow_rows(moved, cols) - _brow_rows(neutral, cols)
        # 3 px at 512 is about 1.6 mm on this head; a rise is a negative row shift
        assert shift * direction >= 3.0, f"AU{au}: brow moved {shift:+.1f} px in columns {cols}"
    window = np.abs(moved - neutral)[150:300, 120:392, :3]
    assert (window.max(axis=2) > 0.05).mean() > 0.02, "AU barely changes the brow region"


def test_framing_is_fixed_across_expressions(make_renderer, rig):
    r = make_renderer(size=128, background=(0, 0, 0, 0))
    a = r.render(resolve(FaceSpec(), rig).shape_weights)
    b = r.render(resolve(FaceSpec.parse(expression="fear"), rig).shape_weights)
    top_a = np.nonzero(a[..., 3].max(axis=1) > 0.5)[0][0]
    top_b = np.nonzero(b[..., 3].max(axis=1) > 0.5)[0][0]
    assert top_a == top_b
    # the crown and the ears do not move: the silhouette above the brows is the same
    assert np.abs(a[:40, :, 3] - b[:40, :, 3]).max() < 0.02


def test_views_turn_the_head(make_renderer, rig, zeros):
    r = make_renderer(size=96, background=(0, 0, 0, 0))
    frontal = r.render(zeros)
    left = r.render(zeros, view="three-quarter-left")
    right = r.render(zeros, view="three-quarter-right")
    profile = r.render(zeros, view="profile")
    assert np.abs(frontal - left).max() > 0.2 and np.abs(left - profile).max() > 0.2
    # three-quarter left and right are mirror images (the head is close to symmetric)
    assert np.abs(left[..., 3] - right[:, ::-1, 3]).mean() < 0.02
    # showing the subject's left cheek (+x) turns the nose toward the image's left
    nose = np.append(rig.landmarks["nose_tip"], 1.0)
    def nose_x(view):
        clip = r.camera.proj @ r.camera.view @ r.model_matrix(view) @ nose
        return clip[0] / clip[3]
    assert nose_x("frontal") == pytest.approx(0.0, abs=1e-6)
    assert nose_x("three-quarter-left") < -0.1 and nose_x("three-quarter-right") > 0.1
    # and the pixels agree: the head's left edge (the profile of the face) moves left
    def left_edge(img):
        return np.nonzero(img[..., 3].max(axis=0) > 0.5)[0][0]
    assert left_edge(left) < left_edge(frontal)


@pytest.mark.parametrize("au, axis, sign", [("51E", 0, +1), ("52E", 0, -1), ("53E", 1, +1), ("54E", 1, -1)])
def test_head_aus_turn_the_head(make_renderer, rig, au, axis, sign):
    """AU51 turns the face toward the subject's left (the image's right), AU53 lifts it."""
    r = make_renderer(size=96, background=(0, 0, 0, 0))
    face = resolve(FaceSpec.parse(aus=(au,)), rig)
    nose = np.append(rig.landmarks["nose_tip"], 1.0)

    def ndc(pose):
        clip = r.camera.proj @ r.camera.view @ r.model_matrix("frontal", pose) @ nose
        return clip[:2] / clip[3]
    assert (ndc(face.head_pose) - ndc({}))[axis] * sign > 0.05
    img = r.render(face.shape_weights, pose=face.head_pose)
    assert np.abs(img - r.render(face.shape_weights))[..., 3].max() > 0.5


def test_transparent_background_and_mask(make_renderer, rig, zeros, tmp_path):
    r = make_renderer(size=64, background=(0, 0, 0, 0))
    img = r.render(zeros)
    assert img[0, 0, 3] == 0 and img[32, 32, 3] == 1
    out = tmp_path / "masked.png"
    render_image(FaceSpec(), out, RenderOptions(size=64, mask=True, background=(0.2, 0.3, 0.4, 1.0)))
    pixels, _ = read_image(out)
    # outside the oval: the background (sRGB of 0.2, 0.3, 0.4); inside: the face
    np.testing.assert_allclose(pixels[2, 2, :3], [124, 149, 170], atol=1)
    assert abs(int(pixels[32, 32, 0]) - 124) > 10


def test_output_types_and_metadata_round_trip(tmp_path):
    spec = FaceSpec.parse(expression="happiness:0.8", recipes="emfacs", aus=("L14A",))
    for name, dtype, want in (("a.png", "uint8", np.uint8), ("b.png", "uint16", np.uint16),
                              ("c.tif", "uint16", np.uint16), ("d.exr", "float", np.float32)):
        record = render_image(spec, tmp_path / name, RenderOptions(size=48, dtype=dtype), sidecar=True)
        pixels, meta = read_image(tmp_path / name)
        assert pixels.dtype == want and pixels.shape[:2] == (48, 48)
        assert meta == record
        assert meta["face"]["spec"]["expression"] == "happiness:0.8"
        assert meta["face"]["shape_weights"]["mouthSmileLeft"] > 0
        assert meta["rig"]["version"] and meta["versions"]["moderngl"]
        assert len(meta["render"]["camera"]["proj"]) == 4 and len(meta["render"]["model_matrix"]) == 4
    # float EXR holds linear light: its mid-grey background is 0.5, the PNG's is sRGB 188
    exr, _ = read_image(tmp_path / "d.exr")
    png, _ = read_image(tmp_path / "a.png")
    assert exr[0, 0, 0] == pytest.approx(0.5, abs=1e-3) and png[0, 0, 0] == 188


def test_renderer_releases_everything(rig, gl_ctx, zeros):
    r = FaceRenderer(rig, size=32, ctx=gl_ctx)
    objects = list(r._objects)
    r.render(zeros)
    r.close()
    assert objects and all(type(o.mglo).__name__ == "InvalidObject" for o in objects)
    assert r.ctx is None
    # the shared context is still alive and clean
    with gl_ctx:
        assert gl_ctx.error == "GL_NO_ERROR"
    # a renderer with its own context releases it too, also when used as a context manager
    with FaceRenderer(rig, size=32) as own:
        own.render(zeros)
        ctx = own.ctx
    assert type(ctx.mglo).__name__ == "InvalidObject"


def test_gl_errors_are_caught(gl_ctx):
    with gl_ctx:
        gl_ctx.enable_direct(0x7FFF)  # not a GL capability: GL_INVALID_ENUM
        with pytest.raises(RenderError, match="GL_INVALID_ENUM"):
            check_gl(gl_ctx, "a deliberate bad call")
        assert gl_ctx.error == "GL_NO_ERROR"


def test_msaa_smooths_edges(make_renderer, zeros):
    hard = make_renderer(size=64, samples=0, background=(0, 0, 0, 0)).render(zeros)
    soft = make_renderer(size=64, samples=4, background=(0, 0, 0, 0)).render(zeros)
    partial = lambda img: ((img[..., 3] > 0.01) & (img[..., 3] < 0.99)).sum()
    assert partial(hard) == 0 and partial(soft) > 20
