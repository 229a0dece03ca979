"""``facsim preview SET -o sheet.png`` (and ``.html``): a real rendered set drawn as a contact sheet grouped by
factors, every image at its place with its id, the page linking the set's own files, and bad input (an
unknown factor, no manifest, a missing image, an unsupported sheet name): one line, exit status 2, nothing
written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stimuli.output import read_image
from stimuli.sets import manifest as mf
from stimuli.sets.preview import draw_sheet, picture, preview_sections

REPO = Path(__file__).resolve().parents[1]

#: 2 views x (4 emotions x 2 intensities + neutral) = 18 images at 48 px.
SET = """
facsim_protocol = 1
[study]
name = "preview"
[stimuli]
size = 48
[[stimuli.blocks]]
design = "factorial"
expressions = ["neutral", "anger", "fear", "happiness", "sadness"]
intensities = [0.5, 1.0]
views = ["frontal", "three-quarter-left"]
"""


def facsim(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "facsim", *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=REPO)


def one_line_error(result) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    text = result.stderr.strip()
    assert "\n" not in text and text.startswith("facsim: error: "), text
    return text


@pytest.fixture(scope="module")
def stimulus_set(make_study):
    return make_study(text=SET).stimuli


def test_sections_follow_the_chosen_factors_and_captions_the_others(stimulus_set):
    frame = mf.read_manifest(stimulus_set)
    sections = preview_sections(frame, ("view",))
    assert [s.title for s in sections] == ["view frontal", "view three-quarter-left"]
    for section, view in zip(sections, ("frontal", "three-quarter-left")):
        assert [t.id for t in section.tiles] == list(frame.sort_values("index").query("`factor.view` == @view")["id"])
    anger = next(t for t in sections[0].tiles if "expression anger" in t.caption)
    assert anger.caption == ("expression anger", "intensity 0.5")  # recipes: the same wherever it applies
    by_two = preview_sections(frame, ("expression", "intensity"))
    assert [s.title for s in by_two][:3] == ["expression neutral, intensity 0", "expression anger, intensity 0.5",
                                            "expression anger, intensity 1"]
    assert all(len(s.tiles) == 2 and s.tiles[0].caption == ("view frontal",) for s in by_two)


def test_the_sheet_shows_every_image_at_its_place_with_its_id(stimulus_set, tmp_path):
    out = tmp_path / "sheet.png"
    p = facsim("preview", stimulus_set, "-o", out, "--by", "view", "--tile", 48, "--columns", 9)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == f"{out}: 18 images of {stimulus_set} by view"
    stored, meta = read_image(out)
    assert meta["by"] == ["view"] and stored.shape[2] == 3
    frame = mf.read_manifest(stimulus_set)
    sections = preview_sections(frame, ("view",))
    sheet, boxes = draw_sheet(stimulus_set, "t", sections, 48, 9)
    assert stored.shape[:2] == sheet.shape[:2] and sorted(boxes) == sorted(frame["id"])
    for row in frame.to_dict("records"):  # each picture, where the layout says, as read from its file
        top, left, h, w = boxes[row["id"]]
        tile = stored[top:top + h, left:left + w].astype(np.float32)
        from stimuli.output.colour_encoding import encode

        expected = encode(np.dstack([picture(stimulus_set / row["file"], 48), np.ones((h, w, 1), np.float32)]),
                          "uint8")[..., :3].astype(np.float32)
        assert np.abs(tile - expected).max() <= 1, row["id"]
        caption = stored[top + h + 2:top + h + 14, left:left + w]
        assert (caption < 100).any(), row["id"]  # ink under the tile: the id
    # the sections are stacked: every frontal image above every three-quarter one
    frontal = [boxes[i][0] for i in frame[frame["factor.view"] == "frontal"]["id"]]
    side = [boxes[i][0] for i in frame[frame["factor.view"] != "frontal"]["id"]]
    assert max(frontal) < min(side)


def test_the_page_links_the_sets_own_files_with_their_ids(stimulus_set, tmp_path):
    out = tmp_path / "pages" / "preview.html"
    out.parent.mkdir()
    p = facsim("preview", stimulus_set, "-o", out)
    assert p.returncode == 0, p.stderr
    text = out.read_text()
    frame = mf.read_manifest(stimulus_set)
    for row in frame.to_dict("records"):
        assert f"<code>{row['id']}</code>" in text
    sources = re.findall(r'<img src="([^"]+)"', text)
    assert len(sources) == 18 and all((out.parent / s).resolve().is_file() for s in sources)
    assert re.findall(r"<h2>(.*?) \(\d+\)</h2>", text) == ["expression neutral", "expression anger", "expression fear",
                                                           "expression happiness", "expression sadness"]


def test_bad_input_is_one_line_and_nothing_is_written(stimulus_set, tmp_path):
    text = one_line_error(facsim("preview", stimulus_set, "-o", tmp_path / "s.png", "--by", "view,colour"))
    assert "--by colour" in text and "expression" in text and "view" in text
    assert "no manifest" in one_line_error(facsim("preview", tmp_path, "-o", tmp_path / "s.png"))
    assert ".html" in one_line_error(facsim("preview", stimulus_set, "-o", tmp_path / "s.bmp"))
    broken = tmp_path / "broken"
    broken.mkdir()
    frame = mf.read_manifest(stimulus_set)
    mf.write_manifest(frame, broken)
    text = one_line_error(facsim("preview", broken, "-o", tmp_path / "s.png"))
    assert "18 image(s)" in text and "missing" in text and frame.loc[0, "file"] in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"]
