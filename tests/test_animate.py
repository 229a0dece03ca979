"""Clips (issue 21 part 2): every output format decoded with PyAV, the same library that wrote it, and checked
for frame count, frame times, a monotonic rise and fall, the record in the sidecar and the tags, and the
lossless apex frame against ``facsim render`` of the apex weights, pixel for pixel. Small frames (64 px, 10 fps)."""

from __future__ import annotations

import json
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from facsim.cli import main
from stimuli.face import FaceSpec
from stimuli.motion import Phases, Timeline
from stimuli.output import read_image
from stimuli.output.clips import CLIP_FORMATS, clip_sidecar_path, read_clip
from stimuli.picture.clip import render_clip
from stimuli.picture.options import RenderOptions

FPS, SIZE = 10, 64
PHASES = Phases(rise=300, apex=200, offset=300)  # frames at 0, 100, ... 800 ms: 9 frames, apex 300-500 ms
OPTIONS = RenderOptions(size=SIZE)
# a container's clock: Matroska and WebM keep whole ms, APNG and GIF their delays in 1/100 s or finer
TIME_TOLERANCE = {".webm": Fraction(1, 2000), ".mkv": Fraction(1, 2000), ".mp4": 0, ".apng": Fraction(1, 2000),
                  ".gif": Fraction(1, 200), "": 0}
LOSSLESS = [e for e, f in CLIP_FORMATS.items() if f.lossless]
# the mean sRGB code difference a frame may have from the lossless frame (lossy codecs, GIF's palette)
LOSSY_TOLERANCE = {".webm": 3.0, ".mp4": 3.0, ".gif": 25.0}


@pytest.fixture(scope="module")
def clips(tmp_path_factory, rig, gl_ctx):
    from stimuli.render.renderer import FaceRenderer

    folder = tmp_path_factory.mktemp("clips")
    tl = Timeline.expression(FaceSpec.parse("fear:E"), PHASES)
    out = {}
    with FaceRenderer(rig, size=SIZE, ctx=gl_ctx) as r:
        for ext in CLIP_FORMATS:
            path = folder / f"fear{ext or '_frames'}"
            out[ext] = (path, render_clip(tl, path, OPTIONS, fps=FPS, renderer=r))
    return out


def _change(frames):
    """Mean |frame - first frame| per frame (how far the face has moved from neutral)."""
    first = frames[0].astype(np.int32)
    return np.array([np.abs(f.astype(np.int32) - first).mean() for f in frames])


@pytest.mark.parametrize("ext", list(CLIP_FORMATS), ids=lambda e: e or "png-frames")
def test_every_format_decodes_to_the_frames_and_times_asked_for(clips, ext):
    path, record = clips[ext]
    frames, times, tags = read_clip(path)
    assert len(frames) == 9 == len(record["frames"]) == record["timeline"]["frames"]
    assert all(f.shape == (SIZE, SIZE, 3) for f in frames)
    for k, t in enumerate(times):
        assert abs(t - Fraction(k, FPS)) <= TIME_TOLERANCE[ext], (k, t)
    assert [Fraction(row["time_ms_exact"]) for row in record["frames"]] == [Fraction(100 * k) for k in range(9)]
    change = _change(frames)
    assert np.all(np.diff(change[:4]) > 0) and np.all(np.diff(change[5:]) < 0)  # rise, then fall
    assert change[-1] <= 1.0  # back to neutral
    side = json.loads(clip_sidecar_path(path).read_text())
    assert side["timeline"]["phases"]["rise"] == 300 and len(side["frames"]) == 9
    assert side["frames"][4]["expression_weights"] == {"fear": 1.0}
    if CLIP_FORMATS[ext].tags:
        assert tags == side
    if ext not in LOSSLESS:
        reference = read_clip(clips[".mkv"][0])[0]
        diff = max(np.abs(f.astype(int) - g).mean() for f, g in zip(frames, reference))
        assert diff <= LOSSY_TOLERANCE[ext]


