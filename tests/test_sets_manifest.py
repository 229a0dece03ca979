"""The manifest schema: rows, canonical tables, atomic CSV + Parquet files, reading back, merging; the progress bar."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pandas.testing as pdt
import pytest

from stimuli.errors import OutputError
from stimuli.sets import manifest as mf
from stimuli.sets import progress

TARGETS = ("browInnerUp", "jawOpen", "mouthSmileLeft")


def record(size=64, aus=None, shapes=None, warnings=()):
    return {
        "face": {"au_weights": aus if aus is not None else {"12": 1.0, "L14": 0.1},
                 "shape_weights": shapes if shapes is not None else {"mouthSmileLeft": 1.0},
                 "warnings": list(warnings)},
        "render": {"size": size, "msaa_samples": 4, "view": "frontal", "light": "neutral",
                   "background": [0.5, 0.5, 0.5, 1.0], "mask": False, "dtype": "uint8"},
        "rig": {"version": "rigv"},
        "versions": {"facsim": "0.1.0", "numpy": "2.0"},
    }


def row(index, *, sid=None, protocol="p" * 64, sha=None, factors=None, **kw):
    sid = sid or f"id{index:04d}"
    return mf.make_row(stimulus_id=sid, index=index, image_format="png",
                       factors=factors if factors is not None else {"expression": "happiness", "intensity": 0.5,
                                                                    "aus": ["L14A"], "repetition": index},
                       record=record(**kw), target_names=TARGETS, sha256=sha or f"{index:064x}", file_bytes=100 + index,
                       seed=7 * index, protocol_hash=protocol)


def test_schema_module_does_not_load_opengl():
    code = ("import sys, stimuli.sets.manifest as m; m.read_manifest; "
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('moderngl', 'glcontext', 'OpenImageIO') "
            "or k.startswith('stimuli.render')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_public_name_resolves_and_importing_the_package_loads_neither_pandas_nor_opengl():
    import stimuli.sets

    for name in stimuli.sets.__all__:
        assert getattr(stimuli.sets, name) is not None
    code = "import sys, stimuli.sets; print('pandas' in sys.modules, 'moderngl' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_row_columns_and_types(tmp_path):
    frame = mf.make_frame([row(1), row(0, aus={"12": 1.0, "4": 0.5})])
    fixed = [c.name for c in mf.FIXED_COLUMNS]
    assert list(frame.columns[:len(fixed)]) == fixed
    assert list(frame["index"]) == [0, 1]  # sorted by design position
    rest = list(frame.columns[len(fixed):])
    assert rest == ["factor.expression", "factor.intensity", "factor.aus", "factor.repetition",
                    "au.4", "au.12", "au.L14",  # AU number, then side
                    "shape.browInnerUp", "shape.jawOpen", "shape.mouthSmileLeft", "version.facsim", "version.numpy"]
    assert frame["file"].tolist() == ["images/id0000.png", "images/id0001.png"]
    assert frame.loc[1, "au.4"] == 0.0 and frame.loc[0, "au.L14"] == 0.0
    assert frame["factor.aus"].tolist() == ['["L14A"]', '["L14A"]']  # a list level as JSON text
    assert frame["factor.repetition"].dtype == "int64" and frame["factor.intensity"].dtype == "float64"
    assert frame["mask"].dtype == bool and frame["width"].dtype == "int64"
    assert frame.loc[0, "background"] == "0.5,0.5,0.5,1.0"
    assert json.loads(frame.loc[0, "warnings"]) == []


def test_columns_follow_the_rows():
    # an AU no image uses with a non-zero weight and an absent tint leave no column
    frame = mf.make_frame([row(0, aus={"12": 1.0, "15": 0.0})])
    assert "au.15" not in frame.columns and not any(c.startswith("tint.") for c in frame.columns)
    frame = mf.make_frame([{**row(0), "tint.delta_e00": 1.5}, row(1)])
    assert frame["tint.delta_e00"].isna().tolist() == [False, True]


def test_csv_and_parquet_round_trip(tmp_path):
    frame = mf.make_frame([row(i) for i in range(5)])
    csv, parquet = mf.write_manifest(frame, tmp_path)
    assert csv.name == "manifest.csv" and parquet.name == "manifest.parquet"
    pdt.assert_frame_equal(mf.read_manifest(tmp_path), frame)
    pdt.assert_frame_equal(mf.read_manifest(parquet), frame)
    pdt.assert_frame_equal(mf.read_manifest(csv), frame)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_csv_keeps_every_float_in_full_after_colour_is_imported(tmp_path):
    """colour-science sets numpy's legacy printing on import, under which pandas wrote 12 significant digits."""
    code = ("import colour, numpy as np, sys\n"
            "sys.path.insert(0, 'tests')\n"
            "from test_sets_manifest import row, mf\n"
            "assert np.get_printoptions()['legacy'] is not False\n"
            "frame = mf.make_frame([row(0, aus={'12': 0.12345678901234567}, shapes={'jawOpen': 1 / 3})])\n"
            f"mf.write_manifest(frame, {str(tmp_path)!r})\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])
    back = mf.read_manifest(tmp_path / "manifest.csv")
    assert back.loc[0, "au.12"] == 0.12345678901234567 and back.loc[0, "shape.jawOpen"] == 1 / 3
    pdt.assert_frame_equal(back, mf.read_manifest(tmp_path / "manifest.parquet"))


def test_csv_keeps_text_levels_as_text(tmp_path):
    frame = mf.make_frame([row(0, factors={"label": "NA", "code": "007"}), row(1, factors={"label": "", "code": "1"})])
    mf.write_manifest(frame, tmp_path)
    back = mf.read_manifest(tmp_path / "manifest.csv")
    assert back.loc[0, "factor.label"] == "NA"
    assert back["factor.code"].tolist() == [7, 1]  # CSV has no types: factor columns are inferred there
    assert mf.read_manifest(tmp_path)["factor.code"].tolist() == ["007", "1"]  # Parquet keeps them


def test_bad_tables_are_refused(tmp_path):
    with pytest.raises(mf.ManifestError, match="more than once"):
        mf.make_frame([row(0), row(1, sid="id0000")])
    with pytest.raises(mf.ManifestError, match="unknown manifest columns"):
        mf.make_frame([{**row(0), "condition": "x"}])
    with pytest.raises(mf.ManifestError, match="lacks"):
        mf.make_frame([{k: v for k, v in row(0).items() if k != "sha256"}])
    with pytest.raises(mf.ManifestError, match="no manifest"):
        mf.read_manifest(tmp_path)
    with pytest.raises(mf.ManifestError, match="safe file name"):
        mf.image_file("../x", "png")


def test_a_failed_write_leaves_the_old_manifest(tmp_path, monkeypatch):
    old = mf.make_frame([row(0)])
    mf.write_manifest(old, tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def full(self, path, *a, **k):
        with open(path, "wb") as f:
            f.write(b"PAR1 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    with pytest.raises(OutputError, match="No space left.*previous manifest"):
        mf.write_manifest(mf.make_frame([row(0), row(1)]), tmp_path)
    monkeypatch.undo()
    # the CSV was replaced (complete, two rows), the Parquet file was not touched; both list complete images only
    assert (tmp_path / "manifest.parquet").read_bytes() == before["manifest.parquet"]
    assert len(mf.read_manifest(tmp_path / "manifest.csv")) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.csv", "manifest.parquet"]


def test_merge():
    a = mf.make_frame([row(i) for i in (0, 2, 4)])
    b = mf.make_frame([row(i, aus={"12": 0.5, "25": 0.2}) for i in (1, 3)])
    whole = mf.make_frame([row(i) for i in (0, 2, 4)] + [row(i, aus={"12": 0.5, "25": 0.2}) for i in (1, 3)])
    pdt.assert_frame_equal(mf.merge([b, a]), whole)
    pdt.assert_frame_equal(mf.merge([a, b, a]), whole)  # a part given twice is listed once
    with pytest.raises(mf.ManifestError, match="different protocols"):
        mf.merge([a, mf.make_frame([row(1, protocol="q" * 64)])])
    with pytest.raises(mf.ManifestError, match="different images"):
        mf.merge([a, mf.make_frame([row(0, sha="f" * 64)])])
    with pytest.raises(mf.ManifestError, match="position 2"):
        mf.merge([a, mf.make_frame([row(2, sid="other")])])
    with pytest.raises(mf.ManifestError, match="nothing to merge"):
        mf.merge([])


def test_progress_docstring(doctests):
    doctests(progress.__name__, optionflags=0)


def test_progress_lines_off_a_terminal():
    clock = iter([0.0, 10.0, 31.0, 40.0, 40.0]).__next__
    out = io.StringIO()
    bar = progress.Progress(10, stream=out, every=30.0, clock=clock)
    bar.advance()        # t = 10: quiet
    bar.advance(3)       # t = 31: a line
    bar.advance()        # t = 40: quiet again
    bar.finish()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("stimuli 4/10  40%") and "ETA 0:46" in lines[0]
    assert lines[1] == "stimuli 5/10  0.1 img/s  5 rendered in 0:40"


def test_progress_on_a_terminal_redraws_in_place():
    t = iter([0.0, 0.5, 1.0, 1.0]).__next__
    out = io.StringIO()
    bar = progress.Progress(4, stream=out, tty=True, clock=t)
    bar.advance()
    bar.advance()
    bar.finish()
    text = out.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n") and text.count("\n") == 1
    assert "[" in text and "ETA" in text
    assert progress.format_duration(3725) == "1:02:05" and progress.format_duration(float("nan")) == "--:--"


def test_progress_of_other_work_names_its_unit():
    clock = iter([0.0, 6.0, 20.0, 20.0]).__next__
    out = io.StringIO()
    bar = progress.Progress(4, label="facsim demo: 2/4 participants", unit="participants", verb="finished",
                            stream=out, every=5.0, clock=clock)
    bar.advance()        # t = 6: a line
    bar.advance(3)       # t = 20: a line
    bar.finish()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("facsim demo: 2/4 participants 1/4  25%  0.2 participants/s  ETA 0:18"), lines[0]
    assert lines[-1] == "facsim demo: 2/4 participants 4/4  0.2 participants/s  4 finished in 0:20"
