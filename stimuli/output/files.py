"""Small file helpers shared by the rig builder, the stimulus-set renderer, the study export and the report."""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterable

from ..errors import OutputError

__all__ = ["file_sha256", "write_atomically", "check_replaceable", "check_parent", "partial_folder", "replace_folder",
           "fsync_dir", "csv_text"]


def file_sha256(path: "str | Path") -> str:
    """Hex SHA-256 of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_atomically(path: "str | Path", write: Callable[[Path], None], *, what: str = "", fsync: bool = False,
                     note: str = "") -> Path:
    """Make ``path`` by calling ``write(tmp)`` on a hidden temporary name beside it, then renaming it over
    ``path`` (atomic on one file system): a reader sees the old file or the whole new one, never part of it.
    ``fsync`` flushes the new bytes before the rename. On any failure the temporary file is removed and
    ``path`` is left as it was; an ``OSError`` becomes :class:`~stimuli.errors.OutputError`, "cannot write
    {what}'{path}': {reason}{note}"."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.urandom(16).hex()}.tmp")
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(f"cannot write {what}{str(path)!r}: {exc.strerror or exc}{note}") from exc
        raise
    return path


def check_replaceable(out: Path, entries: Iterable[str], error: Callable[[str], Exception], what: str,
                      kind: str) -> None:
    """Raise ``error(message)`` unless ``out`` is absent, or a folder holding only names from ``entries`` (an
    earlier ``kind`` of output, which may be replaced). ``what`` starts the message: "cannot export"."""
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir() or out.is_symlink():
        raise error(f"{what} to {out}: it exists and is not a folder")
    allowed = set(entries)
    others = sorted(p.name for p in out.iterdir() if p.name not in allowed)
    if others:
        raise error(f"{what} to {out}: it holds files that are not an earlier {kind}'s "
                    f"({', '.join(others[:5])}{', ...' if len(others) > 5 else ''}); choose an empty or new folder")


def check_parent(out: Path, error: Callable[[str], Exception], what: str) -> None:
    """Raise ``error("{what} to '{out}': '{p}' is not a folder")`` when the nearest existing folder above
    ``out`` is a file (``mkdir`` would only say "File exists")."""
    out = Path(out)
    present = next(p for p in (out.parent, *out.parent.parents) if p.exists() or p.is_symlink())
    if not present.is_dir():
        raise error(f"{what} to {str(out)!r}: {str(present)!r} is not a folder")


def partial_folder(out: Path, error: Callable[[str], Exception], what: str) -> Path:
    """A new, empty hidden folder beside ``out`` (``.NAME.<random>.partial``) to build ``out`` in, making
    ``out``'s parent folders first. Its mode is what ``mkdir`` gives under the umask, as for any folder a tool
    makes (``tempfile.mkdtemp`` would give 0700, and the renamed folder would keep it). An ``OSError`` (an
    unwritable folder, a parent that is a file) raises ``error("{what} to '{out}': {reason}")``."""
    out = Path(out)
    check_parent(out, error, what)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            tmp = out.parent / f".{out.name}.{os.urandom(8).hex()}.partial"
            try:
                os.mkdir(tmp)
            except FileExistsError:
                continue
            return tmp
        raise FileExistsError(f"no free temporary name beside {str(out)!r}")
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(out) else ""
        raise error(f"{what} to {str(out)!r}: {exc.strerror or exc}{where}") from exc


def replace_folder(tmp: Path, out: Path, check: Callable[[Path], None]) -> None:
    """Move the finished folder ``tmp`` to ``out`` (a sibling), replacing an earlier ``out`` as one rename each
    way: a reader sees the old folder or the new one, never a mix. ``check(out)`` runs first (the folder may
    have changed while ``tmp`` was written); on failure the old folder is put back."""
    check(out)
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
        os.rmdir(old)
        os.rename(out, old)
        try:
            os.rename(tmp, out)
        except BaseException:
            os.rename(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)
    fsync_dir(out.parent)


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries (renames into it) to disk, where the platform allows."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def csv_text(frame, path=None, **options):
    """``frame.to_csv(path, index=False, lineterminator="\\n", **options)`` with every float written in full
    (the shortest text that reads back as the same float). colour-science sets numpy's ``legacy="1.13"``
    printing when it is imported, and under it pandas writes floats to 12 significant digits (an epoch time
    in ms to 10 ms), so the writing runs under numpy's own printing options whatever was imported before."""
    import numpy as np

    with np.printoptions(legacy=False):
        return frame.to_csv(path, index=False, lineterminator="\n", **options)
