"""The oval mask holds the whole face, hairline to below the chin, in every view: the rig's chin, under-chin,
hairline, nose tip and mouth project inside it; the ears of a frontal face do not; one oval per view whatever
the expression; and a real masked render shows the face there and the background outside."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli import FaceRig, FaceSpec
from stimuli.output import read_image
from stimuli.picture import RenderOptions, render_image
from stimuli.picture.mask import face_oval, hairline_point, oval_mask, project
from stimuli.render.camera import VIEWS, frame_camera, view_yaw


@pytest.fixture(scope="module")
def rig():
    return FaceRig.default()


def radius(oval, xy: np.ndarray) -> np.ndarray:
    """Where frame points lie relative to the oval: < 1 inside, 1 on its edge."""
    return np.sqrt(((xy[:, 0] - oval.centre_x) / (oval.width / 2)) ** 2
                   + ((xy[:, 1] - oval.centre_y) / (oval.height / 2)) ** 2)


def face_marks(rig) -> dict[str, np.ndarray]:
    v = rig.neutral
    chin = (rig.region("chin") > 0.5) & (np.abs(v[:, 0]) < 0.05)
    return {"chin": rig.landmarks["chin"], "under the chin": v[chin][np.argmin(v[chin][:, 1])],
            "hairline": hairline_point(rig), "nose tip": rig.landmarks["nose_tip"],
            "mouth": rig.landmarks["mouth_center"], "left cheek": rig.landmarks["cheek_l"],
            "right cheek": rig.landmarks["cheek_r"]}


@pytest.mark.parametrize("view", sorted(VIEWS))
def test_chin_and_hairline_project_inside_the_oval_in_every_view(rig, view):
    camera = frame_camera(rig.landmarks)
    model = camera.model(view_yaw(view))
    oval = face_oval(rig, camera, model)
    marks = face_marks(rig)
    xy = project(np.array(list(marks.values())), camera, model)
    r = dict(zip(marks, radius(oval, xy)))
    hidden = {"left cheek"} if view.startswith("profile-right") else {"right cheek"} if view.startswith("profile") \
        else set()
    assert all(r[name] < 0.97 for name in marks if name not in hidden), r
    size = 256
    coverage = oval_mask(size, oval)
    for name, (x, y) in zip(marks, xy):
        if name not in hidden:
            assert coverage[int(y * size), int(x * size)] == 1.0, name
    assert xy[list(marks).index("hairline"), 1] < xy[list(marks).index("under the chin"), 1]  # upright
    assert 1.2 < oval.height / oval.width < 2.0, oval


def test_the_frontal_oval_leaves_the_ears_out_and_stays_in_the_frame(rig):
    camera = frame_camera(rig.landmarks)
    model = camera.model(0.0)
    oval = face_oval(rig, camera, model)
    v = rig.neutral
    ears = rig.material_mask("skin") & (np.abs(v[:, 0]) > 0.8) & (v[:, 1] > 6.8) & (v[:, 1] < 7.5)
    assert ears.sum() > 20
    assert radius(oval, project(v[ears], camera, model)).min() > 1.0
    assert 0.0 < oval.centre_x - oval.width / 2 and oval.centre_x + oval.width / 2 < 1.0
    assert abs(oval.centre_x - 0.5) < 0.01  # a frontal face is symmetric


def test_a_masked_render_shows_the_face_inside_and_the_background_outside(tmp_path):
    from stimuli.picture.mask import Oval

    background = (0.2, 0.3, 0.4, 1.0)
    records = {}
    for expression in ("surprise", "happiness"):
        for view in ("frontal", "profile"):
            spec = FaceSpec.parse(expression=expression, recipes="emfacs")
            masked, plain = tmp_path / f"{expression}-{view}.png", tmp_path / f"{expression}-{view}-plain.png"
            records[expression, view] = render_image(spec, masked, RenderOptions(size=128, mask=True, view=view,
                                                                                 background=background))
            render_image(spec, plain, RenderOptions(size=128, view=view, background=background))
            pixels, meta = read_image(masked)
            face, _ = read_image(plain)
            oval = records[expression, view]["render"]["mask_oval"]
            assert meta["render"]["mask_oval"] == oval
            coverage = oval_mask(128, Oval(**oval))
            assert (pixels[coverage == 1.0][:, :3] == face[coverage == 1.0][:, :3]).all()  # the face, inside
            assert (np.abs(pixels[coverage == 0.0][:, :3].astype(int) - [124, 149, 170]) <= 1).all()  # outside
    for view in ("frontal", "profile"):  # the oval follows the view, never the expression
        assert records["surprise", view]["render"]["mask_oval"] == records["happiness", view]["render"]["mask_oval"]
    ovals = {view: records["surprise", view]["render"]["mask_oval"] for view in ("frontal", "profile")}
    assert ovals["frontal"] != ovals["profile"]
