"""Which friction model explains a log: the same fit under each model, compared by residual.

:func:`compare_friction` runs :func:`~analysis.identification.fit.identify` once per friction
model of the plant (:data:`plant.params.FRICTION_MODELS`: the paper's dead zone, Coulomb with
stiction, none; each with viscous ``b``), from the same start, and scores each by how far its
residuals stay above the log's own noise: ``score = mean over x and theta of
(residual RMS / noise RMS)^2`` (1 is a model that explains the log to its noise). The best is
the lowest score; a model with fewer parameters wins a tie within :data:`TIE` (relative).
"The model does not explain the log" (:class:`~analysis.identification.fit.ModelFitWarning`)
is said once, and only when no model does (every score's channels above
:data:`~analysis.identification.fit.MAX_NOISE_RATIO` times the noise).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping

from plant.params import FRICTION_MODELS

from analysis.identification.fit import (MAX_NOISE_RATIO, IdentificationSettings,
                                         ModelFitWarning, _check_settings, identify)

__all__ = ["compare_friction", "FrictionComparison", "TIE"]

#: Scores within this relative band are a tie, won by the model with fewer parameters.
TIE = 0.02


@dataclass(frozen=True)
class FrictionComparison:
    """The result of :func:`compare_friction` (frozen).

    Attributes
    ----------
    fits : mapping
        Friction model -> its :class:`~analysis.identification.fit.Identification`.
    scores : mapping
        Friction model -> ``mean((residual RMS / noise RMS)^2)`` over ``x`` and ``theta``.
    best : str
        The model with the lowest score (fewer parameters on a tie within :data:`TIE`).
    explained : bool
        Whether the best model's residuals are within
        :data:`~analysis.identification.fit.MAX_NOISE_RATIO` times the noise on both
        channels.
    """

    fits: Mapping
    scores: Mapping
    best: str
    explained: bool

    def table(self) -> list:
        """Rows ``(model, score, residual x, residual theta, best)``, best first."""
        order = sorted(self.scores, key=lambda k: (k != self.best, self.scores[k]))
        return [(k, self.scores[k], self.fits[k].residual_rms["x"],
                 self.fits[k].residual_rms["theta"], k == self.best) for k in order]


def _score(ident) -> float:
    r, n = ident.residual_rms, ident.noise_rms
    return 0.5 * sum((r[c] / n[c]) ** 2 if n[c] > 0 else float("inf") for c in ("x", "theta"))


def _explains(ident) -> bool:
    return all(ident.residual_rms[c] <= MAX_NOISE_RATIO * ident.noise_rms[c] + 1e-12
               for c in ("x", "theta"))


def compare_friction(t, x, theta, u, *, known=None, settings=None, models=FRICTION_MODELS,
                     x_dot=None, theta_dot=None, name="identified") -> FrictionComparison:
    """Fit a log under each friction model and name the one that explains it best.

    Parameters
    ----------
    t, x, theta, u : array_like (N,), or lists of them (one per run)
        The log, as :func:`~analysis.identification.fit.identify` takes it.
    known : PlantParams, mapping or None
        The values of what is not fitted and the start of what is (as for ``identify``).
    settings : IdentificationSettings or None
        The fit's settings; its ``friction`` is replaced by each model in turn (``mu`` is
        fitted where ``fit`` names it and the model has it).
    models : sequence of str
        The friction models to compare, from :data:`plant.params.FRICTION_MODELS`.
    x_dot, theta_dot : array_like, list of them, or None
        Measured velocities (first guesses only).
    name : str
        The identified plants' name.

    Returns
    -------
    FrictionComparison

    Raises
    ------
    ValueError
        For an unknown or repeated model, or what ``identify`` refuses, before any fit.

    Warns
    -----
    ModelFitWarning
        Once, when no model explains the log.
    """
    settings = _check_settings(settings)
    if isinstance(models, str) or not hasattr(models, "__iter__"):
        raise TypeError(f"models must be a sequence of friction models, got {models!r}")
    models = tuple(models)
    bad = [m for m in models if m not in FRICTION_MODELS]
    if bad or not models or len(set(models)) != len(models):
        raise ValueError(f"models must name each of {', '.join(FRICTION_MODELS)} at most once "
                         f"(at least one); got {models!r}")
    fits = {}
    for model in models:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelFitWarning)
            fits[model] = identify(t, x, theta, u, known=known,
                                   settings=replace(settings, friction=model), x_dot=x_dot,
                                   theta_dot=theta_dot, name=name)
    scores = {m: _score(f) for m, f in fits.items()}
    low = min(scores.values())
    tied = [m for m in models if scores[m] <= low * (1.0 + TIE)]
    best = min(tied, key=lambda m: (len(fits[m].fit), scores[m]))
    explained = _explains(fits[best])
    if not explained:
        f = fits[best]
        warnings.warn(
            f"the model does not explain the log under any friction model "
            f"({', '.join(f'{m} {scores[m]:.3g}' for m in models)}, in (residual / noise)^2); "
            f"the best, '{best}', leaves x {f.residual_rms['x']:.3g} (noise "
            f"{f.noise_rms['x']:.3g}), theta {f.residual_rms['theta']:.3g} (noise "
            f"{f.noise_rms['theta']:.3g}); check the units, the angle's convention, the "
            "actuator, or start nearer", ModelFitWarning, stacklevel=2)
    return FrictionComparison(fits=MappingProxyType(fits), scores=MappingProxyType(scores),
                              best=best, explained=explained)
