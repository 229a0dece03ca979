"""Dynamic stimuli in a stimulus set, with the real renderer and encoders: static stills and clips from one
protocol, clips decoded with PyAV, the apex still equal to the clip's apex frames (lossless FFV1), resume after
an interrupted run, shards and two workers byte for byte, the same WebM bytes on a rerun, merge and preview."""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pandas.testing as pdt
import pytest

from stimuli.output.clips import read_clip
from stimuli.output.images import read_image
from stimuli.protocol import expand, load_protocol
from stimuli.sets import manifest as mf
from stimuli.sets.preview import make_preview
from stimuli.sets.progress import Progress
from stimuli.sets.render_set import render_set

PROTOCOL = """
facsim_protocol = 1
[study]
name = "clips-test"
[stimuli]
size = 64
clip_format = "mkv"
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "happiness", "sadness"]
motion = ["static", "dynamic"]
rise = [100]
apex = [100]
offset = [0]
fps = 10
delays = { "6" = 100 }
"""


def load(tmp_path, text=PROTOCOL, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    proto = load_protocol(path)
    return expand(proto), proto.hash


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The design rendered once, uninterrupted, in this process."""
    tmp = tmp_path_factory.mktemp("clips")
    requests, digest = load(tmp)
    result = render_set(requests, tmp / "set", protocol_hash=digest, jobs=1, progress=False)
    return requests, digest, tmp / "set", result


@pytest.fixture(scope="module")
def shards(reference, tmp_path_factory):
    """The design rendered in two shards."""
    requests, digest, _, _ = reference
    tmp = tmp_path_factory.mktemp("shards")
    for i in range(2):
        render_set(requests, tmp / f"part{i}", protocol_hash=digest, shard=f"{i}/2", progress=False)
    return [tmp / f"part{i}" for i in range(2)]


def files(folder):
    """The images, clips and sidecars, by path relative to the set folder."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for d in ("images", "clips", "sidecars")
            if (folder / d).is_dir() for p in (folder / d).iterdir()}


