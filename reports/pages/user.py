"""The report's pages for a user's controllers (those outside the standard line-up).

A user's controller (an :class:`analysis.experiments.plugins.UserFactory`: a ``--controller`` spec, a
factory or class handed to ``build_report(controllers=...)``, or a plugin) goes through every
page that applies to it: the scenario pages and the solve-time page read the comparison's rows;
the margins take it when it offers a linear loop (``reports.pages.comparison``); the robustness pages
are built here:

* a controller that offers a compiled law joins the standard Monte Carlo (the same samples)
  and the regions of attraction (the same grid), in the fused kernel;
* any other runs through the generic harness with ``samples`` sampled plants and a region of
  attraction on a ``grid x grid`` mesh, ``grid = max(3, round(sqrt(samples)))``, on pages of
  their own (``samples = 0`` leaves them out).

A controller whose design or run raises here is left out of these pages with a sentence
saying why (:func:`user_robustness`'s notes); it never stops the report.
"""
from __future__ import annotations

import math
from dataclasses import replace
from types import MappingProxyType

from analysis.experiments.plugins import UnloadableFactory, UserFactory

__all__ = ["USER_FACTORIES", "is_user", "generic_grid", "user_robustness"]

#: The factory types of a user's controller.
USER_FACTORIES = (UserFactory, UnloadableFactory)


def is_user(factory) -> bool:
    """Whether ``factory`` is a user's controller (not the standard line-up's).

    Parameters
    ----------
    factory : callable
    """
    return isinstance(factory, USER_FACTORIES)


def generic_grid(samples: int) -> int:
    """The side of the region-of-attraction grid of the generic path for ``samples``.

    Parameters
    ----------
    samples : int
    """
    return max(3, int(round(math.sqrt(samples))))


def _why(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def user_robustness(users, plant, mc, grid_th, grid_td, samples, settings, tolerance=None):
    """Run a user's controllers through the robustness study.

    Parameters
    ----------
    users : Mapping[str, callable]
        Name -> factory of the user's controllers.
    plant : CartPole
        The nominal plant.
    mc : analysis.robustness.sampled.MonteCarlo or None
        The standard controllers' Monte Carlo (``None``: none ran); the fused users join it.
    grid_th, grid_td : ndarray
        The standard region-of-attraction grid.
    tolerance : float or None
        The regions of attraction's neighbourhood of upright (rad), as the standard
        controllers' (``None``: :func:`analysis.robustness.attraction.AttractionSettings`'s default).
    samples : int
        Samples of the generic path (0: none).
    settings : Mapping
        ``{"samples", "spread", "seed"}`` of the standard study.

    Returns
    -------
    mc : MonteCarlo or None
        ``mc`` with the fused users' results added (or theirs alone).
    fused_roas : list of ROA
        The fused users' regions of attraction (the standard grid).
    generic : tuple of (MonteCarlo or None, list of ROA)
        The generic path's study (``(None, [])`` when no user controller runs there).
    notes : list of str
        One sentence per controller left out, with the reason.
    """
    import numpy as np

    from analysis.robustness.sampled import SamplingSettings, monte_carlo
    from analysis.robustness.attraction import AttractionSettings, region_of_attraction
    from controllers.base import compiled_law_of

    from plant import CartPole

    notes, fused, generic = [], {}, {}
    for name, fac in users.items():
        try:
            law = compiled_law_of(fac(CartPole(plant.params)))
        except Exception as exc:
            notes.append(f"{name} is not in the robustness pages: its design failed "
                         f"({_why(exc)}).")
            continue
        (fused if law is not None else generic)[name] = fac
    fused_roas = []
    kw = dict(sampling=SamplingSettings(spread=settings["spread"], seed=settings["seed"]),
              progress=False)
    roa_settings = AttractionSettings(tolerance=tolerance)
    for name, fac in fused.items():
        try:
            one = monte_carlo({name: fac}, plant, settings["samples"], **kw)
            roa = region_of_attraction(fac, plant, grid_th, grid_td, progress=False, name=name,
                                       settings=roa_settings)
        except Exception as exc:
            notes.append(f"{name} is not in the robustness pages: its study failed "
                         f"({_why(exc)}).")
            continue
        mc = one if mc is None else replace(
            mc, results=MappingProxyType({**mc.results, **one.results}))
        fused_roas.append(roa)
    if generic and samples == 0:
        notes.append("Left out of the robustness pages (robustness samples = 0, no compiled "
                     "law): " + ", ".join(generic) + ".")
        generic = {}
    g_mc, g_roas = None, []
    if generic:
        n = generic_grid(samples)
        th, td = np.linspace(grid_th[0], grid_th[-1], n), np.linspace(grid_td[0], grid_td[-1], n)
        for name, fac in generic.items():
            try:
                one = monte_carlo({name: fac}, plant, samples, **kw)
                roa = region_of_attraction(fac, plant, th, td, progress=False, name=name,
                                           settings=roa_settings)
            except Exception as exc:
                notes.append(f"{name} is not in the robustness pages: its study failed "
                             f"({_why(exc)}).")
                continue
            g_mc = one if g_mc is None else replace(
                g_mc, results=MappingProxyType({**g_mc.results, **one.results}))
            g_roas.append(roa)
    return mc, fused_roas, (g_mc, g_roas), notes
