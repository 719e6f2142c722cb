"""Robustness: Monte Carlo over sampled plants (:mod:`~analysis.robustness.sampled`), regions of
attraction (:mod:`~analysis.robustness.attraction`), the chunked sweep runner they share
(:mod:`~analysis.robustness.sweeps`), stress sweeps of delay, noise and push
(:mod:`~analysis.robustness.stress`) and the report's robustness study
(:mod:`~analysis.robustness.study`)."""
from analysis.robustness.attraction import ROA, region_of_attraction
from analysis.robustness.sampled import MonteCarlo, SamplingSettings, monte_carlo

__all__ = ["monte_carlo", "SamplingSettings", "region_of_attraction", "MonteCarlo", "ROA"]
