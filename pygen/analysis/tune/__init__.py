"""``pygen tune``: weights, reduction order and shaper budgets searched for the ``[specs]`` of a config.

- :mod:`~pygen.analysis.tune.requirements`: the requirements, their stages and margins;
- :mod:`~pygen.analysis.tune.candidates`: the search space and the seeded candidates;
- :mod:`~pygen.analysis.tune.evaluate`: one candidate's cheap and full stages;
- :mod:`~pygen.analysis.tune.search`: the rounds, on dask.distributed;
- :mod:`~pygen.analysis.tune.report`: ``tuned.toml``, the table, ``tune.json``.
"""
from pygen.analysis.tune.search import TuneResult, run_tune

__all__ = ["TuneResult", "run_tune"]
