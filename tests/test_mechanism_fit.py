"""A mechanism's fit (analysis.identification.mechanism_fit): the library's Lagrangian
cart-pole fitted to a log of the independent reference physics (``conftest.py``, the
equations solved by LU) gives the reference plant back; a mechanism's log and options are
refused by their words.

The log is the cart-pole's hanging-rod log of ``tests/test_identify.py`` without dry
friction (a Lagrangian mechanism's dissipation is the viscous ``b``), logged exactly.
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from analysis import IdentifiabilityWarning, IdentificationSettings, identify, validate
from analysis.identification.fit import MAX_ROWS, noise_rms
from plant.mechanisms import cart_pole

from .test_identify import RIG, _hanging_log

#: The reference plant: the rig of test_identify without its dead zone.
SMOOTH = dataclasses.replace(RIG, friction="none", mu=0.0)


@pytest.fixture(scope="module")
def log():
    t, x, th, u, S = _hanging_log(SMOOTH)
    return {"t": t, "x": x, "theta": th, "u": u}, S


def test_the_lagrangian_cart_pole_fitted_to_the_reference_physics_gives_it_back(log):
    columns, S = log
    start = cart_pole(M=6.0, m=SMOOTH.m, l=0.9, b=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = identify(columns, known=start,
                     settings=IdentificationSettings(fit=("M", "l", "b")))
    for n in ("M", "l", "b"):
        assert r.estimates[n] == pytest.approx(getattr(SMOOTH, n), rel=1e-9), n
        assert r.params[n] == r.estimates[n] and 0 < r.stderr[n] < 1e-6
    assert r.params["m"] == SMOOTH.m and r.params["g"] == SMOOTH.g       # as known
    assert r.fit == ("M", "l", "b") and r.success and "(converged)" in r.message
    assert r.residual_rms["x"] < 1e-12 and r.residual_rms["theta"] < 1e-12
    assert r.noise_rms == {"x": noise_rms(columns["x"]), "theta": noise_rms(columns["theta"])}
    # 241 samples of 5 ms in 0.5 s segments: starts 0, 100 (the 41-sample tail joins)
    assert list(r.segment_starts) == [0, 100, 241] and list(r.run_starts) == [0, 241]
    assert np.array_equal(r.measured, np.column_stack([columns["x"], columns["theta"]]))
    assert np.allclose(r.fitted, S, rtol=0, atol=1e-9)
    assert np.array_equal(r.u, columns["u"]) and np.array_equal(r.t, columns["t"])
    # the measured velocities are first guesses only: the same fit
    given = dict(columns, x_dot=S[:, 1], theta_dot=S[:, 3])
    again = identify(given, known=start, settings=IdentificationSettings(fit=("M", "l", "b")))
    assert again.estimates == pytest.approx(r.estimates, rel=1e-9)


def test_a_mechanism_validates_on_a_log_of_its_physics_to_rounding(log):
    columns, S = log
    mech = cart_pole(M=SMOOTH.M, m=SMOOTH.m, l=SMOOTH.l, b=SMOOTH.b)
    v = validate(mech, columns, settings=IdentificationSettings(fit=("M",), segment=0.25))
    assert v.params == mech.params and v.success
    assert v.residual_rms["x"] < 1e-12 and v.residual_rms["theta"] < 1e-12
    assert v.fit_percent["x"] == pytest.approx(100.0, abs=1e-9)
    assert list(v.segment_starts) == [0, 50, 100, 150, 200, 241]
    assert np.allclose(v.predicted, S, rtol=0, atol=1e-9)
    wrong = validate(cart_pole(M=SMOOTH.M, m=SMOOTH.m, l=0.7, b=SMOOTH.b), columns)
    th = columns["theta"]
    expected = 100 * (1 - np.linalg.norm(th - wrong.predicted[:, 2])
                      / np.linalg.norm(th - th.mean()))
    assert wrong.fit_percent["theta"] == pytest.approx(expected, rel=1e-12)
    assert wrong.residual_rms["theta"] == pytest.approx(
        math.sqrt(np.mean((wrong.predicted[:, 2] - th) ** 2)), rel=1e-12)


def test_a_mechanism_s_log_and_options_are_refused_by_their_words(log):
    columns, _ = log
    mech = cart_pole()
    fit = IdentificationSettings(fit=("M",))
    cases = [
        (lambda: identify(columns, known=mech), ValueError,
         "settings: name the parameters of the cart_pole mechanism to fit, "
         "IdentificationSettings(fit=(...)) from M, m, l, J, b, g"),
        (lambda: identify(columns, known=mech, settings=IdentificationSettings(fit=("q",))),
         ValueError, "fit: 'q' is not a parameter of the cart_pole mechanism (M, m, l, J, b, g)"),
        (lambda: identify(columns, known=mech,
                          settings=IdentificationSettings(fit=("M",), integrator="paper")),
         ValueError, "integrator: a mechanism runs euler, semi-implicit or rk4, got 'paper'"),
        (lambda: identify(columns, known=mech,
                          settings=IdentificationSettings(fit=("M",), friction="none")),
         ValueError, "friction: a cart-pole option; the cart_pole mechanism's friction and "
                     "input gain are parameters of its own"),
        (lambda: identify(columns, known=mech,
                          settings=IdentificationSettings(fit=("M",), theta_sign=-1)),
         ValueError, "theta_sign: a cart-pole option"),
        (lambda: validate(mech, columns,
                          settings=IdentificationSettings(fit=("M",), actuator="force")),
         ValueError, "actuator: a cart-pole option"),
        (lambda: identify(columns, known=mech, settings=fit, name=3), TypeError,
         "name must be a str, got int"),
        (lambda: identify(list(columns.values()), known=mech, settings=fit), TypeError,
         "t: for the cart_pole mechanism give the log as a mapping of columns, got list"),
        (lambda: identify({k: v for k, v in columns.items() if k != "u"}, known=mech,
                          settings=fit), ValueError,
         "t: the log lacks column 'u'; a log of the cart_pole mechanism has t, x, theta, u "
         "(velocities x_dot, theta_dot optional)"),
        (lambda: identify({k: v[:19] for k, v in columns.items()}, known=mech, settings=fit),
         ValueError, "column t: has 19 rows; a fit needs at least 20"),
        (lambda: identify(dict(columns, u=columns["u"][:-1]), known=mech, settings=fit),
         ValueError, "column u: has 240 rows, column t has 241"),
        (lambda: identify(dict(columns, x_dot=columns["x"][:-1]), known=mech, settings=fit),
         ValueError, "column x_dot: has 240 rows, column t has 241"),
        (lambda: identify(dict(columns, t=columns["t"][::-1]), known=mech, settings=fit),
         ValueError, "column t: a mechanism's log must be uniformly sampled (every step "
                     "within 1e-6 of -0.005 s) and increasing"),
        (lambda: identify(columns, columns["x"], known=mech, settings=fit), ValueError,
         "t: for the cart_pole mechanism give the whole log as t (a mapping of columns by "
         "state name and input name), without x, theta, u, x_dot, theta_dot"),
        (lambda: validate(mech, columns, theta_dot=columns["x"]), ValueError,
         "t: for the cart_pole mechanism give the whole log as t"),
    ]
    for call, kind, words in cases:
        with pytest.raises(kind) as info:
            call()
        assert str(info.value).startswith(words), str(info.value)
    t = np.arange(20) * 1e-3                   # 20 rows are enough; nothing moves M
    with pytest.warns(IdentifiabilityWarning, match=r"^M: not identified by this log "
                                                     r"\(estimate 5, standard error inf\); "
                                                     r"excite it more or fix it$"):
        r = identify({"t": t, "x": 0 * t, "theta": 0 * t, "u": 0 * t}, known=mech,
                     settings=IdentificationSettings(fit=("M",), max_iter=1))
    assert r.stderr["M"] == math.inf
    n = MAX_ROWS + 1
    big = {"t": np.arange(n) * 1e-3, "x": np.zeros(n), "theta": np.zeros(n), "u": np.zeros(n)}
    with pytest.raises(ValueError, match=f"^t: the log has {n} rows, more than identify fits "
                                         f"\\({MAX_ROWS}\\); decimate it or fit a part of it$"):
        identify(big, known=mech, settings=fit)
    uneven = dict(columns, t=columns["t"] * (1 + 1e-5 * (np.arange(241) % 2)))
    with pytest.raises(ValueError, match="uniformly sampled"):
        identify(uneven, known=mech, settings=fit)
