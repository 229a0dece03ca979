"""Where frames become a clip file: WebM/VP9, MP4/H.264, FFV1 in Matroska, APNG, GIF or a PNG frame folder.

Clips are encoded with PyAV (``av``: BSD-3 bindings whose wheels carry their own FFmpeg, no system ffmpeg),
frame by frame as they come (the clip is never held in memory), into a hidden temporary file beside the
target that is moved into place when the last frame is written; on any failure it is removed, so no partial
clip is left. Formats by the output's extension (case-insensitive):

============  ==========================  ==================================================================
extension     codec (library, licence)    use
============  ==========================  ==================================================================
``.webm``     VP9 (libvpx, BSD-3)         the default: royalty-free, plays in Chromium and Firefox; CRF 18,
                                          libvpx's realtime mode (cpu-used 8: the same error as its "good"
                                          mode at CRF 18 on faces, files about 30 % larger, 3x faster)
``.mp4``      H.264 (libx264, GPL-2+)     where asked for; the encoder is GPL, and H.264 is patent-pooled
``.mkv``      FFV1 (FFmpeg, LGPL-2.1+)    lossless (RGB kept as RGB), for analysis: decodes to the rendered
                                          sRGB pixels exactly
``.apng``     APNG (FFmpeg, LGPL-2.1+)    lossless animated preview for documents
``.gif``      GIF (FFmpeg, LGPL-2.1+)     animated preview, 256 colours (a fixed palette, dithered)
no suffix     PNG (OpenImageIO)           a folder of ``frame_00000.png`` ..., each written as ``facsim render``
                                          writes a picture, with its record; lossless
============  ==========================  ==================================================================

FFmpeg itself is LGPL-2.1+ in the PyAV wheels; the libx264 it links is GPL-2+, so an MP4 made here is
made with GPL software (the file is not GPL, but distributing the encoder is bound by it).

Metadata: the full parameter record goes to the sidecar ``OUTPUT.json`` (``fear.webm`` -> ``fear.webm.json``;
for a frame folder ``clip.json`` inside it) and, where the container has tags, to the container's ``comment``
tag as one JSON object (WebM, Matroska and MP4; APNG and GIF have none FFmpeg writes). Frame times: frame
``k`` has ``pts = k`` in a time base of ``1/fps`` where the container keeps it (MP4, APNG); Matroska and WebM
store times in whole milliseconds, so there a decoded time is ``k/fps`` rounded to the millisecond. The exact
times are in the record. The encoders run bit-exact (no version or date strings, fixed segment ids) with a
fixed number of threads (VP9 and H.264 bytes depend on it; by default they take one per core), so the same
frames give the same bytes on any machine.
"""

from __future__ import annotations

import os
import queue
import shutil
import tempfile
import threading
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .images import _check_directory, frame_pixels, metadata_json, sidecar_path, write_image
from .files import fsync_dir

__all__ = ["CLIP_FORMATS", "ClipFormat", "ClipWriter", "check_clip_path", "clip_sidecar_path", "read_clip",
           "FRAME_FOLDER", "rgb_to_yuv420", "yuv420_to_rgb"]

FRAME_FOLDER = ""
_FRAME_NAME = "frame_{:05d}.png"
_FOLDER_RECORD = "clip.json"


@dataclass(frozen=True)
class ClipFormat:
    """One clip format: the container, codec, pixel formats without and with alpha, and encoder options."""

    container: str
    codec: str
    pix_fmt: str
    alpha_pix_fmt: str | None
    lossless: bool
    tags: bool
    options: tuple = ()
    muxer_options: tuple = ()


# encoder threads, fixed: libvpx and libx264 choose their threads by the machine's cores when left to
# themselves, and their bytes depend on the thread count (VP9 at 512 px: 1 thread differs from 2, 4, 8, 16;
# H.264 differs between every count), so a fixed count gives the same bytes on every machine
_THREADS = "4"

