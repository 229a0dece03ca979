"""Scores on small tables worked by hand: hit rates, confusion, Wagner's Hu, d' and c, kappas, ratings, the
per-stimulus table. Each expected value is computed here from the formula, independently of the code."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.special import ndtri
from statsmodels.stats.inter_rater import cohens_kappa as sm_cohens_kappa
from statsmodels.stats.inter_rater import fleiss_kappa as sm_fleiss_kappa
from statsmodels.stats.proportion import proportion_confint

from analysis.scores import (cohen_kappa, cohen_kappa_participants, confusion_matrix, confusion_wide, fleiss_kappa,
                             hit_rates, rating_means, signal_detection, stimulus_table, unbiased_hit_rate_tests,
                             unbiased_hit_rates)
from analysis.simulate import Observer, Psychometric, Rating, factorial_trials
from analysis.scores.agreement import fleiss_from_table, kappa_from_confusion
from analysis.scores.unbiased import unbiased_hit_rate

LABELS = ["anger", "fear", "happiness"]


def table_from_counts(counts: dict, participants=("p1",), labels=LABELS) -> pd.DataFrame:
    """Trial rows with ``counts[(participant, shown, chosen)]`` faces (one stimulus per emotion)."""
    rows = []
    for (p, shown, chosen), n in counts.items():
        for _ in range(n):
            rows.append({"participant": p, "stimulus_id": f"s-{shown}", "phase": "test", "correct_label": shown,
                         "response_label": chosen, "button_order": "|".join(labels),
                         "factor.expression": shown, "factor.intensity": 1.0})
    return pd.DataFrame(rows)


# one participant's matrix (rows shown, columns chosen), anger / fear / happiness
A1 = np.array([[8, 2, 0], [3, 6, 1], [0, 1, 9]])
A2 = np.array([[5, 5, 0], [1, 9, 0], [2, 0, 8]])


def counts_of(matrix, p):
    return {(p, LABELS[i], LABELS[j]): int(matrix[i, j]) for i in range(3) for j in range(3) if matrix[i, j]}


@pytest.fixture(scope="module")
def two():
    return table_from_counts({**counts_of(A1, "p1"), **counts_of(A2, "p2")})


def hu_by_hand(a):
    a = np.asarray(a, float)
    return np.array([a[i, i] ** 2 / (a[i].sum() * a[:, i].sum()) for i in range(len(a))])


def test_hit_rates_and_wilson_intervals(two):
    out = hit_rates(two).set_index("emotion")
    pooled = A1 + A2
    for i, e in enumerate(LABELS):
        n, h = pooled[i].sum(), pooled[i, i]
        lo, hi = proportion_confint(h, n, alpha=0.05, method="wilson")
        assert out.loc[e, "n"] == n and out.loc[e, "hits"] == h
        assert out.loc[e, "estimate"] == pytest.approx(h / n)
        assert (out.loc[e, "ci_low"], out.loc[e, "ci_high"]) == pytest.approx((lo, hi))
    assert out.loc["(all)", "estimate"] == pytest.approx(np.trace(pooled) / pooled.sum())
    assert (out["k"] == 3).all() and np.allclose(out["chance"], 1 / 3)


def test_hit_rates_by_a_column_split_the_counts(two):
    two = two.assign(half=np.where(np.arange(len(two)) % 2 == 0, "a", "b"))
    out = hit_rates(two, by="half")
    total = out[out.emotion != "(all)"].groupby("emotion")["hits"].sum()
    assert total.to_dict() == {e: int((A1 + A2)[i, i]) for i, e in enumerate(LABELS)}
    assert set(out["half"]) == {"a", "b"}


def test_confusion_counts_and_row_proportions(two):
    out = confusion_matrix(two)
    wide = confusion_wide(out)
    assert wide.to_numpy().tolist() == (A1 + A2).tolist()
    assert list(wide.index) == LABELS and list(wide.columns) == LABELS
    prop = confusion_wide(out, "proportion").to_numpy()
    assert np.allclose(prop.sum(1), 1)
    assert np.allclose(prop, (A1 + A2) / (A1 + A2).sum(1, keepdims=True))


def test_unbiased_hit_rate_formula():
    hu, pc = unbiased_hit_rate(A1)
    assert np.allclose(hu, hu_by_hand(A1))
    n = A1.sum()
    assert np.allclose(pc, A1.sum(1) / n * A1.sum(0) / n)
    # a label never chosen: Hu 0; an emotion never shown: undefined
    a = np.array([[5, 0, 0], [5, 0, 0], [0, 0, 0]])
    hu, pc = unbiased_hit_rate(a)
    assert hu[1] == 0 and np.isnan(hu[2]) and np.isnan(pc[2])
    # vectorised over leading dimensions
    hu2, _ = unbiased_hit_rate(np.stack([A1, A2]))
    assert np.allclose(hu2, [hu_by_hand(A1), hu_by_hand(A2)])


def test_unbiased_hit_rates_participant_mean_and_pooled_are_labelled(two):
    out = unbiased_hit_rates(two, n_boot=200)
    mean = out[out.level == "participant mean"].set_index("emotion")["estimate"]
    pooled = out[out.level == "pooled"].set_index("emotion")["estimate"]
    assert np.allclose(mean[LABELS], (hu_by_hand(A1) + hu_by_hand(A2)) / 2)
    assert np.allclose(pooled[LABELS], hu_by_hand(A1 + A2))
    assert set(out["method"]) == {"Wagner (1993) Hu, mean of the participants' own Hu",
                                  "Wagner (1993) Hu of the pooled confusion matrix"}
    assert (out["ci_low"] <= out["estimate"] + 1e-12).all() and (out["estimate"] <= out["ci_high"] + 1e-12).all()


def test_hu_test_matches_a_paired_t_test_and_holm():
    rng = np.random.default_rng(4)
    counts = {}
    mats = []
    for p in range(8):
        m = rng.integers(0, 4, (3, 3)) + np.diag(rng.integers(3, 9, 3))
        mats.append(m)
        counts.update(counts_of(m, f"p{p}"))
    frame = table_from_counts(counts)
    out = unbiased_hit_rate_tests(frame, alternative="two-sided").set_index("emotion")
    hu, pc = unbiased_hit_rate(np.stack(mats))
    ps = []
    for i, e in enumerate(LABELS):
        res = stats.ttest_rel(np.arcsin(np.sqrt(hu[:, i])), np.arcsin(np.sqrt(pc[:, i])))
        assert out.loc[e, "statistic"] == pytest.approx(res.statistic)
        assert out.loc[e, "p"] == pytest.approx(res.pvalue)
        ps.append(res.pvalue)
    order = np.argsort(ps)
    holm = np.minimum(1, np.maximum.accumulate([(3 - r) * ps[j] for r, j in enumerate(order)]))
    assert np.allclose(out["p_holm"].to_numpy()[order], holm)
    wil = unbiased_hit_rate_tests(frame, test="wilcoxon").set_index("emotion")
    d = np.arcsin(np.sqrt(hu[:, 0])) - np.arcsin(np.sqrt(pc[:, 0]))
    assert wil.loc["anger", "p"] == pytest.approx(stats.wilcoxon(d[d != 0], alternative="greater").pvalue)


def test_dprime_and_criterion_log_linear(two):
    out = signal_detection(two, n_boot=100)
    pooled = A1 + A2
    for i, e in enumerate(LABELS):
        hits, n_s = pooled[i, i], pooled[i].sum()
        fa, n_n = pooled[:, i].sum() - hits, pooled.sum() - n_s
        zh, zf = ndtri((hits + 0.5) / (n_s + 1)), ndtri((fa + 0.5) / (n_n + 1))
        row = out[(out.emotion == e) & (out.level == "pooled")].set_index("measure")
        assert row.loc["d_prime", "estimate"] == pytest.approx(zh - zf)
        assert row.loc["c", "estimate"] == pytest.approx(-(zh + zf) / 2)
        assert row.loc["d_prime", "false_alarms"] == fa and row.loc["d_prime", "n_noise"] == n_n


def test_cohen_kappa_per_participant_matches_statsmodels(two):
    per = cohen_kappa_participants(two).set_index("participant")
    for p, m in (("p1", A1), ("p2", A2)):
        assert per.loc[p, "kappa"] == pytest.approx(sm_cohens_kappa(m).kappa)
    out = cohen_kappa(two, n_boot=200).set_index("level")
    assert out.loc["pooled", "estimate"] == pytest.approx(sm_cohens_kappa(A1 + A2).kappa)
    assert out.loc["pooled", "se_asymptotic"] == pytest.approx(sm_cohens_kappa(A1 + A2).std_kappa)
    assert out.loc["participant mean", "estimate"] == pytest.approx(per["kappa"].mean())
    assert "vs the intended labels" in out["between"].iloc[0]


def test_fleiss_kappa_matches_statsmodels_when_balanced():
    rng = np.random.default_rng(2)
    table = rng.multinomial(6, [0.5, 0.3, 0.2], size=12).astype(float)
    assert fleiss_from_table(table) == pytest.approx(sm_fleiss_kappa(table, method="fleiss"))
    # the same table as trial rows: 6 participants each rating every stimulus once
    rows = []
    for s, counts in enumerate(table.astype(int)):
        answers = np.repeat(np.arange(3), counts)
        for p, a in enumerate(answers):
            rows.append({"participant": f"p{p}", "stimulus_id": f"s{s}", "phase": "test", "correct_label": None,
                         "response_label": LABELS[a], "button_order": "|".join(LABELS)})
    out = fleiss_kappa(pd.DataFrame(rows), n_boot=300)
    assert out["estimate"].iloc[0] == pytest.approx(sm_fleiss_kappa(table, method="fleiss"))
    assert "statsmodels" in out["method"].iloc[0]
    assert out["ci_low"].iloc[0] <= out["estimate"].iloc[0] <= out["ci_high"].iloc[0]


def test_fleiss_with_unequal_ratings_uses_each_stimulus_n():
    table = np.array([[3, 0, 0], [1, 1, 0], [0, 2, 2]], float)
    p_s = [(9 - 3) / 6, (2 - 2) / 2, (8 - 4) / 12]
    p_j = table.sum(0) / table.sum()
    expect = (np.mean(p_s) - (p_j ** 2).sum()) / (1 - (p_j ** 2).sum())
    assert fleiss_from_table(table) == pytest.approx(expect)


def test_perfect_observer_has_kappa_one_and_hu_one():
    labels = ["anger", "fear", "happiness", "neutral"]
    obs = Observer(labels, {e: 1.0 for e in labels})
    frame = obs.simulate(factorial_trials(labels[:3], [0.5, 1.0]), 5, seed=1)
    assert np.allclose(cohen_kappa(frame, n_boot=50)["estimate"], 1.0)
    assert np.allclose(cohen_kappa_participants(frame)["kappa"], 1.0)
    assert fleiss_kappa(frame, n_boot=50)["estimate"].iloc[0] == pytest.approx(1.0)
    assert np.allclose(unbiased_hit_rates(frame, n_boot=50)["estimate"], 1.0)
    assert np.allclose(hit_rates(frame)["estimate"], 1.0)
    # a perfect observer's differences from chance have no variance: the test says so, it does not guess
    tests = unbiased_hit_rate_tests(frame)
    assert not tests["estimable"].any() and tests["note"].str.contains("no variance").all()


def test_kappa_from_confusion_is_vectorised():
    k, po, pe = kappa_from_confusion(np.stack([A1, A2]))
    assert np.allclose(k, [sm_cohens_kappa(A1).kappa, sm_cohens_kappa(A2).kappa])


def test_rating_means_are_means_of_participant_means():
    frame = pd.DataFrame({
        "participant": ["a", "a", "a", "b", "b"], "stimulus_id": ["s1", "s2", "s3", "s1", "s2"],
        "phase": "test", "correct_label": ["anger"] * 5, "response_label": ["anger"] * 5,
        "button_order": "anger|fear", "rating.intensity": [10.0, 20.0, 30.0, 50.0, np.nan],
        "rating.intensity.start": 0.0, "factor.intensity": [0.5, 0.5, 1.0, 0.5, 0.5]})
    out = rating_means(frame).set_index("emotion")
    assert out.loc["anger", "estimate"] == pytest.approx((20 + 50) / 2)
    assert out.loc["anger", "mean_of_trials"] == pytest.approx(110 / 4)
    assert out.loc["anger", "n"] == 4 and out.loc["anger", "n_participants"] == 2
    sd = np.std([20, 50], ddof=1)
    q = stats.t.ppf(0.975, 1)
    assert out.loc["anger", "ci_low"] == pytest.approx(35 - q * sd / np.sqrt(2))
    assert list(rating_means(frame)["rating"]) == ["intensity"]  # the .start column is not a rating
    by_level = rating_means(frame, by=("emotion", "factor.intensity"))
    assert by_level.set_index("factor.intensity").loc[1.0, "estimate"] == 30
    assert "interval and sd not estimable" in by_level.set_index("factor.intensity").loc[1.0, "note"]


def test_stimulus_table_flags_and_hu_share():
    labels = ["anger", "fear", "happiness", "neutral"]
    obs = Observer(labels, {"anger": Psychometric(0.5, 2.0), "fear": Psychometric(0.3, 3.0), "happiness": 0.95,
                            "neutral": 0.8}, ratings={"intensity": Rating()})
    trials = factorial_trials(["anger", "fear", "happiness"], [0.2, 0.6, 1.0])
    frame = obs.simulate(trials, 30, seed=3)
    out = stimulus_table(frame, criterion=0.6)
    assert len(out) == len(trials) and set(out["stimulus_id"]) == set(trials["stimulus_id"])
    assert (out["flagged"] == (out["recognition"] < 0.6)).all()
    assert out.loc[out.flagged, "flag_reason"].str.contains("< criterion 0.6").all()
    # with equal presentations, the mean of the stimuli's Hu shares is the pooled Hu of their emotion
    pooled = unbiased_hit_rates(frame, n_boot=0)
    pooled = pooled[pooled.level == "pooled"].set_index("emotion")["estimate"]
    for e, rows in out.groupby("emotion"):
        assert rows["hu"].mean() == pytest.approx(pooled[e])
    assert "rating.intensity" in out.columns and "factor.intensity" in out.columns
    strict = stimulus_table(frame, criterion=0.0, require_above_chance=True)
    assert (strict["flagged"] == (strict["p_above_chance"] >= 0.05)).all()
    hu_flags = stimulus_table(frame, criterion=0.5, measure="hu")
    assert (hu_flags["flagged"] == (hu_flags["hu"] < 0.5)).all()


def test_stimulus_table_lists_manifest_stimuli_nobody_saw():
    frame = table_from_counts(counts_of(A1, "p1"))
    manifest = pd.DataFrame({"id": ["s-anger", "s-fear", "s-happiness", "s-unseen"],
                             "factor.expression": ["anger", "fear", "happiness", "fear"]})
    out = stimulus_table(frame, manifest=manifest).set_index("stimulus_id")
    assert out.loc["s-unseen", "n"] == 0 and not out.loc["s-unseen", "estimable"]
    assert "shown to nobody" in out.loc["s-unseen", "note"] and out.loc["s-unseen", "emotion"] == "fear"


# --------------------------------------------------------------------------- every label offered is accounted for
OFFERED = ["anger", "fear", "happiness", "surprise"]
# surprise is offered but never shown (chosen once for a fear face); happiness is shown but never chosen
UNSEEN = {("p1", "anger", "anger"): 6, ("p1", "anger", "fear"): 2, ("p1", "fear", "fear"): 5,
          ("p1", "fear", "anger"): 2, ("p1", "fear", "surprise"): 1, ("p1", "happiness", "anger"): 3,
          ("p1", "happiness", "fear"): 5, ("p2", "anger", "anger"): 7, ("p2", "anger", "fear"): 1,
          ("p2", "fear", "fear"): 6, ("p2", "fear", "anger"): 2, ("p2", "happiness", "anger"): 4,
          ("p2", "happiness", "fear"): 4}


@pytest.fixture(scope="module")
def unseen():
    return table_from_counts(UNSEEN, participants=("p1", "p2"), labels=OFFERED)


def test_a_label_never_shown_keeps_its_row(unseen):
    tables = {"hit_rates": hit_rates(unseen), "unbiased_hit_rates": unbiased_hit_rates(unseen, n_boot=50),
              "unbiased_hit_rate_tests": unbiased_hit_rate_tests(unseen),
              "signal_detection": signal_detection(unseen, n_boot=50)}
    for name, table in tables.items():
        emotions = [e for e in dict.fromkeys(table["emotion"]) if e != "(all)"]
        assert emotions == OFFERED, name  # every label offered, in label order
        rows = table[table.emotion == "surprise"]
        assert len(rows) and not rows["estimable"].any(), name
        assert rows["estimate"].isna().all() if "estimate" in rows else rows["p"].isna().all(), name
        assert rows["note"].str.startswith("not estimable: never shown: no face of surprise").all(), name
        assert rows["note"].str.contains("chosen 1 time").all(), name
    tests = tables["unbiased_hit_rate_tests"].set_index("emotion")
    assert np.isnan(tests.loc["surprise", "p_holm"])  # not part of the Holm family
    assert hit_rates(unseen).set_index("emotion").loc["surprise", "n"] == 0


def test_a_label_never_chosen_says_what_its_value_rests_on(unseen):
    hu = unbiased_hit_rates(unseen, n_boot=50).set_index(["emotion", "level"])
    pooled = hu.loc[("happiness", "pooled")]
    assert pooled["estimate"] == 0 and pooled["estimable"]
    assert "label happiness was never chosen: Hu = 0 by convention" in pooled["note"]
    assert "2 of 2 participant(s) never chose label happiness" in hu.loc[("happiness", "participant mean"), "note"]
    assert "never chosen" not in hu.loc[("anger", "pooled"), "note"]
    sd = signal_detection(unseen, n_boot=50)
    row = sd[(sd.emotion == "happiness") & (sd.measure == "d_prime") & (sd.level == "pooled")].iloc[0]
    n_signal, n_noise = 16, 32
    h, f = 0.5 / (n_signal + 1), 0.5 / (n_noise + 1)
    assert row["estimate"] == pytest.approx(ndtri(h) - ndtri(f))
    assert "0 hit(s) of 16 and 0 false alarm(s) of 32 (label happiness was never chosen)" in row["note"]
    assert f"rests on the log-linear correction (Hautus 1995): H = (hits + 0.5) / (n_signal + 1) = {h:.4g}" in \
        row["note"]
    mean = sd[(sd.emotion == "happiness") & (sd.measure == "d_prime") & (sd.level == "participant mean")].iloc[0]
    assert "2 of 2 participant(s) had a hit or false-alarm rate of 0 or 1" in mean["note"]
    anger = sd[(sd.emotion == "anger") & (sd.level == "pooled")].iloc[0]
    assert "correction" not in anger["note"]


def test_ratings_follow_the_label_order():
    labels = ["anger", "sadness", "happiness", "neutral"]
    obs = Observer(labels, {e: 0.7 for e in labels}, ratings={"intensity": Rating(20, 50, 8, 4)})
    frame = obs.simulate(factorial_trials(["anger", "sadness", "happiness"], [0.3, 0.7]), 5, seed=0)
    order = ["anger", "happiness", "sadness", "neutral"]  # the tables' label order: alphabetical, neutral last
    assert list(rating_means(frame)["emotion"]) == order
    assert list(dict.fromkeys(rating_means(frame, by=("emotion", "factor.intensity"))["emotion"])) == order
    assert [e for e in hit_rates(frame)["emotion"] if e != "(all)"] == order


def test_fleiss_kappa_offers_the_first_showings():
    # three participants see s-a twice, p1 and p3 answering anger then fear, p2 fear twice; the trial numbers
    # run backwards, so the first showing (lowest trial number) is the later row: fear for all three
    rows = []
    for p, answers in (("p1", ["anger", "fear"]), ("p2", ["fear", "fear"]), ("p3", ["anger", "fear"])):
        for trial, (stim, answer) in enumerate([("s-b", "happiness"), *[("s-a", a) for a in answers]]):
            rows.append({"participant": p, "stimulus_id": stim, "phase": "test", "correct_label": "anger",
                         "response_label": answer, "button_order": "|".join(LABELS), "trial": 10 - trial})
    out = fleiss_kappa(pd.DataFrame(rows), n_boot=20).set_index("showings")
    assert list(out.index) == ["every showing", "first showing"]
    every = np.array([[2, 4, 0], [0, 0, 3]])
    first = np.array([[0, 3, 0], [0, 0, 3]])  # by row order it would be [[2, 1, 0], ...]: another kappa
    assert fleiss_from_table(first) != pytest.approx(fleiss_from_table(np.array([[2, 1, 0], [0, 0, 3]])))
    assert out.loc["every showing", "estimate"] == pytest.approx(fleiss_from_table(every))
    assert out.loc["first showing", "estimate"] == pytest.approx(fleiss_from_table(first))
    assert out.loc["every showing", "n_ratings"] == 9 and out.loc["first showing", "n_ratings"] == 6
    assert "3 answered showing(s) repeat a stimulus" in out.loc["every showing", "note"]
    assert "a participant agreeing with themself raises kappa" in out.loc["every showing", "note"]
    assert "first answered showing of each stimulus only (3 repeat(s) left out)" in out.loc["first showing", "note"]
