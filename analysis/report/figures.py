"""The report's figures, drawn with matplotlib's Agg canvas (no pyplot, no display, no global state): each
function takes result tables and returns a :class:`matplotlib.figure.Figure`; :func:`png` encodes one.

Colours are the Okabe & Ito (2008) palette, which stays distinguishable under the common colour-vision
deficiencies, and every series also has its own marker; heat maps use ``cividis`` (Nuñez, Anderton & Renslow
2018), a sequential map designed to look the same to viewers with and without deuteranomaly, on a fixed 0..1
scale. Every axis is titled, with its unit.

Okabe, M., & Ito, K. (2008). Color universal design (CUD): how to make figures and presentations that are
friendly to colorblind people. https://jfly.uni-koeln.de/color/
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..errors import AnalysisError

__all__ = ["OKABE_ITO", "MARKERS", "HEATMAP", "colour_of", "png", "confusion_figure", "recognition_figure",
           "psychometric_figure", "effects_figure", "domain_recognition_figure", "domain_choice_figure",
           "stimuli_figure", "ratings_figure", "timing_recognition_figure", "motion_figure", "timing_rt_figure"]

#: Okabe & Ito's eight colours, in the order the report gives them to series (yellow last: little contrast
#: on white).
OKABE_ITO = {"blue": "#0072B2", "vermillion": "#D55E00", "bluish green": "#009E73", "reddish purple": "#CC79A7",
             "orange": "#E69F00", "sky blue": "#56B4E9", "black": "#000000", "yellow": "#F0E442"}
#: A marker per series, so that no distinction rests on colour alone.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: The sequential colour map of every heat map.
HEATMAP = "cividis"

_COLOURS = tuple(OKABE_ITO.values())
_GREY = "#555555"


def colour_of(index: int) -> tuple[str, str]:
    """``(colour, marker)`` of series ``index`` (cycling after eight)."""
    return _COLOURS[index % len(_COLOURS)], MARKERS[index % len(MARKERS)]


def _figure(width: float, height: float):
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib is heavy: loaded when a figure is drawn
        from matplotlib.figure import Figure
    except ImportError as exc:  # a dependency of facsim; say what to install rather than fail obscurely
            raise AnalysisError(f"the report's figures need matplotlib ({exc}): pip install matplotlib") from exc

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def png(fig, dpi: int = 150) -> bytes:
    """The figure as PNG bytes (no metadata that changes between runs)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def _text_colour(value: float) -> str:
    """The text colour with the larger contrast on the heat-map cell of ``value`` (0..1): black where the
    cell's relative luminance exceeds 0.179 (where black and white contrast equally, WCAG 2), else white."""
    from matplotlib import colormaps  # matplotlib is heavy: loaded when a figure is drawn

    if not np.isfinite(value):
        return "black"
    r, g, b, _ = colormaps[HEATMAP](float(np.clip(value, 0, 1)))
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in (r, g, b)]
    return "black" if 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2] > 0.179 else "white"


def _legend_below(fig, axes, ncol: int = 3) -> None:
    """One legend for the figure, below the plots (so it never covers data), without repeated entries."""
    handles, labels = [], []
    for ax in np.atleast_1d(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(ncol, len(handles)), fontsize=8.5,
                   frameon=False)


def _matrix(table: pd.DataFrame, value: str) -> tuple[list, list, np.ndarray]:
    rows = list(dict.fromkeys(table["emotion"]))
    cols = list(dict.fromkeys(table["label"]))
    wide = table.pivot(index="emotion", columns="label", values=value).loc[rows, cols]
    return rows, cols, wide.to_numpy(dtype=float)


