"""Where a rig becomes an AU atlas: every AU it shows, rendered, compared with neutral, measured and written.

:func:`make_atlas` resolves every row's faces first (:mod:`stimuli.atlas.rows`; a face that cannot be made
stops it before anything is written), then draws them all with one renderer (one GL context): per view the
neutral face, the neutral face again (the control row: its difference must be zero), and each row at C and E.
Each picture is compared with the neutral one of its view (:mod:`stimuli.atlas.difference`), and written with
its heat map under ``images/``; the contact sheet (:mod:`stimuli.atlas.sheet`), the page
(:mod:`stimuli.atlas.page`) and the parameter record follow. The folder is built under a hidden temporary
name beside ``DIR`` and renamed into place when complete (an earlier atlas there is replaced in one rename),
every file in it written atomically, so ``DIR`` is never half made.

Folder layout::

    DIR/atlas.html   the page: per AU its FACS name, side, rig shapes, notes, the tiles and the numbers
    DIR/atlas.png    the contact sheet
    DIR/atlas.json   the parameter record (rig, identity, software versions, render settings, per-row numbers)
    DIR/images/      every picture at full size: neutral_<view>.png, <row>_<view>_<C|E>.png and _diff.png
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from ..colour.specs import DEFAULT_SKIN
from ..errors import FACSError, OutputError
from ..face import FaceSpec, resolve
from ..facs.mapping import AUMapping
from ..output.colour_encoding import encode
from ..output.files import check_replaceable, partial_folder, replace_folder, write_atomically
from ..output.images import write_image
from ..picture.image import render_pixels
from ..picture.options import RenderOptions
from ..render.camera import view_yaw
from ..render.frame import check_size
from ..render.renderer import FaceRenderer
from ..rig import FaceRig
from ..versions import software_versions
from .difference import ATLAS_REGIONS, MIN_REGION_SHARE, Change, difference_map, measure_change, region_map
from .page import atlas_page
from .rows import DEFAULT_SIZE, DEFAULT_VIEWS, INTENSITIES, AtlasRow, atlas_rows, unsupported_codes
from .sheet import CONTEXT, HEAT_SCALE, ContactSheet, heat_tile, legend

__all__ = ["ATLAS_ENTRIES", "WEAK_CHANGE", "BACKGROUND", "make_atlas"]

#: What an atlas folder holds (an earlier atlas may be replaced; a folder holding anything else is refused).
ATLAS_ENTRIES = ("atlas.html", "atlas.png", "atlas.json", "images")
#: A row "barely moves" when, at E, its largest region mean is below this (sRGB code values) in every view.
WEAK_CHANGE = 4.0
#: The grey the pictures are shown on (linear 0.5 = sRGB 188, ``facsim render``'s default).
BACKGROUND = (0.5, 0.5, 0.5, 1.0)
_TRANSPARENT = (0.0, 0.0, 0.0, 0.0)


def _check_target(out: Path) -> None:
    check_replaceable(out, ATLAS_ENTRIES, OutputError, "cannot write the atlas", "atlas")


def _start(out: Path) -> Path:
    """The hidden folder the atlas is built in, beside ``out`` (which is checked first)."""
    _check_target(out)
    return partial_folder(out, OutputError, "cannot write the atlas")


def _composited(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A frame drawn on a transparent background (premultiplied) as ``(linear RGBA on the grey, its sRGB
    uint8, its alpha)``."""
    alpha = image[..., 3].copy()
    linear = image + (1.0 - image[..., 3:4]) * np.asarray(BACKGROUND, np.float32)
    return linear, encode(linear, "uint8"), alpha


