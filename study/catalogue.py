"""The stimulus set as participants may see it: metadata-free copies of its images and clips under opaque URLs.

A rendered PNG embeds its whole render record (expression, intensity, AUs, skin: the condition) in text
chunks (:mod:`stimuli.output.images`), and its file name is the stimulus id, which the manifest maps to the
condition. Neither may reach a participant. :meth:`Catalogue.build` therefore

1. reads the set's manifest (:func:`stimuli.sets.manifest.read_manifest`) and checks that it comes from one
   protocol and holds PNG images or WebM / MP4 clips (:data:`SERVED_FORMATS`: browsers show neither TIFF nor
   EXR, nor play FFV1);
2. checks every file against the manifest's SHA-256 (a missing or changed file is an error naming it);
3. writes a copy of each image with every ancillary chunk removed but the colour ones (kept: ``IHDR``,
   ``PLTE``, ``IDAT``, ``IEND``, ``sRGB``, ``gAMA``, ``cHRM``, ``iCCP``, ``tRNS``; dropped: ``tEXt``, ``zTXt``,
   ``iTXt``, ``tIME``, ``eXIf`` and every other chunk), so it decodes to the same pixels, and of each clip
   remuxed without its container's and streams' tags (the ``comment`` tag holds the render record; the coded
   frames and their colour description are copied as they are, :func:`strip_clip`), named
   ``<sha256 of its bytes>.<ext>`` in the cache folder (atomic writes; a copy already there is reused);
4. makes a mask for backward masking: the pixels of the set's first neutral face (or of its first image, or
   of its first clip's first frame) cut into a 16 x 16 grid of blocks and shuffled with a fixed seed, written
   as a PNG the same way.

The work of steps 2 to 4 is done once per set: the cache folder keeps an index (:data:`INDEX_NAME`) of what it
was done for (the manifest's and each image's size and modification time, the mask seed, the served copies'
digests), and a later build whose set still matches it only checks that the files are where the index says,
without reading an image; the manifest itself is then read on first use (:attr:`Catalogue.manifest`), not at
start. A set changed in place (re-rendered, an image replaced) no longer matches, and is checked and copied
again in full.

A stimulus's URL is ``/stimuli/<sha256>.png`` (a clip's ``.webm`` or ``.mp4``): a content hash, which says
nothing about the face but what its pixels show. :meth:`Catalogue.path` maps a digest back to the served file, for exact 64-hex digests of
this catalogue only (so no request can name another file).

>>> catalogue = Catalogue.build("stimuli-out", "study-data/stimuli")     # doctest: +SKIP
>>> catalogue.url(catalogue.manifest["id"][0])               # doctest: +SKIP
'/stimuli/3f2a...e9.png'
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import struct
import uuid
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stimuli.errors import FacsimError
from stimuli.output.images import read_image
from stimuli.sets.manifest import ManifestError, read_manifest

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Catalogue", "CatalogueError", "URL_PREFIX", "KEPT_CHUNKS", "strip_png", "strip_clip", "MASK_GRID",
           "INDEX_NAME", "SERVED_FORMATS", "CLIP_FORMATS", "MEDIA_TYPES"]

#: Where the server serves the catalogue's files: ``URL_PREFIX + digest + "." + format``.
URL_PREFIX = "/stimuli/"
#: The manifest formats a served set may hold: PNG images and the clips browsers play.
SERVED_FORMATS = ("png", "webm", "mp4")
#: The clip formats among them: format -> the PyAV (FFmpeg) muxer that writes the served copy.
CLIP_FORMATS = {"webm": "webm", "mp4": "mp4"}
#: The media type each served format goes out with.
MEDIA_TYPES = {"png": "image/png", "webm": "video/webm", "mp4": "video/mp4"}
#: PNG chunks a served copy keeps: the critical ones and those that say how to show the colours.
KEPT_CHUNKS = frozenset({b"IHDR", b"PLTE", b"IDAT", b"IEND", b"sRGB", b"gAMA", b"cHRM", b"iCCP", b"tRNS"})
#: The mask cuts the image into MASK_GRID x MASK_GRID blocks and shuffles them.
MASK_GRID = 16
#: The cache folder's index of the set its copies were made from (JSON).
INDEX_NAME = "catalogue-index.json"
_INDEX_VERSION = 2
_MANIFEST_FILES = ("manifest.parquet", "manifest.csv")

_UNSERVED_CLIPS = ("mkv", "apng", "gif")  # FFV1 in Matroska; the previews
_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_DIGEST = re.compile(r"^[0-9a-f]{64}$")
_COLOUR_CHUNKS = (b"sRGB", b"gAMA", b"cHRM", b"iCCP")


class CatalogueError(FacsimError):
    """A stimulus set cannot be served: no manifest, a missing or changed image or clip, a format browsers
    cannot show, stimuli from several protocols, a malformed PNG or clip, an unwritable cache folder."""


# ------------------------------------------------------------------------------------------------- PNG chunks


def _chunks(data: bytes, name: str) -> list[tuple[bytes, bytes]]:
    """The ``(type, payload)`` chunks of PNG ``data``, CRCs checked; :class:`CatalogueError` naming ``name``."""
    if not data.startswith(_SIGNATURE):
        raise CatalogueError(f"{name} is not a PNG file (no PNG signature)")
    out: list[tuple[bytes, bytes]] = []
    i = len(_SIGNATURE)
    while i < len(data):
        if i + 12 > len(data):
            raise CatalogueError(f"{name} is a truncated PNG (a chunk header at byte {i} is cut off)")
        length, kind = struct.unpack(">I4s", data[i:i + 8])
        end = i + 8 + length
        if end + 4 > len(data):
            raise CatalogueError(f"{name} is a truncated PNG (chunk {kind!r} at byte {i} runs past the end)")
        payload = data[i + 8:end]
        (crc,) = struct.unpack(">I", data[end:end + 4])
        if zlib.crc32(kind + payload) != crc:
            raise CatalogueError(f"{name} is a damaged PNG (bad CRC of chunk {kind!r} at byte {i})")
        out.append((kind, payload))
        i = end + 4
        if kind == b"IEND":
            break
    if not out or out[0][0] != b"IHDR" or out[-1][0] != b"IEND":
        raise CatalogueError(f"{name} is a malformed PNG (it must start with IHDR and end with IEND)")
    return out


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def strip_png(data: bytes, name: str = "the image") -> bytes:
    """PNG ``data`` without its metadata: only the chunks of :data:`KEPT_CHUNKS` remain, in their order and
    with their bytes, so the copy decodes to the same pixels. An unknown *critical* chunk (upper-case first
    letter), which a decoder may not skip, is a :class:`CatalogueError`, as is a malformed file."""
    parts = [_SIGNATURE]
    for kind, payload in _chunks(data, name):
        if kind in KEPT_CHUNKS:
            parts.append(_chunk(kind, payload))
        elif not kind[0] & 0x20:
            raise CatalogueError(f"{name} holds the critical PNG chunk {kind!r}, which facsim cannot serve safely")
    return b"".join(parts)


def strip_clip(data: bytes, fmt: str, name: str = "the clip") -> bytes:
    """Clip ``data`` (``fmt``: a key of :data:`CLIP_FORMATS`) remuxed without metadata: the video stream's
    packets copied as they are (the same coded frames, times and colour description), every tag of the
    container and of the stream dropped (what remains is the muxer's own ``encoder`` name, written bit-exact,
    and Matroska's per-stream ``DURATION``). Deterministic. Other streams (audio, subtitles, attachments) are
    not copied. A file PyAV cannot read, or one without a video stream, is a :class:`CatalogueError` naming
    ``name``."""
    import io
    import tempfile

    import av  # the demuxer: only when a clip set is built

    if fmt not in CLIP_FORMATS:
        raise CatalogueError(f"{name}: facsim serves clips as {', '.join(CLIP_FORMATS)}, not {fmt!r}")
    # a file, not memory: MP4's faststart moves the index to the front in a second pass over the file
    with tempfile.TemporaryDirectory(prefix=".facsim-strip-") as tmp:
        out = Path(tmp) / f"clip.{fmt}"
        _remux(data, fmt, name, out)
        return out.read_bytes()


def _remux(data: bytes, fmt: str, name: str, out: Path) -> None:
    import io

    import av

    try:
        with av.open(io.BytesIO(data), "r") as source:
            if not source.streams.video:
                raise CatalogueError(f"{name} holds no video stream")
            video = source.streams.video[0]
            options = {"fflags": "+bitexact", **({"movflags": "+faststart"} if fmt == "mp4" else {})}
            with av.open(str(out), "w", format=CLIP_FORMATS[fmt], options=options) as target:
                stream = target.add_stream_from_template(video)
                for key in list(stream.metadata):
                    del stream.metadata[key]
                for packet in source.demux(video):
                    if packet.dts is None:  # the demuxer's end-of-stream packet
                        continue
                    packet.stream = stream
                    target.mux(packet)
    except av.FFmpegError as exc:
        raise CatalogueError(f"{name} is not a clip facsim can serve: {exc}") from exc


def _first_frame(data: bytes, name: str) -> "np.ndarray":
    """The first frame of clip ``data`` as ``(H, W, 3)`` uint8 sRGB."""
    import io

    import av

    try:
        with av.open(io.BytesIO(data), "r") as source:
            for frame in source.decode(video=0):
                return frame.to_ndarray(format="rgb24")
    except av.FFmpegError as exc:
        raise CatalogueError(f"cannot decode {name} to make the mask: {exc}") from exc
    raise CatalogueError(f"{name} holds no frame to make the mask from")


def _encode_png(pixels: "np.ndarray", colour_chunks: list[tuple[bytes, bytes]]) -> bytes:
    """A PNG of ``(H, W, C)`` uint8 or uint16 pixels (C = 1..4: grey, grey+alpha, RGB, RGBA), unfiltered,
    zlib level 9, with ``colour_chunks`` (``(type, payload)``) after IHDR. Deterministic."""
    h, w, c = pixels.shape
    colour_type = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    depth = 16 if pixels.dtype == np.uint16 else 8
    samples = pixels.astype(">u2" if depth == 16 else "u1", copy=False).reshape(h, -1).tobytes()
    row = w * c * depth // 8
    raw = b"".join(b"\x00" + samples[y * row:(y + 1) * row] for y in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour_type, 0, 0, 0)
    return b"".join([_SIGNATURE, _chunk(b"IHDR", ihdr), *(_chunk(k, p) for k, p in colour_chunks),
                     _chunk(b"IDAT", zlib.compress(raw, 9)), _chunk(b"IEND", b"")])


def scramble(pixels: "np.ndarray", seed: int = 0, grid: int = MASK_GRID) -> "np.ndarray":
    """``pixels`` (``(H, W, C)``) cut into ``grid`` x ``grid`` blocks (the largest whole blocks that fit; the
    few rows and columns left over at the bottom and right stay where they are) and shuffled by a numpy
    generator seeded with ``seed``."""
    h, w = pixels.shape[:2]
    bh, bw = max(1, h // grid), max(1, w // grid)
    ny, nx = h // bh, w // bw
    out = pixels.copy()
    core = pixels[:ny * bh, :nx * bw]
    blocks = core.reshape(ny, bh, nx, bw, -1).transpose(0, 2, 1, 3, 4).reshape(ny * nx, bh, bw, -1)
    blocks = blocks[np.random.default_rng(seed).permutation(ny * nx)]
    out[:ny * bh, :nx * bw] = blocks.reshape(ny, nx, bh, bw, -1).transpose(0, 2, 1, 3, 4).reshape(core.shape)
    return out


# ------------------------------------------------------------------------------------------------- the catalogue


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _store(folder: Path, data: bytes, ext: str = "png") -> tuple[str, Path]:
    """Write ``data`` as ``folder/<sha256>.<ext>`` atomically unless a file with those bytes is there."""
    digest = _sha256(data)
    path = folder / f"{digest}.{ext}"
    try:
        if path.is_file() and _sha256(path.read_bytes()) == digest:
            return digest, path
        tmp = folder / f".{digest}.{uuid.uuid4().hex}.tmp"
        try:
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
    except OSError as exc:
        raise CatalogueError(f"cannot write the served copy {str(path)!r}: {exc.strerror or exc}") from exc
    return digest, path


def _stat(path: Path) -> list[int] | None:
    """``[size, mtime_ns]`` of ``path``, or ``None`` when it is missing."""
    try:
        st = path.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _set_key(folder: Path, mask_seed: int) -> dict:
    """What the index is valid for: the manifest files' sizes and times, the mask seed, the layout version."""
    return {"version": _INDEX_VERSION, "mask_seed": mask_seed,
            "manifest": {name: _stat(folder / name) for name in _MANIFEST_FILES}}


def _from_index(folder: Path, cache: Path, mask_seed: int):
    """``(protocol_hash, mask digest, {id: digest}, {digest: path})`` from the cache's index when the set and
    the served copies still match it (sizes and modification times), else ``None``."""
    try:
        index = json.loads((cache / INDEX_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(index, dict) or index.get("key") != _set_key(folder, mask_seed):
        return None
    digests: dict[str, str] = {}
    files: dict[str, Path] = {}
    try:
        for sid, rel, stat, digest, size, ext in index["stimuli"]:
            served = cache / f"{digest}.{ext}"
            if _stat(folder / rel) != stat or (_stat(served) or [None])[0] != size:
                return None
            digests[sid] = digest
            files[digest] = served
        mask_digest, mask_size = index["mask"]
    except (KeyError, TypeError, ValueError):
        return None
    mask = cache / f"{mask_digest}.png"
    if (_stat(mask) or [None])[0] != mask_size:
        return None
    files[mask_digest] = mask
    return index["protocol_hash"], mask_digest, digests, files


def _write_index(folder: Path, cache: Path, mask_seed: int, key: dict, protocol_hash: str, rows: list,
                 mask_digest: str, files: dict) -> None:
    index = {"key": key, "protocol_hash": protocol_hash, "mask": [mask_digest, files[mask_digest].stat().st_size],
             "stimuli": rows}
    tmp = cache / f".{INDEX_NAME}.{uuid.uuid4().hex}.tmp"
    try:
        tmp.write_text(json.dumps(index, separators=(",", ":")), encoding="utf-8")
        os.replace(tmp, cache / INDEX_NAME)
    except OSError:  # no index: the next start checks everything again, nothing worse
        tmp.unlink(missing_ok=True)


@dataclass(frozen=True, eq=False)
class Catalogue:
    """A stimulus set ready to serve (build it with :meth:`build`).

    :attr:`manifest`: the set's manifest (:mod:`stimuli.sets.manifest`), rows in design order (read on first
    use when the build came from the index); ``protocol_hash``: the protocol it was rendered from;
    ``mask_url``: the mask image's URL (a PNG, also for a set of clips); ``folder``, ``cache_dir``: the set and
    where the served copies live;
    ``from_index``: whether the build trusted the cache's index (no image was read).
    """

    folder: Path
    cache_dir: Path
    _manifest: list = field(repr=False)  # [the manifest] once read, else []
    protocol_hash: str
    mask_url: str
    _digests: dict = field(repr=False)  # stimulus id -> digest of the served copy
    _files: dict = field(repr=False)    # digest -> served file (the mask's included)
    from_index: bool = False

    @property
    def manifest(self) -> "pd.DataFrame":
        """The set's manifest (read from the set's folder on first use when the build came from the index)."""
        if not self._manifest:
            try:
                self._manifest.append(read_manifest(self.folder))
            except ManifestError as exc:
                raise CatalogueError(f"cannot serve the stimulus set {str(self.folder)!r}: {exc}") from exc
        return self._manifest[0]

    @classmethod
    def build(cls, stimuli_dir: "str | os.PathLike", cache_dir: "str | os.PathLike", *,
              mask_seed: int = 0) -> "Catalogue":
        """Check the set in ``stimuli_dir`` against its manifest and write its served copies (and the mask,
        shuffled with ``mask_seed``) to ``cache_dir`` (made if missing), or find them there through the cache's
        index (see the module docstring). Raises :class:`CatalogueError`."""
        folder, cache = Path(stimuli_dir), Path(cache_dir)
        key = _set_key(folder, mask_seed)
        found = _from_index(folder, cache, mask_seed) if any(key["manifest"].values()) else None
        if found is not None:
            protocol_hash, mask_digest, digests, files = found
            return cls(folder, cache, [], protocol_hash, URL_PREFIX + mask_digest + ".png", digests, files, True)
        try:
            manifest = read_manifest(folder)
        except ManifestError as exc:
            raise CatalogueError(f"cannot serve the stimulus set {str(folder)!r}: {exc}") from exc
        if not len(manifest):
            raise CatalogueError(f"the stimulus set {str(folder)!r} lists no images: render it first "
                                 "(facsim stimuli PROTOCOL -o DIR)")
        hashes = sorted(set(manifest["protocol_hash"]))
        if len(hashes) != 1:
            raise CatalogueError(f"the stimulus set {str(folder)!r} mixes images of several protocols "
                                 f"(protocol_hash {', '.join(hashes)}): render it again from one protocol")
        formats = sorted(set(manifest["format"]) - set(SERVED_FORMATS))
        clips = [f for f in formats if f in _UNSERVED_CLIPS]
        if clips:
            raise CatalogueError(f"the stimulus set {str(folder)!r} holds {', '.join(clips)} clips, which "
                                 "browsers cannot play: render it with clip_format = \"webm\" (or \"mp4\") in "
                                 "[stimuli]")
        if formats:
            raise CatalogueError(f"the stimulus set {str(folder)!r} holds {', '.join(formats)} images, which "
                                 "browsers cannot show: render it with format = \"png\" in [stimuli]")
        try:
            cache.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CatalogueError(f"cannot make the cache folder {str(cache)!r}: {exc.strerror or exc}") from exc

        digests: dict[str, str] = {}
        files: dict[str, Path] = {}
        rows: list = []
        for sid, rel, expected, fmt in zip(manifest["id"], manifest["file"], manifest["sha256"], manifest["format"]):
            source = folder / rel
            what = "clip" if fmt in CLIP_FORMATS else "image"
            stat = _stat(source)
            try:
                data = source.read_bytes()
            except OSError as exc:
                raise CatalogueError(f"the {what} {str(source)!r} of stimulus {sid} is missing or unreadable "
                                     f"({exc.strerror or exc}): render the set again") from exc
            if _sha256(data) != expected:
                raise CatalogueError(f"the {what} {str(source)!r} of stimulus {sid} has changed since it was "
                                     "rendered (its SHA-256 differs from the manifest's): render the set again")
            served = strip_clip(data, fmt, repr(str(source))) if what == "clip" else strip_png(data, repr(str(source)))
            digest, path = _store(cache, served, fmt)
            digests[str(sid)] = digest
            files[digest] = path
            rows.append([str(sid), str(rel), stat, digest, path.stat().st_size, fmt])

        mask_digest, mask_path = _store(cache, _mask_bytes(folder, manifest, mask_seed))
        files[mask_digest] = mask_path
        _write_index(folder, cache, mask_seed, key, hashes[0], rows, mask_digest, files)
        return cls(folder, cache, [manifest], hashes[0], URL_PREFIX + mask_digest + ".png", digests, files)

    @property
    def ids(self) -> tuple[str, ...]:
        """The stimulus ids, in design order."""
        return tuple(self._digests)

    def digest(self, stimulus_id: str) -> str:
        """The SHA-256 of the served copy of ``stimulus_id``'s image or clip; :class:`CatalogueError` if
        unknown."""
        try:
            return self._digests[stimulus_id]
        except (KeyError, TypeError):
            raise CatalogueError(f"no stimulus {stimulus_id!r} in the set {str(self.folder)!r}") from None

    def url(self, stimulus_id: str) -> str:
        """``/stimuli/<sha256>.<ext>`` (``.png`` for an image, ``.webm`` or ``.mp4`` for a clip): the URL of
        ``stimulus_id``'s served copy; :class:`CatalogueError` if unknown."""
        digest = self.digest(stimulus_id)
        return URL_PREFIX + self._files[digest].name

    def is_clip(self, stimulus_id: str) -> bool:
        """Whether ``stimulus_id`` is a clip (else an image); :class:`CatalogueError` if unknown."""
        return self._files[self.digest(stimulus_id)].suffix[1:] in CLIP_FORMATS

    def path(self, digest: object, ext: str | None = None) -> Path | None:
        """The served file of ``digest`` (64 lower-case hex digits, a stimulus's or the mask's), and of
        format ``ext`` (``png``, ``webm``, ``mp4``) when given, else ``None``: nothing else can be named, so no
        path outside the cache can be reached."""
        if not isinstance(digest, str) or not _DIGEST.match(digest):
            return None
        path = self._files.get(digest)
        if path is None or (ext is not None and path.suffix != "." + ext):
            return None
        return path

    def __len__(self) -> int:
        return len(self._digests)


def _mask_bytes(folder: Path, manifest: "pd.DataFrame", seed: int) -> bytes:
    """The mask image: the first neutral face (else the first image; in a set of clips only, the first frame
    of the first clip), its blocks shuffled (:func:`scramble`)."""
    images = manifest[manifest["format"].eq("png")]
    if not len(images):
        source = folder / manifest.iloc[0]["file"]
        # clips hold sRGB (stimuli.output.clips tags them so): the mask says so too
        return _encode_png(scramble(_first_frame(source.read_bytes(), repr(str(source))), seed), [(b"sRGB", b"\x00")])
    neutral = images.index[images["factor.expression"].eq("neutral")] if "factor.expression" in images else []
    row = images.loc[neutral[0]] if len(neutral) else images.iloc[0]
    source = folder / row["file"]
    try:
        pixels, _ = read_image(source)
    except OSError as exc:
        raise CatalogueError(f"cannot read {str(source)!r} to make the mask: {exc}") from exc
    if pixels.dtype.kind != "u" or pixels.dtype.itemsize not in (1, 2):
        raise CatalogueError(f"{str(source)!r} holds {pixels.dtype} samples; a PNG mask needs 8 or 16 bits")
    colour = [(k, p) for k, p in _chunks(source.read_bytes(), repr(str(source))) if k in _COLOUR_CHUNKS]
    return _encode_png(scramble(pixels, seed), colour)
