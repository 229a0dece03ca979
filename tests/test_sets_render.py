"""Rendering a stimulus set with the real renderer: completeness, opaque names, 1 vs 2 workers byte for byte,
resume after damage or a changed design, shards, validation before work, the folder lock."""

from __future__ import annotations

import hashlib
import json

import pandas.testing as pdt
import pytest

from stimuli.face import FaceSpec
from stimuli.protocol import expand, load_protocol
from stimuli.sets import manifest as mf
from stimuli.sets.render_set import LOCK_NAME, StimulusSetError, _Lock, plan_set, render_set

PROTOCOL = """
facsim_protocol = 1
[study]
name = "sets-test"
[stimuli]
size = 32
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "anger", "happiness", "sadness"]
intensities = [0.5, 1.0]
aus = [[], ["L14A"]]
"""


def load(tmp_path, text=PROTOCOL, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    proto = load_protocol(path)
    return expand(proto), proto.hash


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The design rendered once, uninterrupted, in this process."""
    tmp = tmp_path_factory.mktemp("reference")
    requests, digest = load(tmp)
    result = render_set(requests, tmp / "set", protocol_hash=digest, jobs=1, progress=False)
    return requests, digest, tmp / "set", result


def files(folder):
    """The images and sidecars, by path relative to the set folder."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for d in ("images", "sidecars")
            for p in (folder / d).iterdir()}


