"""Where a designer state becomes a frame: a render process of its own, latest frame wins.

moderngl holds Python's GIL while Mesa rasterises (15-40 ms a frame on llvmpipe), which would stall the web
server's event loop for as long; so frames are drawn in a separate process (spawned, with its own EGL
context: :class:`_Drawer`), and one dispatcher thread of the server waits for it without holding the GIL.
Each page may have several requests on their way; a request still waiting when a newer one from the same
page arrives is answered at once with nothing (204), so a slow browser or a burst of input never builds a
queue: stale frames are dropped, never drawn late.

Frames are the picture :func:`stimuli.picture.render_pixels` makes (the renderer and the settings of
``facsim render``), encoded to 8-bit sRGB by the same :func:`~stimuli.output.colour_encoding.encode`, and sent
as the raw RGBA bytes of the rectangle that holds the face (:func:`crop_to_face`; every other pixel is the
background colour, sent with it), so an *exact* frame holds exactly the pixels a stimulus file holds.
A *preview* frame is the same picture drawn without multisampling and sRGB-encoded by GL
(:meth:`FaceRenderer.render_preview`: edges aliased, colours within one code value; shapes and light unchanged):
on Mesa's llvmpipe an exact frame costs about twice the CPU time, too much for a frame rate that follows the
cursor on two cores. The page asks for previews while the cursor moves and for the exact frame once it rests.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hashlib
import logging
import multiprocessing
import pickle
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from multiprocessing import shared_memory
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stimuli.errors import FacsimError
from stimuli.output.colour_encoding import encode

from .state import DesignState

__all__ = ["FrameMaker", "Frame", "crop_to_face"]

log = logging.getLogger("facsim.design")

_MAX_FRAME_BYTES = 1024 * 1024 * 4  # the designer's largest size (SIZE_RANGE), RGBA
_KEPT_RENDERERS = 1  # one GL context in the render process; another identity, size or background replaces it


@dataclass(frozen=True)
class Frame:
    """One drawn frame of ``size`` x ``size`` pixels, sent as the rectangle that holds the face: ``rect``
    ``(x, y, w, h)`` (top row first) and ``rgba`` its ``w * h * 4`` bytes; every pixel outside the rectangle
    is the background, ``fill`` (4 bytes RGBA, as drawn). ``render_ms`` the time in the render process
    (resolve, draw, read back, encode); ``exact`` False for a preview (no multisampling); ``wait_ms`` from
    the request's arrival to the start of its frame, ``total_ms`` to the frame's return."""

    rgba: bytes | None
    size: int
    render_ms: float
    exact: bool = True
    wait_ms: float = 0.0
    total_ms: float = 0.0
    rect: tuple[int, int, int, int] = (0, 0, 0, 0)
    fill: bytes = bytes(4)

    def pixels(self) -> np.ndarray:
        """The whole frame, ``(size, size, 4)`` uint8, top row first."""
        x, y, w, h = self.rect
        out = np.empty((self.size, self.size, 4), np.uint8)
        out[...] = np.frombuffer(self.fill, np.uint8)
        out[y:y + h, x:x + w] = np.frombuffer(self.rgba, np.uint8).reshape(h, w, 4)
        return out


def crop_to_face(rgba: np.ndarray) -> tuple[bytes, tuple[int, int, int, int], bytes]:
    """``(bytes, rect, fill)`` of a ``(s, s, 4)`` uint8 frame: the smallest rectangle holding every pixel
    that differs from the background, which is the frame's corner pixel when all four corners agree (else the
    whole frame is the rectangle). About half the frame's bytes for the default framing (the neck reaches
    the bottom edge), which the browser then moves and draws in about half the time."""
    s = rgba.shape[0]
    px = rgba.view(np.uint32).reshape(rgba.shape[:2])
    corner = px[0, 0]
    if px[0, -1] != corner or px[-1, 0] != corner or px[-1, -1] != corner:
        return rgba.tobytes(), (0, 0, s, s), rgba[0, 0].tobytes()
    differs = px != corner
    rows, cols = np.flatnonzero(differs.any(axis=1)), np.flatnonzero(differs.any(axis=0))
    if rows.size == 0:  # nothing but background
        return b"", (0, 0, 0, 0), rgba[0, 0].tobytes()
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    return rgba[y0:y1, x0:x1].tobytes(), (x0, y0, x1 - x0, y1 - y0), rgba[0, 0].tobytes()


class _Job:
    """A frame request waiting for the worker: superseded (answered ``None`` at once) if a newer request from
    the same page arrives before the worker starts it."""

    __slots__ = ("seq", "started", "cancelled", "superseded", "arrived")

    def __init__(self, seq: int, superseded: asyncio.Future):
        self.seq, self.started, self.cancelled, self.superseded = seq, False, False, superseded
        self.arrived = time.perf_counter()


class FrameMaker:
    """Draws designer frames for one rig, each page's newest request first.

    ``process=True`` (the default) draws in a spawned render process; ``False`` draws on the dispatcher
    thread of this process (for scripts that want no second process; the GIL is then held while drawing)."""

    def __init__(self, rig, *, process: bool = True):
        self.rig = rig
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="facsim-design")
        # frames come back through shared memory (one frame at a time: one dispatcher thread), not pickled
        # through the pipe, which copies each 1 MB frame twice
        self._shared = shared_memory.SharedMemory(create=True, size=_MAX_FRAME_BYTES) if process else None
        self._process = self._start_process() if process else None
        self._local = None if process else _Drawer(rig)
        self._latest: dict[str, int] = {}
        self._waiting: dict[str, _Job] = {}
        self._lock = threading.Lock()
        self.frames_drawn = 0
        self.frames_skipped = 0

    async def frame(self, state: DesignState, page: str = "", seq: int = 0, preview: bool = False) -> Frame | None:
        """The frame for ``state`` (a preview without multisampling when ``preview``); ``None`` when page
        ``page`` asks for a newer frame (a higher ``seq``) before this one is started: then at once, so the
        page can send its newest state without waiting for the stale one's turn."""
        loop = asyncio.get_running_loop()
        with self._lock:
            if seq < self._latest.get(page, -1):
                self.frames_skipped += 1
                return None
            self._latest[page] = seq
            older = self._waiting.get(page)
            if older is not None and not older.started:
                older.cancelled = True
                older.superseded.set_result(None)
                self.frames_skipped += 1
            job = self._waiting[page] = _Job(seq, loop.create_future())
            if len(self._latest) > 1000:  # pages come and go; forget the oldest
                gone = next(iter(self._latest))
                self._latest.pop(gone)
                self._waiting.pop(gone, None)
        work = loop.run_in_executor(self._pool, self._run, job, page, state, preview)
        await asyncio.wait({work, job.superseded}, return_when=asyncio.FIRST_COMPLETED)
        if job.superseded.done():
            work.add_done_callback(lambda f: f.exception())  # runs later, returns None; nothing to wait for
            return None
        return work.result()

    def _run(self, job: _Job, page: str, state: DesignState, preview: bool) -> Frame | None:
        with self._lock:
            if job.cancelled:
                return None
            job.started = True
            if self._waiting.get(page) is job:
                del self._waiting[page]
        waited = (time.perf_counter() - job.arrived) * 1e3
        frame = self.draw(state, preview)
        return dataclasses.replace(frame, wait_ms=waited, total_ms=(time.perf_counter() - job.arrived) * 1e3)

    def draw(self, state: DesignState, preview: bool = False) -> Frame:
        """Draw ``state`` now (blocking; from the dispatcher thread, or a script that owns this maker)."""
        if self._process is None:
            frame = self._local.draw(state, preview)
        else:
            frame = self._call(_child_draw, state, preview)
        if frame.rgba is None:  # in the shared block: copy it out before the next frame overwrites it
            n = frame.rect[2] * frame.rect[3] * 4
            frame = dataclasses.replace(frame, rgba=bytes(self._shared.buf[:n]))
        self.frames_drawn += 1
        return frame

    async def png(self, state: DesignState) -> tuple[bytes, str]:
        """``(bytes, file name)`` of the picture as ``facsim render`` writes it, metadata embedded."""
        if self._process is None:
            return await asyncio.get_running_loop().run_in_executor(self._pool, self._local.png, state)
        return await asyncio.get_running_loop().run_in_executor(self._pool, self._call, _child_png, state)

    def _start_process(self) -> "_RenderProcess":
        return _RenderProcess(self.rig, self._shared.name)

    def _call(self, fn, *args):
        try:
            return self._process.call(fn, *args)
        except _ProcessGone:
            # the render process died (killed, out of memory, a driver crash): start a new one, try once more
            log.warning("facsim design: the render process ended unexpectedly; starting a new one")
            self._process.close()
            self._process = self._start_process()
            return self._process.call(fn, *args)

    def close(self) -> None:
        """Release the renderers and stop the render process and the dispatcher."""
        try:
            if self._process is not None:
                self._process.close()
            elif self._local is not None:
                self._local.close()
        finally:
            if self._process is not None:
                self._shared.close()
                self._shared.unlink()
            self._pool.shutdown(wait=True)


