"""The report of one study: from a protocol, its export and its stimulus set to ``REPORT_DIR``.

:func:`make_report` loads and checks the data (:func:`analysis.load.load_study`: the join with the manifest,
the exclusions), runs :func:`analysis.run.analyse` with the protocol's ``[analysis]`` settings and writes
(:func:`write_report`)::

    REPORT_DIR/report.html         one self-contained page: every figure and table, what each shows and how it
                                   was computed, the exclusions, the provenance (analysis.report.sections)
    REPORT_DIR/tables/<name>.csv   every table of the report (analysis.report.tables: analysis tables,
    REPORT_DIR/tables/<name>.json  exclusions, participants, settings...) as CSV and as JSON
                                   (analysis.results.to_jsonable: columns, dtypes and rows; NaN as null),
                                   one pair per table
    REPORT_DIR/figures/<name>.png  every figure of the page
    REPORT_DIR/results.json        the whole analysis (analysis.run.AnalysisResults.to_json) with provenance

The folder is built under a hidden temporary name beside ``REPORT_DIR`` and renamed into place when complete;
an existing ``REPORT_DIR`` is replaced only when it is empty or holds nothing but an earlier report.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import platform
import shutil
from collections.abc import Iterable
from pathlib import Path

from stimuli.output.files import check_replaceable, csv_text, partial_folder, replace_folder
from stimuli.versions import facsim_version, package_version
from stimuli.protocol import Protocol, load_protocol
from study.plan.conditions import blocks_shown

import pandas as pd

from ..errors import AnalysisError
from ..load import StudyData, load_study
from ..results import to_jsonable
from ..run import TABLES, AnalysisResults, analyse
from ..scores.stimuli import stimulus_table
from .html import page
from .page import Page
from .sections import page_body
from .tables import report_tables

__all__ = ["make_report", "run_analysis", "write_report", "report_tables", "REPORT_ENTRIES", "ReportError"]

#: The entries of a report folder; a folder holding only these may be replaced by a new report.
REPORT_ENTRIES = ("report.html", "results.json", "tables", "figures")


class ReportError(AnalysisError):
    """The report cannot be written where asked (a folder holding other files)."""


# ------------------------------------------------------------------------------------------------ entry point
def make_report(protocol, data_dir, stimuli_dir, out_dir, *, include_simulated: "bool | str" = False,
                accept_hashes: Iterable[str] = ()) -> Path:
    """Analyse a study from its export and stimulus set, and write its report folder (module docstring).

    Parameters
    ----------
    protocol : str, path or Protocol
        The study's protocol, or the path of its TOML file.
    data_dir : str or path
        The export folder, as ``facsim export`` writes it.
    stimuli_dir : str or path
        The rendered stimulus set (its folder, or its manifest file).
    out_dir : str or path
        The report folder to write; an existing one must be empty or hold only an earlier report.
    include_simulated : bool or str
        Keep the simulated participants, whatever the protocol's ``exclude_simulated`` says; the report names
        who asked (``True``: ``--include-simulated``; a string: that text, e.g. the demo's).
    accept_hashes : iterable of str
        Hashes of earlier protocol versions whose rows are analysed too.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    ReportError
        ``out_dir`` holds other files than a report.
    AnalysisError
        Data it cannot use (one line, naming the file and the column or value at fault).
    ProtocolError, ManifestError
        The protocol's (:func:`stimuli.protocol.load_protocol`) or the stimulus manifest's own errors.
    """
    if not isinstance(protocol, Protocol):
        protocol = load_protocol(protocol)
    out = Path(out_dir)
    _check_target(out)
    study = load_study(protocol, data_dir, stimuli_dir, include_simulated=include_simulated,
                       accept_hashes=accept_hashes)
    results = run_analysis(study)
    return write_report(results, study, out)


def run_analysis(study: StudyData) -> AnalysisResults:
    """:func:`analysis.run.analyse` on a loaded study, with the report's two additions: no effects model when
    the design crosses no factor (said in ``skipped``), and the per-stimulus table with the manifest's stimuli
    that nobody saw.

    Parameters
    ----------
    study : StudyData
        The loaded study (:func:`analysis.load.load_study`).

    Returns
    -------
    AnalysisResults
        Every table that applies, ``skipped`` with the reasons of the others, the study's ``[analysis]``
        settings as ``config`` and the provenance (files with their hashes, notes, software versions, date,
        exclusion rules and counts).

    Raises
    ------
    AnalysisError
        A table the analysis cannot read, its message starting with the data file's path.
    """
    config = study.config
    extra_skipped = {}
    if config.factors == () and (config.tables is None or "factor_effects" in config.tables):
        config = dataclasses.replace(config, tables=tuple(t for t in (config.tables or TABLES)
                                                          if t != "factor_effects"))
        extra_skipped["factor_effects"] = ("the design crosses none of skin, tints, recipes, view, identity, motion "
                                           "or rise time at two or more levels, and [analysis] names no factors")
    source = study.files.get("data", "the trial table")
    try:
        results = analyse(study.trials, manifest=study.manifest, config=config)
        if "stimuli" in results.tables and config.split_by is None:
            results.tables["stimuli"] = stimulus_table(study.trials, criterion=config.criterion,
                                                       measure=config.criterion_measure,
                                                       require_above_chance=config.require_above_chance,
                                                       alpha=config.alpha, labels=config.labels,
                                                       manifest=_shown_manifest(study))
    except AnalysisError as exc:
        if str(exc).startswith(str(source)):
            raise
        raise AnalysisError(f"{source}: {exc}", column=exc.column) from exc
    results.skipped.update(extra_skipped)
    results.config = study.config.to_dict()
    results.provenance.update(_provenance(study))
    return results


def _shown_manifest(study: StudyData) -> pd.DataFrame:
    """The manifest's stimuli of the blocks some condition shows (the others are not in the study), and any
    other stimulus the trials show (rows of an earlier protocol version admitted with ``accept_hashes``)."""
    manifest = study.manifest
    if "factor.block" not in manifest.columns:
        return manifest
    seen = manifest["id"].astype(str).isin(study.trials["stimulus_id"].dropna().astype(str))
    return manifest[manifest["factor.block"].isin(blocks_shown(study.protocol.model)) | seen]


def _versions() -> dict:
    """The versions of facsim, Python and the analysis's libraries."""
    out = {"facsim": facsim_version(), "python": platform.python_version()}
    for name in ("numpy", "pandas", "scipy", "statsmodels", "matplotlib"):
        out[name] = package_version(name)
    return out


def _provenance(study: StudyData) -> dict:
    """What the report records of where its numbers come from: files, notes, versions, date, exclusions."""
    excl = study.exclusions
    rules = study.protocol.model.analysis.exclusions.model_dump()
    if study.simulated_included:
        rules["exclude_simulated"] = False
    ours = excl.participants[excl.participants["excluded_by"] != "another protocol"]
    return {"files": dict(study.files), "notes": list(study.notes), "versions": _versions(),
            "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "study": study.protocol.name, "title": study.protocol.model.study.title,
            "exclusion_rules": rules, "simulated_included": study.simulated_included,
            "n_participants_recorded": int(len(ours)),
            "n_participants_excluded": int(ours["excluded"].sum())}


# ------------------------------------------------------------------------------------------------ writing
def _check_target(out: Path) -> None:
    check_replaceable(out, REPORT_ENTRIES, ReportError, "cannot write the report", "report")


def write_report(results: AnalysisResults, study: StudyData, out_dir) -> Path:
    """Write the report folder (module docstring) of a study's results.

    The folder is built beside ``out_dir`` under a hidden temporary name and moved into place when complete;
    nothing is left behind when writing fails.

    Parameters
    ----------
    results : AnalysisResults
        The analysis (:func:`run_analysis`).
    study : StudyData
        The study it analysed.
    out_dir : str or path
        The report folder; an existing one must be empty or hold only an earlier report.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    ReportError
        ``out_dir`` holds other files than a report.
    """
    out = Path(out_dir)
    _check_target(out)
    tables = report_tables(results, study)
    report = Page(results, study, tables)
    body = page_body(report)
    tmp = partial_folder(out, ReportError, "cannot write the report")
    try:
        (tmp / "tables").mkdir()
        (tmp / "figures").mkdir()
        for name, table in tables.items():
            (tmp / "tables" / f"{name}.csv").write_text(csv_text(table),
                                                       encoding="utf-8")
            (tmp / "tables" / f"{name}.json").write_text(json.dumps(to_jsonable(table), allow_nan=False) + "\n",
                                                        encoding="utf-8")
        for name, data in report.figures.items():
            (tmp / "figures" / f"{name}.png").write_bytes(data)
        (tmp / "results.json").write_text(results.to_json() + "\n", encoding="utf-8")
        title = study.protocol.model.study.title or study.protocol.name
        (tmp / "report.html").write_text(page(f"facsim report: {title}", body), encoding="utf-8")
        _move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _move_into_place(tmp: Path, out: Path) -> None:
    replace_folder(tmp, out, _check_target)
