"""A small text progress bar on stderr: count/total, items (images by default) per second and the time left.

On a terminal the bar is redrawn in place (at most ten times a second). Elsewhere (a log file, a batch job,
CI) it is quiet except for one line every ``every`` seconds and a final line, so logs stay short.

>>> import io
>>> out = io.StringIO()
>>> bar = Progress(4, done=1, stream=out, clock=iter([0.0, 1.0, 2.0, 2.0]).__next__)
>>> bar.advance(2)
>>> bar.finish()
>>> out.getvalue()
'stimuli 3/4 (1 already done)  1.0 img/s  2 rendered in 0:02\\n'
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``H:MM:SS`` or ``M:SS`` (``--:--`` when unknown)."""
    if seconds != seconds or seconds in (float("inf"), float("-inf")) or seconds < 0:
        return "--:--"
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Progress of ``total`` images of which ``done`` were complete before this run started.

    ``stream`` defaults to stderr; ``tty`` (default: ``stream.isatty()``) picks in-place redraws or periodic
    lines (one every ``every`` seconds); ``clock`` is :func:`time.monotonic` (injectable for tests).
    The rate counts only the images rendered in this run. ``unit`` (the rate's, ``img``) and ``verb`` (what
    this run did to them, ``rendered``) let other work use the bar: ``Progress(30, label="participants",
    unit="participants", verb="finished")``.

    Parameters
    ----------
    total : int
        Images in the run's part of the design.
    done : int
        Of those, complete before the run started.
    label : str
        What the bar counts (shown before the numbers).
    stream : text stream, optional
        Where the bar goes (default ``sys.stderr``).
    tty : bool, optional
        Redraw in place (``True``) or print periodic lines (``False``); default ``stream.isatty()``.
    every : float
        Seconds between lines when not a terminal.
    clock : callable
        Returns seconds (default :func:`time.monotonic`).
    unit : str
        The rate's unit (default ``img``).
    verb : str
        What this run did to what it counts (default ``rendered``).
    """

    def __init__(self, total: int, *, done: int = 0, label: str = "stimuli", stream: TextIO | None = None,
                 tty: bool | None = None, every: float = 30.0, clock: Callable[[], float] = time.monotonic,
                 unit: str = "img", verb: str = "rendered"):
        self.total, self.done, self.start_done = int(total), int(done), int(done)
        self.label, self.unit, self.verb = label, unit, verb
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(tty if tty is not None else getattr(self.stream, "isatty", lambda: False)())
        self.every, self.clock = float(every), clock
        self.t0 = clock()
        self._last_draw = self.t0
        self._width = 0
        self._finished = False

    @property
    def rendered(self) -> int:
        return self.done - self.start_done

    def rate(self, now: float | None = None) -> float:
        """Images per second rendered in this run (0 before the first)."""
        elapsed = (self.clock() if now is None else now) - self.t0
        return self.rendered / elapsed if elapsed > 0 and self.rendered else 0.0

    def line(self, now: float | None = None, *, final: bool = False) -> str:
        now = self.clock() if now is None else now
        rate = self.rate(now)
        head = f"{self.label} {self.done}/{self.total}"
        if self.start_done:
            head += f" ({self.start_done} already done)"
        if final:
            return (f"{head}  {rate:.1f} {self.unit}/s  {self.rendered} {self.verb} in "
                    f"{format_duration(now - self.t0)}")
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta = (self.total - self.done) / rate if rate else float("nan")
        bar = ""
        if self.tty:
            n = 24
            filled = int(n * self.done / self.total) if self.total else n
            bar = "[" + "#" * filled + "." * (n - filled) + "] "
        return f"{bar}{head} {pct:3.0f}%  {rate:.1f} {self.unit}/s  ETA {format_duration(eta)}"

    def _write(self, text: str, *, newline: bool) -> None:
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad + ("\n" if newline else ""))
            self._width = 0 if newline else len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def advance(self, n: int = 1) -> None:
        """``n`` more images are complete; redraw if it is time."""
        self.done += n
        now = self.clock()
        if now - self._last_draw >= (0.1 if self.tty else self.every):
            self._last_draw = now
            self._write(self.line(now), newline=False)

    def message(self, text: str) -> None:
        """Print a line of text without garbling the bar."""
        if self.tty and self._width:
            self._write(text, newline=True)
            self._write(self.line(), newline=False)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def finish(self) -> None:
        """The final line (once)."""
        if not self._finished:
            self._finished = True
            self._write(self.line(final=True), newline=True)
