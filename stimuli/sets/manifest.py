"""The manifest of a stimulus set: one row per complete image, the contract the study app and the analysis read.

This module is the one place that names the manifest's columns and their types. It imports pandas (when a
table is made or read) and the standard library only, never the renderer or OpenGL, so the study server and
the analysis can import it on a machine without EGL.

A stimulus-set folder holds::

    DIR/manifest.csv          the manifest as CSV (UTF-8, header row, no index column)
    DIR/manifest.parquet      the same table as Parquet (pyarrow), with the column types below
    DIR/images/<id>.<ext>     the images, named by their opaque id only (no condition in a name or URL)
    DIR/clips/<id>.<ext>      the clips of dynamic stimuli (``webm``, ``mp4``, ``mkv``), named the same way
    DIR/sidecars/<id>.<ext>.json  a sidecar per image or clip: its manifest row plus the full render record

The sidecars, which name the condition, live outside ``images/``, so that folder can be served to
participants as it is (the images' embedded metadata aside: see :mod:`stimuli.output.images`).

Both manifest files are written atomically (a temporary file in ``DIR``, flushed to disk, then
:func:`os.replace`), so a reader sees the old table or the new one, never a partial one. A row is added only
once its image and sidecar are complete on disk.

Fixed columns, in this order:

===================  ========  ==========================================================================
column               dtype     meaning
===================  ========  ==========================================================================
``id``               str       opaque stimulus id (``StimulusRequest.stimulus_id(rig, facsim)``); unique
``index``            int64     position of the stimulus in the protocol's expanded design (``expand``
                               order); rows are sorted by it, and shards keep the full design's numbers
``file``             str       file path relative to ``DIR``, POSIX separators: ``images/<id>.<ext>``, for
                               a clip ``clips/<id>.<ext>``
``format``           str       ``png``, ``tif`` or ``exr``; for a clip ``webm``, ``mp4`` or ``mkv``
``width``            int64     image width in pixels
``height``           int64     image height in pixels
``sha256``           str       SHA-256 of the image file's bytes (lower-case hex)
``file_bytes``       int64     the image file's size in bytes
``seed``             int64     the stimulus's seed from the protocol (-1 for a request without one)
``protocol_hash``    str       SHA-256 of the canonical protocol the set was made from
``rig_version``      str       version (content hash) of the face rig
``view``             str       camera view (:data:`stimuli.render.camera.VIEWS`)
``light``            str       light preset
``msaa_samples``     int64     MSAA samples the renderer actually used
``background``       str       background as linear RGBA, four comma-separated numbers
``mask``             bool      oval mask applied
``dtype``            str       stored sample type: ``uint8``, ``uint16`` or ``float``
``warnings``         str       declared approximations used for this face, JSON list of strings
===================  ========  ==========================================================================

Column groups after the fixed columns, each named ``PREFIX.NAME``:

* ``factor.<name>``: every factor of the design, its level for this image. Numbers stay numbers (int64 or
  float64), booleans bool, text str; a level that is a list or table is stored as compact JSON text; a
  factor that does not apply to an image is empty. Order: the protocol's factor order. ``factor.motion`` is
  ``static`` or ``dynamic``; ``factor.rise_ms``, ``factor.apex_ms``, ``factor.offset_ms`` and ``factor.easing``
  are a clip's timing (empty for a still).
* ``clip.<figure>``: present when some stimulus of the set is a clip, empty for a still (:data:`CLIP_COLUMNS`):
  ``clip.fps`` (Int64), ``clip.frames`` (Int64, frames in the file), ``clip.duration_ms`` (float64,
  ``frames * 1000 / fps``: the last frame's display ends then), ``clip.codec`` (str: ``vp9``, ``h264``,
  ``ffv1``), ``clip.apex_onset_ms`` (float64: when the last moving AU reaches its apex, ``max(delay +
  rise)``) and ``clip.apex_end_ms`` (float64: when the offset starts). A clip's ``au.`` and ``shape.``
  cells are its apex face's.
* ``au.<code>``: the resolved AU weight, 0..1 (float64), for every AU with a non-zero weight in some image
  of the set (``au.12``, ``au.L14``); 0 where the image does not use it. Order: AU number, then side.
* ``shape.<target>``: the resolved shape (blend-target) weight, 0..1 (float64), for every target of the
  rig, 0 where unused. Order: the rig's target order.
* ``skin.<figure>``: the skin asked for and reached (from the render record's ``colour``): ``skin.request``
  (str, e.g. ``preset:ita-intermediate``), ``skin.L``, ``skin.a``, ``skin.b`` (the target CIELAB, D65) and
  ``skin.delta_e00`` (CIEDE2000 of the calibrated skin from the target), float64.
* ``tint.<figure>``: tint figures, present when some image of the set has a tint: per tint,
  ``tint.<tint>.strength`` (the strength applied) and ``tint.<tint>.dL``, ``.da``, ``.db`` (its CIELAB
  shift); per measured region of a tinted image, ``tint.measured.<region>.delta_e00`` (CIEDE2000 of the
  region's mean colour against the same pixels untinted). Empty where an image lacks that tint.
* ``version.<package>``: versions of facsim and of the libraries that shape a picture (str).

``skin.`` and ``tint.`` columns are sorted by name; a column of figures no image has is left out.

Reading: :func:`read_manifest` prefers the Parquet file (exact types); the CSV is for everyone else, and
:func:`read_manifest` gives its fixed, ``au.``, ``shape.`` and ``version.`` columns the types above (factor
columns are inferred by pandas there).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import FacsimError
from ..output.files import csv_text, write_atomically
from ..output.images import jsonable

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Column",
    "FIXED_COLUMNS",
    "PREFIXES",
    "CSV_NAME",
    "PARQUET_NAME",
    "IMAGES_DIR",
    "SIDECARS_DIR",
    "ManifestError",
    "make_row",
    "make_frame",
    "normalise",
    "write_manifest",
    "read_manifest",
    "merge",
    "image_file",
    "clip_file",
    "sidecar_file",
    "CLIP_COLUMNS",
    "CLIP_CODECS",
]

CSV_NAME = "manifest.csv"
PARQUET_NAME = "manifest.parquet"
IMAGES_DIR = "images"
CLIPS_DIR = "clips"
SIDECARS_DIR = "sidecars"


class ManifestError(FacsimError):
    """A manifest is missing, unreadable, inconsistent, or two manifests cannot be merged."""


@dataclass(frozen=True)
class Column:
    """A fixed manifest column: its name, pandas dtype and meaning."""

    name: str
    dtype: str
    doc: str


FIXED_COLUMNS: tuple[Column, ...] = (
    Column("id", "str", "opaque stimulus id"),
    Column("index", "int64", "position in the protocol's expanded design"),
    Column("file", "str", "image path relative to the set folder"),
    Column("format", "str", "png, tif or exr"),
    Column("width", "int64", "image width, px"),
    Column("height", "int64", "image height, px"),
    Column("sha256", "str", "SHA-256 of the image file"),
    Column("file_bytes", "int64", "image file size, bytes"),
    Column("seed", "int64", "the stimulus's seed"),
    Column("protocol_hash", "str", "SHA-256 of the canonical protocol"),
    Column("rig_version", "str", "face rig version"),
    Column("view", "str", "camera view"),
    Column("light", "str", "light preset"),
    Column("msaa_samples", "int64", "MSAA samples used"),
    Column("background", "str", "linear RGBA background"),
    Column("mask", "bool", "oval mask applied"),
    Column("dtype", "str", "stored sample type"),
    Column("warnings", "str", "JSON list of declared approximations"),
)
_FIXED = {c.name: c for c in FIXED_COLUMNS}

#: The ``clip.`` columns, in table order, and their dtypes (nullable: a still's cells are empty).
CLIP_COLUMNS: dict[str, str] = {"clip.fps": "Int64", "clip.frames": "Int64", "clip.duration_ms": "float64",
                                "clip.codec": "str", "clip.apex_onset_ms": "float64", "clip.apex_end_ms": "float64"}
#: Clip format -> the ``clip.codec`` cell.
CLIP_CODECS = {"webm": "vp9", "mp4": "h264", "mkv": "ffv1"}

#: Column groups after the fixed columns, in table order: prefix -> dtype ("infer" for factors and tints).
PREFIXES: dict[str, str] = {"factor.": "infer", "clip.": "infer", "au.": "float64", "shape.": "float64",
                            "skin.": "infer", "tint.": "infer", "version.": "str"}


# ------------------------------------------------------------------------------------------------ rows


def image_file(stimulus_id: str, image_format: str) -> str:
    """The image's path relative to the set folder: ``images/<id>.<ext>`` (the id only: no condition)."""
    if not re.fullmatch(r"[A-Za-z0-9_-]+", str(stimulus_id)):
        raise ManifestError(f"stimulus id {stimulus_id!r} is not a safe file name (letters, digits, _ and - only)")
    return f"{IMAGES_DIR}/{stimulus_id}.{image_format}"


