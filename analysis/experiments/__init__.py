"""Experiments that run the line-up: the standard line-up of controllers
(:mod:`~analysis.experiments.lineup`), users' controllers as plugins
(:mod:`~analysis.experiments.plugins`), the comparison over scenarios
(:func:`~analysis.experiments.compare.compare`), head-to-head maps and standard responses."""
