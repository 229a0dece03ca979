"""Where the tidy table becomes a shareable dataset: a Psych-DS folder with its data dictionary.

:func:`write_dataset` writes::

    OUT/dataset_description.json             schema.org JSON-LD (Psych-DS 0.1.0): name, description, every
                                             column of every data file in variableMeasured, the files
    OUT/README.md                            what each file is
    OUT/data/study-<name>_data.csv           the tidy table of one study (one file per study)
    OUT/raw_data/study-<name>_records.jsonl  every stored record of the study, one JSON object a line
    OUT/raw_data/study-<name>_sessions.jsonl every session of the study with its full plan

``<name>`` is the study's name with everything but ASCII letters and digits removed (Psych-DS keyword values
are alphanumeric), with a number appended if two studies would get the same name; the study each file holds
is named in ``distribution`` of ``dataset_description.json``. Each ``variableMeasured`` entry is a
``PropertyValue`` with ``name``, ``description``, ``unitText`` (where the column has a unit) and
``additionalType`` (the schema.org data type of its values: ``https://schema.org/Integer``, ``Number``,
``Text`` or ``Boolean``).

The folder is built beside ``OUT`` under a hidden temporary name and renamed into place once every file is
written and flushed to disk, so a failed export leaves no folder that looks complete. An existing ``OUT`` is
replaced only when it is empty or holds nothing but an earlier export's files; anything else there is an
error (:class:`ExportError`) and nothing is changed.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import shutil
from pathlib import Path

from stimuli.errors import FacsimError
from stimuli.output.files import check_replaceable, fsync_dir, partial_folder, replace_folder
from stimuli.versions import facsim_version

from ..clock import SYSTEM, Clock
from .columns import describe_column, type_word
from .spreadsheet import spreadsheet_csv
from .tidy import Table, _session_dict, records_of, session_flags

__all__ = ["write_dataset", "ExportError", "SCHEMA_VERSION", "keyword_value", "LAYOUT"]

#: The Psych-DS version the folder follows (``schemaVersion``).
SCHEMA_VERSION = "Psych-DS 0.1.0"
#: The entries of an export folder; a folder holding only these may be replaced by a new export.
LAYOUT = ("dataset_description.json", "README.md", "data", "raw_data")


class ExportError(FacsimError):
    """The dataset cannot be written: an unknown study, or an output folder that holds other files."""


def keyword_value(name: str) -> str:
    """``name`` as a Psych-DS keyword value: ASCII letters and digits only (``study`` if nothing is left).

    >>> keyword_value("alkawaz_2015-replication")
    'alkawaz2015replication'
    """
    value = re.sub(r"[^A-Za-z0-9]", "", name)
    return value or "study"


def _file_names(studies: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    used: set[str] = set()
    for study in studies:
        base = keyword_value(study)
        value, n = base, 2
        while value.lower() in used:
            value, n = f"{base}{n}", n + 1
        used.add(value.lower())
        out[study] = value
    return out


def write_dataset(store, out_dir, study: str | None = None, *, clock: Clock = SYSTEM) -> Path:
    """Write the records of ``store`` (every study, or ``study`` only) as a Psych-DS folder ``out_dir`` (see
    the module docstring); returns its path. ``dateCreated`` is read from ``clock`` (:mod:`study.clock`).
    :class:`ExportError` when ``study`` has no session in the store, or ``out_dir`` exists and holds anything
    but an earlier export."""
    out = Path(out_dir)
    present = sorted({entry["study"] for entry in store.summary()})
    if study is not None and study not in present:
        raise ExportError(f"the study store {store.url} has no session of study {study!r}; "
                          f"its studies: {', '.join(present) or 'none'}")
    studies = present if study is None else [study]
    _check_target(out)
    tmp = partial_folder(out, ExportError, "cannot export")
    try:
        _build(store, tmp, studies, clock.now())
        _move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _check_target(out: Path) -> None:
    check_replaceable(out, LAYOUT, ExportError, "cannot export", "export")


def _move_into_place(tmp: Path, out: Path) -> None:
    replace_folder(tmp, out, _check_target)


def _build(store, folder: Path, studies: list[str], created: _dt.datetime) -> None:
    names = _file_names(studies)
    (folder / "data").mkdir()
    (folder / "raw_data").mkdir()
    columns: dict[str, set[str]] = {}  # column -> type words seen
    files: list[dict] = []
    summary: list[str] = []
    for name in studies:
        value = names[name]
        data_name = f"data/study-{value}_data.csv"
        records_name = f"raw_data/study-{value}_records.jsonl"
        sessions_name = f"raw_data/study-{value}_sessions.jsonl"
        table = Table()
        hashes: set[str] = set()
        n_sessions = n_records = 0
        flagged = session_flags(store, name)
        with _Lines(folder / records_name) as rec_file, _Lines(folder / sessions_name) as ses_file:
            for session in store.iter_sessions(name):  # one session (and its plan) at a time
                recs = records_of(store, session.id)
                table.add(session, recs, flagged.get(session.id))
                rec_file.write_all(recs)
                ses_file.write_all([{**_session_dict(session), "flags": flagged.get(session.id, {})}])
                hashes.add(session.protocol_hash)
                n_sessions += 1
                n_records += len(recs)
        frame = table.frame()
        for column in frame.columns:
            columns.setdefault(column, set()).add(type_word(frame[column].dtype))
        _write_text(folder / data_name, spreadsheet_csv(frame))
        files += [
            {"@type": "DataDownload", "name": name, "contentUrl": data_name, "encodingFormat": "text/csv",
             "description": f"The tidy table of study {name}: one row per face shown "
                            f"({_count(len(frame), 'row')})."},
            {"@type": "DataDownload", "name": name, "contentUrl": records_name,
             "encodingFormat": "application/x-ndjson",
             "description": f"Every stored record of study {name} as it arrived "
                            f"({_count(n_records, 'record')})."},
            {"@type": "DataDownload", "name": name, "contentUrl": sessions_name,
             "encodingFormat": "application/x-ndjson",
             "description": f"Every session of study {name} with its full plan "
                            f"({_count(n_sessions, 'session')})."},
        ]
        summary.append(f"{name} ({_count(n_sessions, 'session')}, {_count(len(frame), 'trial')}; protocol "
                       f"{', '.join(h[:12] for h in sorted(hashes))})")
    if not studies:  # an empty store: document the columns every table has
        empty = Table().frame()
        for column in empty.columns:
            columns.setdefault(column, set()).add(type_word(empty[column].dtype))
    description = _description(columns, files, studies, summary, created)
    _write_text(folder / "dataset_description.json", json.dumps(description, indent=2, ensure_ascii=False) + "\n")
    _write_text(folder / "README.md", _readme(studies, names, summary))
    fsync_dir(folder / "data")
    fsync_dir(folder / "raw_data")
    fsync_dir(folder)


def _description(columns: dict[str, set[str]], files: list[dict], studies: list[str], summary: list[str],
                 created: _dt.datetime) -> dict:
    variables = []
    for column, kinds in columns.items():
        _, text, unit = describe_column(column)
        kind = kinds.pop() if len(kinds) == 1 else "Text"
        entry = {"@type": "PropertyValue", "name": column, "description": text,
                 "additionalType": f"https://schema.org/{kind}"}
        if unit:
            entry["unitText"] = unit
        variables.append(entry)
    what = "; ".join(summary) if summary else "no sessions yet"
    return {
        "@context": "https://schema.org/",
        "@type": "Dataset",
        "name": "facsim study records" + (f": {', '.join(studies)}" if studies else ""),
        "description": ("Perception of facial expressions rendered by facsim from FACS action units: one row per "
                        "face shown, with the response, its correctness, timing, ratings, the browser and the "
                        f"participant's demographic answers. Studies: {what}. In the CSV files a text cell "
                        "that begins with =, +, -, @, tab, carriage return or an apostrophe has a leading "
                        "apostrophe, so a spreadsheet shows it as text instead of running it as a formula "
                        "(drop one leading apostrophe to read the stored text); the raw_data JSONL files keep "
                        "every text exactly as it was stored."),
        "schemaVersion": SCHEMA_VERSION,
        "dateCreated": created.replace(microsecond=0).isoformat(),
        "keywords": ["facial expression", "emotion recognition", "FACS", "avatar", "facsim"],
        "isAccessibleForFree": True,
        "measurementTechnique": f"online experiment (jsPsych 8), facsim {facsim_version()}",
        "variableMeasured": variables,
        "distribution": files,
    }


def _readme(studies: list[str], names: dict[str, str], summary: list[str]) -> str:
    lines = ["# facsim study records (Psych-DS dataset)", "",
             "Written by `facsim export`. Files:", "",
             "- `dataset_description.json`: the dataset's metadata (schema.org JSON-LD, Psych-DS 0.1.0); its "
             "`variableMeasured` documents every column of the data files (meaning, unit, type).",
             ]
    for study, text in zip(studies, summary):
        value = names[study]
        lines += [f"- `data/study-{value}_data.csv`: the tidy table of study `{study}`, one row per face shown "
                  "(practice, test and attention-check trials), ordered by session then plan position.",
                  f"- `raw_data/study-{value}_records.jsonl`: every record of `{study}` as stored, one JSON object "
                  "a line (`session`, `node_index`, `kind`, `phase`, `payload`, `client_time` in epoch ms, "
                  "`server_time` in epoch s, `protocol_hash`).",
                  f"- `raw_data/study-{value}_sessions.jsonl`: every session of `{study}` with its condition, "
                  "seed, status, browser info and full plan (button orders, correct labels, stimulus factors); a "
                  "participant who withdrew, or whose data the experimenter deleted, is a tombstone with status "
                  "`withdrawn` or `deleted` and nothing of theirs (no records, platform id, browser or plan)."]
    if not studies:
        lines += ["", "The database held no sessions: `data/` and `raw_data/` are empty."]
    else:
        lines += ["", "Studies: " + "; ".join(summary) + "."]
    lines += ["", "In the CSV files a text cell that begins with `=`, `+`, `-`, `@`, a tab, a carriage return or an "
              "apostrophe has a leading apostrophe (`'=1+2`), so a spreadsheet shows it as text instead of "
              "running it as a formula (drop one leading apostrophe to read the stored text); numbers are "
              "written as they are, and the `raw_data/` files keep every text exactly as "
              "it was stored."]
    lines += ["", "Rows with `simulated` true come from simulated participants, not people. The stimulus "
              "factors are repeated from the stimulus set's manifest; join on `stimulus_id` (the manifest's "
              "`id`) for AU and shape weights and the measured colours.", ""]
    return "\n".join(lines)


def _write_text(path: Path, text: str) -> None:
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


class _Lines:
    """A JSON-lines file, flushed to disk on close."""

    def __init__(self, path: Path) -> None:
        self._fh = open(path, "w", encoding="utf-8", newline="\n")

    def write_all(self, items) -> None:
        self._fh.writelines(json.dumps(item, sort_keys=True, ensure_ascii=False) + "\n" for item in items)

    def __enter__(self) -> "_Lines":
        return self

    def __exit__(self, *exc) -> None:
        try:
            if exc[0] is None:
                self._fh.flush()
                os.fsync(self._fh.fileno())
        finally:
            self._fh.close()



def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"
