"""Which friction model explains a log: the same fit under each model, compared by an
information criterion.

:func:`compare_friction` runs :func:`~analysis.identification.grey_box.identify` once per
candidate: each friction model of the plant (:data:`plant.params.FRICTION_MODELS`: none, the
paper's dead zone, Coulomb, Coulomb with a breakaway force, Stribeck; each with viscous
``b``) and, for the three velocity-dependent dry-friction models, its asymmetric variant
(``mu_asymmetry`` fitted too, named ``"<model> asymmetric"``; :data:`CANDIDATES`). Each
candidate fits the
settings' parameters and the friction parameters its model reads
(:data:`plant.params.FRICTION_PARAMETERS`).

Every candidate is fitted from ``known`` (a breakaway ratio of 1 there, where the ratio moves
nothing, starts at :data:`FRESH_STICTION_RATIO`); a candidate that contains a simpler one
(Coulomb in the breakaway and Stribeck models at a breakaway ratio of 1, the breakaway model
in Stribeck's at a small Stribeck velocity, a symmetric model in its asymmetric variant) is
also fitted from the simpler one's solution (its parameters and its segments' initial
states, the new parameter at its neutral value), where the richer model is the simpler one
and the fit only goes down; the best of these fits is kept, so a richer candidate does not
fit worse than the one it contains.

The best is the lowest Bayesian information criterion, with the log's own noise
(:func:`~analysis.identification.fit.noise_rms`) as the measurement's standard deviation::

    BIC = chi2 + k ln(n),   chi2 = sum over x, theta of N (residual RMS / noise RMS)^2

for ``k`` fitted physical parameters (the segments' initial states are the same for every
candidate and cancel) and ``n = 2 N`` residuals. An extra parameter must lower ``chi2`` by
``ln(n)`` (about 8 for a 2000-sample log) to be kept: with white noise a parameter the log
does not need lowers it by about 1. BIC rather than AIC (whose penalty is 2): a friction
model named from a log is a claim about the rig, and BIC is the consistent choice (it picks
the true model as the log grows), AIC the predictive one that admits extra parameters more
easily. Residuals of a quantised, slowly moving signal are correlated, so ``chi2`` counts
more independent errors than there are; the penalty is then milder than stated.
"The model does not explain the log" (:class:`~analysis.identification.fit.ModelFitWarning`)
is said once, and only when no candidate does (every candidate leaves a channel above
:data:`~analysis.identification.fit.MAX_NOISE_RATIO` times the noise).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

from plant.params import FRICTION_MODELS, FRICTION_PARAMETERS

from analysis.identification.fit import (MAX_NOISE_RATIO, ModelFitWarning, _check_settings,
                                         _identify, _plant_base)

__all__ = ["compare_friction", "FrictionComparison", "bic", "CANDIDATES", "ASYMMETRIC",
           "FRESH_STICTION_RATIO"]

#: The suffix of an asymmetric candidate's name (``"coulomb asymmetric"``).
ASYMMETRIC = " asymmetric"
#: The candidates :func:`compare_friction` can fit: every friction model, then the
#: asymmetric variant of each model that reads ``mu_asymmetry``.
CANDIDATES = FRICTION_MODELS + tuple(m + ASYMMETRIC for m in FRICTION_MODELS
                                     if "mu_asymmetry" in FRICTION_PARAMETERS[m])
#: The models each model contains (fitted first), with the values at which the richer one
#: is (about) the simpler one: it also starts from their solutions. Stribeck is Coulomb at a
#: breakaway ratio of 1, and about the breakaway model when its Stribeck velocity is a third
#: of the stiction band (None: that value), its surplus 5 % at the band's edge.
_PARENTS = {"stiction": (("coulomb", {"stiction_ratio": 1.0}),),
            "stribeck": (("coulomb", {"stiction_ratio": 1.0}),
                         ("stiction", {"stribeck_velocity": None}))}
#: The breakaway ratio a fit of a model with a breakaway force starts from when ``known``
#: has the neutral 1 (where the ratio moves nothing the fit can see).
FRESH_STICTION_RATIO = 1.5
#: The friction parameters a candidate adds to the settings' fit.
_OWN = ("mu", "stiction_ratio", "stribeck_velocity", "mu_asymmetry")


@dataclass(frozen=True)
class FrictionComparison:
    """The result of :func:`compare_friction` (frozen).

    Attributes
    ----------
    fits : mapping
        Candidate -> its :class:`~analysis.identification.fit.Identification`.
    scores : mapping
        Candidate -> ``mean((residual RMS / noise RMS)^2)`` over ``x`` and ``theta`` (1: the
        model explains the log to its noise).
    bic : mapping
        Candidate -> its Bayesian information criterion (module docstring); the best is
        the lowest.
    best : str
        The candidate with the lowest ``bic``.
    explained : bool
        Whether the best candidate's residuals are within
        :data:`~analysis.identification.fit.MAX_NOISE_RATIO` times the noise on both
        channels.
    failed : mapping
        Candidate -> why it has no fit: every start of it reached a degenerate plant (a
        mass or length at its bound); such a candidate is in none of the other mappings.
    """

    fits: Mapping
    scores: Mapping
    bic: Mapping
    best: str
    explained: bool
    failed: Mapping = field(default_factory=lambda: MappingProxyType({}))

    def table(self) -> list:
        """Rows ``(candidate, score, residual x, residual theta, best)``, by BIC, best
        first."""
        order = sorted(self.bic, key=lambda k: (k != self.best, self.bic[k]))
        return [(k, self.scores[k], self.fits[k].residual_rms["x"],
                 self.fits[k].residual_rms["theta"], k == self.best) for k in order]


def _score(ident) -> float:
    r, n = ident.residual_rms, ident.noise_rms
    return 0.5 * sum((r[c] / n[c]) ** 2 if n[c] > 0 else float("inf") for c in ("x", "theta"))


def bic(ident) -> float:
    """The Bayesian information criterion of a fit, the log's noise taken as the
    measurement's standard deviation (:mod:`analysis.identification.friction`).

    Parameters
    ----------
    ident : Identification
        A fit of a log.

    Returns
    -------
    float
        ``chi2 + k ln(2 N)`` for ``k`` fitted parameters and ``N`` samples.
    """
    n = len(ident.t)
    chi2 = 2 * n * _score(ident)
    return chi2 + len(ident.fit) * math.log(2 * n)


def _explains(ident) -> bool:
    return all(ident.residual_rms[c] <= MAX_NOISE_RATIO * ident.noise_rms[c] + 1e-12
               for c in ("x", "theta"))


def _candidates(models):
    """``(name, model, asymmetric)`` of the candidates ``models`` in fitting order
    (:data:`CANDIDATES`'): each after the candidates it contains."""
    return [(c, c.removesuffix(ASYMMETRIC), c.endswith(ASYMMETRIC)) for c in CANDIDATES
            if c in models]


def compare_friction(t, x, theta, u, *, known=None, settings=None, models=CANDIDATES,
                     x_dot=None, theta_dot=None, name="identified") -> FrictionComparison:
    """Fit a log under each friction model and name the one that explains it best, by BIC.

    Parameters
    ----------
    t, x, theta, u : array_like (N,), or lists of them (one per run)
        The log, as :func:`~analysis.identification.grey_box.identify` takes it.
    known : PlantParams, mapping or None
        The values of what is not fitted and the start of what is (as for ``identify``);
        its ``stiction_ratio``, ``stribeck_velocity`` and ``mu_asymmetry`` start the
        candidates that do not start from a simpler one's solution.
    settings : IdentificationSettings or None
        The fit's settings; its ``friction`` is replaced by each model in turn, and the
        friction parameters of its ``fit`` by those the model reads
        (:data:`plant.params.FRICTION_PARAMETERS`).
    models : sequence of str
        The candidates to compare, from :data:`CANDIDATES`: a friction model of
        :data:`plant.params.FRICTION_MODELS`, or ``"coulomb asymmetric"``, ``"stiction
        asymmetric"``, ``"stribeck asymmetric"`` (the model with ``mu_asymmetry`` fitted
        too). Default: all of them.
    x_dot, theta_dot : array_like, list of them, or None
        Measured velocities (first guesses only).
    name : str
        The identified plants' name.

    Returns
    -------
    FrictionComparison

    Raises
    ------
    TypeError
        For ``models`` that is not a sequence.
    ValueError
        For an unknown or repeated candidate, or what ``identify`` refuses, before any fit.

    Warns
    -----
    ModelFitWarning
        Once, when no candidate explains the log.
    """
    settings = _check_settings(settings)
    if isinstance(models, str) or not hasattr(models, "__iter__"):
        raise TypeError(f"models must be a sequence of friction models, got {models!r}")
    models = tuple(models)
    bad = [m for m in models if m not in CANDIDATES]
    if bad or not models or len(set(models)) != len(models):
        raise ValueError(f"models must name each of {', '.join(CANDIDATES)} at most once "
                         f"(at least one); got {models!r}")
    start = _plant_base(known, None)
    physical = tuple(n for n in settings.fit if n not in _OWN)
    fits, failed = {}, {}
    for cand, model, asym in _candidates(models):
        own = tuple(n for n in FRICTION_PARAMETERS[model] if asym or n != "mu_asymmetry")
        fit = physical + own
        fresh = replace(start, friction=model)
        if "stiction_ratio" in own and fresh.stiction_ratio == 1.0:
            fresh = replace(fresh, stiction_ratio=FRESH_STICTION_RATIO)
        starts = [(fresh, None)]
        parents = ((model, {"mu_asymmetry": 0.0}),) if asym else _PARENTS.get(model, ())
        for parent, neutral in parents:
            if fits.get(parent) is not None:
                # the richer model at (about) its neutral value is its parent: start where
                # that ended too
                p = fits[parent]
                neutral = {k: (v if v is not None else p.params.stiction_velocity / 3.0)
                           for k, v in neutral.items()}
                starts.append((replace(p.params, friction=model, **neutral),
                               p.fitted[p.segment_starts[:-1]]))
        tried, why = [], []
        for known_c, states in starts:
            initial = ({k: v for k, v in settings.initial.items() if k in fit}
                       if settings.initial and states is None else None)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ModelFitWarning)
                try:
                    tried.append(_identify(t, x, theta, u, known=known_c,
                                           settings=replace(settings, friction=model,
                                                            fit=fit, initial=initial or None),
                                           x_dot=x_dot, theta_dot=theta_dot, name=name,
                                           states=states))
                except ValueError as exc:
                    if exc.__cause__ is None:      # a bad log or option: the caller's error
                        raise
                    why.append(str(exc))           # this start reached a degenerate plant
        if tried:
            fits[cand] = min(tried, key=_score)
        else:
            failed[cand] = why[0]
    if not fits:
        raise ValueError(f"models: every candidate's fit reached a degenerate plant "
                         f"({'; '.join(f'{c}: {w}' for c, w in failed.items())})")
    fits = {c: fits[c] for c in models if c in fits}   # in the caller's order
    scores = {c: _score(f) for c, f in fits.items()}
    crit = {c: bic(f) for c, f in fits.items()}
    best = min(crit, key=lambda c: (crit[c], len(fits[c].fit)))
    explained = _explains(fits[best])
    if not explained:
        f = fits[best]
        warnings.warn(
            f"the model does not explain the log under any friction model "
            f"({', '.join(f'{c} {scores[c]:.3g}' for c in fits)}, in (residual / noise)^2); "
            f"the best, '{best}', leaves x {f.residual_rms['x']:.3g} (noise "
            f"{f.noise_rms['x']:.3g}), theta {f.residual_rms['theta']:.3g} (noise "
            f"{f.noise_rms['theta']:.3g}); check the units, the angle's convention, the "
            "actuator, or start nearer", ModelFitWarning, stacklevel=2)
    return FrictionComparison(fits=MappingProxyType(fits), scores=MappingProxyType(scores),
                              bic=MappingProxyType(crit), best=best, explained=explained,
                              failed=MappingProxyType(failed))
