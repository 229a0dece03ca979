"""Simulated participants with known parameters, answering like the real export records them: the ground truth
of the analysis's parameter-recovery tests and of the demo.

* :mod:`analysis.simulate.observer` -- :class:`Observer`, the population (psychometric functions, confusion
  structure, variation, ratings) with its analytic truth, its vectorised :meth:`Observer.simulate` of a whole
  tidy table, and one participant at a time (:meth:`Observer.draw_participant`, :meth:`Observer.sample`);
* :mod:`analysis.simulate.rows` -- the answers :meth:`Observer.simulate` draws, laid out as the export's tidy
  table;
* :mod:`analysis.simulate.observer_file` -- observer files (TOML; ``protocols/observers/default.toml``):
  ``load_observer``, ``ObserverFile``, ``ObserverFileError``;
* :mod:`analysis.simulate.respond` -- ``Respondent``: one participant's answers to their own plan.

Running simulated participants through the real server and browser spans the packages, so it lives above
them: :mod:`facsim.simulation` (``facsim simulate``).
"""

from .observer import Observer, Psychometric, Rating, factorial_trials, map_trials

__all__ = ["Observer", "Psychometric", "Rating", "factorial_trials", "map_trials"]