class _ProcessGone(Exception):
    """The render process ended while a call was on its way."""


class _RenderProcess:
    """A spawned process running the ``_child_*`` functions one call at a time over a pipe (a plain pipe, not a
    process pool: one thread hand-off less per frame, which shows on two busy cores)."""

    def __init__(self, rig, shared_name: str):
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_child_main, args=(child, rig, shared_name), daemon=True,
                                name="facsim-design-render")
        self.proc.start()
        child.close()

    def call(self, fn, *args):
        try:
            self._conn.send((fn, args))
            ok, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise _ProcessGone(str(exc)) from None
        if ok:
            return value
        raise value

    def close(self, timeout: float = 30.0) -> None:
        try:
            self.call(_child_close)
            self._conn.send(None)
        except (_ProcessGone, OSError):
            pass
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self._conn.close()


class _Drawer:
    """The renderers of the render process (or of the dispatcher thread, without one)."""

    def __init__(self, rig):
        self.rig = rig
        self._renderers: dict[tuple, object] = {}

    def draw(self, state: DesignState, preview: bool) -> Frame:
        # the renderer (moderngl) is loaded in the render process only, never in the server's
        from stimuli.picture.image import render_pixels, render_preview_pixels

        t0 = time.perf_counter()
        rig, face = state.resolve(self.rig)
        r = self._renderer(state, rig)
        if preview and not state.options.mask:
            rgba = render_preview_pixels(face, state.options, r)
        else:
            img, _ = render_pixels(face, state.options, r)
            rgba = np.ascontiguousarray(encode(img, "uint8"))
        data, rect, fill = crop_to_face(rgba)
        return Frame(data, state.options.size, (time.perf_counter() - t0) * 1e3, exact=not preview, rect=rect,
                     fill=fill)

    def png(self, state: DesignState) -> tuple[bytes, str]:
        from stimuli.picture.image import render_image  # moderngl: in the render process only

        rig, face = state.resolve(self.rig)
        renderer = self._renderer(state, rig)
        with tempfile.TemporaryDirectory(prefix="facsim-design-") as folder:
            path = Path(folder) / "face.png"
            render_image(face, path, state.options, rig=rig, renderer=renderer)
            data = path.read_bytes()
        return data, f"face-{hashlib.sha256(state.query().encode()).hexdigest()[:10]}.png"

    def _renderer(self, state: DesignState, rig):
        """The renderer for ``state`` on ``rig`` (it draws the previews too)."""
        from stimuli.render.renderer import FaceRenderer  # moderngl: in the render process only

        o = state.options
        key = (id(rig), o.size, o.samples, tuple(o.background))
        r = self._renderers.pop(key, None)
        if r is None:
            if len(self._renderers) >= _KEPT_RENDERERS:
                self._renderers.pop(next(iter(self._renderers))).close()
            r = FaceRenderer(rig, size=o.size, samples=o.samples, view=o.view, light=o.light,
                             background=o.background)
        self._renderers[key] = r  # most recently used last
        return r

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