#: extension -> format (``""``: a folder of PNG frames).
CLIP_FORMATS: dict[str, ClipFormat] = {
    # no alpha in WebM: libvpx writes it (alpha_mode 1), but PyAV's decoders give it back opaque, so it could
    # not be checked here
    ".webm": ClipFormat("webm", "libvpx-vp9", "yuv420p", None, False, True,
                        (("crf", "18"), ("b", "0"), ("deadline", "realtime"), ("cpu-used", "8"), ("row-mt", "1"),
                         ("threads", _THREADS))),
    ".mp4": ClipFormat("mp4", "libx264", "yuv420p", None, False, True,
                       (("crf", "18"), ("preset", "fast"), ("threads", _THREADS)), (("movflags", "+faststart"),)),
    ".mkv": ClipFormat("matroska", "ffv1", "bgr0", "bgra", True, True, (("level", "3"), ("g", "1"))),
    ".apng": ClipFormat("apng", "apng", "rgb24", "rgba", True, False, (("compression_level", "1"),), (("plays", "0"),)),
    ".gif": ClipFormat("gif", "gif", "pal8", None, False, False, (), (("loop", "0"),)),
    FRAME_FOLDER: ClipFormat("png", "png", "rgb24", "rgba", True, False),
}


def _format_for(path: Path) -> ClipFormat:
    ext = path.suffix.lower()
    if ext not in CLIP_FORMATS:
        valid = ", ".join(e for e in CLIP_FORMATS if e) + ", or no suffix for a folder of PNG frames"
        raise OutputError(f"--output: cannot write clip {str(path)!r}: unsupported extension {ext!r}; "
                          f"valid extensions: {valid}")
    return CLIP_FORMATS[ext]


def clip_sidecar_path(path: "str | os.PathLike") -> Path:
    """The record beside a clip (``fear.webm`` -> ``fear.webm.json``), or inside a frame folder (``clip.json``)."""
    p = Path(path)
    return p / _FOLDER_RECORD if p.suffix == FRAME_FOLDER else sidecar_path(p)


def check_clip_path(path: "str | os.PathLike", *, alpha: bool = False) -> Path:
    """Check, before rendering, that a clip can be written to ``path``.

    Parameters
    ----------
    path : path
        The clip file, or a folder (no suffix) for PNG frames (absent, or an earlier frame folder).
    alpha : bool
        The frames have an alpha channel (a transparent background or a mask).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    stimuli.errors.OutputError
        An unsupported extension, a format that cannot hold alpha when ``alpha``, a missing or unwritable
        folder, a directory in the way (or, for a frame folder, a folder holding other files).
    """
    p = Path(path)
    fmt = _format_for(p)
    if alpha and fmt.alpha_pix_fmt is None:
        with_alpha = ", ".join(e or "a PNG frame folder" for e, f in CLIP_FORMATS.items() if f.alpha_pix_fmt)
        raise OutputError(f"--output: {p.suffix} clips cannot hold transparency (--background transparent or "
                          f"--mask); use {with_alpha}")
    if fmt.container == "png":
        if p.exists() and (not p.is_dir() or any(not _is_frame_entry(q.name) for q in p.iterdir())):
            raise OutputError(f"--output: cannot write frames to {str(p)!r}: it exists and is not an earlier "
                              f"frame folder")
        if not p.parent.is_dir() or not os.access(p.parent, os.W_OK | os.X_OK):
            raise OutputError(f"--output: cannot write frames to {str(p)!r}: {str(p.parent)!r} is not a "
                              f"writable folder")
        return p
    _check_directory(p, "clip")
    if sidecar_path(p).is_dir():
        raise OutputError(f"--output: cannot write sidecar {str(sidecar_path(p))!r}: that path is a directory")
    return p


def _is_frame_entry(name: str) -> bool:
    return name == _FOLDER_RECORD or (name.startswith("frame_") and name.endswith(".png"))


