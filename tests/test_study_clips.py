"""Clip trials: a set of rendered WebM clips (tests/fixtures/clipset.py) served without their metadata under
digest names, and played in real Chromium by the study client, which stores each clip's measured frame timing
(the first frame's and the apex frame's presentation, frames presented, dropped and repeated) with the trial;
the tidy export has those columns, documented."""

from __future__ import annotations

import hashlib
import io
import re
import urllib.request

import pytest

from study.catalogue import Catalogue, CatalogueError, strip_clip
from study.export import COLUMNS, describe_column, tidy_table
from study.store import Store

CLIP_KEYS = {"rt_apex", "apex_onset", "frames_presented", "frames_dropped", "frames_repeated", "timing_source"}
CLIP_COLUMNS = ["rt_apex_ms", "apex_onset_ms", "frames_presented", "frames_dropped", "frames_repeated",
                "timing_source"]


@pytest.fixture(scope="module")
def clips_served(chromium, web_client, clip_study, serve):
    return serve.study(clip_study)


def _tags(data: bytes) -> tuple[dict, dict]:
    import av

    with av.open(io.BytesIO(data)) as c:
        return dict(c.metadata), dict(c.streams.video[0].metadata)


def _frames(data: bytes) -> list:
    import av

    with av.open(io.BytesIO(data)) as c:
        return [f.to_ndarray() for f in c.decode(video=0)]


# ------------------------------------------------------------------------------------------- the catalogue
def test_a_served_clip_holds_no_metadata_and_is_named_by_its_digest_only(clip_study, tmp_path):
    from stimuli.sets.manifest import read_manifest

    manifest = read_manifest(clip_study.stimuli)
    catalogue = Catalogue.build(clip_study.stimuli, tmp_path / "cache")
    for sid, rel in zip(manifest["id"], manifest["file"]):
        original = (clip_study.stimuli / rel).read_bytes()
        assert "timeline" in _tags(original)[0].get("COMMENT", "")  # the record is in the rendered clip
        url = catalogue.url(sid)
        assert catalogue.is_clip(sid)
        assert re.fullmatch(r"/stimuli/[0-9a-f]{64}\.webm", url)
        digest = url.split("/")[-1].split(".")[0]
        path = catalogue.path(digest, "webm")
        served = path.read_bytes()
        assert hashlib.sha256(served).hexdigest() == digest and path.name == f"{digest}.webm"
        assert catalogue.path(digest, "png") is None and catalogue.path(digest, "mp4") is None
        container, stream = _tags(served)
        assert set(container) <= {"encoder"} and container.get("encoder", "Lavf") == "Lavf"
        assert set(stream) <= {"DURATION"}
        for needle in (b"COMMENT", b"comment", b"timeline", b"facsim", sid.encode(), b"anger", b"happiness"):
            assert needle not in served, needle
        # the same coded frames: the same pixels, frame for frame
        got, want = _frames(served), _frames(original)
        assert len(got) == len(want) == manifest.set_index("id").loc[sid, "clip.frames"]
        assert all((a == b).all() for a, b in zip(got, want))
    # a clip-only set's mask comes from a clip's first frame, as a PNG
    assert catalogue.mask_url.endswith(".png") and catalogue.path(catalogue.mask_url[9:-4], "png").is_file()
    again = Catalogue.build(clip_study.stimuli, tmp_path / "cache")
    assert again.from_index and again.url(manifest["id"][0]) == catalogue.url(manifest["id"][0])


def test_strip_clip_refuses_what_it_cannot_serve():
    with pytest.raises(CatalogueError, match="not a clip facsim can serve"):
        strip_clip(b"not a video at all", "webm", "'x.webm'")
    with pytest.raises(CatalogueError, match="not 'mkv'"):
        strip_clip(b"", "mkv", "'x.mkv'")


