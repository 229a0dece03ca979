"""The report's tables, by name, as the folder's ``tables/`` holds them: the settings, the exclusion flow,
every participant, every excluded row, the analysis's tables (the per-stimulus one with each stimulus's file),
the fitted psychometric curves drawn and the tables that did not apply, with the reason.

Each has the ``estimable`` and ``note`` columns of every result table (:mod:`analysis.results`).
"""

from __future__ import annotations

from collections.abc import Iterator

import pandas as pd

from ..load import StudyData
from ..models.psychometric import psychometric_curve
from ..run import TABLES, AnalysisResults

__all__ = ["report_tables", "split_parts"]


def split_parts(table: pd.DataFrame, split: "str | None") -> Iterator[tuple[object, pd.DataFrame]]:
    """``(level, rows)`` of ``table`` per level of the column ``split``, in the order the levels first come;
    one part ``(None, table)`` when ``split`` is None or not a column of the table."""
    if split is None or split not in table.columns:
        yield None, table
        return
    for level in dict.fromkeys(table[split]):
        yield level, table[table[split] == level]


def _curves(results: AnalysisResults, split: "str | None", name: str = "psychometric_fits") -> pd.DataFrame:
    """The fitted psychometric curves the page draws (:func:`~analysis.models.psychometric_curve`) of the fits'
    table ``name``, per level of ``split``; empty without fits."""
    fits = results.tables.get(name)
    if fits is None or "emotion" not in fits.columns:  # none, or only a split's empty level
        return pd.DataFrame()
    parts = []
    for level, rows in split_parts(fits, split):
        curve = psychometric_curve(rows[rows["emotion"].notna()])
        if level is not None:
            curve.insert(0, split, level)
        parts.append(curve)
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    out["estimable"] = True
    out["note"] = ""
    return out


def _settings_table(results: AnalysisResults, study: StudyData) -> pd.DataFrame:
    """Every setting of the analysis and of the exclusions, in words, with where it comes from."""
    rows = []
    section = study.protocol.model.analysis
    for key, value in results.config.items():
        shown = "none" if value is None else (", ".join(map(_plain_text, value)) if isinstance(value, list)
                                             else _plain_text(value))
        where = "[analysis]" if key in type(section).model_fields else "derived from the protocol"
        if key == "factors" and section.factors is None:
            where = "derived: the factors the design crosses at two or more levels"
        if key == "psychometric_method":
            where = "facsim's default, not a protocol setting (Python: analyse(..., psychometric_method='ml-bootstrap'))"
        if key == "labels":
            where = "derived: the protocol's response labels"
        rows.append({"setting": key, "value": shown, "source": where})
    for key, value in results.provenance.get("exclusion_rules", {}).items():
        rows.append({"setting": f"exclusions.{key}", "value": _plain_text(value),
                     "source": "[analysis.exclusions]" + (f" (overridden by {study.simulated_included})"
                                                          if key == "exclude_simulated" and study.simulated_included
                                                          else "")})
    out = pd.DataFrame(rows)
    out["estimable"] = True
    out["note"] = ""
    return out


def _plain_text(value) -> str:
    """A setting's value in words (``true``, ``0.05``, ``(a, b)``, ``k = v``, ``none``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(map(_plain_text, value)) + ")"
    if isinstance(value, dict):
        return ", ".join(f"{k} = {_plain_text(v)}" for k, v in value.items()) or "none"
    if isinstance(value, float):
        return f"{value:g}"
    return "none" if value is None else str(value)


def _with_manifest(stimuli: pd.DataFrame, manifest: pd.DataFrame) -> pd.DataFrame:
    """The per-stimulus table with each stimulus's ``file`` from the manifest, second (when the manifest
    has ids and files)."""
    if "id" not in manifest.columns or "file" not in manifest.columns:
        return stimuli
    files = manifest.drop_duplicates("id").set_index(manifest.drop_duplicates("id")["id"].astype(str))["file"]
    out = stimuli.copy()
    out.insert(1, "file", out["stimulus_id"].astype(str).map(files))
    return out


def report_tables(results: AnalysisResults, study: StudyData) -> dict[str, pd.DataFrame]:
    """Every table of the report, by name (the ``tables/`` files).

    Parameters
    ----------
    results : AnalysisResults
        The analysis of the study (:func:`analysis.report.run_analysis`).
    study : StudyData
        The loaded study (:func:`analysis.load.load_study`): its exclusions, manifest and protocol.

    Returns
    -------
    dict of str to DataFrame
        ``settings``, ``exclusions`` (the flow), ``participants``, ``excluded_rows``, the analysis's tables in
        the order of :data:`analysis.run.TABLES`, ``psychometric_curves`` and ``psychometric_curves_by_rise``
        (the fitted curves drawn, when there are fits; the latter's x is ``rise_s``, seconds) and ``skipped``
        (the tables that did not apply, with the reason), in that order.
    """
    split = results.config.get("split_by")
    excl = study.exclusions
    flow = excl.flow.assign(estimable=True, note=excl.flow["note"].fillna(""))
    out = {"settings": _settings_table(results, study), "exclusions": flow, "participants": excl.participants,
           "excluded_rows": excl.excluded.assign(estimable=True, note="")}
    for name in TABLES:
        if name in results.tables:
            table = results.tables[name]
            out[name] = _with_manifest(table, study.manifest) if name == "stimuli" else table
    curves = _curves(results, split)
    if len(curves):
        out["psychometric_curves"] = curves
    rise_curves = _curves(results, split, "psychometric_fits_by_rise")
    if len(rise_curves):
        out["psychometric_curves_by_rise"] = rise_curves.rename(columns={"intensity": "rise_s"})
    out["skipped"] = pd.DataFrame({"table": list(results.skipped), "reason": list(results.skipped.values()),
                                   "estimable": [False] * len(results.skipped),
                                   "note": [f"not made: {r}" for r in results.skipped.values()]},
                                  columns=["table", "reason", "estimable", "note"])
    return out
