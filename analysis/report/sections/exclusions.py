"""The report's "Participants and exclusions" section: the exclusion rules in words, the exclusion flow
and every participant.
"""

from __future__ import annotations

from stimuli.output.files import csv_text

from ..html import Column, download_html, esc, table_html
from ..page import LEGEND, Page, note_col


def section(page: Page) -> str:
    """The exclusion rules as the protocol sets them, the flow (``exclusions``) and every participant
    (``participants``), with the excluded rows' download."""
    lead = ("Who was analysed. The exclusion rules are the protocol's <code>[analysis.exclusions]</code>, fixed "
            "before data collection (they are part of the protocol hash). They are applied in the order of "
            "the table below; each participant and each trial is counted once, at the first rule that leaves "
            "it out. Rows recorded under another protocol version are reported and left out first.")
    rules = page.results.provenance.get("exclusion_rules", {})
    who = page.results.provenance.get("simulated_included", "")
    rules_html = "<ol>" + "".join(f"<li>{i}</li>" for i in _rules_in_words(rules, who)) + "</ol>"
    flow = table_html(page.tables["exclusions"], [
        Column("step", "step", kind="int"), Column("criterion", "criterion"), Column("rule", "rule"),
        Column("participants_excluded", "participants out", kind="int"),
        Column("test_trials_excluded", "test trials out", kind="int"),
        Column("rows_excluded", "rows out (all phases)", kind="int"),
        Column("participants_remaining", "participants left", kind="int"),
        Column("test_trials_remaining", "test trials left", kind="int"), note_col()], scroll=False)
    parts = page.tables["participants"]
    checks = bool(parts["attention_checks"].sum())
    attention = [Column("attention_checks", "attention checks", kind="int"),
                 Column("attention_passed", "passed", kind="int"),
                 Column("attention_pass_proportion", "share passed", digits=2, missing_as="share passed")] \
        if checks else []
    shown = parts if checks else parts.assign(note=parts["note"].str.replace(
        "share passed: not applicable (no attention checks)", "", regex=False).str.strip("; "))
    ptab = ("" if checks else "<p>No participant had attention checks (the protocol asks for none), so the "
            "attention columns are left out here (they are in the file).</p>") + table_html(shown, [
        Column("participant", "participant"), Column("condition", "condition", empty="(none)"),
        Column("status", "status", empty="(none)"),
        Column("simulated", "simulated"), Column("test_trials", "test trials", kind="int"), *attention,
        Column("fast_trials", "too fast", kind="int"), Column("slow_trials", "too slow", kind="int"),
        Column("test_trials_analysed", "trials analysed", kind="int"), Column("excluded", "excluded"),
        Column("excluded_by", "excluded by", empty=""), Column("rules_met", "every rule that applies"),
        note_col()],
        row_class=lambda r: "excluded" if r["excluded"] else "")
    return page.section("exclusions", "Participants and exclusions", lead,
                        rules_html + "<h3>Exclusion flow</h3>" + flow + page.download("exclusions") +
                        f"<h3>Every participant ({len(parts)})</h3>" + ptab + f"<p class=\"tablefoot\">{LEGEND} "
                        + page.download("participants") + "; every excluded row with its reason: "
                        + download_html("excluded_rows", csv_text(page.tables["excluded_rows"])) + "</p>")


def _rules_in_words(rules: dict, who: str = "") -> list[str]:
    """Each exclusion rule (the provenance's ``exclusion_rules``; a missing one at its default) as a sentence;
    ``who``: who kept the simulated participants against the protocol (the report's caller), if anyone."""
    items = []
    if rules.get("exclude_simulated", True):
        items.append("participants whose rows are marked <code>simulated</code> (not people) are left out;")
    else:
        items.append(f"simulated participants are <b>kept</b> ({esc(who)}, although the protocol's "
                     "<code>exclude_simulated</code> is true);" if who else
                     "simulated participants are <b>kept</b> (<code>exclude_simulated</code> is false);")
    items.append("participants whose session is not <code>complete</code> are left out;" if
                 rules.get("exclude_incomplete", True) else "incomplete sessions are <b>kept</b>;")
    mp = float(rules.get("min_attention_pass", 1.0))
    items.append(f"participants who passed fewer than {mp:.0%} of their attention checks are left out (an "
                 "unanswered check counts as failed; participants without checks are kept);" if mp > 0 else
                 "no participant is left out for attention checks (<code>min_attention_pass = 0</code>);")
    items.append("practice trials are never scored, and attention-check trials are not scored as recognition;")
    lo, hi = float(rules.get("rt_min_ms", 150)), float(rules.get("rt_max_ms", 30000))
    items.append((f"test trials answered faster than {lo:g} ms" if lo > 0 else "no lower response-time limit")
                 + (f" or slower than {hi:g} ms are left out" if hi > 0 else "; no upper limit") +
                 " (a time-out, with no response and no response time, is kept and left out of each score, "
                 "which counts it).")
    return items