def test_one_protocol_makes_stills_and_clips(reference):
    requests, digest, folder, result = reference
    # neutral (static only), happiness and sadness static and dynamic
    assert (result.n_design, result.n_rendered) == (5, 5)
    frame = mf.read_manifest(folder)
    assert frame["factor.motion"].tolist() == ["static", "static", "dynamic", "static", "dynamic"]
    clips = frame[frame["factor.motion"] == "dynamic"]
    stills = frame[frame["factor.motion"] == "static"]
    assert (clips["file"] == "clips/" + clips["id"] + ".mkv").all() and set(clips["format"]) == {"mkv"}
    assert (stills["file"] == "images/" + stills["id"] + ".png").all()
    assert clips["factor.rise_ms"].tolist() == [100, 100] and set(clips["factor.easing"]) == {"natural"}
    assert stills["factor.rise_ms"].isna().all() and stills["clip.frames"].isna().all()
    assert str(frame["clip.frames"].dtype) == "Int64" and set(clips["clip.codec"]) == {"ffv1"}
    # happiness has AU6, delayed 100 ms: its apex starts at 200 ms; sadness's at 100 ms
    assert clips["clip.apex_onset_ms"].tolist() == [200.0, 100.0]
    assert clips["clip.apex_end_ms"].tolist() == [300.0, 200.0]
    assert clips["clip.fps"].tolist() == [10, 10]
    csv = mf.read_manifest(folder / mf.CSV_NAME)  # the CSV gives the clip columns the same types
    cols = [c for c in frame.columns if c.startswith("clip.")]
    pdt.assert_frame_equal(csv[cols], frame[cols])
    for r in clips.to_dict("records"):
        data = (folder / r["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == r["sha256"] and len(data) == r["file_bytes"]
        decoded, times, tags = read_clip(folder / r["file"])
        assert len(decoded) == r["clip.frames"] and r["clip.duration_ms"] == len(decoded) * 100.0
        side = json.loads((folder / mf.sidecar_file(r["file"])).read_text())
        assert side["manifest"]["clip.frames"] == r["clip.frames"] and len(side["record"]["frames"]) == len(decoded)
        assert tags["timeline"]["fps"] == 10
    # the clips' records live in sidecars/, not beside the clips that may be served
    assert sorted(p.name for p in (folder / "clips").iterdir()) == sorted(f"{i}.mkv" for i in clips["id"])


def test_the_static_still_is_the_clips_apex(reference):
    _, _, folder, _ = reference
    frame = mf.read_manifest(folder)
    for expression in ("happiness", "sadness"):
        rows = frame[frame["factor.expression"] == expression].set_index("factor.motion")
        still = read_image(folder / rows.loc["static", "file"])[0][..., :3]
        decoded, _, _ = read_clip(folder / rows.loc["dynamic", "file"])
        onset = rows.loc["dynamic", "clip.apex_onset_ms"]
        apex = [f for k, f in enumerate(decoded) if k * 100 >= onset]
        assert apex and all(np.array_equal(f, still) for f in apex)  # FFV1: the rendered pixels exactly
        assert not np.array_equal(decoded[0], still)                 # ... and the first frame is neutral
        # the clip's AU and shape cells are its apex face's: the still's
        cols = [c for c in frame.columns if c.startswith(("au.", "shape."))]
        assert rows.loc["static", cols].tolist() == rows.loc["dynamic", cols].tolist()


class _StopAfter(Progress):
    """A progress bar that asks the run to stop (SIGINT, as Ctrl-C does) once ``n`` stimuli are complete."""

    def __init__(self, total, n, **kw):
        super().__init__(total, stream=io.StringIO(), **kw)
        self.n = n

    def advance(self, n=1):
        super().advance(n)
        if self.rendered == self.n:
            os.kill(os.getpid(), signal.SIGINT)


def test_an_interrupted_run_resumes_to_the_same_set(reference, tmp_path):
    requests, digest, folder, _ = reference
    out = tmp_path / "set"
    first = render_set(requests, out, protocol_hash=digest, progress=_StopAfter(len(requests), 3))
    assert first.interrupted and first.n_rendered == 3
    assert len(mf.read_manifest(out)) == 3 and (out / "clips").is_dir()
    (out / "clips" / ".x.mkv.0123456789abcdef0123456789abcdef.tmp").write_bytes(b"half")  # a killed encode
    again = render_set(requests, out, protocol_hash=digest, progress=False)
    assert (again.n_kept, again.n_rendered) == (3, 2)
    pdt.assert_frame_equal(mf.read_manifest(out), mf.read_manifest(folder))
    assert files(out) == files(folder)
    # a damaged clip is rendered again, the same bytes
    clip = mf.read_manifest(out).query("`factor.motion` == 'dynamic'")["file"].iloc[0]
    (out / clip).write_bytes(b"not a clip")
    fixed = render_set(requests, out, protocol_hash=digest, progress=False)
    assert (fixed.n_kept, fixed.n_rendered) == (4, 1)
    assert files(out) == files(folder)


def test_shards_and_workers_give_the_same_set(reference, shards, tmp_path):
    requests, digest, folder, _ = reference
    pdt.assert_frame_equal(mf.merge([mf.read_manifest(p) for p in shards]), mf.read_manifest(folder))
    assert [len(mf.read_manifest(p)) for p in shards] == [3, 2]
    merged = {**files(shards[0]), **files(shards[1])}
    assert merged == files(folder)
    two = render_set(requests, tmp_path / "two", protocol_hash=digest, jobs=2, progress=False)
    assert two.n_rendered == 5 and files(tmp_path / "two") == files(folder)


def test_webm_clips_have_the_same_bytes_on_a_rerun(tmp_path):
    text = PROTOCOL.replace('clip_format = "mkv"', 'clip_format = "webm"').replace(
        '"neutral", "happiness", "sadness"', '"happiness"').replace('["static", "dynamic"]', '["dynamic"]')
    requests, digest = load(tmp_path, text)
    for name in ("a", "b"):
        render_set(requests, tmp_path / name, protocol_hash=digest, progress=False)
    frame = mf.read_manifest(tmp_path / "a")
    assert frame["file"].tolist() == [f"clips/{frame['id'][0]}.webm"] and frame["clip.codec"].tolist() == ["vp9"]
    assert files(tmp_path / "a") == files(tmp_path / "b")
    decoded, _, _ = read_clip(tmp_path / "a" / frame["file"][0])
    assert len(decoded) == frame["clip.frames"][0] == 4  # 0, 100, 200, 300 ms


def test_merge_and_preview_take_clips(reference, shards, tmp_path):
    _, _, folder, _ = reference
    done = subprocess.run([sys.executable, "-m", "facsim", "manifest", "merge", *map(str, shards),
                           "-o", str(tmp_path / "merged")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert files(tmp_path / "merged") == files(folder)
    out, n = make_preview(folder, tmp_path / "sheet.png", by=["motion"])
    assert n == 5 and out.is_file()
    page, _ = make_preview(folder, tmp_path / "sheet.html")
    assert page.read_text().count("<video ") == 2


MOVING_MAPS = """
facsim_protocol = 1
[study]
name = "moving-maps"
[stimuli]
size = 32
clip_format = "mkv"
motion = ["static", "dynamic"]
rise = [100]
apex = [100]
offset = [100]
fps = 10
[[stimuli.blocks]]
design = "list"
motion = ["static"]
[[stimuli.blocks.items]]
expression = "neutral"
[[stimuli.blocks]]
design = "domain-map"
points = [[0.6, -0.8]]
[[stimuli.blocks]]
design = "continuum"
pairs = [["happiness", "sadness"]]
steps = 3
[[stimuli.blocks]]
design = "list"
[[stimuli.blocks.items]]
map = [-0.5, 0.5]
aus = ["4:0.5"]
[[stimuli.blocks]]
name = "along"
design = "continuum"
pairs = [["fear", "anger"]]
steps = 2
morph_motion = "a-to-b"
"""


def test_a_map_points_and_a_continuum_steps_apex_frames_are_their_stills(tmp_path):
    requests, digest = load(tmp_path, MOVING_MAPS)
    render_set(requests, tmp_path / "set", protocol_hash=digest, progress=False)
    frame = mf.read_manifest(tmp_path / "set")
    assert frame["factor.motion"].tolist() == ["static"] + ["static", "dynamic"] * 5 + ["static"] * 2 + ["dynamic"]
    neutral = read_image(tmp_path / "set" / frame["file"][0])[0][..., :3]
    key = ["factor.block", "factor.map_x", "factor.morph_t"]
    along = frame[frame["factor.block"] == "along"]
    for _, rows in frame.iloc[1:len(frame) - len(along)].groupby(key, dropna=False, sort=False):
        rows = rows.set_index("factor.motion")
        still = read_image(tmp_path / "set" / rows.loc["static", "file"])[0][..., :3]
        decoded, _, _ = read_clip(tmp_path / "set" / rows.loc["dynamic", "file"])
        assert len(decoded) == rows.loc["dynamic", "clip.frames"] == 4  # 0, 100, 200, 300 ms
        onset, end = rows.loc["dynamic", ["clip.apex_onset_ms", "clip.apex_end_ms"]]
        apex = [f for k, f in enumerate(decoded) if onset <= k * 100 <= end]
        assert apex and all(np.array_equal(f, still) for f in apex)  # FFV1: the still's pixels exactly
        assert np.array_equal(decoded[0], neutral)                    # ... from the neutral face
        assert not np.array_equal(neutral, still)
        cols = [c for c in frame.columns if c.startswith(("au.", "shape."))]
        assert rows.loc["static", cols].tolist() == rows.loc["dynamic", cols].tolist()
    # morph_motion = "a-to-b": from fear (the still of t = 0) to anger (t = 1), held, and back
    a, b = (read_image(tmp_path / "set" / f)[0][..., :3] for f in along["file"].iloc[:2])
    decoded, _, _ = read_clip(tmp_path / "set" / along["file"].iloc[2])
    assert len(decoded) == 4 and np.array_equal(decoded[0], a) and not np.array_equal(a, b)
    assert np.array_equal(decoded[1], b) and np.array_equal(decoded[2], b) and np.array_equal(decoded[3], a)
