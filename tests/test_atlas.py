"""The AU atlas, made as a researcher makes it (``facsim au atlas`` in a subprocess, real rendering, real files):
its page names every AU, its sheet has the tile grid it says, its difference maps are zero where nothing moves
and where they say a moving AU changes, and bad input stops it with one line and nothing written."""

from __future__ import annotations

import json
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from stimuli.atlas.difference import difference_map
from stimuli.atlas.rows import UNILATERAL_CHECKS, atlas_rows, unsupported_codes
from stimuli.atlas.sheet import COLUMNS
from stimuli.facs.mapping import AUMapping
from stimuli.output import read_image


FACSIM = [sys.executable, "-m", "facsim"]
SIZE = 96
VIEWS = ("frontal", "three-quarter-left")


def facsim(*args):
    return subprocess.run(FACSIM + [str(a) for a in args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    out = tmp_path_factory.mktemp("atlas") / "atlas"
    p = facsim("au", "atlas", "-o", out, "--size", SIZE, "--aus", "4,12,38,31", "--views", ",".join(VIEWS))
    assert p.returncode == 0, p.stderr
    return out, json.loads((out / "atlas.json").read_text()), p


def rows_by_key(record) -> dict:
    return {row["key"]: row for row in record["rows"]}


def pixels(folder: Path, name: str) -> np.ndarray:
    return read_image(folder / name)[0]


class _Text(HTMLParser):
    def __init__(self):
        super().__init__()
        self.text, self.images = [], []

    def handle_data(self, data):
        self.text.append(data)

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])


def test_the_rows_are_every_supported_code_with_the_sides_a_researcher_checks():
    mapping = AUMapping.default()
    rows = atlas_rows(mapping)
    keys = [r.key for r in rows]
    assert {r.unit.code for r in rows} == set(mapping.supported_codes())
    for code in UNILATERAL_CHECKS:
        assert {f"AU{code}", f"L{code}", f"R{code}"} <= set(keys)
    assert {"L30", "R30", "L46", "R46"} <= set(keys) and "AU30" not in keys and "AU46" not in keys
    assert "L4" not in keys and "AU51" in keys and "AU61" in keys
    assert len(rows) == len(mapping.supported_codes()) + 2 * len(UNILATERAL_CHECKS) + 2
    l12 = rows[keys.index("L12")]
    assert l12.title == "L12 Lip Corner Puller" and l12.shapes == (("fx/strict/mouthSmileLeft", 1.0),)
    assert "approximation" not in l12.notes and rows[keys.index("AU11")].notes
    missing = {u.unit.code: u.reason for u in unsupported_codes(mapping)}
    assert set(missing) == {31, 35, 36, 37} and "masseter" in missing[31]


def test_every_file_is_there_and_the_page_names_each_au(atlas):
    out, record, p = atlas
    assert sorted(x.name for x in out.iterdir()) == ["atlas.html", "atlas.json", "atlas.png", "images"]
    assert [r["key"] for r in record["rows"]] == ["AU4", "AU12", "L12", "R12", "AU38"]
    page = _Text()
    page.feed((out / "atlas.html").read_text(encoding="utf-8"))
    text = " ".join(page.text)
    for title in ("AU4 Brow Lowerer", "AU12 Lip Corner Puller", "L12 Lip Corner Puller", "R12 Lip Corner Puller",
                  "AU38 Nostril Dilator"):
        assert title in text
    assert "subject's left" in text and "fx/strict/mouthSmileLeft 1" in text and "fx/brow-lower-left 1" in text
    assert "Jaw Clencher" in text and "masseter" in text  # unsupported, with the mapping's reason
    assert [u["code"] for u in record["unsupported"]] == [31]
    for src in page.images:
        assert (out / src).is_file(), src
    for row in record["rows"]:
        for view in VIEWS:
            assert set(row["images"][view]) == {"neutral", "C", "E", "C_diff", "E_diff"}
            for path in row["images"][view].values():
                assert path in page.images and (out / path).is_file()
    assert record["rig"]["version"] and record["identity"] == "base"
    assert {"facsim", "moderngl", "numpy", "OpenImageIO", "python"} <= set(record["versions"])
    assert str(out / "atlas.html") in p.stdout


def test_the_sheet_has_the_tile_grid(atlas):
    out, record, _ = atlas
    sheet = pixels(out, "atlas.png")
    lay = record["sheet"]
    n_rows = 1 + len(record["rows"])  # the control row, then the AUs
    assert (lay["tile"], lay["rows"], lay["columns"]) == (SIZE, n_rows, len(COLUMNS) * len(VIEWS))
    assert sheet.shape == (lay["header"] + n_rows * SIZE + lay["footer"], lay["label_width"] + lay["columns"] * SIZE,
                           3)
    # the tiles sit where the layout says: the neutral frontal picture in the first tile of every row, the
    # three-quarter AU12 at E in the third tile of that view (below each row's hairline)
    x, y = lay["label_width"], lay["header"]
    neutral = pixels(out, "images/neutral_frontal.png")
    for row in range(n_rows):
        top = y + row * SIZE
        assert np.array_equal(sheet[top + 1:top + SIZE, x:x + SIZE], neutral[1:])
    au12 = 1 + [r["key"] for r in record["rows"]].index("AU12")
    top, left = y + au12 * SIZE, x + (len(COLUMNS) + 2) * SIZE
    e = pixels(out, rows_by_key(record)["AU12"]["images"]["three-quarter-left"]["E"])
    assert np.array_equal(sheet[top + 1:top + SIZE, left:left + SIZE], e[1:])


