"""The closed loop: :func:`simulate` (the rollout harness: one controller, one run), the batch
entry points that run many (:mod:`~analysis.simulation.batch`) and the fused compiled kernel
they pick where a controller offers its compiled law (:mod:`~analysis.simulation.fused`)."""
from analysis.simulation.batch import (BatchResult, BatchSettings, rollout_batch,
                                       simulate_feedback_batch, simulate_pid_batch)
from analysis.simulation.harness import simulate

__all__ = ["simulate", "BatchSettings", "rollout_batch", "simulate_pid_batch",
           "simulate_feedback_batch",
           "BatchResult"]
