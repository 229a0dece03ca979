"""Where an export becomes the trials to score: reading a study's export and stimulus manifest, joining them,
and applying the protocol's exclusions, each reported with its reason and count.

:func:`load_study` does it all for ``facsim analyse`` (:mod:`analysis.commands`)::

    protocol   = load_protocol("protocols/alkawaz2015.toml")
    study      = load_study(protocol, "study-data", "stimuli-out")   # export folder, stimulus-set folder
    results    = analyse(study.trials, manifest=study.manifest, config=study.config)

The steps, each usable on its own:

* :func:`find_data_file` -- the study's tidy table in a Psych-DS export (``facsim export``): the CSV that
  ``dataset_description.json`` names for the study, else ``data/study-<name>_data.csv``;
* :func:`read_trials` -- the CSV with the export's column types (from ``dataset_description.json``, else from
  :mod:`study.export.columns`), every needed column checked (a missing or misnamed one is an
  :class:`~analysis.errors.AnalysisError` naming the file, the column and the closest the file has);
* :func:`check_manifest` -- every stimulus id of the study's rows must be in the stimulus set's manifest
  (:func:`stimuli.sets.manifest.read_manifest`); an error names how many are not, and a few of them;
* :func:`apply_exclusions` -- the rules of ``[analysis.exclusions]``
  (:class:`stimuli.protocol.analysis.ExclusionsSection`), in this order, each row and participant counted at
  the first rule that leaves it out:

  1. rows of another protocol (another ``protocol_hash``: reported and left out; none of this protocol is an
     error; ``accept_hashes`` admits named earlier versions);
  2. simulated participants (``simulated`` true), with ``exclude_simulated``;
  3. incomplete sessions (``status`` not ``complete``), with ``exclude_incomplete``;
  4. failed attention checks: participants whose share of attention checks passed is below
     ``min_attention_pass`` (an unanswered check counts as failed; participants without checks are kept);
  4b. flagged sessions: participants whose session has a plausibility flag (a ``flag_<name>`` column true),
     any of them with ``flagged``, those named with ``flags`` (an export without the columns is an error);
  5. practice trials (never scored) and 6. attention-check trials (not scored as recognition);
  7. test trials faster than ``rt_min_ms`` and 8. slower than ``rt_max_ms`` (0: no limit); a time-out (no
     response, no RT) is kept and counted by the scores as a trial without a response.

  It returns the trials kept (test rows), the flow table (one row per rule: participants and trials it left
  out, and what remains), the per-participant table (every rule that applies to each) and the excluded rows
  with their reason;
* :func:`analysis_config` -- the :class:`~analysis.run.AnalysisConfig` of the protocol's ``[analysis]`` table,
  with its default effects factors (:func:`default_factors`) and the protocol's labels.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.protocol import protocol_model
from stimuli.protocol.analysis import DEFAULT_EFFECT_FACTORS, SESSION_FLAGS
from stimuli.sets.manifest import CSV_NAME, PARQUET_NAME, read_manifest
from study.export.columns import describe_column
from study.export.psychds import keyword_value
from study.export.spreadsheet import restore_column
from study.plan import OTHER_LABEL, conditions, labels
from study.plan.conditions import blocks_shown
from study.plan.errors import PlanError

from .errors import AnalysisError
from .results import join_notes
from .run import AnalysisConfig
from .trials import REQUIRED_COLUMNS, require_columns

__all__ = ["StudyData", "Exclusions", "load_study", "find_data_file", "read_trials", "check_manifest",
           "apply_exclusions", "analysis_config", "default_factors", "study_labels", "LOAD_COLUMNS", "FLOW_COLUMNS",
           "PARTICIPANT_COLUMNS"]

#: The columns the loader reads besides those every score needs (:data:`analysis.trials.REQUIRED_COLUMNS`).
LOAD_COLUMNS = ("study", "protocol_hash", "session", "condition", "status", "button_order", "rt_ms",
                "attention_passed", "simulated")

#: The columns of the exclusion flow table.
FLOW_COLUMNS = ("step", "criterion", "unit", "rule", "participants_excluded", "test_trials_excluded",
                "rows_excluded", "participants_remaining", "test_trials_remaining", "note")

#: The columns of the per-participant table.
PARTICIPANT_COLUMNS = ("participant", "session", "condition", "status", "simulated", "protocol_hash",
                       "test_trials", "attention_checks", "attention_passed", "attention_pass_proportion",
                       "fast_trials", "slow_trials", "test_trials_analysed", "excluded", "excluded_by",
                       "rules_met", "estimable", "note")

_TYPES = {"Text": "string", "Integer": "Int64", "Number": "Float64", "Boolean": "boolean"}


# ------------------------------------------------------------------------------------------------ the files
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _description(export_dir: Path) -> "dict | None":
    path = export_dir / "dataset_description.json"
    if not path.is_file():
        return None
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise AnalysisError(f"{path}: cannot read the dataset description: {exc}") from exc
    return obj if isinstance(obj, dict) else None


def find_data_file(export_dir: "str | Path", study: str) -> Path:
    """The tidy table of ``study`` in the export folder ``export_dir``: the CSV that
    ``dataset_description.json`` lists for it (``distribution``), else ``data/study-<name>_data.csv``.
    :class:`AnalysisError` naming the studies the export holds when there is none."""
    folder = Path(export_dir)
    if not folder.is_dir():
        raise AnalysisError(f"{folder}: not a folder (--data takes the folder written by 'facsim export')")
    desc = _description(folder)
    listed: dict[str, str] = {}
    for entry in (desc or {}).get("distribution") or ():
        if isinstance(entry, dict) and entry.get("encodingFormat") == "text/csv" and entry.get("contentUrl"):
            listed.setdefault(str(entry.get("name")), str(entry["contentUrl"]))
    if study in listed and (folder / listed[study]).is_file():
        return folder / listed[study]
    guess = folder / "data" / f"study-{keyword_value(study)}_data.csv"
    if guess.is_file():
        return guess
    found = sorted(listed) or sorted(p.name for p in (folder / "data").glob("*_data.csv"))
    raise AnalysisError(f"{folder}: no tidy table of study {study!r} (looked for {guess.relative_to(folder)}); "
                        f"the export holds {', '.join(map(repr, found)) if found else 'no data files'}")


def _declared_types(path: Path) -> dict[str, str]:
    desc = _description(path.parent.parent) if path.parent.name == "data" else None
    types = {}
    for entry in (desc or {}).get("variableMeasured") or ():
        if isinstance(entry, dict) and "name" in entry:
            word = str(entry.get("additionalType", "")).rsplit("/", 1)[-1]
            if word in _TYPES:
                types[str(entry["name"])] = _TYPES[word]
    return types


def _column_type(name: str, declared: dict[str, str]) -> "str | None":
    """The dtype of a column: as declared, else as the export's dictionary has it (None: infer)."""
    if name in declared:
        return declared[name]
    if name.startswith(("factor.", "demographic.")):
        return None
    try:
        return _TYPES[describe_column(name)[0]]
    except KeyError:
        return None


