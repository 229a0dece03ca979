"""Factor effects on recognition (skin tint, recipe set, view, identity...): logistic models with participant
(and stimulus) effects, each effect with an interval.

The model of a correct label on a face (scored test rows)::

    logit P(correct) = cell(emotion x intensity) + sum_f beta_f[level of f] (+ interactions)

``cell`` is one intercept per emotion and intensity level (nuisance: recognition differs by emotion and
intensity, and the factors are crossed with them); each factor is treatment-coded against its reference
level (given, else the first in sorted order: the empty tint ``""`` comes first; a numeric factor such as
``factor.rise_ms`` sorts in numeric order with its empty cells, the static faces, last; ``factor.motion``'s
reference is ``static``), so ``estimate`` is the
log odds ratio of a level against the reference and ``odds_ratio`` its exponential. Methods
(:data:`METHODS`, by name):

``gee`` (default)
    Logistic GEE with an independence working correlation and the robust (sandwich) covariance clustered
    on participant (Liang & Zeger 1986): a population-averaged effect whose interval allows for the
    participants' answers being correlated. Fitted as a binomial GLM on counts aggregated per participant
    and covariate pattern with statsmodels' cluster-robust covariance (no small-sample correction), which
    gives the same estimates and standard errors as ``statsmodels`` ``GEE`` on the trial rows (the tests
    check this) from one row per participant and pattern. Wald intervals and tests.
``bayes-mixed``
    statsmodels ``BinomialBayesMixedGLM`` with crossed random intercepts for participants and stimuli,
    fitted by variational Bayes (``fit_vb``): a subject-specific (conditional) effect. Intervals are
    posterior mean -/+ z * posterior SD (approximate); the random-effect SDs are reported too. Slower:
    it works on the trial rows.

Per factor, a joint Wald test of all its levels (``kind == "joint test"``) says whether it matters at all.

Cells (or factor levels) whose answers are all correct or all wrong carry no information about the other
effects (their own coefficient runs to infinity): they are left out before the fit and said so (a level left
out this way is reported as not estimable). A level confounded with emotion x intensity or with an earlier
factor (e.g. the recipe set of neutral faces, or an identity that always comes with one tint) cannot be
separated from it: it is reported as not estimable and left out of the model. An empty factor cell is the level
``""``.

Liang, K.-Y., & Zeger, S. L. (1986). Longitudinal data analysis using generalized linear models.
*Biometrika*, 73(1), 13-22.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy import sparse, stats
from scipy.special import expit

from .._stats import choose
from ..errors import AnalysisError
from ..results import join_notes, not_estimable
from ..trials import Trials, numeric_column, prepare_trials, require_columns

__all__ = ["factor_effects", "METHODS", "DEFAULT_FACTORS"]

#: The model families, by name.
METHODS = {
    "gee": "logistic GEE, independence working correlation, sandwich covariance clustered on participant",
    "bayes-mixed": "logistic mixed model, crossed random intercepts for participant and stimulus, "
                   "variational Bayes (statsmodels BinomialBayesMixedGLM)",
}

#: The factors modelled by default, when the table has them with two or more levels.
DEFAULT_FACTORS = ("factor.skin", "factor.tints", "factor.recipes", "factor.view", "factor.identity",
                   "factor.motion", "factor.rise_ms")

_COLUMNS = ["term", "level", "reference", "kind", "estimate", "se", "ci_low", "ci_high", "odds_ratio",
            "or_ci_low", "or_ci_high", "statistic", "df", "p", "n", "n_participants", "method", "estimable", "note"]


def _row(**kw) -> dict:
    row = {c: np.nan for c in _COLUMNS}
    row.update(term=None, level=None, reference=None, kind="contrast", n=0, n_participants=0, method="",
               estimable=False, note="")
    row.update(kw)
    return row


def _table(rows: Sequence[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=_COLUMNS)


def _resolve(frame: pd.DataFrame, name: str) -> str:
    if name in frame.columns:
        return name
    if f"factor.{name}" in frame.columns:
        return f"factor.{name}"
    require_columns(frame, [name], "factor_effects")
    return name


def _level_codes(values: pd.Series) -> tuple[np.ndarray, list[str]]:
    """Per row the index of its level in the sorted list of the column's levels as text (numbers and
    booleans too); and that list. An empty cell is the level ``""`` (a CSV cannot tell an empty text, such as
    the tint of an untinted face, from a missing value). Text levels sort as text, ``""`` first; a column of
    numbers (a timeline factor such as ``factor.rise_ms``) sorts in numeric order, ``200`` before ``1000``,
    each level written ``%g``-style, and its empty cells (the static faces of a dynamic design) come last."""
    numeric = _numeric_levels(values)
    if numeric is not None:
        finite = np.isfinite(numeric)
        levels = np.unique(numeric[finite])
        text = [f"{v:g}" for v in levels]
        codes = np.searchsorted(levels, np.where(finite, numeric, levels[0] if len(levels) else 0.0))
        if (~finite).any():
            text.append("")
            codes = np.where(finite, codes, len(text) - 1)
        return codes.astype(np.int64), text
    codes, uniques = pd.factorize(values, use_na_sentinel=True)
    text = [str(u) for u in uniques]
    if (codes < 0).any():
        if "" not in text:
            text.append("")
        codes = np.where(codes < 0, text.index(""), codes)
    order = sorted(range(len(text)), key=lambda i: text[i])
    remap = np.empty(len(text), dtype=np.int64)
    remap[order] = np.arange(len(text))
    return np.where(codes >= 0, remap[np.clip(codes, 0, None)] if len(text) else -1, -1), [text[i] for i in order]


def _numeric_levels(values: pd.Series) -> "np.ndarray | None":
    """The column as float (NaN where empty) when every non-empty cell is a number (not a boolean), else None."""
    if pd.api.types.is_bool_dtype(values.dtype):
        return None
    if pd.api.types.is_numeric_dtype(values.dtype):
        return values.to_numpy(dtype=float, na_value=np.nan)
    present = values.dropna()
    # an object column of Python numbers (a trial list built by hand); text that looks like a number stays text
    if not len(present) or not all(isinstance(v, (int, float, np.number)) and not isinstance(v, (bool, np.bool_))
                                   for v in present):
        return None
    return pd.to_numeric(values, errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def factor_effects(trials: "pd.DataFrame | Trials", *, factors: "Sequence[str] | None" = None,
                   interactions: "Sequence[tuple[str, str]]" = (), reference: "Mapping[str, str] | None" = None,
                   method: str = "gee", labels: "Sequence[str] | None" = None, alpha: float = 0.05) -> pd.DataFrame:
    """Effects of stimulus factors on recognition, adjusted for emotion and intensity (see the module docstring).

    Parameters
    ----------
    trials : DataFrame or Trials
        The tidy trial table (after exclusions), or the :class:`~analysis.trials.Trials` made from it.
    factors : sequence of str, optional
        Factor columns (``"factor.tints"`` or just ``"tints"``); default: those of :data:`DEFAULT_FACTORS`
        with two or more levels among the scored trials.
    interactions : sequence of (str, str)
        Pairs of factors whose interaction is modelled too (a factor named only here is added to ``factors``).
    reference : mapping of str to str, optional
        Factor -> its reference level; default: the first level in sorted order.
    method : str
        A name of :data:`METHODS`: ``"gee"`` or ``"bayes-mixed"`` (case-insensitive).
    labels : sequence of str, optional
        The response labels offered (default: those of the table).
    alpha : float
        The intervals are ``1 - alpha`` intervals.

    Returns
    -------
    DataFrame
        One row per factor level other than the reference (``kind == "contrast"``), per interaction level
        pair, per random effect (``"random effect sd"``, bayes-mixed) and per factor (``"joint test"``), with
        columns ``term, level, reference, kind, estimate (log odds ratio), se, ci_low, ci_high, odds_ratio,
        or_ci_low, or_ci_high, statistic (z, or chi-square of a joint test), df, p, n, n_participants, method,
        estimable, note``. A level that cannot be estimated (one level only, every answer alike, confounded)
        is a row with ``estimable`` False and the reason in its note.

    Raises
    ------
    AnalysisError
        An unknown method, a factor column the table lacks, a reference level the factor does not have, or a
        table :func:`~analysis.trials.prepare_trials` cannot read.
    """
    method = choose("effects method", method, tuple(METHODS))
    t = prepare_trials(trials, labels=labels)
    reference = {(_resolve(t.frame, k)): str(v) for k, v in (reference or {}).items()}
    if factors is None:
        candidates, factors = _default_factors(t)
        if not factors:
            return _table([_row(method=method, note=not_estimable(
                f"no factor with two or more levels among {', '.join(candidates) or 'the default factors'} "
                f"({', '.join(DEFAULT_FACTORS)})"))])
    factors, pairs = _terms(t.frame, factors, interactions)
    correct = (t.response == t.intended).astype(float)
    levels = _fitted_levels(t, factors, reference, correct, method)
    active = [f for f in factors if len(levels.fitted[f]) >= 2]
    if not active or not levels.keep.any():
        return _table(levels.rows or [_row(method=method, note=not_estimable("no factor left to estimate"))])

    idx = np.flatnonzero(levels.keep)
    y, part, stim = correct[idx], t.participant[idx], t.stimulus[idx]
    design = _design(levels, idx, active, [(a, b) for a, b in pairs if a in active and b in active])
    common = {"n": len(idx), "n_participants": int(len(np.unique(part))), "method": METHODS[method]}
    design, confounded = _without_confounded(design)
    rows = levels.rows + [_row(term=term, level=level, reference=ref, **common, note=not_estimable(
        f"{term} = {level!r} is confounded with emotion x intensity or an earlier factor (its design column "
        "is a combination of theirs): left out of the model")) for term, level, ref, _ in confounded]
    notes = list(levels.notes)
    if confounded:
        notes.append(f"{len(confounded)} confounded level(s) left out of the model: see their rows")
        if not design.names:
            return _table(rows)

    fit = _fitter(method, design, y, part, stim, t.n_participants)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            params, cov, extra = fit()
        except (np.linalg.LinAlgError, ValueError) as exc:
            return _table(rows + [_row(term=", ".join(active), **common,
                                       note=not_estimable(f"the fit failed: {exc}"))])
    fit_notes = [f"{w.category.__name__}: {w.message}" for w in caught]
    result = _Fit(params, cov, extra, separation=any("separation" in n.lower() for n in fit_notes),
                  z=stats.norm.ppf(1 - alpha / 2), note=join_notes(*notes, *fit_notes), common=common)
    return _table(rows + _contrast_rows(design, result, method) + _joint_test_rows(design, result)
                  + _random_effect_rows(result))


# ------------------------------------------------------------------------------------------------ the terms
def _default_factors(t: Trials) -> tuple[list[str], list[str]]:
    """The columns of :data:`DEFAULT_FACTORS` the table has, and those of them with two or more levels among
    the scored trials."""
    candidates = [c for c in DEFAULT_FACTORS if c in t.frame.columns]
    return candidates, [c for c in candidates if len(np.unique(_level_codes(t.frame.loc[t.scored, c])[0])) >= 2]


def _terms(frame: pd.DataFrame, factors: Sequence[str], interactions: "Sequence[tuple[str, str]]"):
    """``(factors, pairs)`` as column names; a factor named only in an interaction is added to the factors."""
    factors = [_resolve(frame, f) for f in factors]
    pairs = [(_resolve(frame, a), _resolve(frame, b)) for a, b in interactions]
    for a, b in pairs:
        for f in (a, b):
            if f not in factors:
                factors.append(f)
    return factors, pairs


# ------------------------------------------------------------------------------------------------ the rows fitted
@dataclass
class _Levels:
    """The scored rows that enter the fit, and the levels fitted per factor."""

    keep: np.ndarray  # per row of the trials, whether it enters the fit
    cell: np.ndarray  # per row, its emotion x intensity cell
    codes: dict[str, np.ndarray]  # per factor, each row's index into ``levels[f]``
    levels: dict[str, list[str]]  # per factor, every level (as text, sorted)
    fitted: dict[str, list[str]]  # per factor, the levels fitted, the reference first (empty: none)
    rows: list[dict]  # the levels that cannot be fitted, as output rows
    notes: list[str]  # what was left out, for the notes of the fitted rows


def _cells(t: Trials) -> np.ndarray:
    """Per row, the index of its emotion x intensity cell (emotion only without ``factor.intensity``)."""
    if "factor.intensity" in t.frame.columns:
        x = numeric_column(t.frame, "factor.intensity", "factor_effects")
        cell_key = pd.DataFrame({"e": t.intended, "x": np.nan_to_num(x, nan=-1.0)})
    else:
        cell_key = pd.DataFrame({"e": t.intended, "x": 0.0})
    return cell_key.groupby(["e", "x"], sort=True).ngroup().to_numpy()


def _without_constant_cells(cell: np.ndarray, y: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, int]:
    """``keep`` less the rows of cells whose answers are all correct or all wrong (their coefficient is
    infinite), and how many cells that left out."""
    dropped = 0
    for _ in range(3):
        c_n = np.bincount(cell[keep], minlength=cell.max() + 1)
        c_k = np.bincount(cell[keep], weights=y[keep], minlength=cell.max() + 1)
        const = (c_n > 0) & ((c_k == 0) | (c_k == c_n))
        bad = keep & const[cell]
        if bad.any():
            dropped += int(const.sum())
            keep &= ~bad
    return keep, dropped


def _fitted_levels(t: Trials, factors: Sequence[str], reference: Mapping[str, str], y: np.ndarray,
                   method: str) -> _Levels:
    """The scored rows left once the constant cells, then the constant factor levels, are left out; each
    factor's reference (given, else its first level left) and the levels fitted against it."""
    codes: dict[str, np.ndarray] = {}
    levels: dict[str, list[str]] = {}
    for f in factors:
        codes[f], levels[f] = _level_codes(t.frame[f])
    cell = _cells(t)
    keep, dropped_cells = _without_constant_cells(cell, y, t.scored.copy())
    notes = [f"{dropped_cells} emotion x intensity cell(s) with every answer correct (or every answer wrong) "
             "left out: they carry no information on the factors"] if dropped_cells else []
    rows: list[dict] = []
    fitted: dict[str, list[str]] = {}
    for f in factors:
        present = [levels[f][c] for c in np.unique(codes[f][keep])]
        # the still is what a dynamic advantage is measured against
        first = "static" if f == "factor.motion" and "static" in present else (present[0] if present else None)
        ref = reference.get(f, first)
        if ref is not None and ref not in present:
            raise AnalysisError(f"reference level {ref!r} of {f} is not among its levels "
                                f"({', '.join(map(repr, present))})", column=f)
        others = [lev for lev in present if lev != ref]
        if not others:
            rows.append(_row(term=f, reference=ref, method=method,
                             note=not_estimable(f"{f} has one level only ({ref!r}) among the scored trials")))
        for lev in list(others):
            m = keep & (codes[f] == levels[f].index(lev))
            s = y[m].sum()
            if s == 0 or s == m.sum():
                rows.append(_row(term=f, level=lev, reference=ref, n=int(m.sum()), method=method,
                                 note=not_estimable(f"every answer at {f} = {lev!r} is "
                                                    f"{'correct' if s else 'wrong'} (infinite log odds)")))
                keep &= ~m
                others.remove(lev)
        fitted[f] = [ref] + others if ref is not None else []
    return _Levels(keep, cell, codes, levels, fitted, rows, notes)


