"""The report's header: the study, its files with their hashes, the participants and trials analysed, the
software, the overall recognition and every setting of the analysis.
"""

from __future__ import annotations

from ..html import Column, esc, table_html
from ..page import Page


def header(page: Page) -> str:
    """The header: title, description, provenance, the protocol's notes, overall recognition and the settings."""
    prov = page.results.provenance
    files = prov.get("files", {})
    model = page.study.protocol.model
    title = model.study.title or model.study.name
    n_rec, n_exc = prov.get("n_participants_recorded", 0), prov.get("n_participants_excluded", 0)
    versions = prov.get("versions", {})
    hits = page.results.tables.get("hit_rates")
    overall = ""
    if hits is not None and page.split is None:
        row = hits[hits["emotion"] == "(all)"]
        if len(row) and row["estimable"].iloc[0]:
            r = row.iloc[0]
            overall = (f"Overall, {r['estimate']:.1%} of the {int(r['n']):,} faces answered got their intended "
                       f"label ({page.level} Wilson interval {r['ci_low']:.1%} to {r['ci_high']:.1%}; chance "
                       f"1/k = {1 / page.k:.1%} with k = {page.k} labels).")
    meta = [
        ("Study", f"{esc(title)} (<code>{esc(model.study.name)}</code>)"),
        ("Protocol", f"<code>{esc(files.get('protocol', ''))}</code>, sha256 "
                     f"<code>{esc(files.get('protocol_hash', ''))}</code>"),
        ("Data", f"<code>{esc(files.get('data', ''))}</code>, sha256 "
                 f"<code>{esc(files.get('data_sha256', ''))}</code>"),
        ("Stimulus set", f"<code>{esc(files.get('manifest', ''))}</code>, sha256 "
                         f"<code>{esc(files.get('manifest_sha256', ''))}</code>, "
                         f"{len(page.study.manifest)} stimuli"),
        ("Participants", f"{prov.get('n_participants', 0)} analysed of {n_rec} recorded under this protocol "
                         f"({n_exc} excluded: see <a href=\"#exclusions\">Participants and exclusions</a>)"),
        ("Trials analysed", f"{prov.get('n_test_rows', 0):,} test trials of {prov.get('n_stimuli', 0)} stimuli; "
                            f"{prov.get('n_no_response', 0)} without a response (time-outs, left out of every "
                            "score)"),
        ("Labels offered", f"{esc(', '.join(page.labels))} (k = {page.k})"),
        ("Software", f"facsim {esc(versions.get('facsim', 'unknown'))}; " + ", ".join(
            f"{esc(k)} {esc(v)}" for k, v in versions.items() if k != "facsim")),
        ("Date", f"{esc(prov.get('date', ''))} (UTC)"),
    ]
    dl = "<dl class=\"meta\">" + "".join(f"<dt>{k}</dt><dd>{v}</dd>" for k, v in meta) + "</dl>"
    notes = prov.get("notes") or []
    warn = ("<div class=\"warning\"><ul>" + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul></div>"
            if notes else "")
    desc = f"<p>{esc(model.study.description.strip())}</p>" if model.study.description.strip() else ""
    settings = table_html(page.tables["settings"], [Column("setting", "setting"), Column("value", "value"),
                                                     Column("source", "source")], scroll=False)
    return (f"<header><h1>{esc(title)}</h1><p class=\"lead\">Analysis report written by <code>facsim "
            f"analyse</code>. Every number on this page is in a table under <code>tables/</code> (CSV and "
            f"JSON) and in <code>results.json</code>.</p>{desc}{dl}{warn}"
            f"<p>{overall}</p><details><summary>Every setting of the analysis</summary>"
            f"<p>From the protocol's <code>[analysis]</code> table, which is part of the protocol hash (fixed "
            f"before data collection).</p>{settings}</details></header>")
