"""Psychometric functions: the parameterisation, the fit, and recovery of known thresholds and slopes (their
bootstrap intervals cover them at about the nominal rate over 40 simulated studies)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from analysis.errors import AnalysisError
from analysis.models import wichmann2001 as ml
from analysis.models import psychometric_curve, psychometric_fits, psychometric_points
from analysis.models.functions import core, core_gradient, psi
from analysis.simulate import Observer, Psychometric, factorial_trials

REPS = 40
MIN_COVERED = int(stats.binom.ppf(0.005, REPS, 0.95))
LABELS = ["anger", "fear", "happiness", "neutral"]


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_threshold_and_slope_mean_what_they_say(function):
    t, s, h = 0.4, 2.5, 1e-6
    assert core(t, t, s, function) == pytest.approx(0.5)
    assert (core(t + h, t, s, function) - core(t - h, t, s, function)) / (2 * h) == pytest.approx(s, rel=1e-6)
    assert psi(10.0, t, s, 0.05, 0.25, function) == pytest.approx(0.95, abs=1e-6)
    assert psi(-10.0 if function == "logistic" else 0.0, t, s, 0.05, 0.25, function) == pytest.approx(0.25, abs=1e-6)


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_gradients_match_finite_differences(function):
    x = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    t, u, h = 0.4, np.log(2.0), 1e-6
    f, dt, du = core_gradient(x, t, u, function)
    assert np.allclose(f, core(x, t, np.exp(u), function))
    assert np.allclose(dt, (core(x, t + h, np.exp(u), function) - core(x, t - h, np.exp(u), function)) / (2 * h),
                       atol=1e-7)
    assert np.allclose(du, (core(x, t, np.exp(u + h), function) - core(x, t, np.exp(u - h), function)) / (2 * h),
                       atol=1e-7)


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_batched_fits_reach_the_scipy_optimum(function):
    rng = np.random.default_rng(0)
    x = np.array([0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0])
    n = np.full((25, 7), 60.0)
    k = rng.binomial(60, psi(x, 0.35, 2.0, 0.03, 0.25, function), size=(25, 7)).astype(float)
    fit0 = ml.fit_psychometric(k[0], n[0], x, guess=0.25, function=function)
    theta, nll = ml.fit_batch(k, n, x, fit0["theta"], fit0["lower"], fit0["upper"], fit0["free"], 0.25, function)
    for b in range(25):
        assert nll[b] <= ml.fit_psychometric(k[b], n[b], x, guess=0.25, function=function)["nll"] + 1e-6


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_large_sample_recovers_the_parameters(function):
    truth = {"anger": Psychometric(0.35, 2.0, 0.04), "fear": Psychometric(0.55, 1.4, 0.0),
             "happiness": Psychometric(0.25, 3.5, 0.02)}
    obs = Observer(LABELS, {**truth, "neutral": 0.8}, function=function)
    tr = factorial_trials(list(truth), [0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0], repetitions=5)
    out = psychometric_fits(obs.simulate(tr, 120, seed=1), function=function, n_boot=400)
    est = out.set_index(["emotion", "parameter"])["estimate"]
    for e, p in truth.items():
        assert est[(e, "threshold")] == pytest.approx(p.threshold, abs=0.03)
        assert est[(e, "slope")] == pytest.approx(p.slope, rel=0.15)
        assert est[(e, "lapse")] == pytest.approx(p.lapse, abs=0.03)
        assert est[(e, "guess")] == pytest.approx(0.25)
    neutral = out[out.emotion == "neutral"].set_index("parameter")
    assert not neutral.loc["threshold", "estimable"]
    assert "intensity level" in neutral.loc["threshold", "note"]


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_bootstrap_intervals_cover_threshold_and_slope(function):
    truth = Psychometric(0.4, 2.5, 0.03)
    obs = Observer(LABELS, {"anger": truth, "fear": 0.7, "happiness": 0.7, "neutral": 0.7}, function=function)
    tr = factorial_trials(["anger"], [0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0], neutral=False, repetitions=6)
    covered = {"threshold": 0, "slope": 0}
    estimates = {"threshold": [], "slope": []}
    widths = {"threshold": [], "slope": []}
    for r in range(REPS):
        fit = psychometric_fits(obs.simulate(tr, 40, seed=1000 + r), method="ml-bootstrap", function=function,
                                n_boot=400, seed=r)
        fit = fit[fit.emotion == "anger"].set_index("parameter")
        for p in covered:
            lo, hi = fit.loc[p, "ci_low"], fit.loc[p, "ci_high"]
            covered[p] += lo <= getattr(truth, p) <= hi
            estimates[p].append(fit.loc[p, "estimate"])
            widths[p].append(hi - lo)
    assert min(covered.values()) >= MIN_COVERED, covered
    for p in covered:  # not merely wide: the interval's width matches the estimates' spread over studies
        ratio = np.mean(widths[p]) / (2 * 1.96 * np.std(estimates[p], ddof=1))
        assert 0.7 < ratio < 1.5, (p, ratio)


def test_bootstrap_widens_with_participant_variation():
    base = {"anger": Psychometric(0.4, 2.5, 0.02), "fear": 0.7, "happiness": 0.7, "neutral": 0.7}
    tr = factorial_trials(["anger"], [0.1, 0.2, 0.3, 0.4, 0.6, 1.0], neutral=False, repetitions=5)
    narrow = psychometric_fits(Observer(LABELS, base).simulate(tr, 40, seed=3), method="ml-bootstrap", n_boot=400)
    wide = psychometric_fits(Observer(LABELS, base, threshold_sd=0.1).simulate(tr, 40, seed=3), method="ml-bootstrap",
                             n_boot=400)

    def width(t):
        row = t[(t.emotion == "anger") & (t.parameter == "threshold")].iloc[0]
        return row["ci_high"] - row["ci_low"]

    assert width(wide) > 1.5 * width(narrow)


def test_fixed_lapse_and_points_and_curve():
    obs = Observer(LABELS, {"anger": Psychometric(0.4, 2.0, 0.0), "fear": 0.7, "happiness": 0.7, "neutral": 0.7})
    tr = factorial_trials(["anger", "fear"], [0.2, 0.4, 0.8], neutral=False, repetitions=4)
    frame = obs.simulate(tr, 30, seed=2)
    fits = psychometric_fits(frame, lapse=0.0, n_boot=100)
    lapse = fits[(fits.emotion == "anger") & (fits.parameter == "lapse")].iloc[0]
    assert lapse["estimate"] == 0.0 and "fixed at 0" in lapse["note"] and np.isnan(lapse["ci_low"])
    points = psychometric_points(frame)
    assert set(points["intensity"]) == {0.2, 0.4, 0.8}
    anger = points[points.emotion == "anger"]
    assert (anger["n"] == 30 * 4).all()
    curve = psychometric_curve(fits, [0.4])
    p_anger = curve[curve.emotion == "anger"]["p"].iloc[0]
    t = fits[(fits.emotion == "anger") & (fits.parameter == "threshold")]["estimate"].iloc[0]
    assert p_anger == pytest.approx(float(psi(0.4, t, fits[(fits.emotion == "anger") & (fits.parameter == "slope")]
                                              ["estimate"].iloc[0], 0.0, 0.25)))
    # fear's recognition does not depend on intensity here: a flat curve fits, and its slope has no lower bound
    fear = fits[fits.emotion == "fear"].set_index("parameter")
    assert not fear.loc["slope", "estimable"] and fear.loc["slope", "identified"] == "upper bound"
    assert np.isnan(fear.loc["slope", "estimate"]) and fear.loc["slope", "bound"].startswith("<= ")
    assert "shallower than the tested range shows" in fear.loc["slope", "note"]


def test_bad_settings_are_errors():
    obs = Observer(LABELS, {e: 0.7 for e in LABELS})
    frame = obs.simulate(factorial_trials(["anger"], [0.2, 0.5, 1.0], neutral=False), 3, seed=0)
    with pytest.raises(AnalysisError, match="valid values: logistic, weibull"):
        psychometric_fits(frame, function="probit")
    with pytest.raises(AnalysisError, match="lapse"):
        psychometric_fits(frame, lapse=2.0)
    with pytest.raises(AnalysisError, match="factor.intensity"):
        psychometric_fits(frame.drop(columns="factor.intensity"))
    bad = frame.astype({"factor.intensity": "string"})
    bad.loc[0, "factor.intensity"] = "high"
    with pytest.raises(AnalysisError, match="'factor.intensity' must hold numbers"):
        psychometric_fits(bad)


def test_one_participant_gives_estimates_without_intervals():
    obs = Observer(LABELS, {"anger": Psychometric(0.4, 2.0, 0.02), "fear": 0.7, "happiness": 0.7, "neutral": 0.7})
    frame = obs.simulate(factorial_trials(["anger"], [0.1, 0.3, 0.5, 1.0], neutral=False, repetitions=20), 1, seed=0)
    fits = psychometric_fits(frame, method="ml-bootstrap", n_boot=100).set_index("parameter")
    assert np.isfinite(fits.loc["threshold", "estimate"])
    assert np.isnan(fits.loc["threshold", "ci_low"])
    assert "interval not estimable" in fits.loc["threshold", "note"]


# ------------------------------------------------------------------------------------------ what the data identify
DEMO_LEVELS = [0.2, 0.4, 0.6, 0.8, 1.0]
DEMO_SHOWN = ["anger", "fear", "happiness", "sadness"]


def demo_like(participants: int, seed: int):
    """The demo's design (four expressions at five intensities, each face twice) answered by the default
    observer, whose thresholds mostly lie at or below the lowest intensity tested."""
    from analysis.simulate.observer_file import load_observer

    spec = load_observer()
    obs = spec.observer(DEMO_SHOWN + ["neutral"])
    tr = factorial_trials(DEMO_SHOWN, DEMO_LEVELS, repetitions=1)
    return spec, obs.simulate(tr, participants, seed=seed, repetitions=2)


def statements(fits, spec):
    """Per threshold and slope row: (identified, whether its interval or bound holds the truth)."""
    out = []
    for r in fits[fits.parameter.isin(["threshold", "slope"]) & (fits.emotion != "neutral")].itertuples():
        truth = getattr(spec.emotions[r.emotion], r.parameter)
        bound = float(r.bound.split()[1]) if r.bound else np.nan
        held = {"yes": r.ci_low <= truth <= r.ci_high, "upper bound": truth <= bound,
                "lower bound": truth >= bound, "no": True}[r.identified]
        out.append((r.emotion, r.parameter, r.identified, bool(held)))
    return out


def assert_nothing_unidentified_is_estimable(fits):
    rows = fits[fits.parameter.isin(["threshold", "slope", "lapse"])]
    est = rows[rows.estimable]
    assert ((est.ci_low <= est.estimate) & (est.estimate <= est.ci_high)).all(), est
    thr = est[est.parameter == "threshold"]
    assert ((thr.ci_low >= thr.x_min) & (thr.ci_high <= thr.x_max)).all(), thr  # inside the tested range
    assert (est.identified == "yes").all()
    other = rows[~rows.estimable]
    assert other[["estimate", "ci_low", "ci_high"]].isna().all().all()
    assert other.note.str.startswith("not estimable: ").all()
    assert set(other.identified) <= {"upper bound", "lower bound", "no"}
    one_sided = other[other.identified != "no"]
    assert one_sided.bound.str.match(r"^(?:<=|>=) \d").all() and one_sided.note.str.contains("only an? (?:upper|lower) bound").all()


@pytest.mark.parametrize("method", ["bayes", "ml-bootstrap"])
def test_ten_participants_call_nothing_unidentified_estimable(method):
    spec = None
    held = []
    for seed in range(10):
        spec, frame = demo_like(10, seed)
        fits = psychometric_fits(frame, method=method, max_lapse=0.3, n_boot=400, seed=seed)
        assert_nothing_unidentified_is_estimable(fits)
        said = statements(fits, spec)
        # happiness's true threshold (0.10) lies below the lowest intensity tested: never a point estimate
        assert [s for s in said if s[:2] == ("happiness", "threshold")][0][2] == "upper bound"
        held += said
    if method == "bayes":  # intervals and one-sided bounds hold the truth at about their level (80 statements)
        assert sum(h for *_, h in held) >= 70, [s for s in held if not s[3]]


def test_two_hundred_participants_recover_what_the_design_can_show():
    spec, frame = demo_like(200, 1)
    fits = psychometric_fits(frame, max_lapse=0.3)
    assert_nothing_unidentified_is_estimable(fits)
    assert all(h for *_, h in statements(fits, spec)), statements(fits, spec)
    rows = fits.set_index(["emotion", "parameter"])
    for e, p in [("happiness", "slope"), ("happiness", "lapse"), ("fear", "threshold")]:
        assert rows.loc[(e, p), "identified"] == "yes", (e, p)
        assert rows.loc[(e, p), "ci_low"] <= getattr(spec.emotions[e], p) <= rows.loc[(e, p), "ci_high"], (e, p)
    assert rows.loc[("happiness", "threshold"), "bound"].startswith("<= 0.")
    assert float(rows.loc[("happiness", "threshold"), "bound"][3:]) < DEMO_LEVELS[1]


def test_a_threshold_past_the_tested_range_is_a_one_sided_bound():
    obs = Observer(LABELS, {"anger": Psychometric(0.05, 3.0, 0.02), "fear": Psychometric(1.3, 3.0, 0.02),
                            "happiness": 0.7, "neutral": 0.7})
    tr = factorial_trials(["anger", "fear"], [0.2, 0.4, 0.6, 0.8, 1.0], neutral=False, repetitions=10)
    fits = psychometric_fits(obs.simulate(tr, 40, seed=4)).set_index(["emotion", "parameter"])
    anger, fear = fits.loc[("anger", "threshold")], fits.loc[("fear", "threshold")]
    assert anger["identified"] == "upper bound" and not anger["estimable"] and np.isnan(anger["estimate"])
    assert anger["bound"].startswith("<= ") and 0.05 <= float(anger["bound"][3:]) < 0.4 and "runs below the lowest intensity tested (0.2)" in anger["note"]
    assert fear["identified"] == "lower bound" and 0.6 < float(fear["bound"][3:]) <= 1.3
    assert "runs above the highest intensity tested (1)" in fear["note"]
    # the curve drawn still follows the data inside the tested range
    assert fits.loc[("anger", "threshold"), "fitted"] < 0.2 < fits.loc[("fear", "threshold"), "x_max"]


def test_the_bayesian_fit_gives_one_participant_an_interval():
    obs = Observer(LABELS, {"anger": Psychometric(0.5, 2.0, 0.02), "fear": 0.7, "happiness": 0.7, "neutral": 0.7})
    frame = obs.simulate(factorial_trials(["anger"], [0.1, 0.3, 0.5, 0.7, 1.0], neutral=False, repetitions=30), 1,
                         seed=0)
    fits = psychometric_fits(frame).set_index("parameter")
    row = fits.loc["threshold"]
    assert row["estimable"] and row["ci_low"] < row["estimate"] < row["ci_high"]
    assert row["ci_low"] <= 0.5 <= row["ci_high"] and row["n_boot"] == 0
    assert "credible" in row["ci_method"] and "Schütt" in row["method"]


def test_curves_cover_the_tested_range_only():
    obs = Observer(LABELS, {"anger": Psychometric(0.5, 2.0, 0.02), "fear": 0.7, "happiness": 0.7, "neutral": 0.7})
    frame = obs.simulate(factorial_trials(["anger"], [0.2, 0.5, 0.9], neutral=False, repetitions=5), 20, seed=0)
    curve = psychometric_curve(psychometric_fits(frame))
    assert curve.intensity.min() == pytest.approx(0.2) and curve.intensity.max() == pytest.approx(0.9)


def test_bad_method_and_lapse_range_are_errors():
    obs = Observer(LABELS, {e: 0.7 for e in LABELS})
    frame = obs.simulate(factorial_trials(["anger"], [0.2, 0.5, 1.0], neutral=False), 3, seed=0)
    with pytest.raises(AnalysisError, match="psychometric method.*valid values: bayes, ml-bootstrap"):
        psychometric_fits(frame, method="mle")
    with pytest.raises(AnalysisError, match="max_lapse"):
        psychometric_fits(frame, max_lapse=0.9)  # with 1/k = 0.25 the curve could not rise
    from analysis.run import AnalysisConfig

    with pytest.raises(AnalysisError, match="unknown psychometric_method 'mle'; valid values: bayes, ml-bootstrap"):
        AnalysisConfig(psychometric_method="mle")


@pytest.mark.parametrize("function", ["logistic", "weibull"])
def test_credible_intervals_cover_threshold_and_slope(function):
    """A curve the design brackets: the Bayesian fit identifies it and its 95 % credible intervals cover the
    truth at about their level over 40 simulated studies (participants alike: the pooled binomial model holds)."""
    truth = Psychometric(0.45, 2.0, 0.03)
    obs = Observer(LABELS, {"anger": truth, "fear": 0.7, "happiness": 0.7, "neutral": 0.7}, function=function)
    tr = factorial_trials(["anger"], [0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0], neutral=False, repetitions=6)
    covered = {"threshold": 0, "slope": 0}
    for r in range(REPS):
        fit = psychometric_fits(obs.simulate(tr, 20, seed=2000 + r), function=function)
        fit = fit[fit.emotion == "anger"].set_index("parameter")
        for p in covered:
            row = fit.loc[p]
            covered[p] += row["identified"] == "yes" and row["ci_low"] <= getattr(truth, p) <= row["ci_high"]
    assert min(covered.values()) >= MIN_COVERED, covered