def clip_file(stimulus_id: str, clip_format: str) -> str:
    """A clip's path relative to the set folder: ``clips/<id>.<ext>``."""
    return CLIPS_DIR + image_file(stimulus_id, clip_format)[len(IMAGES_DIR):]


def sidecar_file(file: str) -> str:
    """The sidecar's path relative to the set folder: ``sidecars/<id>.<ext>.json`` for ``images/<id>.<ext>``."""
    return f"{SIDECARS_DIR}/{file.rsplit('/', 1)[-1]}.json"


def _level(value):
    """A factor level as a manifest cell: scalars as they are, anything else as compact sorted JSON."""
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:  # numpy scalar
        return value.item()
    return json.dumps(jsonable(value, "factor level"), sort_keys=True, separators=(",", ":"))


def _colour_figures(colour: Mapping) -> dict:
    """The ``skin.`` and ``tint.`` cells from a render record's ``colour`` part (see the module docstring)."""
    out: dict = {}
    skin, cal = colour.get("skin") or {}, colour.get("calibration") or {}
    if skin:
        out["skin.request"] = str(skin.get("request"))
        lab = cal.get("target_lab") or skin.get("lab")
        if lab:
            out["skin.L"], out["skin.a"], out["skin.b"] = (float(c) for c in lab)
        if cal.get("delta_e00") is not None:
            out["skin.delta_e00"] = float(cal["delta_e00"])
    for tint in colour.get("tints") or ():
        name = str(tint.get("tint") or tint.get("request"))
        out[f"tint.{name}.strength"] = float(tint["strength_applied"])
        for axis, value in zip(("dL", "da", "db"), tint.get("lab_shift") or ()):
            out[f"tint.{name}.{axis}"] = float(value)
    measured = colour.get("measured") or {}
    if measured.get("tinted"):
        for region, m in (measured.get("regions") or {}).items():
            if m.get("delta_e00") is not None:
                out[f"tint.measured.{region}.delta_e00"] = float(m["delta_e00"])
    return out