# ------------------------------------------------------------------------------------------------ the design
@dataclass
class _Design:
    """The model's design over the covariate patterns (cell x factor levels) of the rows fitted."""

    X: np.ndarray  # one row per pattern: intercept, cell dummies, then the factors' and interactions' dummies
    pattern: np.ndarray  # per row fitted, its pattern
    names: list[tuple[str, str, str, str]]  # (term, level, reference, kind) of each column after the cells'
    n_nuisance: int  # the intercept and cell columns


def _design(levels: _Levels, idx: np.ndarray, active: Sequence[str],
            pairs: "Sequence[tuple[str, str]]") -> _Design:
    """The design of the rows ``idx`` with the ``active`` factors (two or more levels fitted) and the
    interactions of ``pairs`` (both factors active), treatment-coded against each reference."""
    fitted = levels.fitted
    cell_k, cells = pd.factorize(levels.cell[idx], sort=True)
    codes = {}
    for f in active:  # each row's level as an index into the levels fitted (the reference 0)
        lut = np.full(len(levels.levels[f]), -1, dtype=np.int64)
        for j, lev in enumerate(fitted[f]):
            lut[levels.levels[f].index(lev)] = j
        codes[f] = lut[levels.codes[f][idx]]
    names = [(f, lev, fitted[f][0], "contrast") for f in active for lev in fitted[f][1:]]
    names += [(f"{a}:{b}", f"{la}:{lb}", f"{fitted[a][0]}:{fitted[b][0]}", "contrast")
              for a, b in pairs for la in fitted[a][1:] for lb in fitted[b][1:]]
    # covariate patterns (cell x factor levels): the GEE works on their counts per participant
    dims = [len(cells)] + [len(fitted[f]) for f in active]
    pattern, _ = pd.factorize(np.ravel_multi_index([cell_k] + [codes[f] for f in active], dims))
    first = np.zeros(int(pattern.max()) + 1, dtype=np.int64)
    first[pattern[::-1]] = np.arange(len(pattern))[::-1]
    X = _dummies(cell_k[first], len(cells), {f: codes[f][first] for f in active}, active, pairs, fitted)
    return _Design(X, pattern, names, len(cells))


