"""Where a designer state becomes a frame: one render thread with its own EGL context, latest frame wins.

The GL context belongs to the thread that made it, so every frame is drawn on one worker thread
(:class:`FrameMaker`); the web handlers await it. Each page sends at most a frame or two ahead, and the
worker skips a request when a newer one from the same page is already waiting, so a slow browser or a burst
of input never builds a queue: stale frames are dropped, never drawn late.

Frames are the picture :func:`stimuli.picture.render_pixels` makes (the renderer and the settings of
``facsim render``), encoded to 8-bit sRGB by the same :func:`~stimuli.output.colour_encoding.encode`, and sent
as raw RGBA bytes, so the page shows exactly the pixels a stimulus file holds.
"""

from __future__ import annotations

import asyncio
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from stimuli.face import resolve
from stimuli.output.colour_encoding import encode

from .state import DesignState

__all__ = ["FrameMaker", "Frame"]

_KEPT_RENDERERS = 1  # one GL context current on the worker; another identity, size or background replaces it


@dataclass(frozen=True)
class Frame:
    """One drawn frame: ``rgba`` the ``size * size * 4`` bytes, top row first; ``render_ms`` the time on the
    worker (resolve, draw, read back, encode)."""

    rgba: bytes
    size: int
    render_ms: float


class FrameMaker:
    """Draws designer frames for one rig on a private thread."""

    def __init__(self, rig):
        self.rig = rig
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="facsim-design")
        self._renderers: dict[tuple, object] = {}
        self._latest: dict[str, int] = {}
        self._lock = threading.Lock()
        self.frames_drawn = 0
        self.frames_skipped = 0

    async def frame(self, state: DesignState, page: str = "", seq: int = 0) -> Frame | None:
        """The frame for ``state``; ``None`` when page ``page`` asked for a newer frame (``seq``) before this
        one was started."""
        with self._lock:
            if seq < self._latest.get(page, -1):
                self.frames_skipped += 1
                return None
            self._latest[page] = seq
            if len(self._latest) > 1000:  # pages come and go; forget the oldest
                self._latest.pop(next(iter(self._latest)))
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._pool, self._draw_latest, state, page, seq)

    def _draw_latest(self, state: DesignState, page: str, seq: int) -> Frame | None:
        with self._lock:
            if seq < self._latest.get(page, -1):
                self.frames_skipped += 1
                return None
        return self.draw(state)

    def draw(self, state: DesignState) -> Frame:
        """Draw ``state`` now, on the calling thread (the worker's, or a script's that owns this maker alone)."""
        from stimuli.picture import render_pixels

        t0 = time.perf_counter()
        rig = state.rig_for(self.rig)
        face = resolve(state.face, rig)
        r = self._renderer(state, rig)
        img, _ = render_pixels(face, state.options, r)
        rgba = np.ascontiguousarray(encode(img, "uint8"))
        self.frames_drawn += 1
        return Frame(rgba.tobytes(), state.options.size, (time.perf_counter() - t0) * 1e3)

    def _renderer(self, state: DesignState, rig):
        from stimuli.render.renderer import FaceRenderer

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
        """Release the renderers (on their thread) and stop the worker."""
        def release():
            for r in self._renderers.values():
                r.close()
            self._renderers.clear()

        self._pool.submit(release).result()
        self._pool.shutdown(wait=True)