# ------------------------------------------------------------------------------------------- the browser
def test_the_server_sends_a_clip_as_video_with_ranges(clips_served):
    from stimuli.sets.manifest import read_manifest

    catalogue = Catalogue.build(clips_served.study.stimuli, clips_served.study.stimuli.parent / "check-cache")
    url = clips_served.url + catalogue.url(read_manifest(clips_served.study.stimuli)["id"][0])
    with urllib.request.urlopen(url) as r:
        whole = r.read()
        assert r.headers["content-type"] == "video/webm"
    request = urllib.request.Request(url, headers={"Range": "bytes=0-99"})
    with urllib.request.urlopen(request) as r:
        assert r.status == 206 and r.read() == whole[:100]
        assert r.headers["content-range"] == f"bytes 0-99/{len(whole)}"
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(url[:-5] + ".png").close()
    err.value.close()
    assert err.value.code == 404


#: A page without requestVideoFrameCallback (as in browsers that lack it): the client falls back to rAF.
NO_RVFC = "delete HTMLVideoElement.prototype.requestVideoFrameCallback"


@pytest.mark.parametrize("source", ["requestVideoFrameCallback", "requestAnimationFrame"])
def test_a_visual_simulation_plays_each_clip_and_stores_its_measured_frames(clips_served, new_page, hooks,
                                                                            check_declared, source):
    from stimuli.sets.manifest import read_manifest

    manifest = read_manifest(clips_served.study.stimuli).set_index("id")
    page, console = new_page()
    if source == "requestAnimationFrame":
        page.add_init_script(NO_RVFC)
    page.goto(clips_served.url + "/study?simulate=visual")
    h = hooks.wait_done(page, timeout=90)
    assert h["state"] == "complete" and h["outbox"] == 0 and h["rejected"] == []
    rvfc = page.evaluate("() => typeof HTMLVideoElement.prototype.requestVideoFrameCallback === 'function'")
    assert rvfc == (source == "requestVideoFrameCallback"), "Debian's Chromium has requestVideoFrameCallback"
    rows = clips_served.stored(h["session"])
    plan = {n["index"]: n for n in clips_served.session_row(h["session"])["plan"]}
    preload = next(n for n in plan.values() if n["kind"] == "preload")
    assert preload["images"] == [] and len(preload["videos"]) == 2
    trials = [(n, data) for n, kind, data in rows if kind == "trial"]
    assert len(trials) == 2
    for n, kind, data in rows:
        check_declared(kind, data, f"node {n} ({kind})")
    for n, data in trials:
        clip = manifest.loc[plan[n]["private"]["stimulus"]]
        assert plan[n]["clip"]["response_during"] is False and plan[n]["image"].endswith(".webm")
        assert data["timing_source"] == ("requestVideoFrameCallback" if rvfc else "requestAnimationFrame")
        frames, period = int(clip["clip.frames"]), 1000 / int(clip["clip.fps"])
        # every frame presented, or nearly: a loaded machine may skip one
        assert frames - 2 <= data["frames_presented"] <= frames, data
        assert data["frames_presented"] + data["frames_dropped"] <= frames
        assert data["frames_repeated"] >= 0
        assert 0 < data["onset"] < data["apex_onset"] < data["offset"], data
        # the apex frame comes clip.apex_onset_ms after the first, within a frame of the clip either way
        # (presentation times land on display refreshes) and the scheduling slack of a shared machine
        apart = data["apex_onset"] - data["onset"]
        assert clip["clip.apex_onset_ms"] - period - 5 <= apart <= clip["clip.apex_onset_ms"] + period + 60, data
        # answered after the clip had played (response_during_clip = false): after the apex, and the clip's end
        assert data["rt_apex"] is not None and data["rt"] == pytest.approx(data["rt_apex"] + apart, abs=0.01)
        assert data["rt"] >= clip["clip.duration_ms"] - period, data
        assert 4 < data["frame_interval"] < 50
    assert console.errors == []

    with Store(f"sqlite:///{clips_served.db}") as store:
        table = tidy_table(store)
    table = table[table["session"] == h["session"]]
    assert len(table) == 2
    for column in CLIP_COLUMNS:
        assert column in table.columns and column in COLUMNS
    assert list(table.columns[table.columns.get_loc("frame_interval_ms") + 1:][:6]) == CLIP_COLUMNS
    assert (table["frames_presented"] >= int(manifest["clip.frames"].min()) - 2).all()
    assert (table["apex_onset_ms"] > table["onset_ms"]).all() and table["rt_apex_ms"].notna().all()
    assert set(table["factor.motion"]) == {"dynamic"}
    assert set(table["factor.rise_ms"]) == set(manifest["factor.rise_ms"]) == {300}
    assert set(table["factor.apex_ms"]) == set(manifest["factor.apex_ms"]) == {300}
    assert str(table["frames_presented"].dtype) == "Int64" and str(table["timing_source"].dtype) == "string"


