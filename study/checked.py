"""The protocol as ``facsim serve`` loads it: checked in full once per file and facsim version, then parsed.

:func:`stimuli.protocol.load_protocol` runs every check of a protocol, which resolves every face of its design
(seconds for a set of a few thousand stimuli) although a study server needs only the validated model and its
hash. :func:`load_checked` runs it the first time a protocol file (its exact bytes) is served by a facsim
version, and notes the file's SHA-256 and its protocol hash in ``checked-protocols.json`` in the server's
cache folder; the next start with the same bytes and version only parses and validates the model (the schema,
milliseconds) and recomputes the hash, which must match the note. The protocol it returns then has no
``requests`` (the resolved faces), which the server does not use.
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
import uuid
from pathlib import Path

from stimuli.protocol import load_protocol
from stimuli.protocol.hashing import sha256_hex
from stimuli.protocol.loaded import Protocol
from stimuli.protocol.rig_view import as_rig
from stimuli.protocol.schema import ProtocolModel
from stimuli.versions import facsim_version

__all__ = ["load_checked", "NOTES_NAME"]

#: The cache folder's notes of the protocol files checked in full: file SHA-256 and facsim version -> hash.
NOTES_NAME = "checked-protocols.json"


def load_checked(path: "str | os.PathLike", cache_dir: "str | os.PathLike") -> Protocol:
    """The validated protocol at ``path``: checked in full unless ``cache_dir`` notes that these bytes were
    checked by this facsim version (see the module docstring). Raises what :func:`load_protocol` raises."""
    path, notes_path = Path(path), Path(cache_dir) / NOTES_NAME
    try:
        raw = path.read_bytes()
    except OSError:
        return load_protocol(path)  # its error names the file
    key = f"{hashlib.sha256(raw).hexdigest()}:{facsim_version()}"
    notes = _read(notes_path)
    if key in notes:
        try:
            model = ProtocolModel.model_validate(tomllib.loads(raw.decode("utf-8")), context={"rig": as_rig(None)})
        except Exception:  # noqa: BLE001 - anything unexpected: the full check says what is wrong
            model = None
        if model is not None and sha256_hex(model.canonical()) == notes[key]:
            return Protocol(path, model, notes[key])
    protocol = load_protocol(path)
    notes[key] = protocol.hash
    _write(notes_path, notes)
    return protocol


def _read(path: Path) -> dict:
    try:
        notes = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return notes if isinstance(notes, dict) else {}


def _write(path: Path, notes: dict) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(notes, indent=1, sort_keys=True), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:  # no note: the next start checks in full again, nothing worse
        tmp.unlink(missing_ok=True)
