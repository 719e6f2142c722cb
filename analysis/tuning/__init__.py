"""Tuning a PID by optimisation, as the paper does: the objective over one or many scenarios
(:mod:`~analysis.tuning.objective`, with :class:`ObjectiveSettings`) and the search
(:func:`tune_pid`, :class:`SearchSettings`, :class:`TuningResult`)."""
from analysis.tuning.objective import ObjectiveSettings
from analysis.tuning.tune import SearchSettings, TuningResult, tune_pid

__all__ = ["tune_pid", "TuningResult", "ObjectiveSettings", "SearchSettings"]
