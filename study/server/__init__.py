"""The study server (Starlette under uvicorn): :func:`create_app` for one protocol and its stimulus set.

Routes:

========================================  =========================================================================
``GET  /study``, ``GET /lab``             the participant page (jsPsych client), the lab's participant-id prompt
``GET  /api/study``                       title, platform and the study link's parameters
``POST /api/sessions``                    open or resume a session: its plan (public nodes), write key, recorded
``POST /api/sessions/{id}/records``       store records (``X-Write-Key``); 200 only once durable
``POST /api/sessions/{id}/complete``      completion code / redirect once every expected record is stored, else 409
``POST /api/sessions/{id}/withdraw``      the participant withdraws: records erased, a tombstone kept
``GET  /stimuli/{sha256}.png``            a stimulus image, metadata removed, by the hash of its bytes
``GET  /stimuli/{sha256}.webm``           a clip (or ``.mp4``), its container tags removed; Range requests answered
``GET  /static/facsim/{file}``            the client's own scripts and styles (``study/web``, ``study/web/client``)
``GET  /static/npm/{package}/{path}``     jsPsych and its plugins from ``study/web/node_modules`` (dist/, css/)
``GET  /experimenter``                    the dashboard (token); ``/experimenter/export/...`` the exports
``/experimenter/participants/...``        one session's raw records, its deletion; ``/experimenter/recruitment``
========================================  =========================================================================

Modules: :mod:`~study.server.app` (the app and its state), :mod:`~study.server.participant` (the participant
API), :mod:`~study.server.bodies` (request models), :mod:`~study.server.files` (allow-listed files),
:mod:`~study.server.experimenter` (dashboard, exports), :mod:`~study.server.controls` (progress,
deletion, recruitment), :mod:`~study.server.withdraw` (a participant's withdrawal); the headers, limits and token checks it shares with
the designer are :mod:`study.security`.
"""

from .app import MAX_BODY, ServerSetupError, StudyState, create_app, resolve_token

__all__ = ["create_app", "resolve_token", "StudyState", "ServerSetupError", "MAX_BODY"]