def _convert(values: pd.Series, dtype: "str | None", path: Path, column: str) -> pd.Series:
    present = values.notna()
    if dtype is None:  # a factor or demographic column: booleans, integers, numbers, else text
        text = values[present]
        if len(text) and text.isin(["True", "False"]).all():
            dtype = "boolean"
        else:
            numbers = pd.to_numeric(text, errors="coerce")
            if len(text) and numbers.notna().all():
                whole = (numbers == np.round(numbers)).all() and not text.str.contains(r"[.eE]").any()
                dtype = "Int64" if whole else "Float64"
            else:
                return restore_column(values)
    if dtype == "string":
        return restore_column(values)  # the export's CSV quotes text a spreadsheet would run
    if dtype == "boolean":
        mapped = values.map({"True": True, "False": False, "true": True, "false": False}, na_action="ignore")
        bad = present & mapped.isna()
        if bad.any():
            raise AnalysisError(f"{path}: column {column!r} must hold True or False; row {int(np.argmax(bad)) + 2} "
                                f"holds {values[bad].iloc[0]!r}", column=column)
        return mapped.astype("boolean")
    numbers = pd.to_numeric(values, errors="coerce")
    bad = present & numbers.isna()
    if bad.any():
        raise AnalysisError(f"{path}: column {column!r} must hold numbers; line {int(np.argmax(bad)) + 2} holds "
                            f"{values[bad].iloc[0]!r}", column=column)
    if dtype == "Int64":
        if (numbers.dropna() != np.round(numbers.dropna())).any():
            raise AnalysisError(f"{path}: column {column!r} must hold whole numbers", column=column)
        return numbers.astype("Int64")
    return numbers.astype("Float64")