def _dummies(cell: np.ndarray, n_cells: int, codes: Mapping[str, np.ndarray], active: Sequence[str],
             pairs: "Sequence[tuple[str, str]]", fitted: Mapping[str, list[str]]) -> np.ndarray:
    """The design columns: an intercept, a dummy per cell but the first, per factor level but the reference,
    and per interaction level pair."""
    cols = [np.ones(len(cell))]
    for c in range(1, n_cells):
        cols.append((cell == c).astype(float))
    for f in active:
        for j in range(1, len(fitted[f])):
            cols.append((codes[f] == j).astype(float))
    for a, b in pairs:
        for i in range(1, len(fitted[a])):
            for j in range(1, len(fitted[b])):
                cols.append(((codes[a] == i) & (codes[b] == j)).astype(float))
    return np.column_stack(cols)


def _without_confounded(design: _Design) -> tuple[_Design, list[tuple[str, str, str, str]]]:
    """The design less its confounded columns, and their names. A level confounded with emotion x intensity
    or with an earlier term (its column lies in the span of the columns before it: a zero on the diagonal of R
    in X = QR) cannot be estimated."""
    X, n_nuis = design.X, design.n_nuisance
    r_diag = np.abs(np.diag(np.linalg.qr(X, mode="r")))
    aliased = [j for j in range(n_nuis, X.shape[1]) if r_diag[j] <= 1e-9 * max(np.linalg.norm(X[:, j]), 1.0)]
    if not aliased:
        return design, []
    keep_cols = [j for j in range(X.shape[1]) if j not in aliased]
    names = [n for j, n in enumerate(design.names) if j + n_nuis not in aliased]
    return (replace(design, X=X[:, keep_cols], names=names),
            [design.names[j - n_nuis] for j in aliased])