def test_a_data_only_simulation_of_clips_measures_nothing(clips_served, new_page, hooks, check_declared):
    page, console = new_page()
    page.goto(clips_served.url + "/study?simulate=data-only")
    h = hooks.wait_done(page, timeout=60)
    assert h["state"] == "complete" and h["rejected"] == []
    trials = [data for n, kind, data in clips_served.stored(h["session"]) if kind == "trial"]
    assert len(trials) == 2
    for data in trials:
        check_declared("trial", data, "a clip trial")
        assert data["rt"] > 0 and all(data[k] is None for k in CLIP_KEYS | {"onset", "offset"}), data
    assert console.errors == []


def test_a_participant_answers_while_the_clip_plays(chromium, web_client, tmp_path, serve, new_page, hooks,
                                                    check_declared):
    """A person (real clicks, no simulation) on a protocol with response_during_clip = true: the buttons work
    from the clip's start; a click before the apex has no rt_apex, one after it has."""
    from tests.fixtures.clipset import make_clip_study

    server = serve.study(make_clip_study(tmp_path / "during", response_during_clip=True))
    page, console = new_page()
    page.goto(server.url + "/study")
    hooks.wait_state(page, "running")
    trials = [n["index"] for n in page.evaluate("() => window.facsim.nodes") if n["kind"] == "trial"]
    hooks.driver(page).until(trials[0])  # consent and instructions, clicked
    # the first clip answered as soon as it plays (before its apex), the second after it has ended
    for node, wait in zip(trials, (0, 900)):
        page.wait_for_function("(n) => window.facsim.node === n && (() => { const v = document.querySelector("
                               "'video'); const b = document.querySelector('#jspsych-video-button-response-"
                               "btngroup button'); return v && v.currentTime > 0 && b && !b.disabled })()",
                               arg=node, timeout=10000)
        page.wait_for_timeout(wait)
        page.click("#jspsych-video-button-response-btngroup [data-choice='0']")
    h = hooks.wait_done(page, timeout=30)
    assert h["state"] == "complete" and h["rejected"] == []
    trials = [data for n, kind, data in server.stored(h["session"]) if kind == "trial"]
    for n, kind, data in server.stored(h["session"]):
        check_declared(kind, data, f"node {n} ({kind})")
    early, late = trials
    assert early["simulated"] is False and early["rt"] > 0 and early["rt_apex"] is None, early
    assert early["frames_presented"] >= 1 and early["onset"] is not None
    assert late["rt_apex"] is not None and late["rt"] > late["rt_apex"] > 0, late
    assert late["apex_onset"] - late["onset"] >= 300 - 100 - 5
    assert console.errors == []


def test_the_clip_columns_are_documented():
    for column in CLIP_COLUMNS:
        kind, text, unit = describe_column(column)
        assert "clip" in text and len(text) > 40
        assert unit == ("ms" if column.endswith("_ms") else None)
    assert "clip" in describe_column("factor.rise_ms")[1]


def test_an_mp4_clip_is_served_without_its_tags_too(tmp_path):
    import numpy as np

    from stimuli.output.clips import ClipWriter

    with ClipWriter(tmp_path / "a.mp4", 10, (32, 32), threaded=False) as writer:
        for k in range(4):
            writer.write(np.full((32, 32, 4), k / 4, np.float32), clip_metadata={"secret": "fear"})
        writer.finish({"secret": "fear"})
    original = (tmp_path / "a.mp4").read_bytes()
    assert b"secret" in original
    served = strip_clip(original, "mp4", "'a.mp4'")
    assert b"secret" not in served and b"fear" not in served
    container, _ = _tags(served)
    assert not {k.lower() for k in container} & {"comment", "title", "description"}
    assert [f.tolist() for f in _frames(served)] == [f.tolist() for f in _frames(original)]