def read_trials(path: "str | Path", *, needed: Sequence[str] = (*REQUIRED_COLUMNS, *LOAD_COLUMNS)) -> pd.DataFrame:
    """The tidy table in the CSV at ``path`` (a ``facsim export`` data file), with the export's dtypes: those
    its ``dataset_description.json`` declares, else those of :mod:`study.export.columns` (factor and
    demographic columns: booleans, whole numbers, numbers or text, as their values are). Only an empty cell
    is missing (a label ``none`` or ``NA`` stays text). Text cells the export quoted for spreadsheets (a
    leading apostrophe, :mod:`study.export.spreadsheet`) are read back as they were stored.

    :class:`AnalysisError` naming the file when it cannot be read, lacks one of ``needed`` (with the closest
    column it has) or holds a value of the wrong type in a column (named, with the line)."""
    path = Path(path)
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=[""], encoding="utf-8")
    except FileNotFoundError as exc:
        raise AnalysisError(f"{path}: no such file") from exc
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise AnalysisError(f"{path}: cannot read the tidy table: {str(exc).splitlines()[0]}") from exc
    try:
        require_columns(raw, needed, "the analysis")
    except AnalysisError as exc:
        raise AnalysisError(f"{path}: {exc}", column=exc.column) from exc
    declared = _declared_types(path)
    return pd.DataFrame({c: _convert(raw[c].astype("string"), _column_type(c, declared), path, c)
                         for c in raw.columns}, index=raw.index)


def check_manifest(trials: pd.DataFrame, manifest: pd.DataFrame, *, source: str = "the trial table",
                   manifest_source: str = "the manifest") -> None:
    """:class:`AnalysisError` when a ``stimulus_id`` of ``trials`` (any phase) is not an ``id`` of
    ``manifest``: how many, and up to five of them."""
    if "id" not in manifest.columns:
        raise AnalysisError(f"{manifest_source}: no 'id' column (is it a stimulus set's manifest?)", column="id")
    ids = trials["stimulus_id"].dropna().astype(str)
    unknown = pd.Index(ids.unique()).difference(pd.Index(manifest["id"].astype(str)))
    if len(unknown):
        rows = int(ids.isin(unknown).sum())
        shown = ", ".join(repr(u) for u in sorted(unknown)[:5])
        raise AnalysisError(f"{source}: {len(unknown)} stimulus id(s) ({rows} row(s)) are not in {manifest_source}: "
                            f"{shown}{', ...' if len(unknown) > 5 else ''} (a stimulus set made from another "
                            "protocol?)", column="stimulus_id")


# ------------------------------------------------------------------------------------------------ exclusions
@dataclass
class Exclusions:
    """What :func:`apply_exclusions` returns: ``trials`` (the test rows kept), ``flow`` (one row per rule,
    :data:`FLOW_COLUMNS`), ``participants`` (one row per participant, :data:`PARTICIPANT_COLUMNS`) and
    ``excluded`` (every row left out, with ``reason``)."""

    trials: pd.DataFrame
    flow: pd.DataFrame
    participants: pd.DataFrame
    excluded: pd.DataFrame


def _rule(rules, name: str, default):
    return getattr(rules, name) if rules is not None else default


