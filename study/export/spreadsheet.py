"""The tidy table as CSV text that a spreadsheet opens safely: formula cells neutralised, controls replaced.

A spreadsheet runs a cell that begins with ``=``, ``+``, ``-`` or ``@`` as a formula (and tab or carriage
return before them too), so a participant's free text, a platform id or a browser string could run as one on
the experimenter's machine ("CSV injection"). :func:`spreadsheet_csv` writes every *text* cell that begins with
one of :data:`FORMULA_START`, or with an apostrophe, with a leading apostrophe (``'=1+2``, ``''quoted``), which
spreadsheets show as the text itself; numeric columns are never touched (``-0.5`` stays a number), and every
float is written in full (:func:`stimuli.output.files.csv_text`). The apostrophe is reversible:
:func:`restore_cell` drops it again (the analysis reads the CSV with it). A carriage return inside a text becomes a newline
(Python's CSV writer, before 3.12, leaves a field holding a lone CR unquoted when lines end in ``\n``, and a
reader then breaks the row there); a control character other than tab, newline and CR (a NUL makes the file
binary) becomes U+FFFD: the server refuses them at input, so only records stored before that can hold one.
The raw JSONL files keep every text exactly as it was stored.
"""

from __future__ import annotations

import re

import pandas as pd

from stimuli.output.files import csv_text

__all__ = ["spreadsheet_csv", "safe_cell", "restore_cell", "restore_column", "FORMULA_START"]

#: What a text cell may not begin with: a spreadsheet would run it as a formula.
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
_CONTROLS = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


def safe_cell(value):
    """A text cell as the CSV holds it (see the module docstring); anything that is not a ``str`` as it is.

    >>> safe_cell("=1+2"), safe_cell("-"), safe_cell("anger"), safe_cell(-0.5), safe_cell("a\\x00b")
    ("'=1+2", "'-", 'anger', -0.5, 'a\\ufffdb')
    >>> safe_cell("'quoted")
    "''quoted"
    >>> safe_cell("\\r=2"), safe_cell("one\\r\\ntwo")
    ("'\\n=2", 'one\\ntwo')
    """
    if not isinstance(value, str):
        return value
    value = _CONTROLS.sub("\ufffd", value)
    if value.startswith(FORMULA_START) or value.startswith("'"):
        value = "'" + value
    return value.replace("\r\n", "\n").replace("\r", "\n")


def restore_cell(value):
    """A text cell of the CSV as it was stored (the apostrophe :func:`safe_cell` added dropped again); anything
    that is not a ``str`` as it is. Replaced controls and carriage returns stay replaced.

    >>> restore_cell("'=1+2"), restore_cell("''quoted"), restore_cell("anger"), restore_cell(-0.5)
    ('=1+2', "'quoted", 'anger', -0.5)
    """
    if isinstance(value, str) and value.startswith("'"):
        return value[1:]
    return value


def restore_column(values: pd.Series) -> pd.Series:
    """:func:`restore_cell` over a column of text read from the CSV (vectorised: a million rows in
    milliseconds when no cell is quoted).

    >>> restore_column(pd.Series(["'-2+3", "anger", None, "''x"], dtype="string")).tolist()
    ['-2+3', 'anger', <NA>, "'x"]
    """
    quoted = values.str.startswith("'").fillna(False).astype(bool)
    if not quoted.any():
        return values
    out = values.copy()
    out[quoted] = values[quoted].str.slice(1)
    return out


def spreadsheet_csv(frame: pd.DataFrame) -> str:
    """``frame`` as CSV text (no index, ``\\n`` line ends) with its text cells made safe by :func:`safe_cell`;
    columns of numbers and booleans are written as they are, every float in full."""
    safe = frame.copy()
    for column in safe.columns:
        if not (pd.api.types.is_numeric_dtype(safe[column]) or pd.api.types.is_bool_dtype(safe[column])):
            safe[column] = safe[column].map(safe_cell, na_action="ignore")
    return csv_text(safe)
