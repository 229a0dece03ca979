"""Where pixels become files: PNG, TIFF and OpenEXR writing with OpenImageIO, atomically, with metadata.

Formats by extension (case-insensitive) and the sample types each accepts:

============  ======================  =====================================================
extension     ``dtype``               stored as
============  ======================  =====================================================
``.png``      ``uint8``, ``uint16``   sRGB code values, straight alpha (PNG's own rule)
``.tif(f)``   ``uint8``, ``uint16``   sRGB code values, alpha marked unassociated
``.tif(f)``   ``float``               linear float32
``.exr``      ``float``, ``half``     linear float32 / float16 (values as given, not premultiplied)
============  ======================  =====================================================

Metadata: the whole ``metadata`` dict is stored as one JSON object (sorted keys, ASCII) in the
``ImageDescription`` attribute, and ``metadata['software']`` (default ``'facsim'``) in ``Software``. A
custom attribute name such as ``facsim:parameters`` survives a PNG (as a text chunk) and an EXR round trip
in OpenImageIO 3.2 but is dropped by the TIFF writer; ``ImageDescription`` survives all three, so it is the
one used. ``DateTime`` is left out on purpose: the same frame and metadata give the same bytes, so a
stimulus file's hash identifies its content.

Safety: :func:`check_output_path` refuses, before any work, an unsupported extension or sample type, a
parent that is missing, is not a directory or cannot be written (probed by creating and removing a file,
which also holds for root and read-only mounts), and a target that is a directory. :func:`write_image` writes
to a hidden temporary file in the target's directory and moves it into place with :func:`os.replace`; on any
failure the temporary files are removed, so no partial file is left and an existing file at the path is
untouched. The optional sidecar ``<name>.json`` (``face.png`` -> ``face.png.json``, so ``face.png`` and
``face.exr`` never share one) is written the same way, fully, before either file is moved into place (the
image first, then the sidecar: each move is atomic, the pair is not).
"""

from __future__ import annotations

import json
import math
import os
import uuid
from collections.abc import Mapping
from pathlib import Path, PurePath

import numpy as np

from ..errors import OutputError
from .colour_encoding import ENCODINGS, encode

__all__ = [
    "IMAGE_FORMATS",
    "SAMPLE_TYPES",
    "SET_FORMATS",
    "sample_types",
    "METADATA_ATTRIBUTE",
    "check_output_path",
    "write_image",
    "read_image",
    "sidecar_path",
    "jsonable",
    "metadata_json",
    "frame_pixels",
]

#: extension -> (OpenImageIO format name, sample types it accepts, in order of preference)
IMAGE_FORMATS: dict[str, tuple[str, tuple[str, ...]]] = {
    ".png": ("png", ("uint8", "uint16")),
    ".tif": ("tiff", ("uint8", "uint16", "float")),
    ".tiff": ("tiff", ("uint8", "uint16", "float")),
    ".exr": ("openexr", ("float", "half")),
}

#: The sample types a picture may be stored with (``half`` is EXR's own, for callers of :func:`write_image`).
SAMPLE_TYPES = ("uint8", "uint16", "float")
#: The image formats of a stimulus set, by the names protocols use, and their file extensions.
SET_FORMATS = {"png": ".png", "tif": ".tif", "exr": ".exr"}


def sample_types(fmt: str) -> tuple[str, ...]:
    """The :data:`SAMPLE_TYPES` a stimulus-set format (``png``, ``tif``, ``exr``) can hold, in that order."""
    accepted = IMAGE_FORMATS[SET_FORMATS[fmt]][1]
    return tuple(t for t in SAMPLE_TYPES if t in accepted)


#: The image attribute holding the metadata JSON (the one name that survives PNG, TIFF and EXR).
METADATA_ATTRIBUTE = "ImageDescription"

_DTYPES = ENCODINGS
_DEFAULT_PNG_LEVEL = 1  # zlib level 1: a little larger than OIIO's default 6, and less than half its time


def _oiio():
    try:
        import OpenImageIO  # heavy (a C++ library): loaded when an image is read or written
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise OutputError("image output needs OpenImageIO: pip install OpenImageIO") from exc
    return OpenImageIO


# ------------------------------------------------------------------------------------------------- metadata