def apply_exclusions(trials: pd.DataFrame, rules=None, *, protocol_hash: "str | None" = None,
                     accept_hashes: Iterable[str] = (), source: str = "the trial table") -> Exclusions:
    """Apply the exclusion rules (an :class:`~stimuli.protocol.analysis.ExclusionsSection`, or anything with
    its attributes; None: its defaults) to a tidy trial table, in the order of the module docstring.

    ``protocol_hash``: the protocol the rows must come from (None: any); ``accept_hashes``: other hashes
    admitted too. :class:`AnalysisError` when the table has no rows, no row is of the protocol, or no test
    trial is left (naming what left them out)."""
    exclude_simulated = bool(_rule(rules, "exclude_simulated", True))
    exclude_incomplete = bool(_rule(rules, "exclude_incomplete", True))
    min_pass = float(_rule(rules, "min_attention_pass", 1.0))
    rt_min = float(_rule(rules, "rt_min_ms", 150.0))
    rt_max = float(_rule(rules, "rt_max_ms", 30_000.0))
    by_flags = _flag_rule(_rule(rules, "flagged", False), _rule(rules, "flags", ()))
    needed = ["participant", "phase", "protocol_hash", "stimulus_id"]
    needed += ["simulated"] * exclude_simulated + ["status"] * exclude_incomplete
    needed += ["attention_passed"] * (min_pass > 0) + ["rt_ms"] * (rt_min > 0 or rt_max > 0)
    needed += [f"flag_{name}" for name in by_flags]
    try:
        require_columns(trials, needed, "the exclusions")
    except AnalysisError as exc:
        raise AnalysisError(f"{source}: {exc}", column=exc.column) from exc
    frame = trials.reset_index(drop=True)
    n = len(frame)
    if n == 0:
        raise AnalysisError(f"{source}: the table is empty: it has its columns but no rows (nothing was collected, "
                            "or the export was made before any participant answered)")
    participant = frame["participant"].astype("string")
    if participant.isna().any():
        raise AnalysisError(f"{source}: column 'participant' is empty in {int(participant.isna().sum())} row(s)",
                            column="participant")
    pid = participant.to_numpy(dtype=object)
    phase = frame["phase"].astype("string").fillna("").to_numpy(dtype=object)
    is_test = phase == "test"
    alive = np.ones(n, dtype=bool)
    reason = np.full(n, "", dtype=object)
    steps: list[dict] = []
    met: dict[str, list[str]] = {p: [] for p in pd.unique(pid)}
    first: dict[str, str] = {}

    def flag(mask) -> pd.Series:
        return pd.Series(mask).fillna(False).to_numpy(dtype=bool)

    def remove(criterion: str, unit: str, rule: str, mask: np.ndarray, note: str = "") -> None:
        hit = mask & alive
        before = set(pid[alive])
        alive[hit] = False
        reason[hit] = criterion
        after = set(pid[alive])
        gone = before - after
        for p in gone:
            first.setdefault(p, criterion)
        steps.append({"step": len(steps) + 1, "criterion": criterion, "unit": unit, "rule": rule,
                      "participants_excluded": len(gone), "test_trials_excluded": int((hit & is_test).sum()),
                      "rows_excluded": int(hit.sum()), "participants_remaining": len(set(pid[alive & is_test])),
                      "test_trials_remaining": int((alive & is_test).sum()), "note": note})

    def per_participant(mask: np.ndarray) -> np.ndarray:
        """Rows of the participants with any row in ``mask``."""
        return np.isin(pid, pd.unique(pid[mask]))

    # 1. another protocol
    hashes = frame["protocol_hash"].astype("string").fillna("").to_numpy(dtype=object)
    if protocol_hash is not None:
        admitted = {protocol_hash, *accept_hashes}
        ours = np.isin(hashes, list(admitted))
        if not ours.any():
            found = pd.Series(hashes).value_counts()
            shown = ", ".join(f"{h[:12] or '(empty)'} ({c} rows)" for h, c in found.items())
            raise AnalysisError(f"{source}: none of its {n} rows was collected with this protocol (sha256 "
                                f"{protocol_hash[:12]}...); it holds protocol(s) {shown}. Analyse them with the "
                                "protocol they were collected with, or admit an earlier version of this one with "
                                "--accept-hash HASH", column="protocol_hash")
        other = ~ours
        detail = "; ".join(f"{h[:12] or '(empty)'}: {int((hashes == h).sum())} rows, "
                           f"{len(set(pid[hashes == h]))} participant(s)" for h in sorted(set(hashes[other])))
        accepted = sorted(set(hashes[ours]) - {protocol_hash})
        note = detail or "every row is of this protocol"
        if accepted:
            note += "; admitted with --accept-hash: " + ", ".join(
                f"{h[:12]} ({int((hashes == h).sum())} rows)" for h in accepted)
        for p in set(pid[other]):
            met[p].append("another protocol")
        remove("another protocol", "rows", f"protocol_hash is not {protocol_hash[:12]}...", other, note)

    # 2. simulated participants
    simulated = flag(frame["simulated"].astype("boolean")) if "simulated" in frame else np.zeros(n, bool)
    if exclude_simulated:
        for p in set(pid[simulated]):
            met[p].append("simulated")
        remove("simulated participants", "participants", "simulated is true (not a person)",
               per_participant(simulated & alive), f"{len(set(pid[simulated]))} participant(s) with simulated rows")

    # 3. incomplete sessions
    status = frame["status"].astype("string").fillna("").to_numpy(dtype=object) if "status" in frame else \
        np.full(n, "complete", dtype=object)
    incomplete = status != "complete"
    if exclude_incomplete:
        for p in set(pid[incomplete]):
            met[p].append(f"session {status[pid == p][0] or 'without status'}")
        counts = pd.Series(status[incomplete & alive]).groupby(pid[incomplete & alive]).first().value_counts()
        remove("incomplete sessions", "participants", "status is not 'complete'", per_participant(incomplete & alive),
               ", ".join(f"{c} {s or 'without status'}" for s, c in counts.items()) or "every session is complete")

    # 4. attention checks
    is_att = phase == "attention"
    if "attention_passed" in frame:
        passed = flag(frame["attention_passed"].astype("boolean"))
    else:
        passed = np.zeros(n, dtype=bool)
    att = pd.DataFrame({"p": pid[is_att], "passed": passed[is_att]}).groupby("p")["passed"].agg(["size", "sum"])
    proportion = (att["sum"] / att["size"]).to_dict()
    if min_pass > 0:
        failing = [p for p, v in proportion.items() if v < min_pass]
        for p in failing:
            met[p].append(f"attention {int(att.loc[p, 'sum'])}/{int(att.loc[p, 'size'])} passed")
        without = len(set(pid[alive]) - set(att.index))
        remove("failed attention checks", "participants",
               f"share of attention checks passed < {min_pass:g}" + (" (every check must be passed)"
                                                                      if min_pass >= 1 else ""),
               np.isin(pid, failing),
               join_notes(f"{without} participant(s) without attention checks kept" if without else "",
                          "an unanswered check counts as failed" if is_att.any() else ""))

    # 4b. plausibility flags
    if by_flags:
        hit = {name: flag(frame[f"flag_{name}"].astype("boolean")) for name in by_flags}
        any_hit = np.logical_or.reduce(list(hit.values()))
        for p in set(pid[any_hit]):
            met[p].append("flagged " + ", ".join(name for name in by_flags if hit[name][pid == p].any()))
        counts = ", ".join(f"{name} {len(set(pid[hit[name]]))}" for name in by_flags if hit[name].any())
        remove("flagged sessions", "participants", "a flag_ column is true: " + ", ".join(by_flags),
               per_participant(any_hit & alive), counts or "no session has these flags")

    # 5.-6. rows that are never scored as recognition
    remove("practice trials", "trials", "phase is 'practice' (never scored)", phase == "practice")
    remove("attention-check trials", "trials", "phase is 'attention' (scored as attention, not recognition)", is_att)
    others = ~is_test & (phase != "practice") & ~is_att
    if others.any():
        remove("other phases", "trials", "phase is not practice, test or attention", others,
               ", ".join(sorted(set(map(str, phase[others])))))

    # 7.-8. response times
    rt = frame["rt_ms"].astype("Float64").to_numpy(dtype=float, na_value=np.nan) if "rt_ms" in frame else \
        np.full(n, np.nan)
    fast = is_test & (rt < rt_min) if rt_min > 0 else np.zeros(n, bool)
    slow = is_test & (rt > rt_max) if rt_max > 0 else np.zeros(n, bool)
    no_rt = int((is_test & alive & np.isnan(rt)).sum())
    remove("responses too fast", "trials", f"rt_ms < {rt_min:g}" if rt_min > 0 else "no lower limit (rt_min_ms = 0)",
           fast, f"{no_rt} test trial(s) without a response time (time-outs) kept" if no_rt else "")
    remove("responses too slow", "trials", f"rt_ms > {rt_max:g}" if rt_max > 0 else "no upper limit (rt_max_ms = 0)",
           slow)

    kept = frame[alive & is_test].reset_index(drop=True)
    flow = pd.DataFrame(steps, columns=list(FLOW_COLUMNS))
    start = {"step": 0, "criterion": "rows read", "unit": "rows", "rule": source, "participants_excluded": 0,
             "test_trials_excluded": 0, "rows_excluded": 0, "participants_remaining": len(set(pid[is_test])),
             "test_trials_remaining": int(is_test.sum()), "note": f"{n} rows, {len(met)} participant(s)"}
    flow = pd.concat([pd.DataFrame([start], columns=list(FLOW_COLUMNS)), flow], ignore_index=True)
    participants = _participants(frame, pid, is_test, is_att, passed, fast, slow, alive, simulated, status, met,
                                 first)
    excluded = frame[~alive].assign(reason=reason[~alive]).reset_index(drop=True)
    keep_cols = [c for c in ("participant", "session", "condition", "status", "phase", "block", "trial",
                             "node_index", "stimulus_id", "rt_ms", "protocol_hash") if c in excluded.columns]
    excluded = excluded[["reason", *keep_cols]]
    if kept.empty:
        cut = [f"{s['criterion']}: {s['participants_excluded']} participant(s), {s['rows_excluded']} row(s)"
               for s in steps if s["rows_excluded"]]
        hint = ""
        if exclude_simulated and any(s["criterion"] == "simulated participants" and s["rows_excluded"]
                                     for s in steps):
            hint = ("; to analyse simulated participants set exclude_simulated = false in "
                    "[analysis.exclusions] or pass --include-simulated")
        raise AnalysisError(f"{source}: no test trials are left after the exclusions "
                            f"({'; '.join(cut) or 'the table has no test rows'}){hint}", column="phase")
    return Exclusions(trials=kept, flow=flow, participants=participants, excluded=excluded)


