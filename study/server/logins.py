"""How often an address may try the experimenter token: a few free tries, then a wait that doubles.

Every request that presents a token (the login form, ``Authorization: Bearer``, the login cookie) and gets it
wrong is a failure of its client address. After :data:`FREE_TRIES` failures in a row an address must wait
before its next try is even checked: 1 s after the last free try failed, doubling with each further
failure up to :data:`MAX_WAIT_S`; a try made while it waits is answered 429 with ``Retry-After`` and
does not count. The first wait is logged (one warning line naming the address). A right token clears the
address's count. So guessing a token of 32 random bytes stays hopeless, and an experimenter who mistyped it
waits seconds, not hours.

The address is the connection's (``request.client``); behind a proxy it is the participant's, not the proxy's,
when the proxy is one ``facsim serve --forwarded-allow-ips`` names (uvicorn then takes it from
``X-Forwarded-For``). Counts live in the process (a server restart clears them; with ``--workers N`` each
process counts its own, so an address gets at most N times the tries), for at most :data:`MAX_ADDRESSES`
addresses, each forgotten :data:`FORGET_S` seconds after its last failure. Times come from a :class:`study.clock.Clock`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from ..clock import SYSTEM, Clock

__all__ = ["LoginLimiter", "FREE_TRIES", "MAX_WAIT_S", "FORGET_S", "MAX_ADDRESSES"]

#: Wrong tokens in a row an address may send before it must wait.
FREE_TRIES = 5
#: The longest wait between two tries of one address (seconds).
MAX_WAIT_S = 300.0
#: An address's count is dropped this long after its last failure (seconds).
FORGET_S = 3600.0
#: Addresses kept at most (the oldest failures go first).
MAX_ADDRESSES = 10_000

log = logging.getLogger("facsim.study")


@dataclass
class _Address:
    failures: int = 0
    last: float = 0.0  # monotonic time of the last failure
    until: float = 0.0  # no try is checked before this monotonic time


class LoginLimiter:
    """The failures of each client address and the wait they impose (see the module docstring)."""

    def __init__(self, clock: Clock = SYSTEM):
        self.clock = clock
        self._addresses: dict[str, _Address] = {}

    def wait(self, address: str) -> float:
        """Seconds ``address`` must still wait before a try of its is checked (0: check it now)."""
        entry = self._addresses.get(address)
        if entry is None:
            return 0.0
        return max(0.0, entry.until - self.clock.monotonic())

    def retry_after(self, address: str) -> int:
        """:meth:`wait` rounded up to whole seconds, for a ``Retry-After`` header (at least 1)."""
        return max(1, math.ceil(self.wait(address)))

    def failed(self, address: str) -> None:
        """A wrong token from ``address``."""
        now = self.clock.monotonic()
        self._forget(now)
        entry = self._addresses.pop(address, None) or _Address()
        entry.failures += 1
        entry.last = now
        beyond = entry.failures - FREE_TRIES + 1
        if beyond > 0:
            wait = min(MAX_WAIT_S, 2.0 ** (beyond - 1))
            entry.until = now + wait
            if beyond == 1:
                log.warning("experimenter token: %d wrong tries in a row from %s; its next tries wait (%.0f s, "
                            "doubling)", entry.failures, address, wait)
        self._addresses[address] = entry  # last in the dict: the newest failure

    def succeeded(self, address: str) -> None:
        """The right token from ``address``: its count starts again."""
        self._addresses.pop(address, None)

    def _forget(self, now: float) -> None:
        stale = [a for a, e in self._addresses.items() if now - e.last > FORGET_S and e.until <= now]
        for address in stale:
            del self._addresses[address]
        while len(self._addresses) >= MAX_ADDRESSES:
            del self._addresses[next(iter(self._addresses))]