def jsonable(value, where: str = "metadata"):
    """A JSON-ready copy of ``value``: numpy arrays -> lists, numpy scalars -> Python numbers, tuples and
    sets -> lists (sets sorted), paths -> strings, mapping keys -> strings.

    NaN and infinite floats have no JSON form and raise :class:`ValueError`, as does any other type; the
    message names the offending entry (``metadata['weights'][3]``).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):
        return jsonable(value.item(), where)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} is {value!r}, which JSON cannot hold; use None for a missing value")
        return float(value)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), where)
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if isinstance(key, np.generic):
                key = key.item()
            if not isinstance(key, (str, int, float, bool)) and key is not None:
                raise ValueError(f"{where} has a key {key!r} of type {type(key).__name__}; keys must be strings")
            out[str(key) if not isinstance(key, str) else key] = jsonable(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, (list, tuple)):
        return [jsonable(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, (set, frozenset)):
        return [jsonable(item, f"{where}[{i}]") for i, item in enumerate(sorted(value))]
    raise ValueError(f"{where} is a {type(value).__name__}, which has no JSON form")


def metadata_json(metadata: Mapping | None, *, indent: int | None = None) -> str:
    """``metadata`` as a JSON object string (sorted keys, ASCII only; compact unless ``indent``)."""
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, Mapping):
        raise TypeError(f"metadata must be a dict, got {type(metadata).__name__}")
    clean = jsonable(metadata)
    if indent is None:
        return json.dumps(clean, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return json.dumps(clean, sort_keys=True, indent=indent, allow_nan=False) + "\n"


def sidecar_path(path: str | os.PathLike) -> Path:
    """The sidecar JSON beside an image: the full file name plus ``.json`` (``face.png`` -> ``face.png.json``)."""
    p = Path(path)
    return p.with_name(p.name + ".json")


# ---------------------------------------------------------------------------------------------------- paths


def _format_for(path: Path) -> tuple[str, tuple[str, ...]]:
    ext = path.suffix.lower()
    if ext not in IMAGE_FORMATS:
        raise OutputError(
            f"cannot write image {str(path)!r}: unsupported extension {ext or '(none)'!r}; "
            f"valid extensions: {', '.join(IMAGE_FORMATS)}"
        )
    return IMAGE_FORMATS[ext]


def _check_directory(path: Path, what: str) -> Path:
    """Refuse a target that is a directory, or whose parent is missing, not a directory or not writable."""
    if path.is_dir():
        raise OutputError(f"cannot write {what} {str(path)!r}: that path is a directory")
    parent = path.parent
    if not parent.is_dir():
        ancestor = parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if ancestor.exists() and not ancestor.is_dir():
            reason = f"{str(ancestor)!r} is a file, not a directory"
        else:
            reason = f"directory {str(parent)!r} does not exist"
        raise OutputError(f"cannot write {what} {str(path)!r}: {reason}")
    # os.access says yes to root and knows nothing of read-only mounts: creating a file is the real test
    probe = parent / f".{path.name}.{uuid.uuid4().hex}.probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise OutputError(f"cannot write {what} {str(path)!r}: directory {str(parent)!r} is not writable "
                          f"({exc.strerror})") from exc
    os.close(fd)
    os.unlink(probe)
    return path


def check_output_path(path: str | os.PathLike, dtype: str = "uint8", *, sidecar: bool = False) -> Path:
    """Check, before rendering, that :func:`write_image` can write ``dtype`` samples to ``path``.

    Raises :class:`~stimuli.errors.OutputError` naming the path and the reason (unsupported extension, a
    sample type the format cannot hold, a missing or unwritable directory, a directory in the way). Creates
    nothing that outlives the call. Returns ``path`` as a :class:`~pathlib.Path`.
    """
    p = Path(path)
    fmt, allowed = _format_for(p)
    name = str(dtype).lower()
    if name not in allowed:
        if name not in _DTYPES:
            raise OutputError(f"cannot write image {str(p)!r}: unknown dtype {dtype!r}; "
                              f"valid values: {', '.join(_DTYPES)}")
        raise OutputError(f"cannot write image {str(p)!r}: {p.suffix.lower()} files cannot hold {name!r} samples; "
                          f"valid dtypes for {p.suffix.lower()}: {', '.join(allowed)}")
    _check_directory(p, "image")
    if sidecar and sidecar_path(p).is_dir():
        raise OutputError(f"cannot write sidecar {str(sidecar_path(p))!r}: that path is a directory")
    return p


def _temporary(path: Path) -> Path:
    # hidden, unique, in the target's directory (os.replace is atomic only within one file system)
    return path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")


def _remove_quietly(path: Path | None) -> None:
    if path is not None:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def _commit(pairs: list[tuple[Path, Path]]) -> None:
    """Move fully written temporary files into place (each move atomic), cleaning up on failure."""
    for tmp, final in pairs:
        try:
            os.replace(tmp, final)
        except OSError as exc:
            for left, _ in pairs:
                _remove_quietly(left)
            raise OutputError(f"cannot move the new file into place at {str(final)!r}: {exc}") from exc


def _write_text_temporary(path: Path, text: str) -> Path:
    tmp = _temporary(path)
    try:
        with open(tmp, "x", encoding="ascii") as f:
            f.write(text)
    except BaseException:
        _remove_quietly(tmp)
        raise
    return tmp


# --------------------------------------------------------------------------------------------------- images


def _pixels(rgba_linear) -> np.ndarray:
    arr = np.asarray(rgba_linear)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"rgba_linear must be an (H, W, 4) float array, got shape {arr.shape}")
    if arr.dtype.kind != "f":
        raise TypeError(f"rgba_linear must hold linear-light floats, got dtype {arr.dtype}")
    return arr


def _unpremultiply(pixels: np.ndarray) -> np.ndarray:
    out = np.array(pixels, np.float32)
    a = out[..., 3:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(out[..., :3], a, out=out[..., :3], where=a > 0)
    out[..., :3][np.broadcast_to(a <= 0, out[..., :3].shape)] = 0.0
    return out


def frame_pixels(rgba_linear, *, dtype: str = "uint8", alpha: bool = True, premultiplied: bool = False) -> np.ndarray:
    """The stored samples of a frame, exactly as :func:`write_image` stores them in a PNG or TIFF: ``(H, W, 4)``
    (or ``(H, W, 3)`` without ``alpha``) sRGB code values of ``dtype`` (``uint8``, ``uint16``), the colour
    divided by alpha first when ``premultiplied``. Clips (:mod:`stimuli.output.clips`) encode these, so a
    lossless clip's frame equals the picture ``facsim render`` writes.

    Parameters
    ----------
    rgba_linear : (H, W, 4) float
        Linear light, top row first.
    dtype : str
        ``uint8`` or ``uint16``.
    alpha : bool
        Keep the alpha channel.
    premultiplied : bool
        The colour is premultiplied by alpha.

    Returns
    -------
    numpy.ndarray
        C-contiguous.

    Raises
    ------
    ValueError, TypeError
        Pixels that are not an ``(H, W, 4)`` float array.
    """
    pixels = _pixels(rgba_linear)
    if premultiplied:
        pixels = _unpremultiply(pixels)
    # colour channels are encoded one by one, so encoding only RGB gives the same codes as dropping alpha after
    return encode(pixels if alpha else pixels[..., :3], str(dtype).lower())


def _spec(oiio, shape: tuple[int, ...], dtype: str, fmt: str, description: str, software: str,
          compression: int | None):
    height, width, channels = shape
    sample = {"uint8": oiio.UINT8, "uint16": oiio.UINT16, "float": oiio.FLOAT, "half": oiio.HALF}[dtype]
    spec = oiio.ImageSpec(width, height, channels, sample)
    spec.attribute(METADATA_ATTRIBUTE, description)
    spec.attribute("Software", software)
    spec.attribute("DateTime", "")  # keeps the bytes a function of pixels and metadata only
    spec.set_colorspace("sRGB" if dtype in ("uint8", "uint16") else "lin_rec709")
    if channels == 4 and fmt in ("png", "tiff"):
        # the pixels are straight alpha: without this the PNG writer would un-premultiply them
        spec.attribute("oiio:UnassociatedAlpha", 1)
    if fmt == "png":
        spec.attribute("png:compressionLevel", _DEFAULT_PNG_LEVEL if compression is None else compression)
    elif fmt == "tiff":
        spec.attribute("compression", "none" if not compression else f"zip:{compression}")
    else:
        spec.attribute("compression", "zip" if compression is None else
                       ("none" if compression == 0 else f"zip:{compression}"))
    return spec


def _write_oiio(oiio, fmt: str, tmp: Path, spec, pixels: np.ndarray) -> None:
    out = oiio.ImageOutput.create(fmt)
    if out is None:  # pragma: no cover - every listed format is built into OpenImageIO
        raise OutputError(f"OpenImageIO has no {fmt} writer: {oiio.geterror()}")
    if not out.open(str(tmp), spec):
        raise OutputError(f"cannot open {str(tmp)!r} for writing: {out.geterror()}")
    try:
        if not out.write_image(pixels):
            raise OutputError(f"writing {str(tmp)!r} failed: {out.geterror()}")
    except BaseException:
        out.close()  # release the file before the caller removes it
        raise
    if not out.close():
        raise OutputError(f"closing {str(tmp)!r} failed: {out.geterror()}")


def write_image(
    path: str | os.PathLike,
    rgba_linear,
    *,
    dtype: str = "uint8",
    alpha: bool = True,
    metadata: dict | None = None,
    sidecar: bool = False,
    compression: int | None = None,
    premultiplied: bool = False,
) -> Path:
    """Write a linear-light frame to ``path`` and return the path.

    ``rgba_linear``: ``(H, W, 4)`` float (float32 preferred), linear light, top row first, with straight
    alpha; pass ``premultiplied=True`` for colour already multiplied by alpha (what blending over a
    transparent background gives), and it is divided out (colour 0 where alpha is 0) before an integer or
    TIFF encoding. EXR keeps the values as given, so premultiplied input stays premultiplied there, which
    is OpenEXR's convention. ``dtype``: ``'uint8'`` or ``'uint16'`` (sRGB-encoded by
    :func:`~stimuli.output.colour_encoding.encode`), ``'float'`` or ``'half'`` (linear); see the module table
    for which formats take which. ``alpha=False`` drops the alpha channel and writes RGB (the straight
    colour, not composited over anything). ``metadata`` is embedded as JSON (``metadata['software']`` also goes to
    ``Software``); ``sidecar=True`` also writes it, pretty-printed with sorted keys, to
    :func:`sidecar_path` (with ``sidecar=False`` an existing sidecar is left as it is). ``compression``: zlib level 0-9; PNG default 1, TIFF default 0 (none), EXR default
    OpenEXR's zip; 0 means uncompressed for TIFF and EXR.

    Raises :class:`~stimuli.errors.OutputError` (bad path, extension or dtype; a failed write) and
    :class:`ValueError` (bad pixels, NaN, metadata without a JSON form) before anything is written; a failure
    while writing leaves neither a partial file nor a changed existing one.

    >>> import tempfile
    >>> frame = np.zeros((2, 3, 4), np.float32); frame[..., 3] = 1
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     written = write_image(Path(folder) / "f.png", frame, metadata={"au": np.array([1, 2])})
    ...     read_image(written)[1]
    {'au': [1, 2]}
    """
    p = check_output_path(path, dtype, sidecar=sidecar)
    fmt = IMAGE_FORMATS[p.suffix.lower()][0]
    name = str(dtype).lower()
    pixels = _pixels(rgba_linear)
    if premultiplied and fmt != "openexr":
        pixels = _unpremultiply(pixels)
    if compression is not None and (isinstance(compression, bool) or not isinstance(compression, (int, np.integer))
                                    or not 0 <= int(compression) <= 9):
        raise ValueError(f"compression must be a zlib level 0..9 or None, got {compression!r}")
    compression = None if compression is None else int(compression)
    description = metadata_json(metadata)
    pretty = metadata_json(metadata, indent=2) if sidecar else None
    software = str((metadata or {}).get("software") or "facsim")

    stored = encode(pixels, name)
    if not alpha:
        stored = np.ascontiguousarray(stored[..., :3])
    oiio = _oiio()
    spec = _spec(oiio, stored.shape, name, fmt, description, software, compression)

    tmp_image = tmp_sidecar = None
    try:
        tmp_image = _temporary(p)
        try:
            _write_oiio(oiio, fmt, tmp_image, spec, stored)
        except OSError as exc:
            if isinstance(exc, OutputError):
                raise
            raise OutputError(f"cannot write image {str(p)!r}: {exc}") from exc
        pairs = [(tmp_image, p)]
        if pretty is not None:
            tmp_sidecar = _write_text_temporary(sidecar_path(p), pretty)
            pairs.append((tmp_sidecar, sidecar_path(p)))
        _commit(pairs)
    except BaseException:
        _remove_quietly(tmp_image)
        _remove_quietly(tmp_sidecar)
        raise
    return p


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """Read an image back: ``(H, W, C)`` pixels in the stored sample type (uint8, uint16, float16 or
    float32; straight alpha, as written) and the metadata dict embedded by :func:`write_image` (``{}`` when
    the file has none or its description is not a JSON object).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no image file at {str(p)!r}")
    oiio = _oiio()
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # do not premultiply on read
    inp = oiio.ImageInput.open(str(p), config)
    if inp is None:
        raise OSError(f"cannot read image {str(p)!r}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(format="unknown")  # the stored sample type
        if pixels is None:
            raise OSError(f"cannot read the pixels of {str(p)!r}: {inp.geterror()}")
        description = spec.get_string_attribute(METADATA_ATTRIBUTE, "")
    finally:
        inp.close()
    pixels = np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)
    try:
        metadata = json.loads(description) if description else {}
    except json.JSONDecodeError:
        metadata = {}
    return pixels, metadata if isinstance(metadata, dict) else {}
