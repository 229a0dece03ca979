"""The designer's routes over HTTP (Starlette's test client, the real renderer on Mesa through EGL)."""

from __future__ import annotations

import shlex

import numpy as np
import pytest
from starlette.testclient import TestClient

from stimuli.output.images import read_image
from study.designer.app import create_design_app


@pytest.fixture(scope="module")
def client():
    with TestClient(create_design_app()) as c:
        yield c


def frame(client, query: str, seq: int = 0, page: str = "t") -> np.ndarray:
    r = client.get(f"/api/frame?{query}", headers={"x-facsim-seq": str(seq), "x-facsim-page": page})
    assert r.status_code == 200, r.text
    return whole_frame(r)


def whole_frame(r) -> np.ndarray:
    """The frame a /api/frame answer carries: its rectangle's bytes placed on the background fill."""
    size = int(r.headers["x-facsim-size"])
    x, y, w, h = (int(v) for v in r.headers["x-facsim-rect"].split(","))
    fill = [int(v) for v in r.headers["x-facsim-fill"].split(",")]
    assert len(r.content) == w * h * 4 and len(fill) == 4
    out = np.tile(np.array(fill, np.uint8), (size, size, 1))
    out[y:y + h, x:x + w] = np.frombuffer(r.content, np.uint8).reshape(h, w, 4)
    return out


def test_the_page_and_its_files_are_served_with_the_security_headers(client):
    r = client.get("/")
    assert r.status_code == 200 and "facsim designer" in r.text
    assert "script-src 'self'" in r.headers["content-security-policy"]
    for module in ("/static/boot.js", "/static/designer.js"):  # a browser runs a module only if it is JavaScript
        assert client.get(module).headers["content-type"].startswith("text/javascript"), module
    assert 'type="module" src="static/boot.js"' in r.text
    assert client.get("/static/../state.py").status_code == 404
    assert client.get("/static/nothing.js").status_code == 404


def test_options_list_what_the_rig_can_show(client):
    o = client.get("/api/options").json()
    codes = {a["code"]: a for a in o["aus"]}
    assert 12 in codes and codes[12]["name"] == "Lip Corner Puller" and codes[12]["laterality"] != "none"
    assert 31 not in codes  # declared unsupported on the default rig
    assert o["poles"] == ["happiness", "anger", "sadness", "fear"]
    assert "fear" in o["recipes"]["alkawaz2015"] and o["letters"]["names"] == ["A", "B", "C", "D", "E"]


def test_frames_change_with_the_map_point_and_the_aus(client):
    neutral = frame(client, "size=64")
    happy = frame(client, "size=64&map=0,1")
    assert neutral.shape == (64, 64, 4) and (neutral[..., 3] == 255).all()
    assert np.abs(neutral.astype(int) - happy.astype(int)).max() > 40
    brow = frame(client, "size=64&au=4E")
    assert (brow != neutral).any()
    assert (frame(client, "size=64&map=0,1") == happy).all()  # deterministic


def test_a_frame_is_the_picture_facsim_render_writes(client, tmp_path):
    from facsim.cli import main

    query = ("size=64&map=-0.4,0.6&au=L12:0.3&view=three-quarter-right&light=studio&background=100&mask=1"
             "&identity=f-old-b&calibrate=1")
    shown = frame(client, query)
    s = client.get(f"/api/state?{query}").json()
    argv = shlex.split(s["command"])[2:-1] + [str(tmp_path / "face.png")]
    assert main(["render", *argv]) == 0
    pixels, meta = read_image(tmp_path / "face.png")
    assert (pixels[..., :3] == shown[..., :3]).all()
    assert meta["face"]["spec"]["map_point"] == [-0.4, 0.6]
    assert meta["face"]["intensity_calibration"]  # the identity's factors, recorded
    assert (shown != frame(client, query.replace("&identity=f-old-b&calibrate=1", ""))).any()


def test_the_download_is_the_png_with_its_metadata(client, tmp_path):
    r = client.get("/api/image.png?size=64&expression=fear:C")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.headers["content-disposition"].startswith('attachment; filename="face-')
    (tmp_path / "d.png").write_bytes(r.content)
    pixels, meta = read_image(tmp_path / "d.png")
    assert pixels.shape[:2] == (64, 64)
    assert meta["face"]["spec"]["expression"] == "fear:0.5" and "versions" in meta  # C, written as its weight
    assert (pixels[..., :3] == frame(client, "size=64&expression=fear:C")[..., :3]).all()


