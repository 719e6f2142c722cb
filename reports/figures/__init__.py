"""Figures as pure functions (data in, ``matplotlib.figure.Figure`` out): trajectories
(:mod:`~reports.figures.plots`), margins, robustness, sweeps, identification, and the one look
per controller (:mod:`~reports.figures.style`)."""
