"""Where a protocol's design becomes a folder of images and a manifest: crash-safe, resumable, sharded, parallel.

:func:`render_set` takes the expanded design (a list of ``StimulusRequest``, see :mod:`stimuli.protocol`)
and a folder, and makes the folder hold exactly that design's images plus a manifest
(:mod:`stimuli.sets.manifest`) listing them.

How it stays consistent (the design in one paragraph):

1. **Plan.** Each request gets its opaque id (``request.stimulus_id(rig version, facsim version)``) and its
   position in the design (``index``). A shard ``i/n`` takes positions ``i, i+n, i+2n, ...``. An image counts
   as *complete* when the existing manifest lists its id, its file's SHA-256 equals the listed one and its
   sidecar exists; only the others are rendered. A changed request has a new id, so it is rendered anew;
   rows of ids no longer in the design leave the manifest (their files are left on disk and counted).
2. **Write.** Every image goes to a hidden temporary file beside its final name and is moved into place with
   :func:`os.replace` (:func:`stimuli.output.images.write_image`); then its sidecar, the same way. Only then
   does its row join the manifest.
3. **Record.** The manifest (CSV and Parquet) is rewritten atomically (temporary file, fsync, rename) when
   the run starts (if the one there lists anything else: stale or damaged rows), every ``manifest_every``
   seconds while it runs (5 by default; never so often that writing costs more than 5 % of the time) and
   when it ends, stops or fails. It therefore lists only complete images at every instant: a kill -9 loses
   at most the rows of the last few seconds, whose images are rendered again next time (the same bytes:
   rendering and encoding are deterministic).
4. **Stop.** Ctrl-C (or SIGTERM from the command) stops handing out work, lets the images in progress finish,
   writes the manifest and returns with ``interrupted=True``; a second Ctrl-C stops at once. Workers ignore
   SIGINT and SIGTERM (the parent decides) and die with the parent (``PR_SET_PDEATHSIG`` on Linux, plus a
   parent-pid check), so a killed run leaves no orphan rendering.
   Temporary files left by a killed worker are removed by the next run; a lock file stops two runs from
   writing one folder at once.

**Clips.** A dynamic request (``request.motion``, see :class:`stimuli.protocol.design.MotionSpec`) is drawn
by :func:`stimuli.picture.clip.render_clip` with the worker's renderer into ``clips/<id>.<ext>`` (encoded into a
hidden temporary file, moved into place when complete) and counts as complete, is resumed, sharded and
recorded exactly as an image is; its sidecar (in ``sidecars/``, never beside the clip) holds its row and the
clip's full record (the timeline, every frame's time and weights), and its row the ``clip.`` figures
(:mod:`stimuli.sets.manifest`). The encoders run bit-exact with a fixed thread count, so a clip rendered
again has the same bytes.

Workers: ``jobs=1`` renders in this process; ``jobs=N>1`` starts N processes from the ``spawn`` context, each
with its own EGL context, ``OPENBLAS_NUM_THREADS=1`` (BLAS threads fight llvmpipe's on small machines) and
``LP_NUM_THREADS`` = cores / N (llvmpipe's rasterizer threads; unless set already).
Each worker keeps one :class:`~stimuli.render.renderer.FaceRenderer` per (identity, size, samples, background)
and reuses it (a renderer is bound to its rig, and an identity is a rig: :func:`stimuli.identity.identity_rig`,
built once per process and cached); requests are handed out sorted by that key, so a worker rarely switches.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import multiprocessing
import os
import queue
import re
import signal
import sys
import threading
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

from ..errors import FacsimError, OutputError
from ..face import resolve
from ..output.files import file_sha256, write_atomically
from ..output.images import SET_FORMATS, sample_types
from ..picture.clip import render_clip
from ..picture.image import picture_record, render_image
from ..protocol.design import StimulusRequest
from ..render.renderer import FaceRenderer
from ..rig import DEFAULT_RIG_PATH, FaceRig
from ..versions import facsim_version
from . import manifest as _mf
from .progress import Progress

__all__ = ["render_set", "plan_set", "SetPlan", "SetResult", "Task", "StimulusSetError", "parse_shard",
           "LOCK_NAME"]

LOCK_NAME = ".facsim-stimuli.lock"
_TEMP_PATTERN = re.compile(r"^\..+\.[0-9a-f]{32}\.(tmp|probe)$")
_RENDERERS_PER_WORKER = 3  # distinct (identity, size, samples, background) kept open per worker
#: environment of the worker processes (read by OpenBLAS and OpenMP when numpy loads in the child)
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class StimulusSetError(FacsimError):
    """A stimulus set cannot be planned or rendered (bad requests, duplicate ids, a failed worker...)."""


def parse_shard(text: "str | tuple[int, int] | None") -> tuple[int, int]:
    """``'i/n'`` (0 <= i < n) -> ``(i, n)``; ``None`` -> ``(0, 1)`` (the whole design).

    Parameters
    ----------
    text : str or (int, int) or None
        ``'I/N'`` (spaces allowed around the numbers), a tuple ``(i, n)`` (checked the same way), or ``None``.

    Returns
    -------
    (int, int)
        ``(i, n)``: this shard takes the design positions ``i, i+n, i+2n, ...``.

    Raises
    ------
    StimulusSetError
        Text not of the form ``I/N``, or not ``0 <= i < n``.
    """
    if text is None:
        return (0, 1)
    if isinstance(text, tuple):
        i, n = text
    else:
        m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
        if not m:
            raise StimulusSetError(f"--shard takes I/N with 0 <= I < N (e.g. 0/4), got {text!r}")
        i, n = int(m.group(1)), int(m.group(2))
    if not (n >= 1 and 0 <= i < n):
        raise StimulusSetError(f"--shard takes I/N with 0 <= I < N (e.g. 0/4), got {i}/{n}")
    return (int(i), int(n))


# ------------------------------------------------------------------------------------------------ planning


@dataclass(frozen=True)
class Task:
    """One image or clip to render: its position in the design, id, file (relative to the set folder) and
    request (with its resolved face: a clip's apex)."""

    index: int
    id: str
    file: str
    request: StimulusRequest


@dataclass
class SetPlan:
    """What a run will do: ``todo`` to render, ``kept`` manifest rows of complete images, ``n_design`` (the
    whole design), ``n_planned`` (this shard), ``stale`` ids listed before but no longer in the design.

    Attributes
    ----------
    folder : pathlib.Path
    todo : list of Task
        The images to render, each with its request (face resolved).
    kept : list of dict
        Manifest rows of the complete images, refreshed to the current design (position, factors, seed,
        protocol hash).
    n_design, n_planned : int
        Stimuli in the whole design, and in this shard.
    shard : (int, int)
        ``(i, n)`` (:func:`parse_shard`).
    protocol_hash : str
    stale : list of str
        Ids the manifest there listed that are no longer in this shard's design.
    rewrite_sidecars : list of dict
        Kept rows the refresh changed, so their sidecars are rewritten.
    had_manifest : bool
        A manifest was in the folder (readable or not).
    up_to_date : bool
        That manifest lists exactly the kept rows, unchanged.
    listed_hashes : frozenset of str
        The protocol hashes the folder's manifest lists (empty for a new folder); another protocol's set when
        one differs from ``protocol_hash`` (:attr:`other_protocols`).
    stale_files : list of str
        The image and sidecar files of the ``stale`` rows, relative to the folder.
    """

    folder: Path
    todo: list[Task]
    kept: list[dict]
    n_design: int
    n_planned: int
    shard: tuple[int, int]
    protocol_hash: str
    stale: list[str] = field(default_factory=list)
    rewrite_sidecars: list[dict] = field(default_factory=list)
    had_manifest: bool = False  # a manifest was there (readable or not)
    up_to_date: bool = False    # ... and it lists exactly the kept rows, unchanged
    listed_hashes: frozenset = frozenset()
    stale_files: list[str] = field(default_factory=list)

    @property
    def other_protocols(self) -> list[str]:
        """The protocol hashes of the folder's earlier set that are not this one's."""
        return sorted(self.listed_hashes - {self.protocol_hash})


@dataclass
class SetResult:
    """The outcome of :func:`render_set`.

    Attributes
    ----------
    folder : pathlib.Path
    n_design, n_planned : int
        Stimuli in the whole design, and in this shard.
    n_kept, n_rendered : int
        Images complete before the run (kept), and rendered by it; ``n_complete`` is their sum.
    seconds : float
        Wall-clock time of the run.
    interrupted : bool
        The run was stopped by a signal (Ctrl-C, or one of ``stop_signals``); the manifest lists what is
        complete.
    stale : list of str
        Ids the previous manifest listed that are not in this shard's part of the design (their files are left
        on disk).
    """

    folder: Path
    n_design: int
    n_planned: int
    n_kept: int
    n_rendered: int
    seconds: float
    interrupted: bool
    stale: list[str]

    @property
    def n_complete(self) -> int:
        return self.n_kept + self.n_rendered


def _renderer_key(options) -> tuple:
    return (int(options.size), int(options.samples), tuple(float(c) for c in options.background))


def _request_key(request: StimulusRequest) -> tuple:
    """What a renderer is bound to: the identity (its rig), then size, samples and background."""
    return (request.identity, *_renderer_key(request.options))


def _check_folder(folder: Path) -> None:
    """Create ``folder`` (and ``images/``, ``sidecars/``) and prove it writable, or raise :class:`OutputError`."""
    try:
        (folder / _mf.IMAGES_DIR).mkdir(parents=True, exist_ok=True)
        (folder / _mf.SIDECARS_DIR).mkdir(exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the stimulus folder {str(folder)!r}: {exc.strerror or exc}") from exc
    probe = folder / f".probe.{os.urandom(16).hex()}.probe"  # the temporaries' pattern: a kill leaves no litter
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write in the stimulus folder {str(folder)!r}: {exc.strerror or exc}") from exc


def _resolved_requests(requests: Sequence[StimulusRequest], rig: FaceRig) -> list[StimulusRequest]:
    """Every request checked before anything is rendered, and each face resolved once (requests from a
    loaded protocol come resolved already); all problems are listed in one :class:`StimulusSetError`."""
    problems: list[str] = []
    seen: dict = {}
    out = []
    for index, req in enumerate(requests):
        try:
            req.options.validate()
            if req.image_format not in SET_FORMATS:
                raise ValueError(f"image format must be {', '.join(SET_FORMATS)}, got {req.image_format!r}")
            if req.options.dtype not in sample_types(req.image_format):
                raise ValueError(f"{req.image_format} cannot hold {req.options.dtype} samples; use "
                                 f"{' or '.join(sample_types(req.image_format))}")
            if req.motion is not None:
                if req.motion.clip_format not in _mf.CLIP_CODECS:
                    raise ValueError(f"clip format must be {', '.join(_mf.CLIP_CODECS)}, got {req.motion.clip_format!r}")
                if req.options.dtype != "uint8":
                    raise ValueError(f"clips hold uint8 samples, got {req.options.dtype}")
        except (ValueError, FacsimError) as exc:
            problems.append(f"stimulus {index}: {exc}")
        if req.resolved is None or req.resolved.spec != req.face:  # unresolved, or its face was replaced since
            key = (req.face, req.identity if req.calibrate_intensity else None)
            if key not in seen:
                try:
                    seen[key] = (None, resolve(req.face, rig, calibration=req.calibration(rig)))
                except (ValueError, FacsimError) as exc:
                    seen[key] = (str(exc), None)
            problem, face = seen[key]
            if problem is not None:
                problems.append(f"stimulus {index}: {problem}")
                continue
            req = replace(req, resolved=face)
        out.append(req)
    if problems:
        shown = problems[:20] + ([f"... and {len(problems) - 20} more"] if len(problems) > 20 else [])
        raise StimulusSetError(f"{len(problems)} stimuli cannot be made:\n  " + "\n  ".join(shown))
    return out


def plan_set(requests: Sequence, folder: "str | os.PathLike", *, protocol_hash: str, shard=None,
             rig=None) -> SetPlan:
    """Decide what a run in ``folder`` renders and keeps (see the module docstring, step 1).

    Checks every request first and resolves its face (:class:`StimulusSetError` listing all problems) and
    reads the folder's manifest if there is one; creates nothing.

    Parameters
    ----------
    requests : sequence of StimulusRequest
        The whole design, in order (:func:`stimuli.protocol.expand`).
    folder : path
        The set folder (it need not exist).
    protocol_hash : str
        The protocol's hash, written into the kept rows.
    shard : str or (int, int) or None
        ``'i/n'`` (:func:`parse_shard`); ``None`` for the whole design.
    rig : FaceRig, optional
        The base rig the ids and faces are made on (default the packaged head).

    Returns
    -------
    SetPlan

    Raises
    ------
    StimulusSetError
        A bad shard, two requests that are the same picture, or requests that cannot be made (every problem
        listed).
    """
    folder = Path(folder)
    shard = parse_shard(shard)
    rig = rig or FaceRig.default()
    version = facsim_version()
    ids: dict[str, int] = {}
    for index, req in enumerate(requests):
        sid = req.stimulus_id(rig.version, version)
        if sid in ids:
            raise StimulusSetError(f"stimuli {ids[sid]} and {index} of the design are the same picture "
                                   f"(id {sid}); each stimulus must differ in what is rendered")
        ids[sid] = index
    order = list(ids)  # ids in design order
    mine = [i for i in range(len(order)) if i % shard[1] == shard[0]]
    checked = dict(zip(mine, _resolved_requests([requests[i] for i in mine], rig)))

    old: dict[str, dict] = {}
    listed: list[set | None] = []  # the ids each manifest file lists (None: missing or unreadable)
    had = (folder / _mf.PARQUET_NAME).is_file() or (folder / _mf.CSV_NAME).is_file()
    # both files list only complete images; after a kill between their two rewrites the CSV is the newer
    # one, so rows of either count (each is checked against its file below). An unreadable file counts as
    # empty: its images are rendered again, which gives the same bytes.
    for name in (_mf.CSV_NAME, _mf.PARQUET_NAME):
        rows = None
        if (folder / name).is_file():
            try:
                rows = {r["id"]: r for r in _mf.read_manifest(folder / name).to_dict("records")}
                old.update(rows)
            except _mf.ManifestError:
                pass
        listed.append(None if rows is None else set(rows))
    todo, kept, rewrite = [], [], []
    for i in mine:
        sid, req = order[i], checked[i]
        file = _stimulus_file(sid, req)
        row = old.get(sid)
        path = folder / file
        if (row is not None and row["file"] == file and path.is_file()
                and (folder / _mf.sidecar_file(file)).is_file() and file_sha256(path) == row["sha256"]):
            fresh = _refresh(row, i, req, protocol_hash)
            kept.append(fresh)
            if _own_cells(fresh) != _own_cells(row):
                rewrite.append(fresh)
        else:
            todo.append(Task(i, sid, file, req))
    wanted = {order[i] for i in mine}
    stale = sorted(set(old) - wanted)
    kept_ids = {r["id"] for r in kept}
    up_to_date = all(ids == kept_ids for ids in listed) and not rewrite
    hashes = frozenset(str(r["protocol_hash"]) for r in old.values())
    stale_files = [name for sid in stale for name in (old[sid]["file"], _mf.sidecar_file(old[sid]["file"]))]
    return SetPlan(folder, todo, kept, len(order), len(mine), shard, protocol_hash, stale, rewrite, had, up_to_date,
                   hashes, stale_files)


def _stimulus_file(sid: str, request: StimulusRequest) -> str:
    """``images/<id>.<ext>``, or ``clips/<id>.<ext>`` for a dynamic request."""
    if request.motion is None:
        return _mf.image_file(sid, request.image_format)
    return _mf.clip_file(sid, request.file_format)


def _clean(row: dict) -> dict:
    """A row read back from a manifest, without the empty cells a wider table gave it."""
    out = {}
    for k, v in row.items():
        if isinstance(v, float) and v != v:
            continue
        if hasattr(v, "item"):
            v = v.item()
        out[k] = v
    return out


def _refresh(row: dict, index: int, request, protocol_hash: str) -> dict:
    """A kept image's row with the current design's position, factors, seed and protocol hash."""
    out = {k: v for k, v in _clean(row).items() if not k.startswith("factor.")}
    out.update(index=int(index), seed=-1 if request.seed is None else int(request.seed),
               protocol_hash=str(protocol_hash))
    out.update({f"factor.{k}": _mf._level(v) for k, v in request.factors.items()})
    return out


# ------------------------------------------------------------------------------------------------ workers


def _write_text_atomic(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _own_cells(row: dict) -> dict:
    """A row without the cells a wider table gives it (empty cells, zero weights of AUs it does not use): what
    its sidecar holds, the same whether the row was just made or read back from a manifest."""
    out = {}
    for k, v in _clean(row).items():
        if v is None or (k.startswith("au.") and v == 0.0):
            continue
        out[k] = v
    return out


def _sidecar_text(row: dict, record: dict | None) -> str:
    # the row holds Python scalars and the record is JSON-ready already (render_image makes it so)
    body = {"manifest": _own_cells(row)}
    if record is not None:
        body["record"] = record
    # compact (a third of the time of an indented dump, which shows at small image sizes); sorted keys
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"


def rewrite_sidecar(folder: Path, row: dict) -> None:
    """Update the ``manifest`` part of a kept image's sidecar (the render record stays)."""
    path = folder / _mf.sidecar_file(row["file"])
    try:
        record = json.loads(path.read_text(encoding="utf-8")).get("record")
    except (OSError, ValueError):
        record = None
    _write_text_atomic(path, _sidecar_text(row, record))


class _Renderer:
    """Renders tasks into one folder, reusing a FaceRenderer per (identity, size, samples, background)."""

    def __init__(self, folder: Path, protocol_hash: str, rig=None):
        self.folder, self.protocol_hash = Path(folder), protocol_hash
        # a worker process gets the rig's file name (a FaceRig does not cross processes cheaply)
        self.rig = FaceRig.load(rig) if isinstance(rig, (str, Path)) else (rig or FaceRig.default())
        self._renderers: OrderedDict[tuple, Any] = OrderedDict()

    def _renderer(self, request: StimulusRequest) -> FaceRenderer:
        key, options = _request_key(request), request.options
        r = self._renderers.get(key)
        if r is None:
            if len(self._renderers) >= _RENDERERS_PER_WORKER:
                self._renderers.popitem(last=False)[1].close()
            r = FaceRenderer(request.on_rig(self.rig), size=options.size, samples=options.samples,
                             view=options.view, light=options.light, background=options.background)
            self._renderers[key] = r
        else:
            self._renderers.move_to_end(key)
        return r

    def render(self, task: Task) -> dict:
        req = task.request
        path = self.folder / task.file
        renderer = self._renderer(req)
        clip = None
        if req.motion is None:
            record = row_record = render_image(req.resolved, path, req.options, renderer=renderer)
        else:
            path.parent.mkdir(exist_ok=True)
            m = req.motion
            record = render_clip(req.timeline(), path, req.options, fps=m.fps, rig=renderer.rig,
                                 calibration=req.calibration(self.rig), renderer=renderer, sidecar=False)
            frames = len(record["frames"])
            clip = {"fps": m.fps, "frames": frames, "duration_ms": frames * 1000 / m.fps,
                    "apex_onset_ms": m.apex_onset_ms, "apex_end_ms": m.apex_end_ms}
            # the row's AU and shape cells are the apex face's (a still's record has them)
            row_record = {**record, "face": picture_record(req.resolved, renderer, req.options)["face"]}
        try:
            sha, size = file_sha256(path), path.stat().st_size
        except OSError as exc:
            raise OutputError(f"cannot read back {str(path)!r}: {exc.strerror or exc}") from exc
        row = _mf.make_row(stimulus_id=task.id, index=task.index, image_format=req.file_format,
                           factors=req.factors, record=row_record, target_names=self.rig.target_names,
                           sha256=sha, file_bytes=size, seed=req.seed, protocol_hash=self.protocol_hash,
                           clip=clip)
        _write_text_atomic(self.folder / _mf.sidecar_file(task.file), _sidecar_text(row, record))
        return row

    def close(self) -> None:
        while self._renderers:
            self._renderers.popitem(last=False)[1].close()


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - the parent-pid check still applies
            pass


def _error_kind(exc: BaseException) -> str:
    return "output" if isinstance(exc, OSError) else ("facsim" if isinstance(exc, FacsimError) else "bug")


def _worker_main(folder: str, protocol_hash: str, tasks, results, parent: int, rig_file: str | None = None) -> None:
    """A render worker: takes tasks until a ``None``, answers ``("ok", index, row)`` or ``("error", ...)``."""
    # the parent decides when to stop (a terminal's Ctrl-C and a scheduler's SIGTERM reach the whole group)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _die_with_parent()
    if os.getppid() != parent:
        return
    worker = None
    try:
        worker = _Renderer(Path(folder), protocol_hash, rig_file)
        while True:
            try:
                task = tasks.get(timeout=1.0)
            except queue.Empty:
                if os.getppid() != parent:
                    return
                continue
            if task is None:
                return
            try:
                results.put(("ok", task.index, worker.render(task)))
            except Exception as exc:  # reported to the parent, which stops the run
                results.put(("error", task.index, _error_kind(exc), _describe(exc)))
    except Exception as exc:  # start-up failure (no EGL...)
        results.put(("error", -1, _error_kind(exc), _describe(exc)))
    finally:
        if worker is not None:
            worker.close()


def _describe(exc: BaseException) -> str:
    if isinstance(exc, (FacsimError, OSError)):
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()


# ------------------------------------------------------------------------------------------------ the run


class _Lock:
    """An exclusive lock on the folder (``flock``: released by the kernel when the process dies)."""

    def __init__(self, folder: Path):
        self.path = folder / LOCK_NAME
        self.fd = None

    def __enter__(self):
        try:
            self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"cannot write in the stimulus folder {str(self.path.parent)!r}: "
                              f"{exc.strerror or exc}") from exc
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self.fd)
            self.fd = None
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise StimulusSetError(f"another facsim stimuli run is writing {str(self.path.parent)!r}; "
                                       "wait for it to finish (or stop it) and run again") from None
            raise
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)  # closing releases the lock; the file itself is harmless
            self.fd = None