def _flag_rule(flagged: bool, names: Iterable[str]) -> list[str]:
    """The flags whose sessions are left out: every flag with ``flagged``, else ``names`` (validated: an unknown
    name is an :class:`AnalysisError` listing the flags)."""
    if flagged:
        return list(SESSION_FLAGS)
    out = []
    for name in names:
        key = str(name).lower().removeprefix("flag_")
        if key not in SESSION_FLAGS:
            raise AnalysisError(f"[analysis.exclusions] flags: unknown flag {name!r}; valid values: "
                                f"{', '.join(SESSION_FLAGS)}")
        out.append(key)
    return list(dict.fromkeys(out))


def _participants(frame, pid, is_test, is_att, passed, fast, slow, alive, simulated, status, met, first):
    order = list(pd.unique(pid))
    g = pd.DataFrame({"p": pid, "test": is_test, "att": is_att, "passed": passed & is_att, "fast": fast,
                      "slow": slow, "kept": alive & is_test, "sim": simulated}).groupby("p", sort=False).sum()
    g = g.reindex(order)

    def first_of(column):
        if column not in frame:
            return [None] * len(order)
        s = frame[column].astype("string").groupby(pid, sort=False).first()
        return [None if pd.isna(v) else str(v) for v in s.reindex(order)]

    checks = g["att"].to_numpy(dtype=np.int64)
    n_passed = g["passed"].to_numpy(dtype=np.int64)
    prop = np.where(checks > 0, n_passed / np.maximum(checks, 1), np.nan)
    rules = []
    for p in order:
        found = list(met[p])
        if g.loc[p, "fast"]:
            found.append(f"{int(g.loc[p, 'fast'])} test trial(s) too fast")
        if g.loc[p, "slow"]:
            found.append(f"{int(g.loc[p, 'slow'])} test trial(s) too slow")
        rules.append("; ".join(found))
    analysed = g["kept"].to_numpy(dtype=np.int64)
    notes = []
    for p, c, a in zip(order, checks, analysed):
        parts = []
        if c == 0:
            parts.append("share passed: not applicable (no attention checks)")
        if a == 0 and p not in first:
            parts.append("no test trials")
        notes.append("; ".join(parts))
    return pd.DataFrame({
        "participant": order, "session": first_of("session"), "condition": first_of("condition"),
        "status": [status[pid == p][0] or None for p in order], "simulated": (g["sim"] > 0).to_numpy(),
        "protocol_hash": first_of("protocol_hash"), "test_trials": g["test"].to_numpy(dtype=np.int64),
        "attention_checks": checks, "attention_passed": n_passed, "attention_pass_proportion": prop,
        "fast_trials": g["fast"].to_numpy(dtype=np.int64), "slow_trials": g["slow"].to_numpy(dtype=np.int64),
        "test_trials_analysed": analysed, "excluded": analysed == 0,
        "excluded_by": [first.get(p, "no test trials" if a == 0 else "") for p, a in zip(order, analysed)],
        "rules_met": rules, "estimable": True, "note": notes}, columns=list(PARTICIPANT_COLUMNS))


