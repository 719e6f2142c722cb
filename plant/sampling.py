"""Sampled plants of a Monte Carlo run, each reproducible from ``(seed, index)`` alone: the
cart-pole's (:func:`draw_sample`) and any mechanism's (:func:`draw_mechanism_sample`, over its
own parameters by name)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from plant import PlantParams
from plant.validation import check_choice, check_real

__all__ = ["Sample", "draw_sample", "SAMPLED", "PLANT_PARAMETERS", "DISTRIBUTIONS",
           "check_spread", "sweepable_parameters", "check_vary", "draw_mechanism_sample",
           "mechanism_parameters", "check_mechanism_vary"]

#: The sampled quantities, in the order they are drawn from each sample's generator.
SAMPLED = ("M", "m", "l", "mu", "b", "noise_std", "delay")
#: The plant parameters among :data:`SAMPLED` (those a one-at-a-time sweep may vary).
PLANT_PARAMETERS = ("M", "m", "l", "mu", "b")
_MUST_BE_POSITIVE = {"M", "m", "l"}
DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class Sample:
    """One sampled plant, reproducible from ``(seed, index)`` alone.

    Attributes
    ----------
    index, seed : int
        Its generator is ``numpy.random.default_rng([seed, index])``.
    factors : Mapping[str, float]
        Relative factor of each quantity of :data:`SAMPLED` (value = factor * nominal).
    params : PlantParams or MechanismParams
        The sampled plant (a mechanism's parameter values for
        :func:`draw_mechanism_sample`).
    noise_std : float or tuple
        Sensor-noise standard deviation of this sample.
    delay : float
        Measurement delay of this sample (s).
    noise_seed : int
        Seed of the sensor noise of this sample's rollout.
    """

    index: int
    seed: int
    factors: Mapping[str, float]
    params: PlantParams
    noise_std: float | tuple
    delay: float
    noise_seed: int


def _factor(rng, spread, distribution, positive):
    if distribution == "uniform":
        return 1.0 + spread * rng.uniform(-1.0, 1.0)
    while True:                                  # normal, truncated to physical values
        f = 1.0 + spread * rng.standard_normal()
        if f > 0.0 or (f == 0.0 and not positive):
            return f


def draw_sample(nominal, seed, index, *, spread=0.2, distribution="uniform",
                noise_std=0.0, delay=0.0, vary=None) -> Sample:
    """Sample ``index`` of a Monte Carlo run, from its own generator.

    Parameters
    ----------
    nominal : PlantParams
        The nominal plant.
    seed : int
        The run's seed (>= 0).
    index : int
        The sample's index (>= 0).
    spread : float
        ``"uniform"``: each factor is uniform on ``[1 - spread, 1 + spread]`` (spread < 1);
        ``"normal"``: normal with mean 1 and standard deviation ``spread``, redrawn until
        physical (> 0 for M, m, l; >= 0 for mu, b, noise and delay).
    distribution : {"uniform", "normal"}
    noise_std : float or tuple of 4 floats
        Nominal sensor-noise standard deviation (a zero nominal stays zero).
    delay : float
        Nominal measurement delay (s).
    vary : None or sequence of str
        ``None``: every quantity of :data:`SAMPLED` is sampled (the joint Monte Carlo). Else
        only these (names of :data:`SAMPLED`); every other factor is 1 (a one-at-a-time
        sweep: ``vary=("m",)``).

    Notes
    -----
    The factors of :data:`SAMPLED` are drawn in that order, every one always drawn (so a
    sample does not depend on which are used), then the noise seed. A zero nominal (e.g.
    ``b = 0``) stays zero under a relative spread. With ``vary``, the factors that are
    varied are those of the joint sample of the same ``(seed, index)``.
    """
    rng = np.random.default_rng([seed, index])
    factors = {name: _factor(rng, spread, distribution, name in _MUST_BE_POSITIVE)
               for name in SAMPLED}
    if vary is not None:
        kept = set(check_vary(vary))
        factors = {k: (v if k in kept else 1.0) for k, v in factors.items()}
    noise_seed = int(rng.integers(2 ** 32))
    params = replace(nominal, **{k: getattr(nominal, k) * factors[k]
                                 for k in ("M", "m", "l", "mu", "b")})
    noise = np.asarray(noise_std, dtype=float) * factors["noise_std"]
    return Sample(index=index, seed=seed, factors=MappingProxyType(factors), params=params,
                  noise_std=float(noise) if noise.ndim == 0 else tuple(noise),
                  delay=float(delay) * factors["delay"], noise_seed=noise_seed)


def check_spread(spread, distribution):
    """``(spread, distribution)`` validated: a known distribution, ``spread >= 0`` and
    ``< 1`` for the uniform one (a factor ``1 - spread`` must stay physical).

    Parameters
    ----------
    spread : float
    distribution : str
    """
    distribution = check_choice("distribution", distribution, DISTRIBUTIONS)
    spread = check_real("spread", spread, low=0.0)
    if distribution == "uniform" and spread >= 1.0:
        raise ValueError(f"spread must be < 1 for a uniform distribution (a factor "
                         f"1 - spread would not be physical); got {spread}")
    return spread, distribution


def check_vary(vary) -> tuple:
    """``vary`` validated: a non-empty sequence of names of :data:`SAMPLED`, once each.

    Parameters
    ----------
    vary : sequence of str
    """
    names = _names(vary, SAMPLED)
    for n in names:
        if n not in SAMPLED:
            raise ValueError(f"vary: {n!r} is not one of {', '.join(SAMPLED)}")
    return names


def _names(vary, allowed) -> tuple:
    """``vary`` as a tuple of names (one name alone allowed), non-empty and without a name
    twice; which names are ``allowed`` each caller checks with its own words."""
    if isinstance(vary, str):
        vary = (vary,)
    try:
        names = tuple(vary)
    except TypeError:
        raise TypeError(f"vary must be a sequence of names, got {type(vary).__name__}") from None
    if not names:
        raise ValueError(f"vary must name at least one of {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise ValueError(f"vary: a name is given twice in {names}")
    return names


def sweepable_parameters(nominal: PlantParams) -> tuple:
    """The plant parameters (:data:`PLANT_PARAMETERS`) a relative spread changes: those
    whose nominal value is not 0. A zero nominal (the paper's viscous ``b = 0``) stays 0
    under ``1 +/- spread``, so "+/-20 % on b" is no experiment and is not offered.

    Parameters
    ----------
    nominal : PlantParams
    """
    if not isinstance(nominal, PlantParams):
        raise TypeError(f"nominal must be a PlantParams, got {type(nominal).__name__}")
    return tuple(k for k in PLANT_PARAMETERS if getattr(nominal, k) != 0.0)


def mechanism_parameters(mech) -> tuple:
    """The parameters of a :class:`plant.Mechanism` a Monte Carlo varies by default: every
    one whose nominal value is not 0 (a relative spread leaves a 0 at 0), except the
    gravity ``g``, a constant of the place rather than of the build.

    Parameters
    ----------
    mech : Mechanism
    """
    return tuple(k for k, v in mech.params.items() if v != 0.0 and k != "g")


def check_mechanism_vary(mech, vary) -> tuple:
    """``vary`` validated against a mechanism's parameters: a non-empty sequence of their
    names, once each, none with a nominal value of 0; ``None``: :func:`mechanism_parameters`.

    Parameters
    ----------
    mech : Mechanism
    vary : sequence of str or None
    """
    if vary is None:
        names = mechanism_parameters(mech)
        if not names:
            raise ValueError(f"vary: the {mech.name} mechanism has no nonzero parameter to "
                             "sample")
        return names
    params = mech.params
    names = _names(vary, params)
    for n in names:
        if n not in params:
            raise ValueError(f"vary: {n!r} is not a parameter of the {mech.name} mechanism "
                             f"({', '.join(params)})")
        if params[n] == 0.0:
            raise ValueError(f"vary: {n} is 0 on the nominal {mech.name} mechanism, and a "
                             "relative spread leaves it 0 (no experiment)")
    return names


def draw_mechanism_sample(mech, seed, index, *, spread=0.2, distribution="uniform",
                          vary=None) -> Sample:
    """Sample ``index`` of a Monte Carlo run over a mechanism's parameters, from its own
    generator ``numpy.random.default_rng([seed, index])``.

    Parameters
    ----------
    mech : Mechanism
        The nominal mechanism.
    seed, index : int
        The run's seed and the sample's index (>= 0).
    spread, distribution
        As in :func:`draw_sample` (the normal distribution redrawn until the factor is
        > 0, so no parameter changes sign or vanishes).
    vary : sequence of str or None
        The parameters sampled (:func:`check_mechanism_vary`); the others keep their
        nominal values.

    Returns
    -------
    Sample
        ``params`` the sampled :class:`~plant.mechanisms.lagrangian.MechanismParams`,
        ``factors`` one per parameter of the mechanism (1 for those not varied), no sensor
        noise and no delay.

    Notes
    -----
    A factor is drawn for every parameter in the mechanism's order, varied or not (so a
    sample does not depend on which are), then the noise seed.
    """
    spread, distribution = check_spread(spread, distribution)
    kept = set(check_mechanism_vary(mech, vary))
    rng = np.random.default_rng([seed, index])
    drawn = {name: _factor(rng, spread, distribution, True) for name in mech.params}
    factors = {k: (v if k in kept else 1.0) for k, v in drawn.items()}
    noise_seed = int(rng.integers(2 ** 32))
    params = mech.params.replace(**{k: mech.params[k] * f for k, f in factors.items()
                                    if k in kept})
    return Sample(index=index, seed=seed, factors=MappingProxyType(factors), params=params,
                  noise_std=0.0, delay=0.0, noise_seed=noise_seed)