# ------------------------------------------------------------------------------------------------ confusion
def confusion_figure(confusion: pd.DataFrame, title: str = ""):
    """The confusion matrix (:func:`analysis.scores.confusion_matrix`): cells coloured by the row proportion,
    each showing the proportion and the count."""
    rows, cols, prop = _matrix(confusion, "proportion")
    _, _, count = _matrix(confusion, "count")
    row_n = confusion.groupby("emotion", sort=False)["row_n"].first().reindex(rows).to_numpy()
    fig = _figure(1.0 + 0.95 * len(cols) + 1.4, 0.9 + 0.75 * len(rows))
    ax = fig.add_subplot()
    im = ax.imshow(prop, cmap=HEATMAP, vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            ax.text(j, i, f"{prop[i, j]:.2f}\n({int(count[i, j])})", ha="center", va="center", fontsize=8.5,
                    color=_text_colour(prop[i, j]))
    ax.set_xticks(range(len(cols)), cols, rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), [f"{r} (n = {int(n)})" for r, n in zip(rows, row_n)])
    ax.set_xlabel("Label chosen")
    ax.set_ylabel("Emotion shown (faces answered)")
    bar = fig.colorbar(im, ax=ax, fraction=0.05)
    bar.set_label("Row proportion (share of the faces shown)")
    if title:
        ax.set_title(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------------ H and Hu
def recognition_figure(hits: pd.DataFrame, hu: pd.DataFrame, title: str = ""):
    """Raw hit rate per emotion (Wilson interval) beside Wagner's Hu, participant mean and pooled
    (participant-bootstrap intervals), each against its chance level."""
    fig = _figure(10.0, 4.8)
    left, right = fig.subplots(1, 2, sharey=True)
    h = hits[hits["emotion"] != "(all)"]
    emotions = list(h["emotion"])
    x = np.arange(len(emotions))
    est = h["estimate"].to_numpy(float)
    lo, hi = h["ci_low"].to_numpy(float), h["ci_high"].to_numpy(float)
    c0, m0 = colour_of(0)
    left.errorbar(x, est, yerr=_yerr(est, lo, hi), fmt=m0, color=c0, ecolor=c0, capsize=4, markersize=7,
                  label="H, raw hit rate (95% Wilson)")
    chance = float(h["chance"].iloc[0]) if len(h) else math.nan
    left.axhline(chance, color=_GREY, linestyle="--", linewidth=1.2, label=f"chance 1/k = {chance:.2f}")
    left.set_title("Raw hit rate H", fontsize=10)
    left.set_ylabel("Proportion (0 to 1)")
    left.set_xticks(x, emotions, rotation=30, ha="right")
    left.set_xlabel("Emotion shown")
    left.set_ylim(0, 1.02)
    left.grid(axis="y", color="#dddddd", linewidth=0.6)

    for i, (level, offset) in enumerate((("participant mean", -0.15), ("pooled", 0.15))):
        part = hu[hu["level"] == level].set_index("emotion").reindex(emotions)
        e = part["estimate"].to_numpy(float)
        c, m = colour_of(i + 1)
        right.errorbar(x + offset, e, yerr=_yerr(e, part["ci_low"].to_numpy(float), part["ci_high"].to_numpy(float)),
                       fmt=m, color=c, ecolor=c, capsize=4, markersize=7,
                       label=f"Hu, {level} (95% bootstrap)")
        ch = part["chance"].to_numpy(float)
        right.hlines(ch, x + offset - 0.12, x + offset + 0.12, colors=_GREY, linewidth=2.0,
                     label="chance pc of each Hu" if i == 0 else None)
    right.set_title("Unbiased hit rate Hu (Wagner 1993)", fontsize=10)
    right.set_xticks(x, emotions, rotation=30, ha="right")
    right.set_xlabel("Emotion shown")
    right.grid(axis="y", color="#dddddd", linewidth=0.6)
    _legend_below(fig, [left, right], ncol=3)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _yerr(est, lo, hi) -> np.ndarray:
    """Error-bar lengths; 0 where the interval is not estimable (the table says why)."""
    down = np.where(np.isfinite(lo), est - lo, 0.0)
    up = np.where(np.isfinite(hi), hi - est, 0.0)
    return np.vstack([np.clip(np.nan_to_num(down), 0, None), np.clip(np.nan_to_num(up), 0, None)])


# ------------------------------------------------------------------------------------------------ psychometric
def _tested_range(points: pd.DataFrame, fits: pd.DataFrame, emotions: Sequence[str]) -> tuple[float, float]:
    """The axis range of the psychometric panels: the intensities tested for ``emotions``, 5 % of their span
    beyond either end."""
    sel = fits[fits["emotion"].isin(emotions)]
    if "x_min" in sel.columns and sel["x_min"].notna().any():
        lo, hi = float(sel["x_min"].min()), float(sel["x_max"].max())
    else:
        x = points.loc[points["emotion"].isin(emotions), "intensity"].to_numpy(float)
        lo, hi = (float(x.min()), float(x.max())) if len(x) else (0.0, 1.0)
    margin = 0.05 * max(hi - lo, 1e-6)
    return lo - margin, hi + margin


def _parameter_text(name: str, row: "pd.Series | None") -> str:
    """``threshold 0.45`` / ``threshold <= 0.23`` / ``threshold not identified`` for a panel's title."""
    if row is None:
        return f"{name} n/e"
    if bool(row["estimable"]):
        return f"{name} {float(row['estimate']):.2f}"
    bound = row.get("bound", "")
    if isinstance(bound, str) and bound:
        op, value = bound.split()
        return f"{name} {'≤' if op == '<=' else '≥'} {float(value):.2f}"
    return f"{name} not identified"


def _interval_bar(ax, lo: float, hi: float, y: float, x_lim: tuple[float, float], colour: str = "black"):
    """The interval [lo, hi] at height y, clipped to the axis, with a triangle where it runs past an end
    (an open end, ``lo`` = -inf or ``hi`` = inf, runs past it too)."""
    if hi < x_lim[0] or lo > x_lim[1]:  # wholly outside the axis: only the mark at the near edge
        left = hi < x_lim[0]
        ax.plot([x_lim[0] if left else x_lim[1]], [y], marker="<" if left else ">", color=colour, markersize=6,
                linestyle="none", clip_on=False)
        return
    a, b = max(lo, x_lim[0]), min(hi, x_lim[1])
    ax.plot([a, b], [y, y], color=colour, linewidth=1.4, solid_capstyle="butt")
    for end, inside, past in ((lo, a, "<"), (hi, b, ">")):
        if end < x_lim[0] or end > x_lim[1]:
            ax.plot([inside], [y], marker=past, color=colour, markersize=6, linestyle="none", clip_on=False)
        else:
            ax.plot([inside], [y], marker="|", color=colour, markersize=9, linestyle="none")


def psychometric_figure(points: pd.DataFrame, fits: pd.DataFrame, curves: pd.DataFrame, emotions: Sequence[str],
                        colours: dict, title: str = "",
                        xlabel: str = "Expression intensity (the recipe's blend weight; the tested range)"):
    """One panel per emotion with a fitted function, over the tested intensities (5 % margin): the observed
    proportions correct per intensity (Wilson intervals), the fitted curve over the tested range only (dashed
    where the data do not identify its threshold), the guess rate 1/k, and the threshold's interval, clipped
    to the axis with a triangle where it runs past it (a one-sided bound is an interval open at one end)."""
    from matplotlib.lines import Line2D  # matplotlib is heavy: loaded when a figure is drawn

    n = len(emotions)
    ncols = 2 if n in (2, 4) else min(3, n)
    nrows = math.ceil(n / ncols)
    fig = _figure(3.6 * ncols + 0.5, 3.0 * nrows + 1.0)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)).ravel()
    x_lim = _tested_range(points, fits, emotions)
    for ax, emotion in zip(axes, emotions):
        colour, marker = colours[emotion]
        pts = points[points["emotion"] == emotion]
        x = pts["intensity"].to_numpy(float)
        p = pts["proportion"].to_numpy(float)
        ax.errorbar(x, p, yerr=_yerr(p, pts["ci_low"].to_numpy(float), pts["ci_high"].to_numpy(float)), fmt=marker,
                    color=colour, ecolor=colour, capsize=3, markersize=6)
        par = fits[fits["emotion"] == emotion].set_index("parameter")
        cur = curves[curves["emotion"] == emotion]
        thr = par.loc["threshold"] if "threshold" in par.index else None
        identified = thr is not None and bool(thr["estimable"])
        if len(cur):
            ax.plot(cur["intensity"], cur["p"], color=colour, linewidth=1.8, linestyle="-" if identified else "--")
        guess = float(par.loc["guess", "estimate"]) if "guess" in par.index else math.nan
        if np.isfinite(guess):
            ax.axhline(guess, color=_GREY, linestyle=":", linewidth=1.0)
        fitted = "fitted" if "fitted" in par.columns else "estimate"
        if thr is not None and np.isfinite(float(par.loc["lapse", fitted])):
            mid = guess + (1 - guess - float(par.loc["lapse", fitted])) / 2
            bound = thr.get("bound", "") if not identified else ""
            if identified:
                lo, hi = float(thr["ci_low"]), float(thr["ci_high"])
            elif isinstance(bound, str) and bound.startswith("<="):
                lo, hi = -math.inf, float(bound.split()[1])
            elif isinstance(bound, str) and bound.startswith(">="):
                lo, hi = float(bound.split()[1]), math.inf
            else:
                lo = hi = math.nan
            if np.isfinite(lo) or np.isfinite(hi):
                _interval_bar(ax, lo, hi, mid, x_lim)
            if identified:
                ax.plot([float(thr["estimate"])], [mid], marker="o", color="black", markersize=3.5)
            slope = par.loc["slope"] if "slope" in par.index else None
            ax.set_title(f"{emotion}: {_parameter_text('threshold', thr)}, {_parameter_text('slope', slope)}",
                         fontsize=9.5)
        else:
            ax.set_title(f"{emotion}: no fit (see the table)", fontsize=9.5)
        ax.set_xlim(*x_lim)
        ax.set_ylim(0, 1.02)
        ax.grid(color="#e4e4e4", linewidth=0.6)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[:n]:
        ax.tick_params(labelbottom=True)
    keys = [Line2D([], [], color=_GREY, marker="o", linestyle="none", label="observed proportion (95% Wilson)"),
            Line2D([], [], color=_GREY, linewidth=1.8, label="fitted function (tested range)"),
            Line2D([], [], color=_GREY, linewidth=1.8, linestyle="--", label="fitted, threshold not identified"),
            Line2D([], [], color=_GREY, linestyle=":", linewidth=1.0, label="guess rate 1/k"),
            Line2D([], [], color="black", marker="|", markersize=9, linestyle="-", linewidth=1.4,
                   label="threshold interval"),
            Line2D([], [], color="black", marker=">", markersize=6, linestyle="none",
                   label="interval runs past the axis")]
    fig.legend(handles=keys, loc="outside upper center", ncol=2 if ncols < 3 else 3, fontsize=8.5, frameon=False)
    fig.supxlabel(xlabel, fontsize=10)
    fig.supylabel("Proportion correct (0 to 1)", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------------ effects
def effects_figure(effects: pd.DataFrame, title: str = ""):
    """Odds ratios of each factor level against its reference, with their intervals, on a log scale."""
    rows = effects[(effects["kind"] == "contrast") & effects["estimable"]].reset_index(drop=True)
    fig = _figure(7.5, 1.3 + 0.42 * max(len(rows), 1))
    ax = fig.add_subplot()
    terms = list(dict.fromkeys(rows["term"]))
    y = np.arange(len(rows))[::-1]
    for i, term in enumerate(terms):
        sel = (rows["term"] == term).to_numpy()
        colour, marker = colour_of(i)
        o = rows.loc[sel, "odds_ratio"].to_numpy(float)
        ax.errorbar(o, y[sel], xerr=_yerr(o, rows.loc[sel, "or_ci_low"].to_numpy(float),
                                          rows.loc[sel, "or_ci_high"].to_numpy(float)),
                    fmt=marker, color=colour, ecolor=colour, capsize=4, markersize=7, label=_term(term))
    ax.axvline(1.0, color=_GREY, linestyle="--", linewidth=1.0)
    ax.set_xscale("log")
    _odds_ticks(ax, rows)
    ax.set_ylim(-0.6, max(len(rows), 1) - 0.4)
    ax.set_yticks(y, [f"{_level(lv)} vs {_level(ref)}" for lv, ref in zip(rows["level"], rows["reference"])])
    ax.set_xlabel("Odds ratio of a correct label, level vs reference (log scale; 1 = no effect)")
    ax.set_ylabel("Factor level")
    ax.grid(axis="x", color="#e4e4e4", linewidth=0.6, which="both")
    if terms:
        fig.legend(*ax.get_legend_handles_labels(), title="factor", fontsize=8, title_fontsize=8,
                   loc="outside right upper", frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _odds_ticks(ax, rows: pd.DataFrame) -> None:
    """Plain-number ticks on the log odds-ratio axis (0.5, 1, 2 ...), not powers of ten."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator  # matplotlib is heavy: loaded when a figure is drawn

    values = np.concatenate([rows[c].to_numpy(float) for c in ("odds_ratio", "or_ci_low", "or_ci_high")] + [[1.0]])
    values = values[np.isfinite(values) & (values > 0)]
    lo, hi = float(values.min()), float(values.max())
    candidates = [0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 0.67, 0.8, 1.0, 1.25, 1.5, 2.0, 4.0, 5.0, 10.0, 20.0, 50.0,
                  100.0]
    ticks = [t for t in candidates if lo / 1.05 <= t <= hi * 1.05] or [1.0]
    if len(ticks) > 7:
        ticks = [t for t in ticks if t in (0.01, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 10.0, 100.0)]
    ax.set_xlim(min(lo, min(ticks)) / 1.15, max(hi, max(ticks)) * 1.15)
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _term(term: str) -> str:
    return str(term).replace("factor.", "")


def _level(level) -> str:
    text = "" if level is None or (isinstance(level, float) and math.isnan(level)) else str(level)
    text = text or "(none)"
    return text if len(text) <= 40 else text[:37] + "..."


# ------------------------------------------------------------------------------------------------ domain map
def _grid(table: pd.DataFrame, value: str):
    xs = np.sort(table["map_x"].astype(float).unique())
    ys = np.sort(table["map_y"].astype(float).unique())
    z = np.full((len(ys), len(xs)), np.nan)
    xi = {v: i for i, v in enumerate(xs)}
    yi = {v: i for i, v in enumerate(ys)}
    for _, row in table.iterrows():
        z[yi[float(row["map_y"])], xi[float(row["map_x"])]] = float(row[value]) if pd.notna(row[value]) else np.nan
    return xs, ys, z


def _map_axes(ax, poles: Sequence[str]) -> None:
    ax.set_xlabel(f"Map x (-1 = {poles[3]}, +1 = {poles[2]})")
    ax.set_ylabel(f"Map y (-1 = {poles[1]}, +1 = {poles[0]})")
    ax.set_aspect("equal")


def _edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def domain_recognition_figure(recognition: pd.DataFrame, poles: Sequence[str], title: str = ""):
    """Recognition of the dominant pole at each point of the domain control map, each cell showing its
    share and modal label."""
    xs, ys, z = _grid(recognition, "recognition")
    fig = _figure(6.8, 5.6)
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), cmap=HEATMAP, vmin=0, vmax=1,
                         edgecolors="white", linewidth=0.5)
    for _, row in recognition.iterrows():
        value = float(row["recognition"]) if pd.notna(row["recognition"]) else math.nan
        text = f"{value:.2f}" if np.isfinite(value) else "n/e"
        ax.text(float(row["map_x"]), float(row["map_y"]), f"{text}\n{row['modal_label'] or ''}", ha="center",
                va="center", fontsize=7, color=_text_colour(value) if np.isfinite(value) else "black")
    _map_axes(ax, poles)
    bar = fig.colorbar(mesh, ax=ax, fraction=0.05)
    bar.set_label("Share naming the dominant pole (0 to 1)")
    ax.set_title(title or "Recognition over the domain control map", fontsize=10)
    return fig


def domain_choice_figure(choices: pd.DataFrame, poles: Sequence[str], labels: Sequence[str], title: str = ""):
    """One map per label: the share of answers choosing it at each point of the domain control map."""
    n = len(labels)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig = _figure(3.3 * ncols + 0.9, 3.1 * nrows + 0.5)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    mesh = None
    for ax, label in zip(axes, labels):
        xs, ys, z = _grid(choices[choices["label"] == label], "proportion")
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), cmap=HEATMAP, vmin=0, vmax=1,
                             edgecolors="white", linewidth=0.4)
        ax.set_title(f"chose {label}", fontsize=9.5)
        ax.set_aspect("equal")
        ax.set_xticks([-1, 0, 1])
        ax.set_yticks([-1, 0, 1])
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.supxlabel(f"Map x (-1 = {poles[3]}, +1 = {poles[2]})", fontsize=10)
    fig.supylabel(f"Map y (-1 = {poles[1]}, +1 = {poles[0]})", fontsize=10)
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes[:n]), fraction=0.03)
        bar.set_label("Share of answers (0 to 1)")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------------ stimuli
def stimuli_figure(stimuli: pd.DataFrame, emotions: Sequence[str], *, measure: str, criterion: float,
                   chance: float, title: str = ""):
    """Each stimulus's screening measure by emotion, flagged stimuli marked, with the criterion and chance."""
    column = "recognition" if measure == "recognition" else "hu"
    rows = stimuli[stimuli["estimable"] & stimuli["emotion"].isin(emotions)]
    fig = _figure(max(6.5, 3.0 + 0.9 * len(emotions)), 4.2)
    ax = fig.add_subplot()
    ok_c, ok_m = colour_of(0)
    bad_c = OKABE_ITO["vermillion"]
    shown_ok = shown_bad = False
    for i, emotion in enumerate(emotions):
        sub = rows[rows["emotion"] == emotion].sort_values(column)
        if not len(sub):
            continue
        offsets = np.linspace(-0.25, 0.25, len(sub)) if len(sub) > 1 else np.zeros(1)
        flagged = sub["flagged"].to_numpy(bool)
        v = sub[column].to_numpy(float)
        ax.scatter(i + offsets[~flagged], v[~flagged], marker=ok_m, color=ok_c, s=30, zorder=3,
                   label=None if shown_ok else "stimulus")
        ax.scatter(i + offsets[flagged], v[flagged], marker="X", color=bad_c, s=55, zorder=3,
                   label=None if shown_bad or not flagged.any() else "flagged stimulus")
        shown_ok |= bool((~flagged).any())
        shown_bad |= bool(flagged.any())
    ax.axhline(criterion, color=bad_c, linestyle="--", linewidth=1.2, label=f"criterion {criterion:g}")
    if measure == "recognition":
        ax.axhline(chance, color=_GREY, linestyle=":", linewidth=1.2, label=f"chance 1/k = {chance:.2f}")
    ax.set_xticks(range(len(emotions)), emotions, rotation=30, ha="right")
    ax.set_xlabel("Emotion shown")
    ax.set_ylabel("Recognition, hit rate (0 to 1)" if measure == "recognition" else "Hu share of the stimulus (0 to 1)")
    ax.set_ylim(0, 1.02)
    ax.grid(axis="y", color="#e4e4e4", linewidth=0.6)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8.5, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------------ ratings
def ratings_figure(ratings: pd.DataFrame, colours: dict, title: str = "", scales: "dict | None" = None):
    """Mean rating (t interval over participant means) against intensity, one line per emotion (in the order
    of ``colours``), one panel per rating; ``scales``: rating -> its scale in words, for the axis title."""
    names = list(dict.fromkeys(ratings["rating"].dropna()))
    ncols = min(2, len(names))
    nrows = math.ceil(len(names) / ncols)
    fig = _figure(5.0 * ncols + 0.4, 3.4 * nrows + 0.4)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, name in zip(axes, names):
        sub = ratings[(ratings["rating"] == name) & ratings["estimable"]]
        present = set(sub["emotion"].dropna())
        for emotion in [e for e in colours if e in present] + sorted(present - set(colours)):
            part = sub[sub["emotion"] == emotion].sort_values("factor.intensity")
            colour, marker = colours.get(emotion, colour_of(len(colours)))
            x = part["factor.intensity"].to_numpy(float)
            m = part["estimate"].to_numpy(float)
            ax.errorbar(x, m, yerr=_yerr(m, part["ci_low"].to_numpy(float), part["ci_high"].to_numpy(float)),
                        fmt=marker + "-", color=colour, ecolor=colour, capsize=3, markersize=5, label=emotion)
        ax.set_title(f"rating: {name}", fontsize=10)
        ax.set_xlabel("Expression intensity (blend weight, 0 to 1)")
        scale = (scales or {}).get(name)
        ax.set_ylabel(f"Mean rating ({scale}; 95% t interval)" if scale else "Mean rating (95% t interval)")
        ax.grid(color="#e4e4e4", linewidth=0.6)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    _legend_below(fig, axes[:len(names)], ncol=6)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------------ timing
def _rise_axis(ax, rises: Sequence[float], static: bool) -> float:
    """Ticks at the rise times tested (ms) and, when there are stills, a tick ``static`` left of them at the
    returned x."""
    rises = sorted(rises)
    span = (rises[-1] - rises[0]) if len(rises) > 1 else max(rises[0], 100.0) if rises else 100.0
    x_static = (rises[0] if rises else 0.0) - 0.25 * span
    ticks = ([x_static] if static else []) + list(rises)
    ax.set_xticks(ticks, (["static"] if static else []) + [f"{r:g}" for r in rises])
    if static and rises:
        ax.axvline((x_static + rises[0]) / 2, color="#cccccc", linewidth=0.8)
    return x_static


def timing_recognition_figure(recognition: pd.DataFrame, colours: dict, title: str = ""):
    """Raw hit rate per emotion against the clip's rise time (ms; Wilson intervals, a line per emotion), the
    stills at their own tick ``static`` left of the rise times, and chance 1/k."""
    fig = _figure(8.0, 4.8)
    ax = fig.subplots()
    rows = recognition[recognition["emotion"] != "(all)"]
    dyn = rows[(rows["motion"] == "dynamic") & rows["rise_ms"].notna()]
    rises = sorted(set(dyn["rise_ms"].astype(float)))
    static = rows[rows["motion"] == "static"]
    x_static = _rise_axis(ax, rises, len(static) > 0)
    emotions = list(dict.fromkeys(rows["emotion"]))
    span = (rises[-1] - rises[0]) if len(rises) > 1 else 100.0
    for i, emotion in enumerate(emotions):
        colour, marker = colours.get(emotion, colour_of(i))
        shift = (i - (len(emotions) - 1) / 2) * 0.008 * span  # a little apart, so the intervals do not hide
        d = dyn[dyn["emotion"] == emotion].sort_values("rise_ms")
        est = d["estimate"].to_numpy(float)
        ax.errorbar(d["rise_ms"].to_numpy(float) + shift, est, yerr=_yerr(est, d["ci_low"].to_numpy(float),
                    d["ci_high"].to_numpy(float)), fmt=f"{marker}-", color=colour, ecolor=colour, capsize=3,
                    markersize=6, linewidth=1.4, label=emotion)
        st = static[static["emotion"] == emotion]
        if len(st):
            e = st["estimate"].to_numpy(float)
            ax.errorbar(np.full(len(st), x_static + shift), e, yerr=_yerr(e, st["ci_low"].to_numpy(float),
                        st["ci_high"].to_numpy(float)), fmt=marker, color=colour, ecolor=colour, capsize=3,
                        markersize=6, markerfacecolor="white")
    chance = float(rows["chance"].iloc[0]) if len(rows) else math.nan
    if np.isfinite(chance):
        ax.axhline(chance, color=_GREY, linestyle="--", linewidth=1.0, label=f"chance 1/k = {chance:.2f}")
    ax.set_xlabel("Rise time of the clip (ms, neutral to apex); static: the apex frame as a still")
    ax.set_ylabel("Raw hit rate H (0 to 1)")
    ax.set_ylim(0, 1.02)
    ax.grid(color="#e4e4e4", linewidth=0.6)
    _legend_below(fig, [ax], ncol=4)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def motion_figure(recognition: pd.DataFrame, title: str = "", alpha: float = 0.05):
    """Raw hit rate per emotion of the stills beside the clips (every rise time pooled: hits and faces summed
    over the rise levels of ``recognition``), with Wilson intervals, and chance 1/k."""
    from .._stats import wilson

    fig = _figure(8.0, 4.6)
    ax = fig.subplots()
    rows = recognition[recognition["emotion"] != "(all)"]
    emotions = list(dict.fromkeys(rows["emotion"]))
    x = np.arange(len(emotions))
    for i, (motion, offset) in enumerate((("static", -0.14), ("dynamic", 0.14))):
        part = rows[rows["motion"] == motion].groupby("emotion", sort=False)[["hits", "n"]].sum().reindex(emotions)
        hits, n = part["hits"].to_numpy(float), part["n"].to_numpy(float)
        if not np.nansum(n):
            continue
        est = np.where(n > 0, hits / np.where(n > 0, n, 1.0), np.nan)
        lo, hi = wilson(np.nan_to_num(hits), np.nan_to_num(n), alpha)
        colour, marker = colour_of(i)
        ax.errorbar(x + offset, est, yerr=_yerr(est, lo, hi), fmt=marker, color=colour, ecolor=colour, capsize=4,
                    markersize=7, label=f"{motion} ({'every rise time pooled' if motion == 'dynamic' else 'still'})")
    chance = float(rows["chance"].iloc[0]) if len(rows) else math.nan
    if np.isfinite(chance):
        ax.axhline(chance, color=_GREY, linestyle="--", linewidth=1.0, label=f"chance 1/k = {chance:.2f}")
    ax.set_xticks(x, emotions, rotation=30, ha="right")
    ax.set_xlabel("Emotion shown")
    ax.set_ylabel("Raw hit rate H (0 to 1)")
    ax.set_ylim(0, 1.02)
    ax.grid(axis="y", color="#dddddd", linewidth=0.6)
    _legend_below(fig, [ax], ncol=3)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def timing_rt_figure(rt: pd.DataFrame, colours: dict, title: str = ""):
    """Median response time per emotion against rise time: from the clip's onset (left; the stills at their own
    tick) and from its apex (right; answers before the apex have no time from it)."""
    fig = _figure(10.0, 4.6)
    left, right = fig.subplots(1, 2, sharey=True)
    rows = rt[rt["emotion"] != "(all)"]
    dyn = rows[(rows["motion"] == "dynamic") & rows["rise_ms"].notna()]
    rises = sorted(set(dyn["rise_ms"].astype(float)))
    static = rows[rows["motion"] == "static"]
    x_static = _rise_axis(left, rises, len(static) > 0)
    _rise_axis(right, rises, False)
    for i, emotion in enumerate(dict.fromkeys(rows["emotion"])):
        colour, marker = colours.get(emotion, colour_of(i))
        d = dyn[dyn["emotion"] == emotion].sort_values("rise_ms")
        left.plot(d["rise_ms"], d["rt_onset_median"], f"{marker}-", color=colour, markersize=6, linewidth=1.4,
                  label=emotion)
        right.plot(d["rise_ms"], d["rt_apex_median"], f"{marker}-", color=colour, markersize=6, linewidth=1.4)
        st = static[static["emotion"] == emotion]
        if len(st):
            left.plot(np.full(len(st), x_static), st["rt_onset_median"], marker, color=colour, markersize=6,
                      markerfacecolor="white")
    left.set_title("From the onset (first frame)", fontsize=10)
    right.set_title("From the apex (first frame at the apex)", fontsize=10)
    left.set_ylabel("Median response time (ms)")
    for ax in (left, right):
        ax.set_xlabel("Rise time of the clip (ms)")
        ax.grid(color="#e4e4e4", linewidth=0.6)
    left.set_ylim(bottom=0)
    _legend_below(fig, [left], ncol=4)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
