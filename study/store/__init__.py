"""The durable store of the study app: where a click becomes a stored row.

* :mod:`study.store.tables` -- the SQLAlchemy Core tables (``sessions``, ``records``, ``meta``), portable
  between SQLite and PostgreSQL;
* :mod:`study.store.writer` -- group commit: one thread owns the write connection and commits the writes
  queued together in one transaction, answering each caller only once its write is durable;
* :mod:`study.store.store` -- :class:`Store`, the sessions and records API (async for the server, ``_sync``
  for tests, the command line and the export), :class:`SessionRow`, :class:`RecordIn` and
  :class:`StoreError` (and its :class:`RecordConflict`: a strict resubmission that differs);
* :mod:`study.store.flags` -- the sessions' plausibility flags and browser fingerprints (the store's
  :class:`~study.store.flags.FlagStore` methods).
* :mod:`study.store.control` -- what the experimenter and participant control: erasing a session (its
  tombstone), the audit log, the recruitment state (open, paused, closed), each session's progress.
"""

from .store import (BACKENDS, COMMIT_MODES, Chooser, RecordConflict, RecordIn, SessionRow, SessionState, Store,
                    StoreError)
from .tables import ERASED, STATUSES, STORE_VERSION

__all__ = ["Store", "SessionRow", "SessionState", "RecordIn", "StoreError", "RecordConflict", "Chooser", "BACKENDS", "COMMIT_MODES", "STATUSES", "ERASED",
           "STORE_VERSION"]
