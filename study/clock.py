"""The clocks the study app reads, gathered in one object so that a test can drive them.

:data:`SYSTEM` reads the machine's clocks. The parts of the app that read the time take a ``clock=`` argument
that defaults to it: the store (:class:`study.store.Store`: ``created_at``, ``updated_at``, ``server_time``
and the summary's cut-off for abandoned sessions), the participant API's session cache
(:class:`study.server.participant.ParticipantAPI`: how long a cached key and status are trusted, the
refresher's wait) and the export (:func:`study.export.write_dataset`: ``dateCreated``).

>>> SYSTEM.now().tzinfo
datetime.timezone.utc
>>> SYSTEM.monotonic() <= SYSTEM.monotonic()
True
"""

from __future__ import annotations

import asyncio
import datetime as _dt
import time

__all__ = ["Clock", "SYSTEM"]


class Clock:
    """The machine's clocks. A test's clock subclasses this and replaces :meth:`time`, :meth:`monotonic` and
    :meth:`sleep`; :meth:`now` follows :meth:`time`."""

    def time(self) -> float:
        """Wall-clock time, epoch seconds (what the store writes)."""
        return time.time()

    def monotonic(self) -> float:
        """Seconds on a clock that never goes back (intervals: how long a cached session is trusted)."""
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` on :meth:`monotonic`'s clock (the session refresher's pause)."""
        await asyncio.sleep(seconds)

    def now(self) -> _dt.datetime:
        """:meth:`time` as an aware UTC datetime."""
        return _dt.datetime.fromtimestamp(self.time(), _dt.timezone.utc)


#: The machine's clocks: the default of every ``clock=`` argument.
SYSTEM = Clock()