@pytest.mark.parametrize("ext", LOSSLESS, ids=lambda e: e or "png-frames")
def test_lossless_apex_frames_equal_facsim_render_pixel_for_pixel(clips, ext, tmp_path):
    still = tmp_path / "apex.png"
    p = subprocess.run([sys.executable, "-m", "facsim", "render", "--expression", "fear:E", "--size", str(SIZE),
                        "-o", str(still)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    reference = read_image(still)[0]
    frames = read_clip(clips[ext][0])[0]
    for k in (3, 4, 5):  # 300, 400 and 500 ms: the apex
        assert np.array_equal(frames[k], reference), k
    assert not np.array_equal(frames[2], reference)


def test_the_command_line_makes_the_same_lossless_bytes_twice(tmp_path):
    args = ["animate", "--expression", "fear:E", "--rise", "200", "--apex", "100", "--offset", "200", "--fps", "10",
            "--size", "64", "--blink", "natural:30", "--seed", "4"]
    a, b = tmp_path / "a.mkv", tmp_path / "b.mkv"
    for out in (a, b):
        p = subprocess.run([sys.executable, "-m", "facsim", *args, "-o", str(out)], capture_output=True, text=True,
                           timeout=300)
        assert p.returncode == 0, p.stderr
    assert a.read_bytes() == b.read_bytes()
    record = json.loads((tmp_path / "a.mkv.json").read_text())
    assert record["timeline"]["blinks"]["seed"] == 4 and record["render"]["size"] == 64


def test_morph_path_and_tints_over_time(tmp_path, rig, gl_ctx, capsys):
    out = tmp_path / "path.apng"
    assert main(["animate", "--path", "0,0@0;0.8,0@200;0,-0.8@400", "--fps", "10", "--size", "32",
                 "--tint", "anger-flush:0.8@expression", "--au", "53B", "--rise", "100", "--apex", "200",
                 "--offset", "0", "--au-timing", "53:delay=100",
                 "-o", str(out)]) == 0
    record = json.loads((tmp_path / "path.apng.json").read_text())
    assert record["timeline"]["kind"] == "path" and len(record["frames"]) == 5
    assert [f["head_pose"]["pitch_deg"] > 0 for f in record["frames"]] == [False, False, True, True, True]
    strengths = [json.dumps(f["tints"]) for f in record["frames"]]
    assert len(set(strengths)) > 1  # the coupled tint follows the expression's weight
    out = tmp_path / "morph.mkv"
    assert main(["animate", "--morph", "happiness,sadness", "--rise", "200", "--apex", "0", "--offset", "0",
                 "--fps", "10", "--size", "32", "--background", "transparent", "-o", str(out)]) == 0
    frames = read_clip(out, alpha=True)[0]
    assert len(frames) == 3 and frames[0][0, 0, 3] == 0


@pytest.mark.parametrize("args, option", [
    (["--rise", "-100"], "--rise"),
    (["--apex", "x"], "--apex"),
    (["--easing", "bouncy"], "--easing"),
    (["--fps", "0"], "--fps"),
    (["--fps", "500"], "--fps"),
    (["--au-timing", "7:delay=100"], "--au-timing"),
    (["--au-timing", "99:delay=100"], "--au-timing"),
    (["--au-timing", "6:later=100"], "--au-timing"),
    (["--blink", "natural:0"], "--blink"),
    (["--path", "0,0"], "--path"),
    (["--morph", "happiness,sadness"], "--morph"),
    (["-o", "OUT.avi"], "--output"),
    (["--background", "transparent", "-o", "OUT.mp4"], "--output"),
    (["--mask", "-o", "OUT.webm"], "--output"),
    (["--size", "63"], "--size"),
])
def test_bad_input_is_one_line_naming_the_option_exit_2_nothing_written(tmp_path, capsys, args, option):
    argv = ["animate", "--expression", "happiness", "--rise", "100", "--apex", "0", "--offset", "0", "--size", "32",
            "-o", str(tmp_path / "x.webm")]
    argv += [str(tmp_path / a) if a.startswith("OUT") else a for a in args]
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert option in err[-1], err
    assert list(tmp_path.iterdir()) == []


def test_the_writer_thread_changes_no_byte_and_a_failure_leaves_nothing(tmp_path):
    from stimuli.output.clips import ClipWriter

    rng = np.random.default_rng(0)
    source = [np.concatenate([rng.random((32, 32, 3), dtype=np.float32), np.ones((32, 32, 1), np.float32)], 2)
              for _ in range(4)]
    for threaded in (False, True):
        with ClipWriter(tmp_path / f"{threaded}.mkv", 10, (32, 32), threaded=threaded) as w:
            for f in source:
                frame = f.copy()
                w.write(frame)
                frame[...] = 0  # the caller reuses its array: what was written is what was given
            w.finish({"frames": 4})
    assert (tmp_path / "False.mkv").read_bytes() == (tmp_path / "True.mkv").read_bytes()
    with pytest.raises(ValueError, match="shape"):
        with ClipWriter(tmp_path / "bad.webm", 10, (32, 32)) as w:
            w.write(np.zeros((32, 32, 4), np.float32))
            w.write(np.zeros((16, 16, 4), np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["False.mkv", "False.mkv.json", "True.mkv",
                                                         "True.mkv.json"]


def test_every_lossless_frame_is_the_picture_of_its_weights(tmp_path, rig, gl_ctx):
    """Mid-movement frames too, with a tint coupled to the expression's weight: each frame of the clip equals
    render_image of the face the timeline gives at that frame's time."""
    from stimuli.picture.image import render_image
    from stimuli.render.renderer import FaceRenderer

    tl = Timeline.expression(FaceSpec.parse("anger:D", aus=["51B"]), Phases(rise=200, apex=0, offset=200),
                             au_phases={51: Phases(rise=200, apex=0, offset=200, delay=100)})
    options = RenderOptions(size=SIZE, tints=("anger-flush:0.8@expression",))
    with FaceRenderer(rig, size=SIZE, ctx=gl_ctx) as r:
        render_clip(tl, tmp_path / "a.mkv", options, fps=FPS, renderer=r)
        frames = read_clip(tmp_path / "a.mkv")[0]
        assert len(frames) == 6
        for k, t in enumerate(tl.frame_times(FPS)):
            render_image(tl.face_at(t, rig), tmp_path / f"{k}.png", options, renderer=r)
            assert np.array_equal(frames[k], read_image(tmp_path / f"{k}.png")[0]), k