def make_row(*, stimulus_id: str, index: int, image_format: str, factors: Mapping, record: Mapping,
             target_names: Sequence[str], sha256: str, file_bytes: int, seed: int, protocol_hash: str,
             clip: Mapping | None = None) -> dict:
    """One manifest row (a flat dict) from a rendered image's record (:func:`stimuli.picture.render_image`).

    For a clip, ``image_format`` is the clip's format and ``clip`` its figures: ``fps``, ``frames``,
    ``duration_ms``, ``apex_onset_ms``, ``apex_end_ms`` (the ``clip.`` cells; ``clip.codec`` follows from the
    format); ``record["face"]`` is then the apex face's record.

    ``record`` needs ``face`` (``au_weights``, ``shape_weights``, ``warnings``), ``render`` (``size``,
    ``msaa_samples``, ``view``, ``light``, ``background``, ``mask``, ``dtype``), ``rig.version`` and
    ``versions``, and may have ``colour`` (skin and tints); ``target_names`` are the rig's targets (every one
    gets a ``shape.`` column).
    """
    face, render = record["face"], record["render"]
    row = {
        "id": str(stimulus_id),
        "index": int(index),
        "file": image_file(stimulus_id, image_format) if clip is None else clip_file(stimulus_id, image_format),
        "format": str(image_format),
        "width": int(render["size"]),
        "height": int(render["size"]),
        "sha256": str(sha256),
        "file_bytes": int(file_bytes),
        "seed": -1 if seed is None else int(seed),
        "protocol_hash": str(protocol_hash),
        "rig_version": str(record["rig"]["version"]),
        "view": str(render["view"]),
        "light": str(render["light"]),
        "msaa_samples": int(render["msaa_samples"]),
        "background": ",".join(repr(float(c)) for c in render["background"]),
        "mask": bool(render["mask"]),
        "dtype": str(render["dtype"]),
        "warnings": json.dumps(list(face.get("warnings", [])), separators=(",", ":")),
    }
    for name, level in factors.items():
        row[f"factor.{name}"] = _level(level)
    if clip is not None:
        row.update({"clip.fps": int(clip["fps"]), "clip.frames": int(clip["frames"]),
                    "clip.duration_ms": float(clip["duration_ms"]), "clip.codec": CLIP_CODECS[str(image_format)],
                    "clip.apex_onset_ms": float(clip["apex_onset_ms"]), "clip.apex_end_ms": float(clip["apex_end_ms"])})
    for code, w in face["au_weights"].items():
        row[f"au.{code}"] = float(w)
    shapes = face["shape_weights"]
    for name in target_names:
        row[f"shape.{name}"] = float(shapes.get(name, 0.0))
    row.update(_colour_figures(record.get("colour") or {}))
    for name, version in record["versions"].items():
        row[f"version.{name}"] = str(version)
    return row


