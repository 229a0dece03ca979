"""The psychometric figure shows what was tested: its axis spans the tested intensities with a small margin,
its curves cover that range only, and an interval that runs past the axis is clipped with a mark there."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.models import psychometric_curve, psychometric_fits, psychometric_points
from analysis.report.figures import colour_of, psychometric_figure
from analysis.simulate import Observer, Psychometric, factorial_trials

LABELS = ["anger", "fear", "happiness", "neutral"]


@pytest.fixture(scope="module")
def drawn():
    # anger's threshold (0.05) lies below the lowest intensity tested: a one-sided bound
    obs = Observer(LABELS, {"anger": Psychometric(0.05, 3.0, 0.02), "fear": Psychometric(0.6, 3.0, 0.02),
                            "happiness": 0.7, "neutral": 0.7})
    frame = obs.simulate(factorial_trials(["anger", "fear"], [0.2, 0.4, 0.6, 0.8, 1.0], repetitions=8), 30, seed=4)
    fits = psychometric_fits(frame)
    colours = {e: colour_of(i) for i, e in enumerate(LABELS)}
    fig = psychometric_figure(psychometric_points(frame), fits, psychometric_curve(fits), ["anger", "fear"],
                              colours)
    return fits, {ax.get_title().split(":")[0]: ax for ax in fig.axes if ax.get_visible()}


def test_the_axis_spans_the_tested_range(drawn):
    _, axes = drawn
    for ax in axes.values():
        assert ax.get_xlim() == pytest.approx((0.2 - 0.04, 1.0 + 0.04))


def test_curves_are_drawn_over_the_tested_range_only(drawn):
    _, axes = drawn
    for ax in axes.values():
        curve = max(ax.get_lines(), key=lambda line: len(line.get_xdata()))
        x = np.asarray(curve.get_xdata(), float)
        assert x.min() == pytest.approx(0.2) and x.max() == pytest.approx(1.0)
    # the curve of an unidentified threshold is dashed, an identified one solid
    style = {e: max(ax.get_lines(), key=lambda line: len(line.get_xdata())).get_linestyle() for e, ax in axes.items()}
    assert style == {"anger": "--", "fear": "-"}


def test_an_open_or_long_interval_is_clipped_with_a_mark(drawn):
    fits, axes = drawn
    assert "threshold ≤" in axes["anger"].get_title()
    marks = [line for line in axes["anger"].get_lines() if line.get_marker() == "<"]
    assert marks and marks[0].get_xdata()[0] == pytest.approx(axes["anger"].get_xlim()[0])
    fear = fits[(fits.emotion == "fear") & (fits.parameter == "threshold")].iloc[0]
    assert fear["identified"] == "yes" and f"threshold {fear['estimate']:.2f}" in axes["fear"].get_title()
    assert not [line for line in axes["fear"].get_lines() if line.get_marker() in ("<", ">")]