class ClipWriter:
    """Encode frames into a clip as they come; a context manager (a failure inside removes everything).

    Parameters
    ----------
    path : path
        Checked by :func:`check_clip_path`.
    fps : int
        Frames a second; frame ``k`` is shown at ``k / fps`` s.
    size : (int, int)
        Width and height in pixels (even for the YUV 4:2:0 formats, WebM and MP4).
    alpha : bool
        Keep the frames' alpha channel.
    threaded : bool
        Encode on a worker thread, in order, while the caller draws the next frame (at most three frames in
        flight); an encoder error is raised by the next :meth:`write` or by :meth:`finish`.

    Raises
    ------
    stimuli.errors.OutputError
        A path that cannot be written; an odd size for WebM or MP4.

    Examples
    --------
    ``with ClipWriter("a.webm", 30, (64, 64)) as w: w.write(rgba_linear); w.finish(record)``
    """

    def __init__(self, path: "str | os.PathLike", fps: int, size: tuple[int, int], *, alpha: bool = False,
                 threaded: bool = True) -> None:
        self.path = check_clip_path(path, alpha=alpha)
        self.format = _format_for(self.path)
        self.fps, self.size, self.alpha = int(fps), (int(size[0]), int(size[1])), bool(alpha)
        if self.format.pix_fmt == "yuv420p" and (self.size[0] % 2 or self.size[1] % 2):
            raise OutputError(f"--size: {self.path.suffix} clips need an even width and height, got "
                              f"{self.size[0]}x{self.size[1]}")
        self.frames = 0
        # 32 hex digits: the pattern a stimulus set removes after a kill (stimuli.sets.render_set)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.urandom(16).hex()}.tmp")
        self._container = self._stream = None
        self._done = False
        self.threaded = bool(threaded)
        self._worker = self._queue = None
        self._error: BaseException | None = None

    # -------------------------------------------------------------------------------------------- open

    def __enter__(self) -> "ClipWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None or not self._done:
            self.abort()

    def _open(self, metadata: dict | None) -> None:
        import av  # the codecs: only for the code that encodes

        fmt = self.format
        if fmt.container == "png":
            self._tmp.mkdir()
            return
        options = {"fflags": "+bitexact", **dict(fmt.muxer_options)}
        try:
            self._container = av.open(str(self._tmp), "w", format=fmt.container, options=options)
            stream = self._container.add_stream(fmt.codec, rate=self.fps, options=dict(fmt.options))
        except (OSError, av.FFmpegError) as exc:
            raise OutputError(f"cannot write clip {str(self.path)!r}: {exc}") from exc
        stream.width, stream.height = self.size
        stream.pix_fmt = fmt.alpha_pix_fmt if self.alpha else fmt.pix_fmt
        stream.time_base = Fraction(1, self.fps)
        stream.codec_context.time_base = Fraction(1, self.fps)
        stream.codec_context.flags |= av.codec.context.Flags.bitexact
        if fmt.pix_fmt == "yuv420p":  # sRGB primaries and transfer, BT.709 matrix, limited range, tagged
            cc = stream.codec_context
            cc.colorspace, cc.color_primaries, cc.color_trc, cc.color_range = 1, 1, 13, 1
        if fmt.tags and metadata is not None:
            self._container.metadata["comment"] = metadata_json(metadata)
        self._stream = stream

    # ------------------------------------------------------------------------------------------- write

    def write(self, rgba_linear, *, premultiplied: bool = False, record: dict | None = None,
              clip_metadata: dict | None = None) -> None:
        """Encode the next frame.

        Parameters
        ----------
        rgba_linear : (H, W, 4) float
            Linear light, top row first; sRGB-encoded here as ``facsim render`` encodes a PNG.
        premultiplied : bool
            The colour is premultiplied by alpha (a transparent background); divided out as for a PNG.
        record : dict, optional
            The frame's own record (a PNG frame folder embeds it in each frame).
        clip_metadata : dict, optional
            The record embedded in the container's tags (read only with the first frame: the tags are
            written with the header).

        Raises
        ------
        stimuli.errors.OutputError
            The encoder failed; ValueError for pixels of the wrong shape.
        """
        self._raise_worker_error()
        if self.frames == 0 and self._container is None and not self._tmp.exists():
            self._open(clip_metadata)
        shape = np.shape(rgba_linear)
        if len(shape) != 3 or shape[1::-1] != self.size or shape[2] != 4:
            raise ValueError(f"frame {self.frames} has shape {shape}, the clip is {self.size[0]}x{self.size[1]} RGBA")
        if self.threaded and isinstance(rgba_linear, np.ndarray) and rgba_linear.flags.writeable:
            rgba_linear = rgba_linear.copy()  # encoded later: the caller may reuse its array (read-only ones stay)
        item = (self.frames, rgba_linear, premultiplied, record)
        self.frames += 1
        if not self.threaded:
            self._encode(*item)
            return
        if self._worker is None:
            self._queue = queue.Queue(maxsize=2)  # at most three frames in flight: memory stays bounded
            self._worker = threading.Thread(target=self._work, name=f"encode {self.path.name}", daemon=True)
            self._worker.start()
        self._queue.put(item)

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is None:
                try:
                    self._encode(*item)
                except BaseException as exc:  # handed to the caller's next write, finish or abort
                    self._error = exc

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _stop_worker(self) -> None:
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join()
            self._worker = None

    def _encode(self, index: int, rgba_linear, premultiplied: bool, record: dict | None) -> None:
        if self.format.container == "png":
            write_image(self._tmp / _FRAME_NAME.format(index), rgba_linear, alpha=self.alpha,
                        premultiplied=premultiplied, metadata=record)
            return
        import av

        pixels = frame_pixels(rgba_linear, alpha=self.alpha, premultiplied=premultiplied)
        if self._stream.pix_fmt == "yuv420p":
            frame = av.VideoFrame.from_ndarray(rgb_to_yuv420(pixels), format="yuv420p")
        elif self.format.container == "gif":
            frame = av.VideoFrame.from_ndarray((_gif_indices(pixels), _GIF_PALETTE), format="pal8")
        else:
            frame = av.VideoFrame.from_ndarray(pixels, format="rgba" if self.alpha else "rgb24")
        frame.pts = index
        frame.time_base = Fraction(1, self.fps)
        try:
            self._container.mux(self._stream.encode(frame))
        except av.FFmpegError as exc:
            raise OutputError(f"encoding frame {index} of {str(self.path)!r} failed: {exc}") from exc

    def finish(self, record: dict, *, sidecar: bool = True) -> Path:
        """Flush the encoder, write the sidecar record and move both into place; returns the clip's path.

        ``sidecar=False`` writes no sidecar beside a clip file (a stimulus set keeps its records in its own
        folder); a frame folder always holds its record. Raises :class:`~stimuli.errors.OutputError` when no
        frame was written or a write fails (nothing is left behind)."""
        self._stop_worker()
        self._raise_worker_error()
        if self.frames == 0:
            raise OutputError(f"cannot write clip {str(self.path)!r}: no frames")
        text = metadata_json(record, indent=2)
        try:
            if self._container is not None:
                import av

                try:
                    self._container.mux(self._stream.encode(None))
                    self._container.close()
                except av.FFmpegError as exc:
                    raise OutputError(f"finishing {str(self.path)!r} failed: {exc}") from exc
                self._container = None
                if not sidecar:
                    os.replace(self._tmp, self.path)
                else:
                    side = sidecar_path(self.path)
                    side_tmp = side.with_name(f".{side.name}.{os.urandom(16).hex()}.tmp")
                    side_tmp.write_text(text, encoding="ascii")
                    try:
                        os.replace(self._tmp, self.path)
                        os.replace(side_tmp, side)
                    finally:
                        if side_tmp.exists():
                            side_tmp.unlink()
            else:
                (self._tmp / _FOLDER_RECORD).write_text(text, encoding="ascii")
                if self.path.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".old", dir=self.path.parent))
                    os.rmdir(old)
                    os.rename(self.path, old)
                    os.rename(self._tmp, self.path)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.rename(self._tmp, self.path)
            fsync_dir(self.path.parent)
        except OSError as exc:
            self.abort()
            if isinstance(exc, OutputError):
                raise
            raise OutputError(f"cannot write clip {str(self.path)!r}: {exc.strerror or exc}") from exc
        self._done = True
        return self.path

    def abort(self) -> None:
        """Stop and remove the temporary output (the target is left as it was)."""
        self._stop_worker()
        self._error = None
        if self._container is not None:
            try:
                self._container.close()
            except Exception:  # the file goes anyway; the first error is the one that matters
                pass
            self._container = None
        if self._tmp.is_dir():
            shutil.rmtree(self._tmp, ignore_errors=True)
        elif self._tmp.exists():
            self._tmp.unlink()


