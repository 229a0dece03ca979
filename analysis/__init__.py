"""facsim.analysis: where rows become a score. Recognition scores, agreement, ratings, psychometric and factor
models of the tidy trial table, and simulated observers to test them against.

One module per step (each table function takes the tidy trial table of :func:`study.export.tidy_table`, after
exclusions, or the :class:`~analysis.trials.Trials` made from it, and returns a tidy DataFrame; the formulas
and their sources are in each module's docstring):

* :mod:`analysis.trials` -- the test rows checked and coded once (:func:`~analysis.trials.prepare_trials`);
* :mod:`analysis.scores` -- hit rates (:mod:`~analysis.scores.hits`), the confusion matrix
  (:mod:`~analysis.scores.confusion`), Wagner's unbiased hit rate (:mod:`~analysis.scores.unbiased`), d' and
  c (:mod:`~analysis.scores.detection`), Cohen's and Fleiss' kappa (:mod:`~analysis.scores.agreement`),
  ratings (:mod:`~analysis.scores.ratings`), the per-stimulus screening table (:mod:`~analysis.scores.stimuli`);
* :mod:`analysis.models` -- psychometric functions of intensity (:mod:`~analysis.models.psychometric`,
  shapes in :mod:`~analysis.models.functions`, the Bayesian fit in :mod:`~analysis.models.schutt2016`, the
  maximum-likelihood one in :mod:`~analysis.models.wichmann2001`) and factor effects
  (:mod:`~analysis.models.effects`);
* :mod:`analysis.domain` -- choice proportions and recognition over the domain control map;
* :mod:`analysis.timing` -- dynamic stimuli: recognition, Hu, confusion, ratings and response times (from the
  clip's onset and from its apex) by motion and rise time, psychometric functions of rise time;
* :mod:`analysis.run` -- :func:`~analysis.run.analyse`, every table that applies from one
  :class:`~analysis.run.AnalysisConfig`, as :class:`~analysis.run.AnalysisResults` that round-trip through JSON;
* :mod:`analysis.simulate` -- :class:`~analysis.simulate.Observer`, simulated participants with known
  parameters;
* :mod:`analysis.results` -- the "not estimable" marker and the JSON helpers;
* :mod:`analysis.errors` -- :class:`~analysis.errors.AnalysisError`, raised for a table the analysis cannot read.

Every result table has ``estimable`` and ``note`` columns: a NaN estimate is never silent (see
:mod:`analysis.results`).

>>> from analysis.scores import hit_rates
>>> from analysis.simulate import Observer, Psychometric, factorial_trials
>>> obs = Observer(["anger", "fear", "neutral"], {"anger": Psychometric(0.4, 2.0), "fear": 0.8, "neutral": 0.9})
>>> trials = obs.simulate(factorial_trials(["anger", "fear"], [0.5, 1.0]), 20, seed=1)
>>> hit_rates(trials)[["emotion", "n", "hits", "estimate"]]
   emotion    n  hits  estimate
0    anger   40    36      0.90
1     fear   40    30      0.75
2  neutral   20    18      0.90
3    (all)  100    84      0.84
"""
