#!/usr/bin/env python
"""Seconds per Bayesian psychometric fit: facsim's grid posterior against psignifit 4 on the same counts.

Usage::

    python bench/psychometric_fit.py [--repeats 5] [--json out.json]

The data sets are those of ``tests/test_analysis_psignifit.py`` (five intensities 0.2..1.0, 5 labels: a well
identified curve, few trials, a shallow weak expression, a threshold at the lowest level, a steep curve), each
fitted ``--repeats`` times by :func:`analysis.models.schutt2016.posterior_fit` and by ``psignifit.psignifit``
(logistic, ``5AFC``, ``eta`` fixed at 0, 95 % intervals, no messages), interleaved in one process so that both
meet the same machine. Reported: the median seconds per fit of each, over all fits, their ratio, and the largest
difference of the threshold's median and interval ends between the two. psignifit is in the ``bench`` and
``test`` extras (GPL-3; used here only to compare).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CASES = [(0.5, 3.0, 0.03, 300), (0.65, 2.0, 0.08, 20), (0.6, 0.8, 0.2, 60), (0.21, 1.0, 0.25, 60),
         (0.35, 4.0, 0.0, 100)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import numpy as np
    import psignifit

    from analysis.models.functions import psi
    from analysis.models.schutt2016 import posterior_fit

    x = np.array([0.2, 0.4, 0.6, 0.8, 1.0])
    ours, theirs, diff = [], [], 0.0
    for case, (t, s, lam, trials) in enumerate(CASES):
        n = np.full(len(x), trials)
        k = np.random.default_rng(case).binomial(n, psi(x, t, s, lam, 0.2))
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            mine = posterior_fit(k, n, x, guess=0.2, max_lapse=0.5)
            t1 = time.perf_counter()
            ref = psignifit.psignifit(np.column_stack([x, k, n]), sigmoid="logistic", experiment_type="5AFC",
                                      fixed_parameters={"eta": 0.0}, confP=(0.95,), verbose=False)
            t2 = time.perf_counter()
            ours.append(t1 - t0)
            theirs.append(t2 - t1)
        v = np.asarray(ref.parameter_values["threshold"])
        m = np.asarray(ref.marginal_posterior_values["threshold"], float)
        m = m / m.sum()
        med = float(np.interp(0.5, np.cumsum(m) - m / 2, v))
        lo, hi = ref.confidence_intervals["threshold"]["0.95"]
        th = mine["threshold"]
        diff = max(diff, abs(th["estimate"] - med), abs(th["ci_low"] - lo), abs(th["ci_high"] - hi))
    figures = {"fits": len(ours), "ours_median_s": float(np.median(ours)), "psignifit_median_s":
               float(np.median(theirs)), "ratio": float(np.median(theirs) / np.median(ours)),
               "threshold_max_difference": diff, "python": platform.python_version(), "cpus": os.cpu_count(),
               "psignifit": importlib.metadata.version("psignifit")}
    print(f"{figures['fits']} fits each: facsim {1000 * figures['ours_median_s']:.1f} ms, psignifit "
          f"{1000 * figures['psignifit_median_s']:.1f} ms per fit (median); psignifit/facsim = "
          f"{figures['ratio']:.1f}x; threshold median and interval ends within {diff:.4f} of psignifit's")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
