"""Where stored rows become tables to analyse and share: the tidy table, the raw records, a Psych-DS folder.

* :mod:`study.export.tidy` -- :func:`tidy_table`, one row per face shown (the button label decoded on the
  server from the plan's button order, correctness, timing, ratings, browser, demographics), and
  :func:`raw_records` / :func:`raw_sessions`, the stored rows as JSON-able dicts;
* :mod:`study.export.columns` -- :data:`COLUMNS`, the data dictionary: every column's type and meaning;
* :mod:`study.export.psychds` -- :func:`write_dataset`, the Psych-DS folder (``dataset_description.json``,
  ``data/study-<name>_data.csv``, ``raw_data/*.jsonl``, ``README.md``), written atomically;
* :mod:`study.export.spreadsheet` -- :func:`~study.export.spreadsheet.spreadsheet_csv`, the table as CSV that a
  spreadsheet opens safely (a text cell that would run as a formula gets a leading apostrophe).

The analysis reads the tidy table (``facsim export -o DIR``, or ``/experimenter/export/trials.csv``), never
the store::

    from study.store import Store
    with Store("sqlite:///study-data/pilot.db") as store:
        trials = tidy_table(store)
        write_dataset(store, "pilot-dataset")
"""

from .columns import COLUMNS, describe_column
from .psychds import ExportError, write_dataset
from .tidy import raw_records, raw_sessions, tidy_table

__all__ = ["tidy_table", "raw_records", "raw_sessions", "write_dataset", "COLUMNS", "describe_column",
           "ExportError"]