# ------------------------------------------------------------------------------------------------ the config
def _levels(block, plural: str, singular: str) -> set:
    """The levels a block shows of a factor: a list block's items' own values, any other block's list (a block
    without the key, such as a timeline key in a block of pictures, shows none)."""
    if block.design == "list":
        values = [getattr(item, singular) for item in block.items if hasattr(item, singular)]
    else:
        values = getattr(block, plural, None) or []
    return {tuple(v) if isinstance(v, list) else v for v in values}


#: Each default effects factor's block key (a list of levels) and a list item's key.
_BLOCK_KEYS = {"skin": ("skins", "skin"), "tints": ("tints", "tints"), "recipes": ("recipes", "recipes"),
               "view": ("views", "view"), "identity": ("identities", "identity"), "motion": ("motion", "motion"),
               "rise_ms": ("rise", "rise")}


def default_factors(protocol) -> list[str]:
    """The effects factors of a protocol without ``[analysis] factors``: those of
    :data:`~stimuli.protocol.analysis.DEFAULT_EFFECT_FACTORS` that the blocks some condition shows cross
    at two or more levels (skins, tint combinations, recipe sets, views, identities, static and dynamic
    motion, rise times), in that order."""
    model = protocol_model(protocol)
    shown = set(blocks_shown(model))
    blocks = [b for b in model.stimuli.blocks if b.name in shown]
    out = []
    for name in DEFAULT_EFFECT_FACTORS:
        plural, singular = _BLOCK_KEYS[name]
        levels: set = set()
        for block in blocks:
            levels |= _levels(block, plural, singular)
        if len(levels) >= 2:
            out.append(name)
    return out


