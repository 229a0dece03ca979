#!/usr/bin/env python
"""Seconds per analysis table on a million trial rows: does every table fit in 60 s on a small machine?

Usage::

    python bench/analysis_scale.py [--rows 1000000] [--n-boot 2000] [--budget 60] [--mixed-rows 20000]
                                   [--json out.json]

A simulated study (:class:`analysis.simulate.Observer`, seed 0) is made first and not timed as analysis: six EMFACS
emotions at five intensities x three tints x two skin tones, neutral on each, and a 5 x 5 domain-map grid
(211 stimuli), each shown 5 times to each participant, with two ratings (intensity, naturalness); as many
participants as it takes to reach ``--rows`` (948 for a million). Then, timed one by one on that table:
:func:`analysis.trials.prepare_trials` (checking and coding the rows, once) and every table of
:data:`analysis.run.TABLES`, with ``--n-boot`` participant resamples where a table bootstraps (Hu, d' and c,
both kappas, Fleiss' twice: every showing and first showings), the psychometric fits from their
Bayesian posteriors (no resamples), the effects by GEE. ``total`` = preparation + every table; the run
fails (exit status 1) when it exceeds ``--budget`` seconds.

The Bayesian mixed model (``factor_effects(method="bayes-mixed")``) works on trial rows, not counts, and is
not part of the budget: it is timed on the first ``--mixed-rows`` rows of whole participants, separately.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def make_table(rows: int, seed: int = 0):
    import pandas as pd

    from analysis.simulate import Observer, Psychometric, Rating, factorial_trials, map_trials

    emotions = ["anger", "disgust", "fear", "happiness", "sadness", "surprise"]
    labels = emotions + ["neutral"]
    observer = Observer(
        labels,
        {**{e: Psychometric(0.25 + 0.04 * i, 2.0 + 0.3 * i, 0.03) for i, e in enumerate(emotions)}, "neutral": 0.8},
        errors={"fear": {"surprise": 3, "sadness": 1, "anger": 1, "disgust": 1, "happiness": 0.2, "neutral": 1},
                "anger": {"disgust": 3, "fear": 1, "sadness": 1, "surprise": 0.5, "happiness": 0.2, "neutral": 1}},
        threshold_sd=0.03, participant_logit_sd=0.3, stimulus_logit_sd=0.1,
        effects={"factor.tints": {"anger-flush:1@expression": 0.4, "fear-pallor:1@expression": -0.2}},
        ratings={"intensity": Rating(20, 60, 12, participant_sd=5), "naturalness": Rating(55, 5, 15)})
    trials = pd.concat([
        factorial_trials(emotions, [0.2, 0.4, 0.6, 0.8, 1.0],
                         factors={"tints": ["", "anger-flush:1@expression", "fear-pallor:1@expression"],
                                  "skin": ["preset:ita-light", "preset:ita-dark"]}),
        map_trials(5)], ignore_index=True)
    per = len(trials) * 5
    participants = -(-rows // per)
    return observer.simulate(trials, participants, seed=seed, repetitions=5), participants


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--mixed-rows", type=int, default=20_000, help="rows for the mixed-model timing (0: skip)")
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)

    import numpy as np

    from analysis.models import factor_effects
    from analysis.run import TABLES, AnalysisConfig
    from analysis.trials import prepare_trials

    t0 = time.perf_counter()
    frame, participants = make_table(args.rows)
    t_make = time.perf_counter() - t0
    config = AnalysisConfig(n_boot=args.n_boot)
    timings: list[tuple[str, float, int]] = []
    t0 = time.perf_counter()
    trials = prepare_trials(frame)
    timings.append(("prepare_trials", time.perf_counter() - t0, len(trials.frame)))
    for name, table in TABLES.items():
        t0 = time.perf_counter()
        reason = table.applies(trials)
        out = None if reason else table.run(trials, config)
        timings.append((name, time.perf_counter() - t0, 0 if out is None else len(out)))
        if reason:
            print(f"warning: {name} skipped: {reason}", file=sys.stderr)
    total = sum(t for _, t, _ in timings)

    mixed = None
    if args.mixed_rows:
        per = len(frame) // participants
        sub = frame.iloc[: -(-args.mixed_rows // per) * per]  # whole participants
        t0 = time.perf_counter()
        factor_effects(sub, method="bayes-mixed")
        mixed = (len(sub), time.perf_counter() - t0)

    print(f"analysis scale: {len(frame):,} trial rows ({participants} participants x {len(frame) // participants} "
          f"trials, {frame['stimulus_id'].nunique()} stimuli, k = {trials.k}), n_boot = {args.n_boot}")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
          f"{platform.python_version()}, numpy {np.__version__}")
    print(f"simulating the table (not timed as analysis): {t_make:.1f} s\n")
    width = max(len(n) for n, _, _ in timings)
    print(f"{'table':<{width}}  {'seconds':>8}  {'rows out':>8}")
    print(f"{'-' * width}  {'-' * 8}  {'-' * 8}")
    for name, sec, n in timings:
        print(f"{name:<{width}}  {sec:8.2f}  {n:8d}")
    print(f"{'-' * width}  {'-' * 8}")
    print(f"{'total':<{width}}  {total:8.2f}   (budget {args.budget:g} s: {'ok' if total <= args.budget else 'OVER'})")
    if mixed:
        print(f"\nnot in the budget: factor_effects(method='bayes-mixed') on {mixed[0]:,} rows: {mixed[1]:.2f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": len(frame), "participants": participants, "n_boot": args.n_boot,
                       "simulate_s": t_make, "tables": {n: s for n, s, _ in timings}, "total_s": total,
                       "budget_s": args.budget, "mixed": mixed}, fh, indent=2)
    return 0 if total <= args.budget else 1


if __name__ == "__main__":
    sys.exit(main())
