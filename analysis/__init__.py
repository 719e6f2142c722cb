"""Computation only: closed-loop rollouts, their evaluation, linear analysis, tuning,
experiments over scenarios, robustness, system identification and real-time runs on a rig,
one subpackage per concept (bottom up: ``common``, ``evaluation``, ``simulation``,
``scenarios``, ``linear``, ``tuning``, ``experiments``, ``robustness``, and beside them
``identification`` and ``rig``). The names below are the stable API;
paths inside the subpackages may change."""
from analysis.evaluation.metrics import Metrics, compute_metrics
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import DEFAULT_TRACK, Verdict, success
from analysis.experiments.compare import Comparison, compare
from analysis.experiments.lineup import standard_controllers
from analysis.identification.fit import (IdentifiabilityWarning, Identification,
                                         IdentificationSettings, ModelFitWarning, Validation)
from analysis.identification.grey_box import identify, validate
from analysis.linear.routh import pid_stability_region
from analysis.rig.links import RigLink
from analysis.rig.runner import run_on_rig
from analysis.linear.stability import Margins, margins
from analysis.robustness.attraction import ROA, AttractionSettings, region_of_attraction
from analysis.robustness.sampled import MonteCarlo, SamplingSettings, monte_carlo
from analysis.scenarios.scenario import SUITE_DIR, Scenario, load_scenarios
from analysis.simulation.batch import (BatchResult, BatchSettings, rollout_batch,
                                       simulate_feedback_batch, simulate_pid_batch)
from analysis.simulation.harness import simulate
from analysis.tuning.objective import ObjectiveSettings
from analysis.tuning.tune import SearchSettings, TuningResult, tune_pid

__all__ = ["simulate", "BatchSettings", "rollout_batch", "simulate_pid_batch",
           "simulate_feedback_batch",
           "BatchResult", "Trajectory", "Metrics", "compute_metrics", "success", "Verdict",
           "DEFAULT_TRACK", "Scenario",
           "load_scenarios", "SUITE_DIR", "compare", "Comparison", "standard_controllers",
           "Margins", "margins", "pid_stability_region", "TuningResult", "tune_pid",
           "ObjectiveSettings", "SearchSettings",
           "monte_carlo", "SamplingSettings", "region_of_attraction", "AttractionSettings",
           "MonteCarlo", "ROA",
           "identify", "Identification", "IdentificationSettings", "validate", "Validation",
           "IdentifiabilityWarning", "ModelFitWarning", "run_on_rig", "RigLink"]