def test_difference_maps_are_zero_for_neutral_and_locate_a_moving_au(atlas):
    out, record, _ = atlas
    rows = rows_by_key(record)
    for view in VIEWS:
        neutral = pixels(out, f"images/neutral_{view}.png")
        control = record["control"]["images"][view]
        assert not difference_map(pixels(out, control["E"]), neutral).any()  # the same face, drawn again
        for letter in ("C", "E"):
            c = record["control"]["change"][view][letter]
            assert c["face_mean"] == 0 and c["top_region"] is None and not any(c["regions"].values())
        d12 = difference_map(pixels(out, rows["AU12"]["images"][view]["E"]), neutral)
        assert d12.max() > 40 and (d12 > 0).sum() > 50
        assert not np.array_equal(pixels(out, rows["AU12"]["images"][view]["E_diff"]),
                                  pixels(out, control["E_diff"]))
        assert rows["AU12"]["change"][view]["E"]["top_region"] == "lips"
        assert rows["AU4"]["change"][view]["E"]["top_region"] == "brows"
        for key in ("AU4", "AU12"):  # E moves the face more than C
            change = rows[key]["change"][view]
            assert change["E"]["face_mean"] > change["C"]["face_mean"] > 0.3
    # laterality: the subject's left is the image's right in a frontal view, and faces the camera in
    # three-quarter-left
    neutral = pixels(out, "images/neutral_frontal.png")
    half = SIZE // 2
    for key, moving in (("L12", "right"), ("R12", "left")):
        d = difference_map(pixels(out, rows[key]["images"]["frontal"]["E"]), neutral)
        left, right = d[:, :half].sum(), d[:, half:].sum()
        assert (right > 3 * left) if moving == "right" else (left > 3 * right), key
    three = {k: rows[k]["change"]["three-quarter-left"]["E"]["face_mean"] for k in ("L12", "R12")}
    assert three["L12"] > 1.5 * three["R12"]


def test_an_au_that_barely_moves_is_flagged(atlas):
    out, record, p = atlas
    rows = rows_by_key(record)
    assert rows["AU38"]["barely_moves"] and not rows["AU4"]["barely_moves"] and not rows["AU12"]["barely_moves"]
    assert rows["AU38"]["change"]["frontal"]["E"]["top_region_mean"] < rows["AU4"]["change"]["frontal"]["E"][
        "top_region_mean"] / 5
    assert "AU38" in p.stdout.splitlines()[-1]
    assert "barely moves" in (out / "atlas.html").read_text(encoding="utf-8")


def test_an_identity_with_calibrated_intensity_and_a_replaced_atlas(tmp_path):
    out = tmp_path / "old-face"
    args = ("au", "atlas", "-o", out, "--size", 48, "--aus", "12", "--views", "frontal")
    assert facsim(*args).returncode == 0
    first = json.loads((out / "atlas.json").read_text())
    p = facsim(*args, "--identity", "m-old-c", "--calibrate-intensity")  # replaces the earlier atlas
    assert p.returncode == 0, p.stderr
    record = json.loads((out / "atlas.json").read_text())
    assert record["identity"] == "m-old-c" and first["identity"] == "base"
    assert record["intensity_calibration"]["factors"]["12"] != 1.0
    assert "m-old-c" in (out / "atlas.html").read_text(encoding="utf-8")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["old-face"]  # no temporary folder left


def test_an_imported_rig_shows_what_its_mapping_supports(tmp_path, obj_head):
    rig = tmp_path / "head.npz"
    p = facsim("rig", "import", obj_head.write(tmp_path / "head"), "-o", rig)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "atlas"
    p = facsim("au", "atlas", "--rig", rig, "-o", out, "--size", 48, "--views", "frontal", "--aus", "1,12,26")
    assert p.returncode == 0, p.stderr
    record = json.loads((out / "atlas.json").read_text())
    assert [r["key"] for r in record["rows"]] == ["AU12", "L12", "R12", "AU26"]
    assert record["rig"]["source"] == "head.npz" and record["rig"]["mapping"]["name"] != "hm08"
    (missing,) = record["unsupported"]
    assert missing["code"] == 1 and "browInnerUp" in missing["reason"]
    assert rows_by_key(record)["AU26"]["change"]["frontal"]["E"]["face_mean"] > 0


@pytest.mark.parametrize("args, needle, one_line", [
    (["--identity", "nobody"], "'nobody'", True),
    (["--rig", "missing.npz"], "missing.npz", True),
    (["--aus", "31"], "Jaw Clencher", True),
    (["--size", "5"], "16..8192", True),
    (["--views", "frontal,sideways"], "'sideways'", False),  # argparse's own: the usage, then the line
    (["--aus", "4,99"], "'99'", False),
])
def test_bad_input_is_named_and_writes_nothing(tmp_path, args, needle, one_line):
    p = facsim("au", "atlas", "-o", tmp_path / "atlas", *args)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert needle in p.stderr.splitlines()[-1] and "Traceback" not in p.stderr
    assert not one_line or p.stderr.count("\n") == 1, p.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_or_foreign_folder_is_one_line_and_nothing_written(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    p = facsim("au", "atlas", "-o", blocker / "atlas", "--size", 32, "--aus", "4")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and str(blocker) in p.stderr, p.stderr
    p = facsim("au", "atlas", "-o", blocker, "--size", 32, "--aus", "4")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "not a folder" in p.stderr, p.stderr
    other = tmp_path / "results"
    other.mkdir()
    (other / "data.csv").write_text("keep me")
    p = facsim("au", "atlas", "-o", other, "--size", 32, "--aus", "4")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "data.csv" in p.stderr, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["file.txt", "results"]
    assert [x.name for x in other.iterdir()] == ["data.csv"] and (other / "data.csv").read_text() == "keep me"