# BT.709 with limited range, in numpy: swscale's fast conversions are biased by about half a code value each
# way (-0.6 when encoding, -0.5 when decoding, measured on a face at 64 px), numpy's are correctly rounded
_KR, _KB = 0.2126, 0.0722
_KG = 1.0 - _KR - _KB


def rgb_to_yuv420(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3+) uint8`` sRGB code values -> the ``(3H/2, W) uint8`` planes of BT.709 limited-range YUV
    4:2:0 (chroma from the mean of each 2 x 2 block), as :meth:`av.VideoFrame.from_ndarray` takes ``yuv420p``."""
    x = rgb[..., :3].astype(np.float32)
    h, w = x.shape[:2]
    y = x @ np.array([_KR, _KG, _KB], np.float32)
    q = (x[0::2, 0::2] + x[0::2, 1::2] + x[1::2, 0::2] + x[1::2, 1::2]) * np.float32(0.25)  # chroma is linear
    qy = q @ np.array([_KR, _KG, _KB], np.float32)
    cb = (q[..., 2] - qy) * np.float32(224 / 255 / (2 * (1 - _KB)))
    cr = (q[..., 0] - qy) * np.float32(224 / 255 / (2 * (1 - _KR)))
    out = np.empty((h * 3 // 2, w), np.uint8)
    out[:h] = np.rint(y * np.float32(219 / 255) + 16)
    out[h:].reshape(-1)[: h * w // 4] = np.rint(cb + 128).ravel()
    out[h:].reshape(-1)[h * w // 4:] = np.rint(cr + 128).ravel()
    return out


def yuv420_to_rgb(planes: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rgb_to_yuv420` (chroma repeated over each 2 x 2 block): ``(H, W, 3) uint8``."""
    h, w = planes.shape[0] * 2 // 3, planes.shape[1]
    flat = planes.ravel().astype(np.float64)
    y = (flat[: h * w].reshape(h, w) - 16) / 219
    cb, cr = ((flat[h * w * (4 + i) // 4: h * w * (5 + i) // 4].reshape(h // 2, w // 2) - 128) / 224
              for i in (0, 1))
    cb, cr = (np.repeat(np.repeat(c, 2, 0), 2, 1) for c in (cb, cr))
    r, b = y + 2 * (1 - _KR) * cr, y + 2 * (1 - _KB) * cb
    g = (y - _KR * r - _KB * b) / _KG
    return np.clip(np.round(np.stack([r, g, b], -1) * 255), 0, 255).astype(np.uint8)


# GIF: a fixed palette of 6 x 7 x 6 sRGB levels (252 colours) and a 4 x 4 ordered dither: deterministic,
# frame by frame (no second pass over the clip), good enough for a preview in a document
_GIF_LEVELS = np.array([6, 7, 6])
_BAYER = (np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float32) + 0.5) / 16 - 0.5


def _gif_palette() -> np.ndarray:
    r, g, b = np.meshgrid(*(np.round(np.linspace(0, 255, n)) for n in _GIF_LEVELS), indexing="ij")
    rgb = np.stack([r.ravel(), g.ravel(), b.ravel()], 1).astype(np.uint8)
    pal = np.zeros((256, 4), np.uint8)
    pal[: len(rgb), 0] = 255  # ARGB, as PyAV takes it
    pal[: len(rgb), 1:] = rgb
    return pal


_GIF_PALETTE = _gif_palette()


def _gif_indices(rgb: np.ndarray) -> np.ndarray:
    h, w = rgb.shape[:2]
    dither = np.tile(_BAYER + np.float32(0.5), (h // 4 + 1, w // 4 + 1))[:h, :w]
    index = np.zeros((h, w), np.float32)
    for c, (levels, stride) in enumerate(zip(_GIF_LEVELS, (_GIF_LEVELS[1] * _GIF_LEVELS[2], _GIF_LEVELS[2], 1))):
        q = rgb[..., c] * np.float32((levels - 1) / 255) + dither
        np.floor(q, out=q)
        np.clip(q, 0, levels - 1, out=q)
        index += q * np.float32(stride)
    return index.astype(np.uint8)


def read_clip(path: "str | os.PathLike", *, alpha: bool = False):
    """Decode a clip written by :class:`ClipWriter`: ``(frames, times, metadata)``.

    Parameters
    ----------
    path : path
        A clip file or a PNG frame folder.
    alpha : bool
        Decode RGBA (else RGB).

    Returns
    -------
    frames : list of (H, W, 3 or 4) uint8
        sRGB, in presentation order.
    times : list of Fraction
        Each frame's time in seconds, as the container stores it (``pts * time_base``).
    metadata : dict
        The container's ``comment`` tag as JSON (``{}`` when it has none); for a frame folder its record.
    """
    import json

    p = Path(path)
    if p.is_dir():
        from .images import read_image

        names = sorted(q for q in p.iterdir() if q.name.startswith("frame_"))
        frames = [read_image(q)[0][..., : 4 if alpha else 3] for q in names]
        record = json.loads((p / _FOLDER_RECORD).read_text())
        fps = record.get("timeline", {}).get("fps", 1)
        return frames, [Fraction(k, fps) for k in range(len(frames))], record
    import av

    frames, times = [], []
    with av.open(str(p)) as c:
        raw = c.metadata.get("comment") or c.metadata.get("COMMENT") or ""
        stream = c.streams.video[0]
        for frame in c.decode(stream):
            if frame.format.name == "yuv420p" and not alpha:
                frames.append(yuv420_to_rgb(frame.to_ndarray()))
            else:
                frames.append(frame.to_ndarray(format="rgba" if alpha else "rgb24"))
            times.append(Fraction(frame.pts) * frame.time_base)
    try:
        metadata = json.loads(raw) if raw else {}
    except json.JSONDecodeError:
        metadata = {}
    return frames, times, metadata
