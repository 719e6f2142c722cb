"""Rollouts, metrics, tuning and stability analysis of cart-pole controllers."""
from .batch import (
           BatchResult,
           rollout_batch,
           simulate_feedback_batch,
           simulate_pid_batch,
)
from .harness import simulate
from .metrics import Metrics, compute_metrics
from .routh import pid_stability_region
from .stability import Margins, margins
from .trajectory import Trajectory
from .tuning import TuningResult, tune_pid

__all__ = ["simulate", "rollout_batch", "simulate_pid_batch", "simulate_feedback_batch", "BatchResult",
           "Trajectory", "Metrics", "compute_metrics", "Margins", "margins",
           "pid_stability_region", "TuningResult", "tune_pid"]