# ------------------------------------------------------------------------------------------------ the fit
def _fitter(method: str, design: _Design, y: np.ndarray, part: np.ndarray, stim: np.ndarray,
            n_participants: int):
    """The fit of ``method`` on the rows fitted, as a function of no argument returning ``(params, cov,
    extra)`` (``extra``: random effect -> (mean, sd) of its log SD)."""
    if method == "gee":
        G = design.X.shape[0]
        key = part * G + design.pattern
        succ = np.bincount(key, weights=y, minlength=n_participants * G).reshape(n_participants, G)
        tot = np.bincount(key, minlength=n_participants * G).reshape(n_participants, G).astype(float)
        return lambda: _fit_gee(succ, tot, design.X)
    X = design.X[design.pattern]
    return lambda: _fit_mixed(y, X, part, stim)


@dataclass
class _Fit:
    """A fitted model and what every row of it shares."""

    params: np.ndarray
    cov: np.ndarray
    extra: dict  # random effect -> (mean, sd) of its log SD
    separation: bool  # the fit warned of perfect separation
    z: float  # the normal quantile of the intervals
    note: str  # what was left out and what the fit warned of
    common: dict  # n, n_participants, method

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))


def _contrast_rows(design: _Design, fit: _Fit, method: str) -> list[dict]:
    """A row per column of a factor level or interaction level pair: the log odds ratio with its interval."""
    rows, z, se = [], fit.z, fit.se
    for j, (term, level, ref, kind) in enumerate(design.names):
        col = design.n_nuisance + j
        b, s = float(fit.params[col]), float(se[col])
        zz = b / s if s > 0 else np.nan
        p = float(2 * stats.norm.sf(abs(zz))) if method == "gee" and np.isfinite(zz) else np.nan
        note = join_notes("df: not applicable (Wald z)", fit.note) if method == "gee" else join_notes(
            "df and p: not applicable (posterior interval from variational Bayes; statistic = mean / sd)", fit.note)
        rows.append(_row(term=term, level=level, reference=ref, kind=kind, estimate=b, se=s,
                         ci_low=b - z * s, ci_high=b + z * s, odds_ratio=np.exp(b), or_ci_low=np.exp(b - z * s),
                         or_ci_high=np.exp(b + z * s), statistic=zz, df=np.nan, p=p, **fit.common,
                         estimable=not fit.separation,
                         note=join_notes(not_estimable("perfect separation in the fit") if fit.separation else "",
                                         note)))
    return rows