def _manifest_stamp(folder: Path) -> tuple:
    out = []
    for name in (_mf.CSV_NAME, _mf.PARQUET_NAME):
        try:
            st = (folder / name).stat()
            out.append((st.st_mtime_ns, st.st_size, st.st_ino))
        except OSError:
            out.append(None)
    return tuple(out)


def _remove_temporaries(folder: Path) -> int:
    n = 0
    for d in (folder, folder / _mf.IMAGES_DIR, folder / _mf.CLIPS_DIR, folder / _mf.SIDECARS_DIR):
        for p in d.iterdir() if d.is_dir() else ():
            if _TEMP_PATTERN.match(p.name) and p.is_file():
                try:
                    p.unlink()
                    n += 1
                except FileNotFoundError:
                    pass
    return n


class _Book:
    """The rows of complete images and the manifest's periodic, atomic rewrite."""

    def __init__(self, folder: Path, rows: list[dict], every: float, total: int, dirty: bool = True):
        self.folder, self.every, self.total = folder, every, total
        self.rows = {r["id"]: r for r in rows}
        self.dirty = dirty  # the manifest on disk differs from the rows
        self.added = 0      # rows added since the last write
        self.last = time.monotonic()
        self.cost = 0.0
        self.listed: int | None = None  # rows in the manifest on disk (None: an earlier run's manifest)
        self.writes = 0

    def add(self, row: dict) -> None:
        self.rows[row["id"]] = row
        self.dirty = True
        self.added += 1

    def write(self) -> None:
        t = time.monotonic()
        try:
            _mf._write(_mf.make_frame(self.rows.values()), self.folder)
        except OutputError as exc:
            raise _Stop("output", str(exc)) from exc
        self.listed = len(self.rows)
        self.added = 0
        self.last = time.monotonic()
        # the first write in a process also loads pandas' and pyarrow's writers: not a cost to plan by
        self.cost = self.last - t if self.writes else 0.0
        self.writes += 1
        self.dirty = False

    def maybe_write(self) -> None:
        # every `every` seconds once there is something new, but never so often that writing takes more than
        # 5 % of the time (a large manifest takes longer to write)
        if self.added and time.monotonic() - self.last >= max(self.every, 20.0 * self.cost):
            self.write()