def test_bad_values_answer_400_naming_the_key(client):
    for route in ("frame", "state", "image.png"):
        r = client.get(f"/api/{route}?au=99&size=64")
        assert r.status_code == 400 and r.json()["key"] == "au" and "99" in r.json()["error"]
    r = client.get("/api/frame?size=64", headers={"x-facsim-seq": "x"})
    assert r.status_code == 400 and r.json()["key"] == "x-facsim-seq"


def test_a_request_older_than_the_pages_newest_is_dropped(client):
    assert frame(client, "size=64&map=0.5,0", seq=10, page="drop").shape == (64, 64, 4)
    r = client.get("/api/frame?size=64&map=0.2,0", headers={"x-facsim-seq": "9", "x-facsim-page": "drop"})
    assert r.status_code == 204
    assert frame(client, "size=64&map=0.2,0", seq=3, page="another").shape == (64, 64, 4)  # pages are separate
    assert client.app.app.state.designer.frames.frames_skipped >= 1


def test_serve_offers_the_designer_behind_the_experimenter_token(make_study, study_app):
    token = "designer-test-token-0123456789"
    with study_app(make_study(), token=token) as c:
        assert c.get("/experimenter/design/api/options").status_code == 401
        page = c.get("/experimenter/design/", headers={"accept": "text/html"})
        assert page.status_code == 401 and "token" in page.text  # the login form
        auth = {"authorization": f"Bearer {token}"}
        assert "facsim designer" in c.get("/experimenter/design/", headers=auth).text
        r = c.get("/experimenter/design", headers=auth, follow_redirects=False)
        assert r.status_code == 307 and r.headers["location"] == "/experimenter/design/"
        r = c.get("/experimenter/design/api/frame?size=64", headers=auth)
        w, h = (int(v) for v in r.headers["x-facsim-rect"].split(",")[2:])
        assert r.status_code == 200 and 0 < len(r.content) == w * h * 4 < 64 * 64 * 4
        assert "/experimenter/design/" in c.get("/experimenter", headers=auth).text


def test_an_imported_rig_works_in_the_designer(obj_head, tmp_path):
    from stimuli.rig.importing import import_rig

    imported = import_rig(obj_head.write(tmp_path / "head"))
    with TestClient(create_design_app(imported.rig)) as c:
        codes = {a["code"] for a in c.get("/api/options").json()["aus"]}
        assert {12, 26, 45} <= codes and 4 not in codes  # only what its five ARKit targets can show
        rest = frame(c, "size=64")
        assert (frame(c, "size=64&au=26") != rest).sum() > 40  # the jaw drops
        r = c.get("/api/frame?size=64&au=4")
        assert r.status_code == 400 and r.json()["key"] == "au"


def test_a_preview_is_the_same_picture_without_multisampling(client):
    r = client.get("/api/frame?size=64&map=0.6,0.6", headers={"x-facsim-quality": "preview"})
    assert r.status_code == 200 and r.headers["x-facsim-quality"] == "preview"
    preview = whole_frame(r).astype(int)
    exact = frame(client, "size=64&map=0.6,0.6").astype(int)
    diff = np.abs(preview - exact).max(axis=2)
    assert diff.max() > 0  # edges differ...
    assert (diff > 8).mean() < 0.15 and np.abs(preview - exact).mean() < 3  # ...the picture does not
    r = client.get("/api/frame?size=64", headers={"x-facsim-quality": "draft"})
    assert r.status_code == 400 and r.json()["key"] == "x-facsim-quality"


def test_a_waiting_request_is_answered_at_once_when_a_newer_one_arrives():
    import asyncio
    import time
    from urllib.parse import parse_qs

    from stimuli.rig import FaceRig
    from study.designer.frames import FrameMaker
    from study.designer.state import DesignState

    maker = FrameMaker(FaceRig.default())
    states = [DesignState.from_query(parse_qs(f"size=256&map=0,0.{i}")) for i in range(3)]

    async def timed(i):
        t = time.perf_counter()
        f = await maker.frame(states[i], "p", seq=i + 1)
        return f, time.perf_counter() - t

    async def scene():
        first = asyncio.create_task(timed(0))  # being drawn
        await asyncio.sleep(0.005)
        second = asyncio.create_task(timed(1))  # waits for the worker...
        await asyncio.sleep(0.005)
        third = asyncio.create_task(timed(2))  # ...and is superseded by this one
        return await asyncio.gather(first, second, third)

    try:
        (f1, t1), (f2, t2), (f3, t3) = asyncio.run(scene())
    finally:
        maker.close()
    assert f1 is not None and f3 is not None and f2 is None
    assert t2 < t1  # answered before the frame in progress was done, not after its turn
    assert maker.frames_drawn == 2