def _joint_test_rows(design: _Design, fit: _Fit) -> list[dict]:
    """A row per term: the Wald chi-square test that every one of its levels equals the reference."""
    rows = []
    for term in dict.fromkeys(n[0] for n in design.names):
        cols = [design.n_nuisance + j for j, n in enumerate(design.names) if n[0] == term]
        b = fit.params[cols]
        v = fit.cov[np.ix_(cols, cols)]
        try:
            chi2 = float(b @ np.linalg.solve(v, b))
            pval = float(stats.chi2.sf(chi2, len(cols)))
            ok = np.isfinite(chi2)
        except np.linalg.LinAlgError:
            chi2, pval, ok = np.nan, np.nan, False
        rows.append(_row(term=term, kind="joint test", statistic=chi2, df=float(len(cols)), p=pval, **fit.common,
                         estimable=ok and not fit.separation,
                         note=join_notes("" if ok else not_estimable("singular covariance of the term"),
                                         f"Wald chi-square test that every level of {term} equals the "
                                         "reference; estimate and interval: not applicable", fit.note)))
    return rows


def _random_effect_rows(fit: _Fit) -> list[dict]:
    """A row per random effect (bayes-mixed): the SD of its intercepts with its interval."""
    z = fit.z
    return [_row(term=name, kind="random effect sd", estimate=float(np.exp(mean)),
                 ci_low=float(np.exp(mean - z * sd)), ci_high=float(np.exp(mean + z * sd)), **fit.common,
                 estimable=True, note=join_notes("the SD of the random intercepts (logit scale); "
                                                 "odds ratios, se and p: not applicable", fit.note))
            for name, (mean, sd) in fit.extra.items()]