def test_a_set_lists_every_complete_image(reference):
    requests, digest, folder, result = reference
    assert (result.n_design, result.n_planned, result.n_rendered, result.n_kept) == (14, 14, 14, 0)
    frame = mf.read_manifest(folder)
    assert len(frame) == 14 and frame["index"].tolist() == list(range(14))
    assert set(frame["protocol_hash"]) == {digest}
    for r in frame.to_dict("records"):
        data = (folder / r["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == r["sha256"] and len(data) == r["file_bytes"]
        assert r["file"] == f"images/{r['id']}.png"  # the opaque id only
        side = json.loads((folder / mf.sidecar_file(r["file"])).read_text())
        assert side["record"]["face"]["spec"]["expression"] is not None
        assert side["manifest"]["sha256"] == r["sha256"] and side["record"]["render"]["size"] == 32
    levels = {str(v).lower() for c in frame.columns if c.startswith("factor.") for v in frame[c] if v == v}
    assert not [f for f in frame["file"] if any(lv and lv in f.lower() for lv in levels if len(lv) > 2)]
    assert frame.loc[frame["factor.aus"] == "L14A", "au.L14"].eq(0.1).all()
    assert frame["factor.expression"].tolist()[:2] == ["neutral", "neutral"]
    assert sorted(p.name for p in folder.iterdir()) == sorted([LOCK_NAME, "images", "manifest.csv",
                                                               "manifest.parquet", "sidecars"])
    assert sorted(p.name for p in (folder / "images").iterdir()) == sorted(f"{i}.png" for i in frame["id"])


def test_two_workers_make_the_same_bytes(reference, tmp_path):
    requests, digest, folder, _ = reference
    result = render_set(requests, tmp_path / "two", protocol_hash=digest, jobs=2, progress=False)
    assert result.n_rendered == 14
    pdt.assert_frame_equal(mf.read_manifest(tmp_path / "two"), mf.read_manifest(folder))
    assert (tmp_path / "two" / "manifest.csv").read_bytes() == (folder / "manifest.csv").read_bytes()
    assert files(tmp_path / "two") == files(folder)


def test_a_rerun_renders_only_what_is_missing_or_damaged(reference, tmp_path):
    requests, digest, folder, _ = reference
    out = tmp_path / "set"
    render_set(requests[:9], out, protocol_hash=digest, progress=False)  # a part, as if stopped
    assert render_set(requests, out, protocol_hash=digest, progress=False).n_rendered == 5
    stamp = [(out / n).stat().st_mtime_ns for n in ("manifest.csv", "manifest.parquet")]
    again = render_set(requests, out, protocol_hash=digest, progress=False)
    assert (again.n_rendered, again.n_kept) == (0, 14)
    assert [(out / n).stat().st_mtime_ns for n in ("manifest.csv", "manifest.parquet")] == stamp  # untouched
    frame = mf.read_manifest(out)
    (out / frame.loc[3, "file"]).unlink()                                   # a lost image
    (out / frame.loc[5, "file"]).write_bytes(b"not a png")                  # a damaged one
    (out / mf.sidecar_file(frame.loc[7, "file"])).unlink()                  # a lost sidecar
    (out / "images" / ".x.png.0123456789abcdef0123456789abcdef.tmp").write_bytes(b"half")  # a killed write
    fixed = render_set(requests, out, protocol_hash=digest, progress=False)
    assert (fixed.n_rendered, fixed.n_kept) == (3, 11)
    pdt.assert_frame_equal(mf.read_manifest(out), mf.read_manifest(folder))
    assert files(out) == files(folder)


def test_a_changed_design_keeps_what_it_can(reference, tmp_path):
    requests, digest, folder, _ = reference
    out = tmp_path / "set"
    render_set(requests, out, protocol_hash=digest, progress=False)
    text = PROTOCOL.replace('"sadness"]', '"sadness", "fear"]').replace("size = 32", "size = 32\nseed = 0")
    changed, changed_hash = load(tmp_path, text.replace('aus = [[], ["L14A"]]', "aus = [[]]"), "q.toml")
    result = render_set(changed, out, protocol_hash=changed_hash, progress=False)
    # 7 faces without AU14 were there already; 2 fear faces are new; 7 faces with AU14 left the design
    assert (result.n_kept, result.n_rendered, len(result.stale)) == (7, 2, 7)
    frame = mf.read_manifest(out)
    assert len(frame) == 9 and set(frame["protocol_hash"]) == {changed_hash}
    assert "au.L14" not in frame.columns
    side = json.loads((out / mf.sidecar_file(frame.loc[0, "file"])).read_text())
    assert side["manifest"]["protocol_hash"] == changed_hash and side["manifest"]["index"] == 0
    fresh = tmp_path / "fresh"
    render_set(changed, fresh, protocol_hash=changed_hash, progress=False)
    pdt.assert_frame_equal(frame, mf.read_manifest(fresh))
    listed = {name for f in frame["file"] for name in (f, mf.sidecar_file(f))}
    assert {k: v for k, v in files(out).items() if k in listed} == files(fresh)


def test_shards_split_the_design(reference, tmp_path):
    requests, digest, folder, _ = reference
    parts = [render_set(requests, tmp_path / f"part{i}", protocol_hash=digest, shard=f"{i}/3", progress=False)
             for i in range(3)]
    assert [p.n_planned for p in parts] == [5, 5, 4] and {p.n_design for p in parts} == {14}
    frames = [mf.read_manifest(tmp_path / f"part{i}") for i in range(3)]
    assert frames[1]["index"].tolist() == [1, 4, 7, 10, 13]
    pdt.assert_frame_equal(mf.merge(frames), mf.read_manifest(folder))
    with pytest.raises(StimulusSetError, match="I/N"):
        plan_set(requests, tmp_path / "x", protocol_hash=digest, shard="3/3")


def test_bad_requests_are_all_reported_before_anything_is_written(reference, tmp_path):
    import dataclasses

    requests, digest, _, _ = reference
    bad = list(requests)
    bad[2] = dataclasses.replace(bad[2], face=FaceSpec.parse(expression="joy"))
    bad[4] = dataclasses.replace(bad[4], face=FaceSpec.parse(aus=("31",)))  # AU31: the rig cannot show it
    with pytest.raises(StimulusSetError, match=r"2 stimuli cannot be made:\n  stimulus 2: .*joy.*\n  stimulus 4"):
        render_set(bad, tmp_path / "never", protocol_hash=digest, progress=False)
    assert not (tmp_path / "never").exists()
    with pytest.raises(StimulusSetError, match="same picture"):
        render_set([requests[0], requests[0]], tmp_path / "never", protocol_hash=digest, progress=False)


def test_one_run_per_folder(reference, tmp_path):
    requests, digest, _, _ = reference
    (tmp_path / "set").mkdir()
    with _Lock(tmp_path / "set"):
        with pytest.raises(StimulusSetError, match="another facsim stimuli run"):
            render_set(requests, tmp_path / "set", protocol_hash=digest, progress=False)


def test_skin_and_tint_figures_are_listed(reference, tmp_path):
    import dataclasses

    requests, digest, _, _ = reference
    tinted = [dataclasses.replace(r, options=dataclasses.replace(r.options, tints=("anger-flush",)))
              if r.factors["expression"] == "anger" else r for r in requests[:6]]
    render_set(tinted, tmp_path / "set", protocol_hash=digest, progress=False)
    frame = mf.read_manifest(tmp_path / "set")
    anger = frame["factor.expression"] == "anger"
    assert anger.sum() == 4
    assert frame["skin.request"].eq("preset:ita-intermediate").all() and frame["skin.L"].between(0, 100).all()
    assert frame.loc[anger, "tint.anger-flush.strength"].eq(1.0).all()
    assert frame.loc[~anger, "tint.anger-flush.strength"].isna().all()
    assert (frame.loc[anger, "tint.measured.cheeks.delta_e00"] > 1.0).all()
    tint_columns = [c for c in frame.columns if c.startswith("tint.")]
    assert tint_columns == sorted(tint_columns)


def test_a_kill_between_the_two_manifest_files_loses_nothing(reference, tmp_path):
    import shutil

    requests, digest, folder, _ = reference
    out = tmp_path / "set"
    shutil.copytree(folder, out)
    full_csv = (out / "manifest.csv").read_bytes()
    mf.write_manifest(mf.read_manifest(out).iloc[:3], out)   # an older pair of files ...
    (out / "manifest.csv").write_bytes(full_csv)             # ... of which the CSV was replaced when killed
    result = render_set(requests, out, protocol_hash=digest, progress=False)
    assert (result.n_kept, result.n_rendered) == (14, 0)
    assert len(mf.read_manifest(out / "manifest.parquet")) == 14  # brought up to date
    pdt.assert_frame_equal(mf.read_manifest(out), mf.read_manifest(folder))