# ------------------------------------------------------------------------------------------------ tables


def _au_key(column: str):
    code = column[len("au."):]
    m = re.fullmatch(r"([LR]?)(\d+)(.*)", code)
    return (int(m.group(2)), m.group(1), m.group(3)) if m else (math.inf, "", code)


def _group(column: str) -> str | None:
    for prefix in PREFIXES:
        if column.startswith(prefix):
            return prefix
    return None


def _column_order(columns: Iterable[str]) -> list[str]:
    cols = list(dict.fromkeys(columns))
    unknown = [c for c in cols if c not in _FIXED and _group(c) is None]
    if unknown:
        raise ManifestError(f"unknown manifest columns {unknown}; columns are the fixed ones "
                            f"({', '.join(_FIXED)}) or start with one of {', '.join(PREFIXES)}")
    missing = [c for c in _FIXED if c not in cols]
    if missing:
        raise ManifestError(f"the manifest lacks the columns {missing}")
    order = [c.name for c in FIXED_COLUMNS]
    for prefix in PREFIXES:
        group = [c for c in cols if c.startswith(prefix)]
        if prefix == "au.":
            group.sort(key=_au_key)
        elif prefix in ("skin.", "tint."):  # which figures exist depends on the rows: sorted, not first-seen
            group.sort()
        elif prefix == "clip.":
            group.sort(key=lambda c: (list(CLIP_COLUMNS).index(c) if c in CLIP_COLUMNS else len(CLIP_COLUMNS), c))
        order += group
    return order


def _infer(series: pd.Series) -> pd.Series:
    values = [v for v in series if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if values and all(isinstance(v, bool) for v in values) and len(values) == len(series):
        return series.astype("bool")
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values) and len(values) == len(series):
        return series.astype("int64")
    if values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return series.astype("float64")
    return series.map(lambda v: None if v is None or (isinstance(v, float) and math.isnan(v)) else
                      (v if isinstance(v, str) else json.dumps(v))).astype("str")


def _clip_cells(series: pd.Series, dtype: str) -> pd.Series:
    """A ``clip.`` column in its dtype, empty cells kept empty (``<NA>``, NaN or None)."""
    if dtype == "str":
        return series.map(lambda v: None if v is None or (isinstance(v, float) and math.isnan(v)) else
                          str(v)).astype(object)
    if dtype == "Int64":
        return series.astype("float64").astype("Int64") if series.dtype == object else series.astype("Int64")
    return series.astype(dtype)


