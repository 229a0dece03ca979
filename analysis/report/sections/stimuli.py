"""The report's "Per-stimulus table" section: the screening of each stimulus (recognition, chance, its share
of Hu, flagged or not), with a preview of its face.
"""

from __future__ import annotations

import base64
import io
from pathlib import Path

import pandas as pd

from .. import figures as fg
from ..html import Column, ci, esc, table_html
from ..page import LEGEND, NO_LABEL, Page, note_col
from ..tables import split_parts


def section(page: Page) -> str:
    """The strip plot of each stimulus's screening measure and the per-stimulus table (``stimuli``)."""
    table = page.tables.get("stimuli")
    measure, criterion = page.config["criterion_measure"], float(page.config["criterion"])
    lead = (
        "Stimulus screening, the first use of a validation study. Per stimulus: recognition = hits / answers "
        f"({page.level} Wilson interval), a one-sided exact binomial p against chance 1/k, and its share of Hu "
        "(recognition times the precision of its emotion's label in the pooled matrix). A stimulus is "
        f"<b>flagged</b> when its {esc(measure)} is below the protocol's criterion {criterion:g}"
        + (f", or when it is not recognised above chance (p &ge; {page.alpha:g})"
           if page.config.get("require_above_chance") else "")
        + ". Faces without an intended label (morphs, domain-map points) are listed with their modal label and "
          "never flagged; stimuli of the set that nobody saw are listed too. Rows are sorted by emotion, in the "
          f"label order of every table ({esc(', '.join(page.labels))}), then by recognition from lowest to "
          "highest (the stimuli most in need of a look first), then by stimulus id; within an emotion, stimuli "
          "nobody saw come last, and faces without an intended label after every emotion.")
    if table is None:
        return page.section("stimuli", "Per-stimulus table", lead, page.skipped("stimuli"))
    content = ""
    emotions = [e for e in page.labels if e in set(table["emotion"].dropna())]
    for level, rows in split_parts(table, page.split):
        if emotions and rows["estimable"].any():
            fig = fg.stimuli_figure(rows, emotions, measure=measure, criterion=criterion,
                                    chance=1 / max(page.k, 1), title=page.part_title(level))
            content += page.figure(
                f"stimuli{page.suffix(level)}", fig,
                "Strip plot of each stimulus's screening measure by emotion, flagged stimuli marked.",
                f"Each stimulus's {esc(measure)} by emotion; crosses: flagged (below the criterion, dashed line)"
                + ("; dotted: chance 1/k." if measure == "recognition" else "."))
    n_flagged = int(table["flagged"].sum())
    content += (f"<p><b>{n_flagged}</b> of {int(table['estimable'].sum())} scored stimuli flagged.</p>")
    thumbs = _thumbnails(page, table)
    cols = [*page.split_col()]
    if thumbs:
        cols.append(Column(lambda r: thumbs.get(str(r["stimulus_id"])), "face", html=True))
    cols += [Column("stimulus_id", "stimulus"), Column("emotion", "emotion", empty=NO_LABEL)]
    varying = [c for c in table.columns if c.startswith("factor.") and c not in ("factor.block", "factor.design",
                                                                                  "factor.expression")
               and table[c].astype("string").nunique(dropna=True) > 1]
    cols += [Column(c, c[len("factor."):], kind="g", empty="(none)" if c == "factor.tints" else "—")
             for c in varying]
    cols += [Column("n", "answers", kind="int"), Column("recognition", "recognition"), ci(title=f"{page.level} CI"),
             Column("p_above_chance", "p (above chance)", kind="p"), Column("hu", "Hu share"),
             Column("modal_label", "modal label"), Column("modal_proportion", "modal share")]
    cols += [Column(c, c, digits=1) for c in table.columns if c.startswith("rating.")]
    cols += [Column("flagged", "flagged"), Column("flag_reason", "flag reason"), note_col()]
    content += table_html(table, cols, row_class=lambda r: "flagged" if r["flagged"] else "")
    content += (f"<p class=\"tablefoot\">{LEGEND} —: the factor does not apply to the face; tints (none): "
                f"no tint. {page.download('stimuli')}</p>")
    return page.section("stimuli", "Per-stimulus table", lead, content)


def _thumbnails(page: Page, table: pd.DataFrame, limit: int = 400) -> dict[str, str]:
    """Per stimulus id, an ``<img>`` of its face (a PNG of at most 96 px, shown at 48 px; a clip's apex frame);
    none for a set above ``limit`` stimuli, or for an image that cannot be read."""
    if "file" not in table.columns or len(table) > limit:
        return {}
    try:
        from PIL import Image  # optional here: without Pillow the table has no previews
    except ImportError:
        return {}
    from stimuli.sets.preview import CLIP_SUFFIXES, clip_apex  # a clip's preview: its apex frame

    root = Path(page.results.provenance.get("files", {}).get("manifest", "")).parent
    out = {}
    for sid, file in zip(table["stimulus_id"].astype(str), table["file"]):
        if not isinstance(file, str):
            continue
        try:
            path = root / file
            if path.suffix.lower() in CLIP_SUFFIXES:
                im = Image.fromarray(clip_apex(path))
            else:
                with Image.open(path) as opened:
                    im = opened.convert("RGBA")
            im.thumbnail((96, 96))
            buf = io.BytesIO()
            im.save(buf, format="PNG")
        except (OSError, ValueError):
            continue
        data = base64.b64encode(buf.getvalue()).decode("ascii")
        out[sid] = f'<img src="data:image/png;base64,{data}" alt="stimulus {esc(sid)}">'
    return out
