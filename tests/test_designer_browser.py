"""The expression designer in real headless Chromium against the real ``facsim design`` server: dragging on the
map and moving AU sliders change the face, a saved face rendered by ``facsim render`` gives the pixels the
page showed, a bad link gives a clear message, and stale frames are dropped rather than queued."""

from __future__ import annotations

import base64
import shlex
import subprocess
import sys
import urllib.request
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np
import pytest

from stimuli.output.images import read_image

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


@pytest.fixture(scope="module")
def server(chromium, serve):
    """The URL of ``facsim design`` on its own."""
    return serve.designer().url


@pytest.fixture
def page(new_page):
    page, console = new_page(1300, 950)
    page.console = console
    return page


def open_page(page, server, query: str = "", frames: int = 1):
    page.goto(f"{server}/?{query}")
    wait_frames(page, frames)


def wait_frames(page, n: int, timeout: float = 60.0):
    page.wait_for_function("(n) => window.facsimDesigner && window.facsimDesigner.stats.frames >= n", arg=n,
                           timeout=timeout * 1000)


def settle(page, timeout: float = 30.0):
    """Until every input has been shown and the exact frame of the last one is on the canvas."""
    page.wait_for_function("() => { const d = window.facsimDesigner; return d.ready && d.stats.latencies.length"
                           " >= d.stats.inputs && d.exact(); }", timeout=timeout * 1000)


def shown(page) -> np.ndarray:
    """The canvas's pixels, exactly as put there."""
    data = page.evaluate("""() => { const c = document.getElementById('face');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let s = ''; for (let i = 0; i < d.length; i += 8192) s += String.fromCharCode(...d.subarray(i, i + 8192));
        return [c.width, btoa(s)]; }""")
    size, b64 = data
    return np.frombuffer(base64.b64decode(b64), np.uint8).reshape(size, size, 4)


def url_state(page) -> dict:
    return parse_qs(urlparse(page.url).query)


def drag(page, points, steps: int = 1):
    """Press on the map at the first point, move through the others (``steps`` mouse events per segment,
    sent without a round trip to Python in between), release."""
    box = page.locator("#pad").bounding_box()
    at = [(box["x"] + box["width"] * (x + 1) / 2, box["y"] + box["height"] * (1 - y) / 2) for x, y in points]
    page.mouse.move(*at[0])
    page.mouse.down()
    for p in at[1:]:
        page.mouse.move(*p, steps=steps)
    page.mouse.up()


def test_dragging_on_the_map_changes_the_face_and_the_link(page, server):
    open_page(page, server, "size=128")
    neutral = shown(page)
    drag(page, [(0.0, 0.0), (0.2, 0.4), (0.0, 0.9)])  # toward happiness (+y)
    settle(page)
    page.wait_for_function("() => location.search.includes('map=')")
    happy = shown(page)
    assert np.abs(happy.astype(int) - neutral.astype(int)).max() > 30
    x, y = (float(c) for c in url_state(page)["map"][0].split(","))
    assert abs(x) < 0.02 and abs(y - 0.9) < 0.02
    assert page.locator("#map-out").inner_text().startswith("x 0.0")
    assert page.console.errors == []


def test_an_au_slider_changes_the_face(page, server):
    open_page(page, server, "size=128")
    before = shown(page)
    slider = page.locator("#au-4")  # Brow Lowerer
    slider.focus()
    for _ in range(60):
        page.keyboard.press("ArrowRight")
    settle(page)
    page.wait_for_function("() => location.search.includes('au=4')")
    after = shown(page)
    assert (after != before).any()
    assert url_state(page)["au"] == ["4:0.600"] or url_state(page)["au"][0].startswith("4")
    assert "0.60" in page.locator(".au[data-code='4'] .letter").inner_text()
    assert page.console.errors == []


