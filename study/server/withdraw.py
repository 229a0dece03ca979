"""Where a participant withdraws: ``POST /api/sessions/{id}/withdraw`` (``X-Write-Key``, like every other
request of the session).

The session's records, plan and platform id are erased in one transaction and its tombstone kept, with an
audit entry (:func:`study.store.control.erase_session`); the answer comes once that is durable::

    {"withdrawn": true, "status": "withdrawn", "records_deleted": 12, "code": "...", "redirect": "..."}

``code`` and ``redirect`` are the completion code and redirect when the protocol's
``[recruitment] code_on_withdrawal`` is true, else empty. Withdrawal is idempotent: a second request with the
session's key answers the same (``records_deleted`` 0; a redirect that names the platform id then lacks it,
as the id is gone). A session the experimenter deleted answers ``status: "deleted"``. Every other request of a
tombstone is answered 410 (:func:`study.server.participant.gone`).
"""

from __future__ import annotations

import dataclasses

from starlette.requests import Request
from starlette.responses import Response

from ..store.control import erase_session
from .participant import ParticipantAPI, _json

__all__ = ["WithdrawRoute"]


class WithdrawRoute:
    """The withdraw endpoint over a :class:`~study.server.participant.ParticipantAPI` (its sessions, their keys
    and its cache)."""

    def __init__(self, api: ParticipantAPI):
        self.api = api

    async def withdraw(self, request: Request) -> Response:
        api = self.api
        st = api.state
        got = await api._session(request, fresh=True, erased_ok=True)
        if isinstance(got, Response):
            return got
        row = got.row  # read before the erasure: the redirect may name the platform's parameters
        erased = await erase_session(st.store, row.id, status="withdrawn", actor="participant")
        give = st.protocol.model.recruitment.code_on_withdrawal
        code = st.completion_code if give else ""
        redirect = st.redirect_for(row) if give else ""
        got.row = dataclasses.replace(row, status=erased.status)
        got.recorded = set()
        return _json({"withdrawn": True, "status": erased.status, "records_deleted": erased.records,
                      "code": code, "redirect": redirect})