class _Drawing:
    """The atlas's one renderer and what it draws: pictures, their comparison with neutral, the files."""

    def __init__(self, renderer: FaceRenderer, folder: Path, sheet: ContactSheet, views):
        self.r, self.folder, self.sheet, self.views = renderer, folder, sheet, tuple(views)
        self.software = f"facsim {software_versions()['facsim']}"
        self.neutral: dict[str, tuple] = {}
        self.regions: dict = {}

    def picture(self, face, view: str):
        img, _ = render_pixels(face, RenderOptions(size=self.r.size, samples=self.r.samples, view=view,
                                                   background=_TRANSPARENT), self.r)
        return _composited(img)

    def write(self, name: str, linear: np.ndarray, what: dict) -> str:
        write_image(self.folder / "images" / name, linear, dtype="uint8", alpha=False,
                    metadata={"software": self.software, "atlas": what})
        return f"images/{name}"

    def draw_neutral(self, face) -> dict:
        paths = {}
        for v, view in enumerate(self.views):
            linear, srgb, alpha = self.picture(face, view)
            self.neutral[view] = (self.sheet.reduce(linear), srgb)
            self.regions[view] = region_map(self.r, view, alpha)
            paths[view] = self.write(f"neutral_{view}.png", linear, {"row": "neutral", "view": view})
        return paths

    def draw_row(self, index: int, stem: str, faces: dict, key: str) -> tuple[dict, dict]:
        """Row ``index`` of the sheet: ``faces`` by intensity letter, each drawn in every view, compared with
        neutral and written; returns ``(changes, image paths)`` by view and letter."""
        changes: dict = {}
        paths: dict = {}
        for v, view in enumerate(self.views):
            n_tile, n_srgb = self.neutral[view]
            self.sheet.put_tile(index, v, 0, n_tile)
            changes[view], paths[view] = {}, {"neutral": f"images/neutral_{view}.png"}
            drawn: dict = {}
            for c, (letter, _) in enumerate(INTENSITIES):
                face = faces[letter]
                if id(face) not in drawn:
                    drawn[id(face)] = self.picture(face, view)
                linear, srgb, _ = drawn[id(face)]
                diff = difference_map(srgb, n_srgb)
                change = measure_change(diff, self.regions[view])
                heat = heat_tile(diff, n_srgb)
                what = {"row": key, "view": view, "intensity": letter}
                paths[view][letter] = self.write(f"{stem}_{view}_{letter.lower()}.png", linear, what)
                paths[view][f"{letter}_diff"] = self.write(f"{stem}_{view}_{letter.lower()}_diff.png", heat,
                                                           {**what, "difference": True})
                changes[view][letter] = change
                self.sheet.put_tile(index, v, 1 + c, linear)  # COLUMNS: neutral, the letters, their maps
                self.sheet.put_tile(index, v, 1 + len(INTENSITIES) + c, heat, _caption(change))
        return changes, paths


def _caption(change: Change) -> str:
    if change.top_region is None:
        return f"{change.face_mean:.1f}"
    return f"{change.face_mean:.1f} | {change.top_region} {change.top_mean:.0f}"


def _faces(rows, rig, mapping, calibration) -> list[dict]:
    """Every row's faces by intensity letter (resolved before anything is drawn)."""
    return [{letter: resolve(FaceSpec(aus=(row.activation(weight),)), rig, mapping, calibration=calibration)
             for letter, weight in INTENSITIES} for row in rows]


def _barely_moves(changes: dict) -> bool:
    return all(by_letter["E"].top_mean < WEAK_CHANGE for by_letter in changes.values())


def _label_lines(row: AtlasRow, changes: dict, weak: bool) -> list[tuple[str, str]]:
    lines = [("plain", row.laterality), ("plain", row.shapes_text())]
    if row.notes:
        lines.append(("note", "approximation (see atlas.html)"))
    first = next(iter(changes))
    e = changes[first]["E"]
    lines.append(("plain", f"E, {first}: face {e.face_mean:.1f}, {e.top_region or '-'} {e.top_mean:.1f}"))
    if weak:
        lines.append(("flag", f"barely moves: under {WEAK_CHANGE:g} in every region at E"))
    return lines


def _row_record(row: AtlasRow, faces: dict, changes: dict, paths: dict, weak: bool) -> dict:
    return {"key": row.key, "code": row.unit.code, "side": row.side, "name": row.unit.name, "title": row.title,
            "kind": row.unit.kind, "laterality": row.laterality,
            "shapes": {t: c for t, c in row.shapes}, "shapes_text": row.shapes_text(),
            "pose": None if row.pose is None else {"axis": row.pose[0], "amount_at_E": row.pose[1]},
            "notes": list(row.notes), "warnings": sorted({w for f in faces.values() for w in f.warnings}),
            "weights": {letter: w for letter, w in INTENSITIES}, "barely_moves": weak,
            "change": {view: {letter: c.as_dict() for letter, c in by.items()} for view, by in changes.items()},
            "images": paths}