def test_a_saved_face_rendered_by_facsim_render_gives_the_pixels_shown(page, server, tmp_path):
    open_page(page, server, "size=128&map=-0.5,0.3&au=R12:0.35&view=three-quarter-left&light=studio&mask=1"
                            "&skin=preset:ita-brown&tint=anger-flush:0.5")
    settle(page)
    page.click("#save-button")
    page.wait_for_selector("#saved:not([hidden])")
    command = page.locator("#command").input_value()
    item = page.locator("#protocol-item").input_value()
    assert "[[stimuli.blocks.items]]" in item and "map = [-0.5, 0.3]" in item
    argv = shlex.split(command)
    assert argv[:2] == ["facsim", "render"]
    out = tmp_path / "face.png"
    done = subprocess.run([sys.executable, "-m", "facsim", "render", *argv[2:-2], "-o", str(out)], cwd=REPO,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    written, meta = read_image(out)
    on_page = shown(page)
    assert written.shape[:2] == on_page.shape[:2] == (128, 128)
    assert (written[..., :3] == on_page[..., :3]).all()
    assert meta["render"]["skin"] == "preset:ita-brown"
    href = page.locator("#download").get_attribute("href")
    assert href.startswith("api/image.png?") and "map=-0.5,0.3" in href


def test_a_frame_whose_face_rectangle_shrinks_leaves_no_trace_of_the_last(page, server):
    """Frames come as the rectangle that holds the face: after a profile (a wide rectangle), a frontal view
    and a new background, the canvas holds exactly the frame the server draws for the page's state, the
    background included."""
    def served() -> tuple[np.ndarray, tuple]:
        with urllib.request.urlopen(f"{server}/api/frame?{urlparse(page.url).query}") as r:
            rect = tuple(int(v) for v in r.headers["x-facsim-rect"].split(","))
            fill = np.array([int(v) for v in r.headers["x-facsim-fill"].split(",")], np.uint8)
            body = r.read()
        x, y, w, h = rect
        out = np.tile(fill, (128, 128, 1))
        out[y:y + h, x:x + w] = np.frombuffer(body, np.uint8).reshape(h, w, 4)
        return out, rect

    open_page(page, server, "size=128&view=profile-left&map=0.3,0.6")
    settle(page)
    _, wide = served()
    page.select_option("#view", "frontal")
    page.wait_for_function("() => location.search.includes('view=frontal') || !location.search.includes('view=')")
    settle(page)
    expect, narrow = served()
    assert narrow[0] > wide[0] or narrow[0] + narrow[2] < wide[0] + wide[2]  # the profile reached further out
    np.testing.assert_array_equal(shown(page), expect)
    page.fill("#background", "#336699")
    page.press("#background", "Enter")
    page.wait_for_function("() => location.search.includes('background=')")
    settle(page)
    expect, (x, y, w, h) = served()
    assert 0 < w * h < 128 * 128 and tuple(expect[0, 0, :3]) == (0x33, 0x66, 0x99)
    np.testing.assert_array_equal(shown(page), expect)
    assert page.console.errors == []


@pytest.mark.parametrize("query, key", [("au=99", "au"), ("map=3,0", "map"), ("view=sideways", "view"),
                                        ("expression=joy", "expression"), ("bogus=1", "bogus")])
def test_a_bad_link_gives_a_clear_message_and_a_working_page(page, server, query, key):
    open_page(page, server, f"size=64&{query}")
    message = page.locator("#message")
    assert message.is_visible()
    text = message.inner_text()
    assert f'"{key}"' in text and "left out" in text
    assert shown(page).shape == (64, 64, 4)  # the rest of the link was kept
    drag(page, [(0, 0), (0.5, 0.5)])
    settle(page)
    page.wait_for_function("() => location.search.includes('map=')")
    assert "size" in url_state(page)
    # the browser logs the refused check of the bad link (a 400), and nothing else
    assert [e for e in page.console.errors if "status of 400" not in e] == []


def rush(page, points):
    """Press on the map at the first point, move through the others and release, all within one task of the
    page: far faster than frames can be drawn."""
    page.evaluate("""(points) => { const pad = document.getElementById('pad'), r = pad.getBoundingClientRect();
        const at = ([x, y]) => ({clientX: r.left + r.width * (x + 1) / 2, clientY: r.top + r.height * (1 - y) / 2,
                                 pointerId: 7, bubbles: true});
        pad.dispatchEvent(new PointerEvent('pointerdown', at(points[0])));
        for (const p of points.slice(1)) pad.dispatchEvent(new PointerEvent('pointermove', at(p)));
        pad.dispatchEvent(new PointerEvent('pointerup', at(points[points.length - 1]))); }""", points)


def test_when_the_browser_falls_behind_frames_are_dropped_not_queued(page, server):
    open_page(page, server, "size=512")
    points = [(0.9 * np.sin(i / 20), 0.9 * np.cos(i / 13)) for i in range(300)] + [(0.3, -0.6)]
    rush(page, points)  # 300 moves
    settle(page)
    page.wait_for_timeout(300)  # the link follows the state within 200 ms
    st = page.evaluate("() => window.facsimDesigner.stats")
    assert st["inputs"] >= 300
    assert st["requests"] <= 10 and st["frames"] <= 10  # intermediate faces were dropped...
    # ...so no backlog builds: queued, 120 frames of 512 px would take seconds after the last move
    assert max(st["latencies"]) < 1500 and st["settle"] and st["settle"][-1] < 1500
    assert st["stale"] == 0
    assert len(st["latencies"]) == st["inputs"]  # ...but every input was answered by a newer face
    assert st["exactFrames"] >= 1 and page.locator("#quality").inner_text().startswith("exact")
    x, y = (float(c) for c in url_state(page)["map"][0].split(","))
    assert abs(x - points[-1][0]) < 0.02 and abs(y - points[-1][1]) < 0.02
    # the last face shown is the last cursor position's
    page.goto(f"{server}/?{urlparse(page.url).query}")
    wait_frames(page, 1)
    settle(page)
    final = shown(page)
    page.goto(f"{server}/?size=512")
    wait_frames(page, 1)
    assert (shown(page) != final).any()


def test_the_shipped_page_takes_no_benchmark_switches(page, server):
    """The designs the benchmark compares (exact frames throughout, more requests in flight, one exact frame
    per input in order) are options of startDesigner that bench/designer_speed.py sets in its own boot; the
    page as served keeps its design whatever its link says."""
    open_page(page, server, "size=128#queue&exact&inflight=100")
    rush(page, [(0.9 * np.sin(i / 10), 0.9 * np.cos(i / 7)) for i in range(100)])
    settle(page)
    st = page.evaluate("() => window.facsimDesigner.stats")
    assert st["inputs"] >= 100
    assert st["requests"] <= 10  # folded: not one request per input (queue), nor up to 100 at once (inflight)
    assert st["exactFrames"] < st["frames"]  # previews while the cursor moved (not exact throughout)
    assert page.console.errors == []


def test_facsim_serve_offers_the_designer_after_the_experimenter_logs_in(web_client, make_study, serve, new_page):
    with serve.study(make_study("lab")) as server:
        page, console = new_page(1300, 950)
        page.goto(f"{server.url}/experimenter/design/?map=0,0.8&size=128")
        assert "Experimenter login" in page.content()  # the token is needed
        page.fill("input[name=token]", server.token)
        page.click("button[type=submit]")
        page.wait_for_url(f"{server.url}/experimenter/design/")  # back where the experimenter was going
        wait_frames(page, 1)
        drag(page, [(0, 0), (-0.6, -0.4)])
        settle(page)
        assert shown(page).shape == (512, 512, 4)
        assert [e for e in console.errors if "status of 401" not in e] == []  # only the page before the login


def served_frame(server: str, query: str) -> np.ndarray:
    """The whole frame ``/api/frame`` draws for ``query``."""
    with urllib.request.urlopen(f"{server}/api/frame?{query}") as r:
        size = int(r.headers["x-facsim-size"])
        x, y, w, h = (int(v) for v in r.headers["x-facsim-rect"].split(","))
        fill = np.array([int(v) for v in r.headers["x-facsim-fill"].split(",")], np.uint8)
        body = r.read()
    out = np.tile(fill, (size, size, 1))
    out[y:y + h, x:x + w] = np.frombuffer(body, np.uint8).reshape(h, w, 4)
    return out


def test_a_timeline_is_scrubbed_played_and_saved(page, server):
    """Set a timeline, scrub to a frame (the canvas holds the server's frame at that time), play it (the face
    moves through several frames, the readout follows), save it (the item's timeline keys, facsim animate)."""
    open_page(page, server, "size=128&expression=happiness:D&au=4:0.3")
    assert page.locator("#player").is_hidden()
    page.check("#motion")
    page.wait_for_selector("#player:not([hidden])")
    for key, value in (("rise", "600"), ("apex", "300"), ("offset", "300"), ("fps", "10"), ("delays", "4:100")):
        page.fill(f"#{key}", value)
        page.press(f"#{key}", "Enter")
    page.select_option("#easing", "sigmoid")
    page.wait_for_selector("#slope-box:not([hidden])")
    page.wait_for_function("() => location.search.includes('delays=4:100') && location.search.includes('easing=')")
    assert "14 frames over 1300 ms" in page.locator("#timeline-about").inner_text()
    page.locator("#scrub").fill("3")
    page.wait_for_function("() => location.search.includes('frame=3')")
    settle(page)
    np.testing.assert_array_equal(shown(page), served_frame(server, urlparse(page.url).query))
    assert page.locator("#time-out").inner_text().startswith("t = 300 / 1300 ms · frame 4 of 14 · rise")
    rising = shown(page)

    page.click("#play")
    page.wait_for_function("() => !window.facsimDesigner.play.on", timeout=30_000)
    settle(page)
    play = page.evaluate("() => window.facsimDesigner.play")
    assert len(set(play["shown"])) >= 3 and play["shown"] == sorted(play["shown"])  # forward in time, frames skipped
    assert page.locator("#time-out").inner_text().startswith("t = 1300 / 1300 ms · frame 14 of 14 · offset")
    page.wait_for_function("() => location.search.includes('frame=13')")  # the link follows within 200 ms
    assert url_state(page)["frame"] == ["13"]
    assert (shown(page) != rising).any()
    page.wait_for_function("() => document.getElementById('play-note').textContent.startsWith('Last play')")

    page.click("#save-button")
    page.wait_for_selector("#clip-box:not([hidden])")
    item = page.locator("#protocol-item").input_value()
    for line in ('motion = "dynamic"', "rise = 600", "apex = 300", "offset = 300", 'easing = "sigmoid:10.0"',
                 "fps = 10", 'delays = { "4" = 100 }', 'expression = "happiness"'):
        assert line in item.splitlines(), line
    clip = shlex.split(page.locator("#clip-command").input_value())
    assert clip[:2] == ["facsim", "animate"] and clip[-2:] == ["-o", "clip.webm"]
    # AU4 starts 100 ms late and every AU leaves the apex together: the others hold it 100 ms longer
    for arg in ("--expression=happiness:0.80", "--rise=600", "--apex=400", "--offset=300", "--easing=sigmoid:10.0",
                "--au-timing=4:delay=100,apex=300", "--fps=10", "--size=128"):
        assert arg in clip, arg
    assert page.locator("#command").input_value().startswith("facsim render --expression=happiness:0.80")
    assert "frame=" not in page.locator("#download").get_attribute("href")
    assert page.console.errors == []