def _fit_gee(succ: np.ndarray, tot: np.ndarray, X: np.ndarray):
    """Logistic GEE, independence working correlation, from counts ``(participants, patterns)`` and the
    patterns' design ``X``: the estimates are the binomial GLM's (statsmodels) on the pattern totals, the
    covariance the sandwich clustered on participant, bread (X' W X)^-1 and meat sum_i U_i U_i' with U_i the
    participant's score (Liang & Zeger 1986; no small-sample correction, as statsmodels' GEE)."""
    import statsmodels.api as sm  # heavy to import: loaded when a model is fitted

    s, n = succ.sum(0), tot.sum(0)
    res = sm.GLM(np.column_stack([s, n - s]), X, family=sm.families.Binomial()).fit()
    beta = np.asarray(res.params)
    p = expit(X @ beta)
    scores = (succ - tot * p) @ X
    bread = np.linalg.inv(X.T @ ((n * p * (1 - p))[:, None] * X))
    return beta, bread @ (scores.T @ scores) @ bread, {}


def _fit_mixed(y: np.ndarray, X: np.ndarray, part: np.ndarray, stim: np.ndarray):
    """Bayesian logistic mixed model of the trial rows (design ``X``) with crossed random intercepts for the
    participants and the stimuli, fitted by variational Bayes: the posterior means, their covariance
    (diagonal) and each random effect's posterior (mean, sd) of its log SD."""
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM  # heavy: loaded when fitted

    p_codes, _ = pd.factorize(part)
    s_codes, _ = pd.factorize(stim)
    n = len(y)
    P, S = p_codes.max() + 1, s_codes.max() + 1
    rows = np.r_[np.arange(n), np.arange(n)]
    cols = np.r_[p_codes, P + s_codes]
    vc = sparse.csr_matrix((np.ones(2 * n), (rows, cols)), shape=(n, P + S))
    ident = np.r_[np.zeros(P, dtype=int), np.ones(S, dtype=int)]
    model = BinomialBayesMixedGLM(y, X, vc, ident, vcp_p=1.0, fe_p=2.0)
    res = model.fit_vb(fit_method="L-BFGS-B")
    cov = np.diag(np.asarray(res.fe_sd) ** 2)
    extra = {"participant": (float(res.vcp_mean[0]), float(res.vcp_sd[0])),
             "stimulus": (float(res.vcp_mean[1]), float(res.vcp_sd[1]))}
    return np.asarray(res.fe_mean), cov, extra
