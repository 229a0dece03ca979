"""Where scores become a report: one self-contained HTML page with every figure and table, and every table as
CSV and JSON, for a reviewer to follow.

* :mod:`analysis.report.build` -- :func:`make_report` (protocol + export + stimulus set -> report folder):
  the analysis (:func:`run_analysis`) and the folder (:func:`write_report`);
* :mod:`analysis.report.tables` -- :func:`report_tables`, every table of the folder's ``tables/``;
* :mod:`analysis.report.page` -- the page being built: what its sections read and are made of;
* :mod:`analysis.report.sections` -- the page's sections, one module each, what each says;
* :mod:`analysis.report.figures` -- the figures (matplotlib's Agg canvas; Okabe-Ito colours, cividis heat
  maps);
* :mod:`analysis.report.html` -- the HTML: escaped cells that never read ``nan``, ``data:`` URIs only, an
  inline stylesheet allowed by the page's own Content-Security-Policy, no script.

``facsim analyse PROTOCOL --data EXPORT --stimuli DIR -o REPORT`` (:mod:`analysis.commands`) calls
:func:`make_report`.
"""

from .build import REPORT_ENTRIES, ReportError, make_report, run_analysis, write_report
from .tables import report_tables

__all__ = ["make_report", "run_analysis", "write_report", "report_tables", "REPORT_ENTRIES", "ReportError"]
