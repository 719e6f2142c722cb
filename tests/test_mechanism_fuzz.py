"""Property-based fuzzing of the mechanisms' API (:mod:`plant.mechanisms`): the library's
parameters, a mechanism's derivative, step and rollout, the Simulator and the LQR on one.
Any argument may be a bad or extreme value; a call either returns finite numbers or raises
a ``ValueError``/``TypeError`` naming an argument (:func:`tests.test_fuzz.classify`)."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from controllers import LQR
from plant import Simulator
from plant.mechanisms import acrobot, cart_pole, double_cart_pole, furuta
from tests.test_fuzz import (BAD_SCALARS, BAD_STRINGS, Case, _finite, _kwargs, floats,
                             install_tests)

MECHANISMS = {"cart_pole": cart_pole(), "double_cart_pole": double_cart_pole(),
              "furuta": furuta(), "acrobot": acrobot()}
FACTORIES = {"cart_pole": cart_pole, "double_cart_pole": double_cart_pole,
             "furuta": furuta, "acrobot": acrobot}
PARAMETERS = {name: tuple(m.params) for name, m in MECHANISMS.items()}
BAD_STATES = [[0.0, math.nan, 0.0, 0.0], [0.0] * 3, [0.0] * 7, "0000", None, [[0.0] * 4],
              [10 ** 400, 0, 0, 0], [2e150, 0, 0, 0], [True, 0, 0, 0]]


def state_of(mech, spread=0.5):
    n = mech.n_states
    return st.lists(floats(-spread, spread), min_size=n, max_size=n).map(
        lambda v: (mech.target + np.array(v)).tolist())


def _check_array(v):
    return None if _finite(v) else f"returned non-finite {v!r:.200}"


def _library(kw):
    name = kw.pop("mechanism")
    return FACTORIES[name](**kw).derivative(MECHANISMS[name].target, 0.0)


@st.composite
def library_kwargs(draw):
    name = draw(st.sampled_from(sorted(FACTORIES)))
    p = draw(st.sampled_from(PARAMETERS[name]))
    bad = draw(st.booleans())
    value = draw(st.sampled_from(BAD_SCALARS + ["1", None, True])) if bad \
        else MECHANISMS[name].params[p] * draw(floats(0.5, 2.0))
    return {"mechanism": name, p: value}


def _call(kw):
    mech = MECHANISMS[kw.pop("mechanism")]
    what = kw.pop("what")
    if what == "derivative":
        return mech.derivative(kw.get("s", mech.target), kw.get("u", 0.0))
    if what == "step":
        return mech.step(kw.get("s", mech.target), kw.get("u", 0.0), kw.get("dt", 1e-3),
                         kw.get("integrator", "rk4"))
    return mech.rollout(kw.get("s", mech.target), [kw.get("u", 0.0)] * 5, kw.get("dt", 1e-3),
                        kw.get("integrator", "rk4"))


@st.composite
def call_kwargs(draw):
    name = draw(st.sampled_from(sorted(MECHANISMS)))
    mech = MECHANISMS[name]
    kw = draw(_kwargs({"s": (state_of(mech), BAD_STATES),
                       "u": (floats(-5, 5), BAD_SCALARS + [None, "1", [1.0, 2.0]]),
                       "dt": (st.sampled_from([1e-3, 2e-3, 1e-2]),
                              BAD_SCALARS + [0.0, -1e-3, "0.001"]),
                       "integrator": (st.sampled_from(["euler", "semi-implicit", "rk4"]),
                                      BAD_STRINGS)}, k=3))
    return {"mechanism": name, "what": draw(st.sampled_from(["derivative", "step",
                                                             "rollout"])), **kw}


def _simulate(kw):
    mech = MECHANISMS[kw.pop("mechanism")]
    sim = Simulator(mech, kw.get("dt", 1e-3), kw.get("integrator", "rk4"),
                    theta_limit=kw.get("theta_limit"))
    out = [sim.reset(kw.get("s0", mech.target))]
    for _ in range(3):
        if not sim.completed:
            break
        out.append(sim.step(kw.get("u", 0.0), kw.get("disturbance", 0.0)))
    return np.array(out)


@st.composite
def simulator_kwargs(draw):
    name = draw(st.sampled_from(sorted(MECHANISMS)))
    mech = MECHANISMS[name]
    kw = draw(_kwargs({"s0": (state_of(mech), BAD_STATES),
                       "u": (floats(-5, 5), BAD_SCALARS + [None, "1"]),
                       "disturbance": (floats(-1, 1), BAD_SCALARS),
                       "dt": (st.sampled_from([1e-3, 5e-3]), BAD_SCALARS + [0.0]),
                       "integrator": (st.sampled_from(["euler", "rk4"]), BAD_STRINGS + ["paper"]),
                       "theta_limit": (st.one_of(st.none(), floats(0.5, 3.0)), BAD_SCALARS)},
                      k=3))
    return {"mechanism": name, **kw}


def _lqr(kw):
    mech = MECHANISMS[kw.pop("mechanism")]
    lqr = LQR(mech, Q=kw.get("Q", np.ones(mech.n_states)), R=kw.get("R", 1.0))
    return lqr(0.0, kw.get("s", mech.target))


@st.composite
def lqr_kwargs(draw):
    name = draw(st.sampled_from(["double_cart_pole", "acrobot", "cart_pole"]))
    mech = MECHANISMS[name]
    n = mech.n_states
    kw = draw(_kwargs({"Q": (st.lists(floats(0.1, 100), min_size=n, max_size=n),
                             [np.eye(n + 1), [math.nan] * n, "I", None, -np.eye(n),
                              [[1.0] * n] * n]),
                       "R": (floats(1e-3, 10), BAD_SCALARS + [0.0, -1.0, None]),
                       "s": (state_of(mech, 0.2), BAD_STATES)}, k=3))
    return {"mechanism": name, **kw}


CASES = [
    Case("library parameters", tuple({p for ps in PARAMETERS.values() for p in ps}),
         library_kwargs(), _library, _check_array, 60),
    Case("Mechanism.derivative/step/rollout", ("s", "s0", "u", "dt", "integrator"),
         call_kwargs(), _call, _check_array, 80),
    Case("Simulator(mechanism)", ("s0", "u", "disturbance", "dt", "integrator",
                                  "theta_limit"),
         simulator_kwargs(), _simulate, _check_array, 60),
    Case("LQR(mechanism)", ("Q", "R", "s"), lqr_kwargs(), _lqr, _check_array, 40),
]


install_tests(CASES, globals())
