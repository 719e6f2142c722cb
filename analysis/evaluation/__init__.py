"""The record of a run and how it is judged: :class:`Trajectory` (what a rollout returns), the
one success verdict (:mod:`~analysis.evaluation.verdict`), the metrics of a run
(:mod:`~analysis.evaluation.metrics`), and what a run's state columns are on any plant
(:mod:`~analysis.evaluation.coordinates`). The lowest layer of :mod:`analysis`: it reads runs and
never makes them."""
from analysis.evaluation.metrics import Metrics, compute_metrics
from analysis.evaluation.trajectory import Trajectory

__all__ = ["Trajectory", "Metrics", "compute_metrics"]