def normalise(frame: pd.DataFrame) -> pd.DataFrame:
    """The manifest in canonical form: columns in schema order, typed, rows sorted by ``index``, ids unique.

    ``au.`` and ``shape.`` cells missing in a row (an AU another row uses) become 0; missing fixed cells are an
    error. Idempotent.
    """
    import pandas as pd  # heavy: loaded when a manifest is read or written, not when the schema is imported

    order = _column_order(frame.columns)
    weights = [c for c in order if c.startswith(("au.", "shape."))]
    w = frame[weights].astype("float64").fillna(0.0)
    # AU columns exist for AUs some image uses, skin and tint columns for figures some image has: a set's
    # columns are a function of its rows (a resumed or merged set has the columns of an uninterrupted one)
    used = (w != 0.0).any() if len(frame) else pd.Series(False, index=weights)
    columns: dict[str, pd.Series] = {}
    for col in order:
        group = _group(col)
        series = frame[col]
        if col in _FIXED:
            if series.isna().any():
                raise ManifestError(f"manifest column {col!r} has empty cells")
            dtype = _FIXED[col].dtype
            columns[col] = series if str(series.dtype) == dtype else series.astype(dtype)
        elif group in ("au.", "shape."):
            if group == "shape." or used[col]:
                columns[col] = w[col]
        elif group in ("skin.", "tint.", "clip.") and series.isna().all():
            continue
        elif group == "clip.":
            columns[col] = _clip_cells(series, CLIP_COLUMNS.get(col, "str"))
        elif group == "version.":
            columns[col] = series.astype("str")
        else:
            columns[col] = _infer(series) if series.dtype == object else series
    frame = pd.DataFrame(columns, index=frame.index)
    dup = frame["id"][frame["id"].duplicated()]
    if len(dup):
        raise ManifestError(f"the manifest lists the id {dup.iloc[0]!r} more than once")
    return frame.sort_values("index", kind="stable").reset_index(drop=True)


def make_frame(rows: Iterable[Mapping]) -> pd.DataFrame:
    """A manifest :class:`~pandas.DataFrame` from rows made by :func:`make_row` (any order), normalised.

    Parameters
    ----------
    rows : iterable of mapping
        Manifest rows (:func:`make_row`), each with an ``index``.

    Returns
    -------
    pandas.DataFrame
        One row per stimulus, sorted by ``index``, columns in schema order (:func:`normalise`); no rows gives
        the fixed columns, empty and typed.

    Raises
    ------
    ManifestError
        A row lacks a fixed column or has an unknown one, or two rows share an id.
    """
    import pandas as pd  # heavy: loaded when a manifest is read or written, not when the schema is imported

    rows = sorted(rows, key=lambda r: r["index"])  # first-seen column order = design order
    if not rows:
        return pd.DataFrame({c.name: pd.Series([], dtype=c.dtype) for c in FIXED_COLUMNS})
    return normalise(pd.DataFrame.from_records(rows))


# ------------------------------------------------------------------------------------------------ files


def _atomic_write(path: Path, write) -> None:
    """Write ``path`` by calling ``write(tmp_path)``, fsync, then move into place; nothing partial is left."""
    write_atomically(path, write, what="the manifest ", fsync=True,
                     note="; the previous manifest (if any) is unchanged")


def write_manifest(frame: pd.DataFrame, folder: "str | os.PathLike") -> tuple[Path, Path]:
    """Write ``frame`` (normalised first) as ``manifest.csv`` and ``manifest.parquet`` in ``folder``, each
    atomically. Returns the two paths. Raises :class:`~stimuli.errors.OutputError` when the folder cannot
    be written (a full disk included); the files already there are then unchanged.

    Parameters
    ----------
    frame : pandas.DataFrame
        A manifest (:func:`make_frame`, :func:`read_manifest`, :func:`merge`).
    folder : path
        The set folder; it must exist.

    Returns
    -------
    csv, parquet : pathlib.Path
        ``folder/manifest.csv`` and ``folder/manifest.parquet``.

    Raises
    ------
    ManifestError
        ``frame`` is not a valid manifest (unknown or missing columns, empty fixed cells, duplicate ids).
    stimuli.errors.OutputError
        A file cannot be written; the files already there are unchanged.
    """
    return _write(normalise(frame), Path(folder))


