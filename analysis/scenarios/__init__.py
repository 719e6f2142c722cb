"""Experiments as data: :class:`Scenario` (one experiment: plant and model overrides, initial
state, duration, sampling, sensor, disturbances, track), its TOML reader
:func:`load_scenarios`, grids of scenarios, and the standard suite shipped in ``suite/``
(:data:`SUITE_DIR`)."""
from analysis.scenarios.scenario import SUITE_DIR, Scenario, load_scenarios, scenario_grid

__all__ = ["Scenario", "load_scenarios", "scenario_grid", "SUITE_DIR"]