_DISK_FULL = ("No space left on device", "Disk quota exceeded", "File too large")


class _Stop(Exception):
    """Why a run stops early (``kind``: output, facsim or bug); turned into the reported error once the
    manifest has been written for the last time, so that the message can say what it lists."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind, self.message = kind, message


def _failure(kind: str, message: str, book: _Book) -> FacsimError:
    if book.listed is None and not (book.folder / _mf.CSV_NAME).exists():
        listed = "no manifest has been written yet"
    elif book.listed is None:
        listed = f"the manifest in {str(book.folder)!r} is the previous run's and lists only complete images"
    else:
        listed = (f"the manifest in {str(book.folder)!r} lists only complete images (at least {book.listed} of "
                  f"{book.total})")
    hint = f"{listed}; fix the cause and run the command again to render the rest"
    if kind == "output":
        head = "the disk is full: " if any(s in message for s in _DISK_FULL) else ""
        return OutputError(f"{head}{message}\n{hint}")
    if kind == "facsim":
        return StimulusSetError(f"{message}\n{hint}")
    return StimulusSetError(f"a render worker failed:\n{message}\n{hint}")


class _StopRequest:
    """While active (in the main thread), the first of ``signals`` asks the run to stop after the images in
    progress; a second one raises :class:`KeyboardInterrupt` at once."""

    def __init__(self, signals: Sequence[int]):
        self.signals, self.requested, self._saved = tuple(signals), False, {}

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> "_StopRequest":
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._saved[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)
        self._saved.clear()


def render_set(requests: Sequence, folder: "str | os.PathLike", *, protocol_hash: str, jobs: int = 1,
               shard=None, progress: "Progress | bool | None" = True, manifest_every: float = 5.0,
               rig=None, on_plan: Callable[[SetPlan], None] | None = None,
               stop_signals: Sequence[int] = (signal.SIGINT,), remove_stale: bool = False) -> SetResult:
    """Render the stimuli of ``requests`` (this ``shard``'s part) into ``folder`` that are not complete there.

    ``jobs`` worker processes (1 = this process). ``manifest_every``: seconds between manifest rewrites
    while rendering. ``progress``: ``True`` for a bar on stderr, ``False``/``None``
    for none, or a :class:`Progress`. ``on_plan`` is called with the plan before anything is written (the
    command uses it to ask for ``--yes``; it may raise to stop). Returns a :class:`SetResult`;
    ``interrupted`` is true after Ctrl-C, or any of ``stop_signals`` (the command adds SIGTERM): the images in
    progress are finished, the manifest lists what is complete. A second signal stops at once.
    ``remove_stale``: delete the files of the rows the manifest drops (``SetResult.stale``: images of an
    earlier design, another protocol's set) once the manifest no longer lists them; by default they are
    left on disk.

    Raises :class:`StimulusSetError` for bad requests (all listed, nothing written) or a failed worker, and
    :class:`~stimuli.errors.OutputError` for an unwritable folder or a full disk; the manifest then lists
    exactly the complete images.

    Parameters
    ----------
    requests : sequence of StimulusRequest
        The whole design, in order (:func:`stimuli.protocol.expand`).
    folder : path
        The set folder; created (with ``images/`` and ``sidecars/``) if missing.
    protocol_hash : str
        The protocol's hash, recorded in every manifest row.
    jobs : int
        Worker processes, 1 or more (1 renders in this process).
    shard : str or (int, int) or None
        ``'i/n'`` (:func:`parse_shard`); ``None`` for the whole design.
    progress : Progress or bool or None
        ``True`` for a bar on stderr, ``False`` or ``None`` for none, or a :class:`Progress`.
    manifest_every : float
        Seconds between manifest rewrites while rendering.
    rig : FaceRig, optional
        The base rig (default the packaged head); with ``jobs > 1`` it must have been loaded from a file.
    on_plan : callable, optional
        Called with the :class:`SetPlan` before anything is written; it may raise to stop.
    stop_signals : sequence of int
        Signals that stop the run gracefully (``interrupted`` then true).
    remove_stale : bool
        Delete the image and sidecar files of the rows the manifest drops, once it no longer lists them
        (``facsim stimuli --replace``).

    Returns
    -------
    SetResult

    Raises
    ------
    StimulusSetError
        ``jobs`` below 1, a bad shard, bad requests (all listed, nothing written), another run writing the
        folder, or a failed worker.
    stimuli.errors.OutputError
        The folder cannot be created or written, or the disk is full.
    """
    folder = Path(folder)
    jobs = int(jobs)
    if jobs < 1:
        raise StimulusSetError(f"--jobs must be 1 or more, got {jobs}")
    t0 = time.monotonic()
    stamp = _manifest_stamp(folder)
    plan = plan_set(requests, folder, protocol_hash=protocol_hash, shard=shard, rig=rig)
    plan_rig = rig
    if on_plan is not None:
        on_plan(plan)
    _check_folder(folder)
    with _Lock(folder):
        if _manifest_stamp(folder) != stamp:  # another run changed the folder while we planned
            plan = plan_set(requests, folder, protocol_hash=protocol_hash, shard=shard, rig=rig)
        _remove_temporaries(folder)
        for row in plan.rewrite_sidecars:
            rewrite_sidecar(folder, row)
        book = _Book(folder, plan.kept, manifest_every, plan.n_planned, dirty=not plan.up_to_date)
        if plan.had_manifest and not plan.up_to_date:
            try:
                book.write()  # the manifest now lists exactly the complete images of this design
            except _Stop as exc:
                raise _failure(exc.kind, exc.message, book) from None
        if remove_stale:  # the manifest no longer lists them: nothing that reads the set can miss them
            for name in plan.stale_files:
                try:
                    os.unlink(folder / name)
                except FileNotFoundError:
                    pass
                except OSError as exc:
                    raise OutputError(f"cannot remove {str(folder / name)!r} of the earlier set: "
                                      f"{exc.strerror or exc}") from exc
        if progress is True:
            progress = Progress(plan.n_planned, done=len(plan.kept))
        bar = progress or None
        todo = sorted(plan.todo, key=lambda t: (_request_key(t.request), t.index))
        interrupted = False
        stop: _Stop | None = None
        try:
            with _StopRequest(stop_signals) as stop_request:
                if not todo:
                    pass
                elif jobs == 1 or len(todo) == 1:
                    interrupted = _run_here(todo, folder, protocol_hash, book, bar, stop_request, plan_rig)
                else:
                    interrupted = _run_workers(todo, folder, protocol_hash, book, bar, min(jobs, len(todo)),
                                               stop_request, plan_rig)
        except _Stop as exc:
            stop = exc
        finally:
            if bar is not None:
                bar.finish()
            if book.dirty:
                try:
                    book.write()
                except _Stop as exc:
                    # the first error is the one to report; the manifest on disk is the last one written,
                    # which lists only complete images
                    stop = stop or exc
        if stop is not None:
            raise _failure(stop.kind, stop.message, book)
    return SetResult(folder, plan.n_design, plan.n_planned, len(plan.kept), len(book.rows) - len(plan.kept),
                     time.monotonic() - t0, interrupted, plan.stale)


def _run_here(todo: list[Task], folder: Path, protocol_hash: str, book: _Book, bar, stop: _StopRequest,
              rig=None) -> bool:
    worker = _Renderer(folder, protocol_hash, rig)
    try:
        for task in todo:
            if stop.requested:
                return True
            try:
                row = worker.render(task)
            except Exception as exc:
                raise _Stop(_error_kind(exc), _describe(exc)) from None
            book.add(row)
            if bar is not None:
                bar.advance()
            book.maybe_write()
    except KeyboardInterrupt:
        return True
    finally:
        worker.close()
    return False


def _run_workers(todo: list[Task], folder: Path, protocol_hash: str, book: _Book, bar, jobs: int,
                 stop: _StopRequest, rig=None) -> bool:
    rig_file = None if rig is None or Path(rig.source) == DEFAULT_RIG_PATH else str(rig.source)
    if rig_file is not None and not Path(rig_file).is_file():
        raise _Stop("facsim", f"the rig {rig_file!r} is not a file, so worker processes cannot load it; use --jobs 1")
    ctx = multiprocessing.get_context("spawn")
    tasks, results = ctx.Queue(), ctx.Queue()
    env = dict(WORKER_ENV)
    if "LP_NUM_THREADS" not in os.environ:
        # llvmpipe starts one rasterizer thread per core in every context: with a worker per core they would
        # fight for the cores, so each worker gets its share
        env["LP_NUM_THREADS"] = str(max(1, (os.cpu_count() or 1) // jobs))
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # read by the children at start-up (numpy loads OpenBLAS there, Mesa llvmpipe)
    procs = []
    try:
        for _ in range(jobs):
            p = ctx.Process(target=_worker_main,
                            args=(str(folder), protocol_hash, tasks, results, os.getpid(), rig_file), daemon=True)
            p.start()
            procs.append(p)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    pending = list(reversed(todo))
    outstanding: set[int] = set()
    failure: _Stop | None = None
    interrupted = False

    def feed():
        while pending and len(outstanding) < 2 * jobs:
            t = pending.pop()
            tasks.put(t)
            outstanding.add(t.index)

    def receive(timeout: float) -> bool:
        nonlocal failure
        try:
            msg = results.get(timeout=timeout)
        except queue.Empty:
            return False
        if msg[0] == "ok":
            outstanding.discard(msg[1])
            book.add(msg[2])
            if bar is not None:
                bar.advance()
        else:
            outstanding.discard(msg[1])
            if failure is None:
                failure = _Stop(msg[2], msg[3])
        return True

    try:
        try:
            feed()
            while outstanding and failure is None and not stop.requested:
                if not receive(0.25):
                    dead = [p for p in procs if not p.is_alive()]
                    if dead and outstanding:
                        code = dead[0].exitcode
                        failure = _Stop("bug", f"a render worker stopped unexpectedly (exit code {code})")
                        break
                feed()
                book.maybe_write()
        except KeyboardInterrupt:
            interrupted = True
        except _Stop as exc:  # the manifest could not be written: stop in order
            failure = exc
        # stop: no new work; let the images in progress finish (a second Ctrl-C stops at once)
        pending.clear()
        while True:  # take back what no worker has started
            try:
                outstanding.discard(tasks.get(timeout=0.05).index)
            except queue.Empty:
                break
        for _ in procs:
            tasks.put(None)
        deadline = time.monotonic() + 60.0
        try:
            while outstanding and time.monotonic() < deadline and any(p.is_alive() for p in procs):
                receive(0.25)
            while receive(0.0):
                pass
        except KeyboardInterrupt:
            interrupted = True
    finally:
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.kill()
                p.join()
        tasks.cancel_join_thread()
        results.cancel_join_thread()
    interrupted = interrupted or stop.requested
    if failure is not None and not interrupted:
        raise failure
    return interrupted