def make_atlas(out_dir, rig: FaceRig | None = None, *, identity: str = "base", calibration=None,
               views=DEFAULT_VIEWS, size: int = DEFAULT_SIZE, samples: int = 4, codes=None) -> dict:
    """Render the AU atlas of ``rig`` into the folder ``out_dir`` (layout in the module docstring).

    Parameters
    ----------
    out_dir : path
        The atlas folder: absent, empty, or an earlier atlas (replaced).
    rig : FaceRig, optional
        The rig to show (default: the packaged head); an identity's rig is a rig like any other.
    identity : str
        The identity's name, for the record (``rig`` is already its rig).
    calibration : stimuli.identity.calibration.Calibration, optional
        An intensity calibration: every AU weight is multiplied by its factor.
    views : sequence of str
        Views (:data:`~stimuli.render.camera.VIEWS`), left to right.
    size : int
        Picture side in pixels.
    samples : int
        MSAA samples.
    codes : iterable of int, optional
        Only these FACS codes (default every code the rig's mapping supports).

    Returns
    -------
    dict
        The parameter record written as ``atlas.json``.

    Raises
    ------
    stimuli.errors.FacsimError, ValueError
        A bad view or size, codes none of which the rig can show, a face that cannot be made, or a folder that
        cannot be written (all before anything is written).
    """
    out = Path(out_dir)
    rig = rig or FaceRig.default()
    views = tuple(dict.fromkeys(views))
    for view in views:
        view_yaw(view)
    size = check_size(size)
    if not views:
        raise ValueError("an atlas needs at least one view")
    mapping = AUMapping.for_rig(rig)
    rows = atlas_rows(mapping, codes)
    unsupported = unsupported_codes(mapping, codes)
    if not rows:
        reasons = "; ".join(f"{u.unit.label}: {u.reason}" for u in unsupported)
        raise FACSError(f"none of the AUs asked for can be shown by this rig ({reasons})")
    faces = _faces(rows, rig, mapping, calibration)
    neutral = resolve(FaceSpec(), rig, mapping, calibration=calibration)
    title = f"AU atlas: rig {rig.version} ({Path(rig.source).name}), identity {identity}" + (
        ", intensity calibrated" if calibration is not None else "")
    footer = [f"Columns per view: {', '.join(('neutral', 'the AU at C', 'at E'))}, and |AU - neutral| at C and E "
              f"(heat scale 0..{HEAT_SCALE:g} sRGB code values on every tile; caption: mean over the face | "
              "the region of largest mean and that mean). Row 'control': the neutral face drawn again (its "
              "difference must be 0)."]
    footer += [f"Not shown: {u.unit.label}: {u.reason}" for u in unsupported]

    folder = _start(out)
    try:
        (folder / "images").mkdir()
        sheet = ContactSheet(size, views, 1 + len(rows), title, footer)
        with FaceRenderer(rig, size=size, samples=samples, background=_TRANSPARENT) as renderer:
            drawing = _Drawing(renderer, folder, sheet, views)
            neutral_paths = drawing.draw_neutral(neutral)
            control_changes, control_paths = drawing.draw_row(0, "control", {letter: neutral for letter, _ in
                                                                             INTENSITIES}, "control")
            sheet.put_label(0, "control: neutral again", [("plain", "the neutral face drawn a second time: "
                                                                    "its difference maps must be 0")])
            records = []
            for i, (row, by_letter) in enumerate(zip(rows, faces), start=1):
                changes, paths = drawing.draw_row(i, row.key.lower(), by_letter, row.key)
                weak = _barely_moves(changes)
                sheet.put_label(i, row.title, _label_lines(row, changes, weak))
                records.append(_row_record(row, by_letter, changes, paths, weak))
            render = {**renderer.parameters(), "views": list(views), "light": renderer.light.name,
                      "skin": DEFAULT_SKIN, "shown_on": list(BACKGROUND)}
        write_image(folder / "images" / "legend.png", legend(320, 12), dtype="uint8", alpha=False)
        record = {
            "what": "facsim AU atlas", "versions": software_versions(),
            "rig": {"version": rig.version, "source": Path(rig.source).name, "targets": rig.n_targets,
                    "mapping": {"name": mapping.name, "origin": Path(str(mapping.origin)).name}},
            "identity": identity,
            "intensity_calibration": None if calibration is None else calibration.record(),
            "render": render,
            "method": {
                "difference": "per pixel, the mean over R, G, B of |AU - neutral| in 8-bit sRGB code values",
                "face_mean": "the difference's mean over the face: pixels of the neutral picture that show the "
                             "rig's 'face' region or the eyes (weight >= 0.5)",
                "regions": "each neutral pixel takes the region weights of the nearest visible rig vertex; a "
                           "region's mean is the weighted mean of the difference; the top region has the largest "
                           f"(regions under {MIN_REGION_SHARE:g} of the frame left out)",
                "regions_reported": [n for n in ATLAS_REGIONS if n in rig.region_names],
                "heat_scale": [0.0, HEAT_SCALE], "heat_colour_map": "inferno", "heat_context": CONTEXT,
                "barely_moves": f"the largest region mean at E is under {WEAK_CHANGE:g} sRGB code values in every "
                                "view",
            },
            "intensities": {letter: w for letter, w in INTENSITIES},
            "sheet": sheet.layout.as_dict(),
            "neutral_images": neutral_paths,
            "control": {"change": {view: {letter: c.as_dict() for letter, c in by.items()}
                                   for view, by in control_changes.items()}, "images": control_paths},
            "rows": records,
            "unsupported": [{"code": u.unit.code, "name": u.unit.name, "reason": u.reason} for u in unsupported],
        }
        write_image(folder / "atlas.png", sheet.pixels, dtype="uint8", alpha=False,
                    metadata={"software": f"facsim {software_versions()['facsim']}", "what": "facsim AU atlas",
                              "rig": record["rig"], "identity": identity, "sheet": record["sheet"]})
        text = json.dumps(record, indent=2, sort_keys=False, allow_nan=False) + "\n"
        write_atomically(folder / "atlas.json", lambda p: p.write_text(text, encoding="utf-8"),
                         what="the atlas record ")
        page = atlas_page(record)
        write_atomically(folder / "atlas.html", lambda p: p.write_text(page, encoding="utf-8"),
                         what="the atlas page ")
        replace_folder(folder, out, _check_target)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return record