def _write(frame: pd.DataFrame, folder: Path) -> tuple[Path, Path]:
    """:func:`write_manifest` of a frame already normalised."""
    csv, parquet = folder / CSV_NAME, folder / PARQUET_NAME
    # CSV first, then Parquet: readers prefer Parquet, and either file alone lists only complete images
    _atomic_write(csv, lambda p: csv_text(frame, p))
    _atomic_write(parquet, lambda p: frame.to_parquet(p, index=False, engine="pyarrow"))
    return csv, parquet


def read_manifest(path: "str | os.PathLike") -> pd.DataFrame:
    """Read a manifest: a set folder (its Parquet file, else its CSV), or a ``.parquet`` or ``.csv`` file.

    Returns it normalised (:func:`normalise`). Raises :class:`ManifestError` when there is none or it
    cannot be read.

    Parameters
    ----------
    path : path
        A set folder, or a manifest file (``.parquet``; any other suffix is read as CSV).

    Returns
    -------
    pandas.DataFrame
        One row per stimulus, sorted by ``index``, with the schema's columns and dtypes.

    Raises
    ------
    ManifestError
        No manifest at ``path``, a file that cannot be read, or one that is not a valid manifest.
    """
    import pandas as pd  # heavy: loaded when a manifest is read or written, not when the schema is imported

    p = Path(path)
    if p.is_dir():
        p = p / PARQUET_NAME if (p / PARQUET_NAME).is_file() else p / CSV_NAME
    if not p.is_file():
        raise ManifestError(f"no manifest at {str(p)!r}")
    try:
        if p.suffix == ".parquet":
            frame = pd.read_parquet(p, engine="pyarrow")
        else:
            types = {c.name: c.dtype for c in FIXED_COLUMNS}
            header = pd.read_csv(p, nrows=0).columns
            types.update({c: PREFIXES[_group(c)] for c in header if _group(c) in ("au.", "shape.", "version.")})
            types.update({c: ("object" if t == "str" else t) for c, t in CLIP_COLUMNS.items() if c in header})
            frame = pd.read_csv(p, dtype={c: t for c, t in types.items() if c in header},
                                keep_default_na=False, na_values={c: [""] for c in header
                                                                  if _group(c) in ("factor.", "skin.", "tint.", "clip.")})
    except (OSError, ValueError) as exc:
        raise ManifestError(f"cannot read the manifest {str(p)!r}: {exc}") from exc
    return normalise(frame)


def merge(parts: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """Join the manifests of shards of one stimulus set into one (rows sorted by ``index``).

    The parts must come from the same protocol (one ``protocol_hash``). An id may appear in more than one
    part only with the same index and image hash (it is then listed once); two different stimuli may not
    claim the same ``index``. Raises :class:`ManifestError` naming the conflict.

    Parameters
    ----------
    parts : sequence of pandas.DataFrame
        The shards' manifests (:func:`read_manifest`), at least one.

    Returns
    -------
    pandas.DataFrame
        The merged manifest, normalised, each stimulus once.

    Raises
    ------
    ManifestError
        No parts, parts of different protocols, an id with two images or positions, a position claimed by
        two stimuli, or a part that is not a valid manifest.
    """
    import pandas as pd  # heavy: loaded when a manifest is read or written, not when the schema is imported

    parts = [normalise(p) for p in parts]
    if not parts:
        raise ManifestError("nothing to merge: no manifests given")
    hashes = sorted({h for p in parts for h in p["protocol_hash"].unique()})
    if len(hashes) > 1:
        raise ManifestError(f"the parts come from different protocols (protocol_hash {', '.join(hashes)}); "
                            "only shards of one protocol can be merged")
    frame = pd.concat(parts, ignore_index=True)
    frame = frame[_column_order(frame.columns)]
    seen = frame.drop_duplicates(subset=["id", "index", "sha256"])
    clash = seen["id"][seen["id"].duplicated()]
    if len(clash):
        raise ManifestError(f"stimulus {clash.iloc[0]!r} appears in two parts with different images or positions")
    clash = seen["index"][seen["index"].duplicated()]
    if len(clash):
        raise ManifestError(f"two different stimuli claim position {int(clash.iloc[0])} of the design")
    return normalise(seen)