# ---------------------------------------------------------------------- in the render process
_DRAWER: _Drawer | None = None
_SHARED: shared_memory.SharedMemory | None = None


def _child_start(rig, shared_name: str) -> None:
    global _DRAWER, _SHARED
    _DRAWER = _Drawer(rig)
    # the server made the block and unlinks it (a spawned child shares the server's resource tracker, so the
    # registration that attaching makes here is the same entry, removed by that unlink)
    _SHARED = shared_memory.SharedMemory(name=shared_name)


def _child_draw(state: DesignState, preview: bool) -> Frame:
    frame = _DRAWER.draw(state, preview)
    _SHARED.buf[:len(frame.rgba)] = frame.rgba
    return dataclasses.replace(frame, rgba=None)


def _child_png(state: DesignState) -> tuple[bytes, str]:
    return _DRAWER.png(state)


def _child_close() -> None:
    if _DRAWER is not None:
        _DRAWER.close()


def _child_main(conn, rig, shared_name: str) -> None:
    _child_start(rig, shared_name)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            break
        if msg is None:
            break
        fn, args = msg
        try:
            reply = (True, fn(*args))
        except Exception as exc:  # goes back to the server, which raises it there
            try:
                pickle.loads(pickle.dumps(exc))  # some error classes take other arguments than their message
                reply = (False, exc)
            except Exception:
                kind = FacsimError if isinstance(exc, FacsimError) else RuntimeError
                reply = (False, kind(str(exc)))
        conn.send(reply)
    _child_close()
