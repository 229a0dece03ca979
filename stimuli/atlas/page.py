"""Where an atlas's record becomes its page: ``atlas.html``, one self-contained HTML file (no script, the
style inline) that shows the pictures under ``images/`` beside it.

The page has the atlas's settings, how the numbers are measured, a summary table (one line per row: the
change at E in each view, the region where it is largest, and a flag for rows that barely move), then one
table per AU (its FACS 2002 name, side, rig shapes, the mapping's approximation notes and the warnings
recorded with its pictures, and the tiles with their numbers), and the codes the rig cannot show, with the
mapping's reasons.
"""

from __future__ import annotations

from html import escape

from .sheet import COLUMNS, HEAT_SCALE

__all__ = ["atlas_page"]

_STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin: 1.6em 0 0.3em; }
table { border-collapse: collapse; margin: 0.4em 0; }
th, td { border: 1px solid #ccc; padding: 3px 6px; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.flag { color: #a01000; font-weight: bold; }
.note { color: #8a4b00; }
div.tiles { display: grid; grid-template-columns: repeat(5, minmax(0, 1fr)); gap: 4px; align-items: start; }
figure { margin: 0; text-align: center; }
figure img { display: block; width: 100%; height: auto; image-rendering: pixelated; }
figcaption { font-size: 12px; color: #555; }
section.au { border-top: 2px solid #ddd; margin-top: 1.4em; }
"""


def _number(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def _settings(record: dict) -> str:
    rig, render = record["rig"], record["render"]
    rows = [("rig", f"{rig['source']} (version {rig['version']}, {rig['targets']} targets, AU mapping "
                    f"{rig['mapping']['name']} from {rig['mapping']['origin']})"),
            ("identity", record["identity"] + (", intensity calibrated" if record["intensity_calibration"] else "")),
            ("pictures", f"{render['size']} px, {render['msaa_samples']} MSAA samples, light {render['light']}, "
                         f"skin {render['skin']}, views {', '.join(render['views'])}"),
            ("intensities", ", ".join(f"{k} = weight {v:g}" for k, v in record["intensities"].items())),
            ("software", ", ".join(f"{k} {v}" for k, v in record["versions"].items()))]
    method = record["method"]
    rows += [("difference", method["difference"]), ("face mean", method["face_mean"]),
             ("regions", method["regions"]), ("barely moves", method["barely_moves"])]
    body = "".join(f"<tr><th>{escape(k)}</th><td>{escape(str(v))}</td></tr>" for k, v in rows)
    scale = (f"<p>Heat maps: <img src=\"images/legend.png\" alt=\"heat scale\" style=\"vertical-align:middle\"> "
             f"0 to {HEAT_SCALE:g} code values (and above), the same on every tile, over a faint copy of the "
             "neutral face.</p>")
    return f"<table>{body}</table>{scale}"


def _summary(record: dict) -> str:
    views = record["render"]["views"]
    head = "".join(f"<th>{escape(v)}: face</th><th>{escape(v)}: top region</th>" for v in views)
    lines = []
    for row in record["rows"]:
        cells = ""
        for view in views:
            e = row["change"][view]["E"]
            cells += (f"<td class=\"num\">{_number(e['face_mean'])}</td>"
                      f"<td>{escape(e['top_region'] or '-')} {_number(e['top_region_mean'])}</td>")
        flag = "<span class=\"flag\">barely moves</span>" if row["barely_moves"] else ""
        note = "<span class=\"note\">approximation</span>" if row["notes"] else ""
        lines.append(f"<tr><td><a href=\"#{escape(row['key'])}\">{escape(row['key'])}</a></td>"
                     f"<td>{escape(row['name'])}</td><td>{escape(row['laterality'])}</td>{cells}"
                     f"<td>{flag} {note}</td></tr>")
    return (f"<table><tr><th>row</th><th>FACS name</th><th>side</th>{head}<th></th></tr>{''.join(lines)}</table>"
            "<p>Numbers: |AU - neutral| at E in sRGB code values, the mean over the face and the mean in the "
            "region where it is largest.</p>")


def _change_text(c: dict) -> str:
    if c["top_region"] is None:
        return f"face {_number(c['face_mean'])}; no change"
    return f"face {_number(c['face_mean'])}; {c['top_region']} {_number(c['top_region_mean'])}"


def _tiles(images: dict, change: dict, views, size: int) -> str:
    lines = []
    for view in views:
        keys = ("neutral", "C", "E", "C_diff", "E_diff")
        figures = []
        for key, name in zip(keys, COLUMNS):
            caption = escape(name)
            if key.endswith("_diff"):
                caption += f"<br>{escape(_change_text(change[view][key[0]]))}"
            figures.append(f"<figure><img src=\"{escape(images[view][key])}\" alt=\"{escape(view)} {escape(name)}\">"
                           f"<figcaption>{caption}</figcaption></figure>")
        lines.append(f"<tr><th>{escape(view)}</th><td><div class=\"tiles\" style=\"max-width: {5 * size + 16}px\">"
                     f"{''.join(figures)}</div></td></tr>")
    return "".join(lines)


def _regions_table(change: dict, views) -> str:
    names = list(next(iter(change[views[0]].values()))["regions"])
    head = "".join(f"<th>{escape(n)}</th>" for n in names)
    body = ""
    for view in views:
        for letter, c in change[view].items():
            cells = "".join(f"<td class=\"num\">{_number(c['regions'][n])}</td>" for n in names)
            body += f"<tr><th>{escape(view)} {escape(letter)}</th>{cells}</tr>"
    return f"<table><tr><th>region means</th>{head}</tr>{body}</table>"


def _au_section(row: dict, views, size: int) -> str:
    info = [("FACS name", row["name"]), ("side", row["laterality"]), ("rig shapes", row["shapes_text"]),
            ("weights", ", ".join(f"{k} = {v:g}" for k, v in row["weights"].items()))]
    info += [("approximation", n) for n in row["notes"]]
    info += [("recorded warning", w) for w in row["warnings"] if not any(n in w for n in row["notes"])]
    cells = "".join(f"<tr><th>{escape(k)}</th><td{' class=note' if k == 'approximation' else ''}>"
                    f"{escape(str(v))}</td></tr>" for k, v in info)
    flag = " <span class=\"flag\">barely moves</span>" if row["barely_moves"] else ""
    return (f"<section class=\"au\" id=\"{escape(row['key'])}\"><h2>{escape(row['title'])}{flag}</h2>"
            f"<table>{cells}{_tiles(row['images'], row['change'], views, size)}</table>"
            f"{_regions_table(row['change'], views)}</section>")


def atlas_page(record: dict) -> str:
    """The HTML text of an atlas page from its parameter record (the ``atlas.json`` object of
    :func:`stimuli.atlas.build.make_atlas`; image paths relative to the page)."""
    views, size = record["render"]["views"], record["render"]["size"]
    control = record["control"]
    control_row = {"key": "control", "title": "control: the neutral face drawn again", "name": "neutral",
                   "laterality": "-", "shapes_text": "none", "weights": {}, "notes": [], "warnings": [],
                   "barely_moves": False, "images": control["images"], "change": control["change"]}
    unsupported = "".join(f"<tr><td>AU{u['code']}</td><td>{escape(u['name'])}</td><td>{escape(u['reason'])}</td></tr>"
                          for u in record["unsupported"])
    parts = [f"<h1>AU atlas: {escape(record['rig']['source'])}, identity {escape(record['identity'])}</h1>",
             "<p>Every action unit the rig shows, at FACS intensities C and E, next to the neutral face, with "
             "the difference from neutral. The sheet with every row is <a href=\"atlas.png\">atlas.png</a>; "
             "the numbers are in <a href=\"atlas.json\">atlas.json</a>.</p>",
             _settings(record), "<h2>Summary</h2>", _summary(record),
             _au_section(control_row, views, size)]
    parts += [_au_section(row, views, size) for row in record["rows"]]
    if unsupported:
        parts.append("<h2>Not shown: codes this rig cannot show</h2><table><tr><th>code</th><th>FACS name</th>"
                     f"<th>reason (from the AU mapping)</th></tr>{unsupported}</table>")
    title = escape(f"facsim AU atlas: {record['rig']['source']}, {record['identity']}")
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>"
            f"<style>{_STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")