def study_labels(protocol, manifest: pd.DataFrame, trials: "pd.DataFrame | None" = None) -> list[str]:
    """The forced-choice labels in the protocol's order (:func:`study.plan.labels`, then ``none`` when the
    protocol offers the "other" choice), followed by any other label the trials' ``button_order`` offers
    (an earlier protocol version admitted with ``accept_hashes``)."""
    model = protocol_model(protocol)
    try:
        out = list(labels(protocol, manifest))
    except PlanError as exc:
        raise AnalysisError(str(exc)) from exc
    if model.responses.other and OTHER_LABEL not in out:
        out.append(OTHER_LABEL)
    if trials is not None and "button_order" in trials:
        for order in pd.unique(trials["button_order"].dropna().astype(str)):
            out += [lab for lab in order.split("|") if lab and lab not in out]
    return out


def analysis_config(protocol, *, labels: "Sequence[str] | None" = None) -> AnalysisConfig:
    """The :class:`AnalysisConfig` of the protocol's ``[analysis]`` table (exclusions aside): ``factors``
    from :func:`default_factors` when the table names none, ``split_by`` as the trial table's column
    (``condition``, ``block``, else ``factor.<name>``), the protocol's conditions when split by condition (a
    condition without trials then gets rows marked not estimable), and ``labels``."""
    model = protocol_model(protocol)
    section = model.analysis
    settings = section.model_dump(exclude={"exclusions"})
    if settings["factors"] is None:
        settings["factors"] = default_factors(model)
    split = settings.pop("split_by")
    if split is not None:
        settings["split_by"] = split if split in ("condition", "block") else f"factor.{split}"
        if split == "condition":
            settings["conditions"] = conditions(model)
    settings["interactions"] = [tuple(p) for p in settings["interactions"]]
    settings["reference"] = dict(settings["reference"]) or None
    if labels is not None:
        settings["labels"] = list(labels)
    return AnalysisConfig.from_mapping(settings)