def test_a_render_process_that_dies_is_replaced(client):
    import os
    import signal

    frame(client, "size=64&map=0.1,0")
    maker = client.app.app.state.designer.frames
    pid = maker._process.proc.pid
    os.kill(pid, signal.SIGKILL)
    maker._process.proc.join()
    again = frame(client, "size=64&map=0.1,0")  # answered by a new render process
    assert again.shape == (64, 64, 4)
    assert maker._process.proc.pid != pid


def test_the_login_returns_to_the_experimenter_page_asked_for_and_nowhere_else():
    from study.server.experimenter import _login_form, _return_path

    assert _return_path("/experimenter/design/") == "/experimenter/design/"
    for elsewhere in ("https://evil.example/", "//evil.example", "/study", "/experimenter/../study",
                      "/experimenter/design/?x=1", "/experimenter/login", ""):
        assert _return_path(elsewhere) == "/experimenter"
    assert 'name="next" value="/experimenter/design/"' in _login_form("/experimenter/design/")
    assert 'name="next"' not in _login_form("/experimenter")


def test_an_error_in_the_render_process_comes_back_with_its_message(client):
    from stimuli.errors import FacsimError
    from stimuli.facs.recipes import get_recipe

    frame(client, "size=64")
    maker = client.app.app.state.designer.frames
    with pytest.raises(FacsimError, match="joy"):  # UnknownNameError takes other arguments than its message
        maker._process.call(get_recipe, "alkawaz2015", "joy")
    assert frame(client, "size=64").shape == (64, 64, 4)  # and the render process carries on


def test_without_a_render_process_the_same_frames_are_drawn_here(client):
    import asyncio
    from urllib.parse import parse_qs

    from stimuli.rig import FaceRig
    from study.designer.frames import FrameMaker
    from study.designer.state import DesignState

    maker = FrameMaker(FaceRig.default(), process=False)
    try:
        s = DesignState.from_query(parse_qs("size=64&map=0.2,0.7"))
        here = asyncio.run(maker.frame(s, "p", 1))
        png, name = asyncio.run(maker.png(s))
    finally:
        maker.close()
    there = frame(client, "size=64&map=0.2,0.7")
    assert here.pixels().tolist() == there.tolist()
    assert png.startswith(b"\x89PNG") and name.endswith(".png")


def test_a_frame_is_sent_as_the_rectangle_that_holds_the_face():
    """The bytes on the wire are the face's bounding rectangle; everything outside it is the background, so
    the rebuilt frame is the whole picture, pixel for pixel (here against a frame drawn without cropping)."""
    from stimuli.rig import FaceRig
    from urllib.parse import parse_qs

    from study.designer.frames import _Drawer, crop_to_face
    from study.designer.state import DesignState

    drawer = _Drawer(FaceRig.default())
    try:
        s = DesignState.from_query(parse_qs("size=96&map=-0.4,0.6&view=three-quarter-left"))
        f = drawer.draw(s, preview=False)
    finally:
        drawer.close()
    full = f.pixels()
    x, y, w, h = f.rect
    assert 0 < w * h < 96 * 96 and len(f.rgba) == w * h * 4
    outside = np.ones((96, 96), bool)
    outside[y:y + h, x:x + w] = False
    assert (full[outside] == np.frombuffer(f.fill, np.uint8)).all()
    # every edge of the rectangle holds a face pixel: it is the smallest one
    inner = full[y:y + h, x:x + w].view(np.uint32)[..., 0] != np.frombuffer(f.fill, np.uint32)[0]
    assert inner[0].any() and inner[-1].any() and inner[:, 0].any() and inner[:, -1].any()
    # a frame whose corners differ (no single background) is sent whole; an empty one as nothing
    odd = full.copy()
    odd[0, 0] = (1, 2, 3, 255)
    data, rect, _ = crop_to_face(odd)
    assert rect == (0, 0, 96, 96) and data == odd.tobytes()
    data, rect, fill = crop_to_face(np.full((8, 8, 4), 7, np.uint8))
    assert (data, rect, fill) == (b"", (0, 0, 0, 0), bytes([7, 7, 7, 7]))