def test_a_plan_of_clips_preloads_them_as_videos_and_tells_the_client_their_timing(clip_study, tmp_path):
    from stimuli.protocol import load_protocol
    from study.plan import build_plan

    catalogue = Catalogue.build(clip_study.stimuli, tmp_path / "cache")
    plan = build_plan(load_protocol(clip_study.protocol), catalogue, seed=7, condition="main")
    preload = next(n for n in plan.nodes if n["kind"] == "preload")
    trials = [n for n in plan.nodes if n["kind"] == "trial"]
    assert sorted(preload["videos"]) == sorted(n["image"] for n in trials) and preload["images"] == []
    for node in trials:
        assert node["clip"] == {"fps": 10, "frames": 7, "duration_ms": 700.0, "apex_onset_ms": 300.0,
                                "response_during": False}
    public = plan.public()
    assert all("private" not in n for n in public)


def test_response_during_clip_is_a_boolean_and_leaves_the_hash_alone_at_its_default(tmp_path):
    from stimuli.errors import FacsimError
    from stimuli.protocol import load_protocol

    base = ("facsim_protocol = 1\n[study]\nname = \"x\"\n[[stimuli.blocks]]\nname = \"b\"\ndesign = \"factorial\"\n"
            "expressions = [\"anger\", \"happiness\"]\n")
    paths = {}
    for name, extra in {"none": "", "true": "response_during_clip = true\n",
                        "false": "response_during_clip = false\n", "bad": "response_during_clip = \"yes\"\n"}.items():
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_text(base + "[presentation]\n" + extra)
    assert load_protocol(paths["none"]).hash == load_protocol(paths["true"]).hash
    assert load_protocol(paths["false"]).hash != load_protocol(paths["none"]).hash
    assert load_protocol(paths["false"]).model.presentation.response_during_clip is False
    with pytest.raises(FacsimError, match="response_during_clip"):
        load_protocol(paths["bad"])


def test_a_set_of_stills_and_clips_of_the_same_faces_runs_as_one_study(make_study, chromium, web_client, serve,
                                                                      new_page, hooks, check_declared):
    """``motion = ["static", "dynamic"]``: each face as its apex still and as a clip, in one study; the preload
    lists the pictures and the clips, the clip trials carry measured frames and the still trials none."""
    from tests.fixtures.clipset import PROTOCOL

    study = make_study(text=PROTOCOL.replace('name = "browser-clips"', 'name = "browser-mixed"')
                       .replace('motion = ["dynamic"]', 'motion = ["static", "dynamic"]'))
    with serve.study(study) as server:
        page, console = new_page()
        page.goto(server.url + "/study?simulate=visual")
        h = hooks.wait_done(page, timeout=120)
        assert h["state"] == "complete" and h["outbox"] == 0 and h["rejected"] == []
        plan = {n["index"]: n for n in server.session_row(h["session"])["plan"]}
        preload = next(n for n in plan.values() if n["kind"] == "preload")
        assert len(preload["images"]) == 2 and len(preload["videos"]) == 2
        rows = server.stored(h["session"])
        for n, kind, data in rows:
            check_declared(kind, data, f"node {n} ({kind})")
        with Store(f"sqlite:///{server.db}") as store:
            table = tidy_table(store)
    assert console.errors == []
    table = table[table["session"] == h["session"]]
    assert sorted(table["factor.motion"]) == ["dynamic", "dynamic", "static", "static"]
    clips, stills = table[table["factor.motion"] == "dynamic"], table[table["factor.motion"] == "static"]
    assert (clips["frames_presented"] >= 5).all() and (clips["apex_onset_ms"] > clips["onset_ms"]).all()
    assert stills[CLIP_COLUMNS].isna().all().all() and stills["factor.rise_ms"].isna().all()
    assert set(clips["factor.rise_ms"]) == {300}