# ------------------------------------------------------------------------------------------------ all of it
@dataclass
class StudyData:
    """A study ready to analyse (:func:`load_study`): the test ``trials`` kept after the exclusions, the
    stimulus ``manifest``, the :class:`Exclusions`, the :class:`AnalysisConfig` of the protocol, and
    ``files``: the data file and the manifest with their SHA-256, the protocol and its hash."""

    protocol: object
    trials: pd.DataFrame
    manifest: pd.DataFrame
    exclusions: Exclusions
    config: AnalysisConfig
    files: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: Who kept the simulated participants against the protocol's ``exclude_simulated`` ("" when nobody did).
    simulated_included: str = ""


def load_study(protocol, export_dir: "str | Path", stimuli_dir: "str | Path", *,
               include_simulated: "bool | str" = False, accept_hashes: Iterable[str] = ()) -> StudyData:
    """Read the export and the stimulus set of ``protocol`` (a :class:`~stimuli.protocol.Protocol`), check
    them against each other and apply the exclusions (see the module docstring). ``include_simulated``
    keeps simulated participants whatever the protocol says, and the report says who asked: ``True`` is the
    command line's ``--include-simulated``; a string names the caller (``"the demo, whose participants are all
    simulated"``)."""
    model = protocol.model
    data_file = find_data_file(export_dir, protocol.name)
    trials = read_trials(data_file)
    stimuli = Path(stimuli_dir)
    manifest = read_manifest(stimuli)
    manifest_file = stimuli / PARQUET_NAME if (stimuli / PARQUET_NAME).is_file() else stimuli / CSV_NAME
    if stimuli.is_file():
        manifest_file = stimuli
    accept = [h.strip().lower() for h in accept_hashes]
    ours = trials["protocol_hash"].astype("string").isin([protocol.hash, *accept]).fillna(False).to_numpy(bool)
    check_manifest(trials[ours], manifest, source=str(data_file), manifest_source=f"the manifest of {stimuli}")
    rules = model.analysis.exclusions
    notes = []
    who = ""
    if include_simulated and rules.exclude_simulated:
        who = include_simulated if isinstance(include_simulated, str) else "--include-simulated"
        rules = rules.model_copy(update={"exclude_simulated": False})
        notes.append(f"simulated participants are included ({who}), although the protocol's "
                     "[analysis.exclusions] exclude_simulated is true")
    excl = apply_exclusions(trials, rules, protocol_hash=protocol.hash, accept_hashes=accept, source=str(data_file))
    set_hashes = sorted(map(str, manifest["protocol_hash"].dropna().unique())) if "protocol_hash" in manifest else []
    if set_hashes and set_hashes != [protocol.hash]:
        notes.append(f"the stimulus set was made from protocol {', '.join(h[:12] for h in set_hashes)}, not from this "
                     f"file's {protocol.hash[:12]} (the stimuli are matched by id, which depends only on the "
                     "pictures)")
    if accept:
        notes.append(f"rows of protocol(s) {', '.join(h[:12] for h in accept)} were admitted with --accept-hash: "
                     "they were collected under another version of this protocol")
    config = analysis_config(protocol, labels=study_labels(protocol, manifest, excl.trials))
    files = {"protocol": str(protocol.path), "protocol_hash": protocol.hash, "data": str(data_file),
             "data_sha256": _sha256(data_file), "manifest": str(manifest_file),
             "manifest_sha256": _sha256(manifest_file), "stimulus_set_protocol_hashes": set_hashes,
             "accepted_hashes": accept}
    return StudyData(protocol=protocol, trials=excl.trials, manifest=manifest, exclusions=excl, config=config,
                     files=files, notes=notes, simulated_included=who)
