"""What identify and validate accept and refuse: the settings (:class:`IdentificationSettings`
and the check of ``settings``) and the log's columns (one run, or a list of runs per column,
velocities measured in some runs only), read before any fit.

Every accepted form is checked by what is read from it, the arrays written out here by hand
(small logs of exactly representable numbers, so the expected values are exact); every
refusal by its exact words. No test fits anything: the refusals come before any work, and
the log is read by :func:`analysis.identification.fit._read_runs` alone.
"""
from __future__ import annotations

import math
import re
from types import MappingProxyType

import numpy as np
import pytest

from analysis import IdentificationSettings as Settings
from analysis import identify, validate
from analysis.identification.fit import _check_settings, _is_runs, _read_runs
from plant import PAPER

# Equivalent mutants (mutmut 3.8.1 on analysis/identification/fit.py, docs/testing.md), each
# named with the reason no input tells it from the code:
# - _read_runs: the one-column branch's test ``nm != "t"`` made ``nm != "XXtXX"`` or
#   ``nm != "T"`` (x__read_runs__mutmut_54, _55). That branch runs only when ``t`` is not a
#   list of runs (``several = _is_runs(t)`` is false), so for ``t`` itself ``_is_runs(v)`` is
#   already false and the name test decides nothing.

#: The fittable parameters as the documentation lists them.
FITTABLE_WORDS = ("M, m, l, J, b, mu, k_v, k_e, stiction_ratio, stribeck_velocity, "
                  "mu_asymmetry")
FITTABLE_REPR = ("('M', 'm', 'l', 'J', 'b', 'mu', 'k_v', 'k_e', 'stiction_ratio', "
                 "'stribeck_velocity', 'mu_asymmetry')")
TWO_PI = "6.283185307179586"                 # repr(2 pi), the bound of theta_offset


def _refused(kind, words, f, *args, **kwargs):
    """``f(*args, **kwargs)`` raises exactly ``kind`` with exactly ``words``."""
    with pytest.raises(Exception) as info:
        f(*args, **kwargs)
    assert type(info.value) is kind, (type(info.value), str(info.value))
    assert str(info.value) == words


def _log(n=200, shift=0):
    """A small log by hand: ``n`` samples 10 ms apart; ``x``, ``theta`` and ``u`` dyadic
    fractions (so offsets and sign changes are exact), the columns different from each
    other."""
    k = np.arange(n) + shift
    return k / 100, (k % 5) / 256, (k % 8) / 1024, (k % 3) - 1.0


# --------------------------------------------------------------------------- _is_runs
@pytest.mark.parametrize("value,runs", [
    ([np.zeros(3), np.ones(2)], True),                    # two runs of different lengths
    ((np.zeros(3), np.ones(2)), True),                    # a tuple of runs
    ([np.zeros(3)], True),                                # a list holding one run
    ([[0.0, 0.1], [0.2, 0.3, 0.4]], True),                # runs as plain lists
    ([], False),                                          # no run at all
    ([0.0, 0.1, 0.2], False),                             # one column as a plain list
    ((0.0, 0.1, 0.2), False),
    (np.zeros(3), False),                                 # one column as an array
    (np.zeros((2, 3)), False),                            # an array is never a list of runs
    ([np.zeros(3), None], False),                         # a run missing
    ([np.zeros(3), np.zeros((2, 3))], False),             # a run that is not a column
    ([np.zeros(3), 0.5], False),
    (None, False),
    (3.0, False),
    ("abc", False),
])
def test_a_list_of_runs_is_a_list_or_tuple_of_columns(value, runs):
    assert _is_runs(value) is runs


# --------------------------------------------------------------------------- reading one run
def test_one_run_is_read_as_logged():
    t, x, th, u = _log()
    runs = _read_runs(t, x, th, u, None, None, Settings())
    assert runs.t.dtype == runs.x.dtype == runs.theta.dtype == runs.u.dtype == np.float64
    assert np.array_equal(runs.t, np.arange(200) / 100)
    assert np.array_equal(runs.x, (np.arange(200) % 5) / 256)
    assert np.array_equal(runs.theta, (np.arange(200) % 8) / 1024)
    assert np.array_equal(runs.u, (np.arange(200) % 3) - 1.0)
    assert runs.x_dot == [None] and runs.theta_dot == [None]
    assert runs.x_dot[0] is None and runs.theta_dot[0] is None
    assert runs.bounds.dtype == np.int64 and list(runs.bounds) == [0, 200]
    assert runs.n == 200


def test_one_run_may_be_given_as_plain_lists_of_numbers():
    t, x, th, u = _log()
    runs = _read_runs(t.tolist(), x.tolist(), th.tolist(), [int(v) for v in u], None,
                      (x / 2).tolist(), Settings())
    assert np.array_equal(runs.t, t) and np.array_equal(runs.x, x)
    assert np.array_equal(runs.theta, th) and np.array_equal(runs.u, u)
    assert runs.u.dtype == np.float64
    assert runs.x_dot[0] is None
    assert runs.theta_dot[0].dtype == np.float64
    assert np.array_equal(runs.theta_dot[0], (np.arange(200) % 5) / 512)


def test_the_angle_and_its_velocity_are_read_in_the_model_s_convention():
    """``theta = theta_sign (theta_logged - theta_offset)``, ``theta_dot`` times the sign;
    ``x`` and ``x_dot`` as logged. A log hanging about 2 rad whose angle grows the other way:
    logged ``2 + d`` reads ``-d`` exactly (dyadic numbers)."""
    t, x, d, u = _log()
    x_dot = (np.arange(200) % 7) / 64 - 0.25
    th_dot = (np.arange(200) % 6) / 32 + 0.125
    runs = _read_runs(t, x, 2.0 + d, u, x_dot, th_dot, Settings(theta_offset=2, theta_sign=-1))
    assert np.array_equal(runs.theta, -(np.arange(200) % 8) / 1024)
    assert np.array_equal(runs.theta_dot[0], -((np.arange(200) % 6) / 32 + 0.125))
    assert np.array_equal(runs.x_dot[0], (np.arange(200) % 7) / 64 - 0.25)
    assert np.array_equal(runs.x, x) and np.array_equal(runs.u, u) and np.array_equal(runs.t, t)
    # the offset alone: logged 2 + d reads d
    runs = _read_runs(t, x, 2.0 + d, u, x_dot, th_dot, Settings(theta_offset=2.0))
    assert np.array_equal(runs.theta, (np.arange(200) % 8) / 1024)
    assert np.array_equal(runs.theta_dot[0], th_dot)
    # the sign alone: logged d reads -d, the cart's velocity unchanged
    runs = _read_runs(t, x, d, u, x_dot, None, Settings(theta_sign=-1))
    assert np.array_equal(runs.theta, -d) and np.array_equal(runs.x_dot[0], x_dot)
    assert runs.theta_dot == [None]


def test_a_velocity_is_read_whichever_of_the_two_is_given():
    t, x, th, u = _log()
    v = (np.arange(200) % 9) / 128
    only_x = _read_runs(t, x, th, u, v, None, Settings())
    assert np.array_equal(only_x.x_dot[0], v) and only_x.theta_dot[0] is None
    only_theta = _read_runs(t, x, th, u, None, v, Settings())
    assert only_theta.x_dot[0] is None and np.array_equal(only_theta.theta_dot[0], v)


# --------------------------------------------------------------------------- several runs
def test_several_runs_are_laid_end_to_end_with_their_bounds():
    a, b = _log(200), _log(250, shift=3)
    xd_a = (np.arange(200) % 7) / 64
    thd_b = (np.arange(250) % 6) / 32 + 0.5
    runs = _read_runs([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], [a[3], b[3]],
                      [xd_a, None], [None, thd_b], Settings(theta_sign=-1))
    k = np.r_[np.arange(200), np.arange(250) + 3]
    assert np.array_equal(runs.t, k / 100) and np.array_equal(runs.x, (k % 5) / 256)
    assert np.array_equal(runs.theta, -(k % 8) / 1024)
    assert np.array_equal(runs.u, (k % 3) - 1.0)
    assert runs.bounds.dtype == np.int64 and list(runs.bounds) == [0, 200, 450]
    assert len(runs.x_dot) == 2 and np.array_equal(runs.x_dot[0], xd_a)
    assert runs.x_dot[1] is None and runs.theta_dot[0] is None
    assert np.array_equal(runs.theta_dot[1], -((np.arange(250) % 6) / 32 + 0.5))
    assert [len(p) for p in runs.pieces(runs.x)] == [200, 250]


def test_runs_may_be_tuples_a_single_run_in_a_list_and_velocities_in_every_run():
    a, b = _log(200), _log(220, shift=1)
    runs = _read_runs(tuple([a[0], b[0]]), (a[1], b[1]), (a[2], b[2]), (a[3], b[3]),
                      (a[1] * 2, b[1] * 4), [a[2], b[2]], Settings())
    assert list(runs.bounds) == [0, 200, 420]
    assert np.array_equal(runs.x_dot[0], a[1] * 2) and np.array_equal(runs.x_dot[1], b[1] * 4)
    assert np.array_equal(runs.theta_dot[0], a[2]) and np.array_equal(runs.theta_dot[1], b[2])
    one = _read_runs([a[0]], [a[1]], [a[2]], [a[3]], [None], None, Settings())
    assert list(one.bounds) == [0, 200] and np.array_equal(one.theta, a[2])
    assert one.x_dot == [None] and one.theta_dot == [None]
    none = _read_runs([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], [a[3], b[3]], [None, None],
                      None, Settings())
    assert none.x_dot == [None, None] and none.theta_dot == [None, None]


def _two(**change):
    """Two runs' columns (200 and 250 rows) as keyword arguments, some changed."""
    a, b = _log(200), _log(250)
    cols = dict(t=[a[0], b[0]], x=[a[1], b[1]], theta=[a[2], b[2]], u=[a[3], b[3]],
                x_dot=None, theta_dot=None)
    cols.update(change)
    return cols


def _read(cols, settings=None):
    return _read_runs(cols["t"], cols["x"], cols["theta"], cols["u"], cols["x_dot"],
                      cols["theta_dot"], Settings() if settings is None else settings)


def _list_words(name, k=2):
    return f"{name}: t is a list of {k} runs, so {name} must be a list of {k} columns too"


A, B = _log(200), _log(250)


@pytest.mark.parametrize("change,name", [
    (dict(u=A[3]), "u"),                                    # one column for two runs
    (dict(u=[A[3]]), "u"),                                  # a list of one run
    (dict(x=[A[1], B[1], B[1]]), "x"),                      # a list of three
    (dict(x=[A[1], None]), "x"),                            # a run missing
    (dict(theta=[A[2], np.zeros((2, 250))]), "theta"),      # a run that is not a column
    (dict(x_dot=A[1]), "x_dot"),                            # one velocity column
    (dict(x_dot=[A[1]]), "x_dot"),
    (dict(x_dot=[np.zeros((2, 200)), None]), "x_dot"),
    (dict(x_dot=[0.5, None]), "x_dot"),
    (dict(theta_dot=A[2]), "theta_dot"),                    # x_dot None, theta_dot wrong
    (dict(theta_dot=[A[2], B[2], B[2]]), "theta_dot"),
    (dict(theta_dot=[None]), "theta_dot"),
])
def test_several_runs_need_every_column_as_a_list_of_as_many_runs(change, name):
    _refused(ValueError, _list_words(name), _read, _two(**change))


@pytest.mark.parametrize("name", ["x", "theta", "u", "x_dot", "theta_dot"])
def test_a_list_of_runs_with_t_one_column_is_refused_by_its_name(name):
    a = _log()
    cols = dict(t=a[0], x=a[1], theta=a[2], u=a[3], x_dot=None, theta_dot=None)
    cols[name] = [a[1], a[1]]
    _refused(ValueError, f"{name} is a list of runs but t is one column; give t as a list of "
                         "runs too", _read, cols)


# --------------------------------------------------------------------------- bad columns
#: a non-finite value as the log's check names it (numpy's repr of the float64 read)
NOT_FINITE = f"value {np.float64(np.nan)!r} is not finite (NaN or inf); remove or fill the row"


def _with_nan(a, i):
    a = np.array(a, dtype=float)
    a[i] = np.nan
    return a


def test_a_bad_column_of_one_run_is_named_without_a_run():
    t, x, th, u = _log()
    _refused(ValueError, f"column theta, row 4 (sample index 3): {NOT_FINITE}",
             _read_runs, t, x, _with_nan(th, 3), u, None, None, Settings())
    _refused(ValueError, f"column theta, row 4 (sample index 3): {NOT_FINITE}",
             _read_runs, t, x, _with_nan(th, 3), u, None, None,
             Settings(theta_offset=1.0, theta_sign=-1))
    _refused(ValueError, "column theta: values must be numbers",
             _read_runs, t, x, ["a"] * 200, u, None, None, Settings())
    _refused(ValueError, "column theta: must be one-dimensional, got shape (2, 200)",
             _read_runs, t, x, np.zeros((2, 200)), u, None, None, Settings())
    _refused(ValueError, f"column x, row 8 (sample index 7): {NOT_FINITE}",
             _read_runs, t, _with_nan(x, 7), th, u, None, None, Settings())
    _refused(ValueError, f"column u, row 1 (sample index 0): {NOT_FINITE}",
             _read_runs, t, x, th, _with_nan(u, 0), None, None, Settings())
    _refused(ValueError, "column u: has 199 rows, column t has 200",
             _read_runs, t, x, th, u[:-1], None, None, Settings())
    _refused(ValueError, f"column x_dot, row 11 (sample index 10): {NOT_FINITE}",
             _read_runs, t, x, th, u, _with_nan(x, 10), None, Settings())
    _refused(ValueError, f"column theta_dot, row 2 (sample index 1): {NOT_FINITE}",
             _read_runs, t, x, th, u, None, _with_nan(th, 1), Settings())
    _refused(ValueError, "column x_dot: has 199 rows, column t has 200",
             _read_runs, t, x, th, u, x[:-1], None, Settings())
    _refused(ValueError, "column theta_dot: has 201 rows, column t has 200",
             _read_runs, t, x, th, u, None, np.r_[th, 0.0], Settings())
    _refused(ValueError, "column theta_dot: must be one-dimensional, got shape ()",
             _read_runs, t, x, th, u, None, 0.5, Settings())


def test_a_bad_column_of_several_runs_names_its_run():
    _refused(ValueError, f"run 2: column theta, row 6 (sample index 5): {NOT_FINITE}",
             _read, _two(theta=[A[2], _with_nan(B[2], 5)]))
    _refused(ValueError, f"run 1: column theta, row 1 (sample index 0): {NOT_FINITE}",
             _read, _two(theta=[_with_nan(A[2], 0), B[2]]))
    _refused(ValueError, "run 1: column x_dot: has 199 rows, column t has 200",
             _read, _two(x_dot=[A[1][:-1], None]))
    _refused(ValueError, "run 2: column x_dot: has 200 rows, column t has 250",
             _read, _two(x_dot=[None, A[1]]))
    _refused(ValueError, f"run 2: column theta_dot, row 3 (sample index 2): {NOT_FINITE}",
             _read, _two(theta_dot=[None, _with_nan(B[2], 2)]))
    _refused(ValueError, "run 2: column u: has 200 rows, column t has 250",
             _read, _two(u=[A[3], A[3]]))
    _refused(ValueError, f"run 3: column theta, row 10 (sample index 9): {NOT_FINITE}",
             _read_runs, [A[0]] * 3, [A[1]] * 3, [A[2], A[2], _with_nan(A[2], 9)],
             [A[3]] * 3, None, None, Settings())


# --------------------------------------------------------------------------- the log's size
def _still(n):
    """``n`` samples 1 ms apart of a cart and rod at rest (no motion: no angle convention
    to read, so nothing to warn of)."""
    z = np.zeros(n)
    return np.arange(n) / 1000, z, z, z


def test_a_log_of_max_rows_is_read_and_one_row_more_is_refused():
    from analysis.identification.fit import MAX_ROWS

    assert MAX_ROWS == 100_000
    runs = _read_runs(*_still(100_000), None, None, Settings())
    assert list(runs.bounds) == [0, 100_000]
    words = ("t: the log has 100001 rows, more than identify fits (100000, a few minutes); "
             "decimate it or fit a part of it")
    _refused(ValueError, words, _read_runs, *_still(100_001), None, None, Settings())
    # the rows of all the runs count together, whichever run is the longer
    a, b = _still(50_000), _still(50_001)
    _refused(ValueError, words, _read_runs, *[[a[i], b[i]] for i in range(4)], None, None,
             Settings())
    _refused(ValueError, words, _read_runs, *[[b[i], a[i]] for i in range(4)], None, None,
             Settings())
    c = _still(40_000)
    _refused(ValueError, "t: the log has 130001 rows, more than identify fits (100000, a few "
                         "minutes); decimate it or fit a part of it",
             _read_runs, *[[c[i], c[i], b[i]] for i in range(4)], None, None, Settings())
    two = _read_runs(*[[a[i], a[i]] for i in range(4)], None, None, Settings())
    assert list(two.bounds) == [0, 50_000, 100_000]


# --------------------------------------------------------------------------- the settings
def test_the_settings_default_to_the_documented_fit():
    s = Settings()
    assert s.fit == ("M", "m", "l", "mu", "b") and type(s.fit) is tuple
    assert s.friction is None and s.initial is None and s.actuator is None
    assert s.segment == 0.5 and type(s.segment) is float
    assert s.integrator == "rk4"
    assert s.max_iter == 100 and type(s.max_iter) is int
    assert s.theta_offset == 0.0 and type(s.theta_offset) is float
    assert s.theta_sign == 1 and type(s.theta_sign) is int


def test_the_settings_store_what_they_accept_as_plain_checked_values():
    s = Settings(fit=["l", "mu"], initial={"l": 1, "mu": np.float32(0.25)}, segment=2,
                 max_iter=np.int64(7), theta_offset=1, theta_sign=-1.0)
    assert s.fit == ("l", "mu") and type(s.fit) is tuple
    assert isinstance(s.initial, MappingProxyType) and dict(s.initial) == {"l": 1.0, "mu": 0.25}
    assert type(s.initial["l"]) is float and type(s.initial["mu"]) is float
    with pytest.raises(TypeError):
        s.initial["l"] = 2.0                               # read-only
    assert s.segment == 2.0 and type(s.segment) is float
    assert s.max_iter == 7 and type(s.max_iter) is int
    assert s.theta_offset == 1.0 and type(s.theta_offset) is float
    assert s.theta_sign == -1 and type(s.theta_sign) is int
    assert Settings(fit=(n for n in ("M", "b"))).fit == ("M", "b")       # any iterable
    assert Settings(theta_sign=np.int64(-1)).theta_sign == -1
    assert type(Settings(theta_sign=np.int64(-1)).theta_sign) is int
    assert Settings(theta_sign=1).theta_sign == 1
    assert Settings(initial={}).initial == {}


def test_a_mechanism_s_parameter_names_are_kept_for_identify_to_check():
    assert Settings(fit=("Mp", "Lp")).fit == ("Mp", "Lp")
    assert Settings(fit=("q",)).fit == ("q",)
    assert Settings(fit=("q",), initial={"q": 2}).initial == {"q": 2.0}


@pytest.mark.parametrize("name", ["none", "paper", "coulomb", "stiction", "stribeck", None])
def test_every_friction_model_is_accepted(name):
    assert Settings(friction=name).friction == name


@pytest.mark.parametrize("name", ["rk4", "semi-implicit", "euler", "paper"])
def test_every_integrator_is_accepted(name):
    assert Settings(integrator=name).integrator == name


@pytest.mark.parametrize("name", ["force", "voltage", "command", None])
def test_every_actuator_is_accepted(name):
    assert Settings(actuator=name).actuator == name


@pytest.mark.parametrize("name,low,high", [
    ("segment", 5e-324, 1000.0),                     # (0, MAX_SEGMENT]
    ("max_iter", 1, 10_000),                         # 1..MAX_ITER
    ("theta_offset", -2 * math.pi, 2 * math.pi),     # [-2 pi, 2 pi]
])
def test_the_ranges_hold_their_ends(name, low, high):
    assert getattr(Settings(**{name: low}), name) == low
    assert getattr(Settings(**{name: high}), name) == high


@pytest.mark.parametrize("kwargs,kind,words", [
    # fit
    (dict(fit="M"), TypeError, f"fit must be a sequence of names from {FITTABLE_REPR}, got 'M'"),
    (dict(fit=3), TypeError, f"fit must be a sequence of names from {FITTABLE_REPR}, got 3"),
    (dict(fit=None), TypeError,
     f"fit must be a sequence of names from {FITTABLE_REPR}, got None"),
    (dict(fit=("M", "g")), ValueError,
     f"fit: cannot fit 'g'; choose from {FITTABLE_WORDS} (or, for a mechanism, names of its "
     "parameters)"),
    (dict(fit=("g", "M")), ValueError,
     f"fit: cannot fit 'g'; choose from {FITTABLE_WORDS} (or, for a mechanism, names of its "
     "parameters)"),
    (dict(fit=("M", 3)), ValueError,
     f"fit: cannot fit 3; choose from {FITTABLE_WORDS} (or, for a mechanism, names of its "
     "parameters)"),
    (dict(fit=(3,)), ValueError,
     f"fit: cannot fit 3; choose from {FITTABLE_WORDS} (or, for a mechanism, names of its "
     "parameters)"),
    (dict(fit=("a b",)), ValueError,
     f"fit: cannot fit 'a b'; choose from {FITTABLE_WORDS} (or, for a mechanism, names of its "
     "parameters)"),
    (dict(fit=("M", "M")), ValueError,
     "fit must name each parameter once (at least one), got ('M', 'M')"),
    (dict(fit=()), ValueError, "fit must name each parameter once (at least one), got ()"),
    (dict(fit=[]), ValueError, "fit must name each parameter once (at least one), got ()"),
    # friction
    (dict(friction="sticky"), ValueError,
     "friction must be one of 'none', 'paper', 'coulomb', 'stiction', 'stribeck' or None; "
     "got 'sticky'"),
    (dict(friction=3), ValueError,
     "friction must be one of 'none', 'paper', 'coulomb', 'stiction', 'stribeck' or None; "
     "got 3"),
    # initial
    (dict(initial=[("M", 1.0)]), TypeError,
     "initial must be a mapping of names to values, got list"),
    (dict(initial=2.0), TypeError, "initial must be a mapping of names to values, got float"),
    (dict(initial={"g": 1.0}), ValueError,
     "initial: 'g' is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
    (dict(initial={"z": 1.0, "g": 1.0, "M": 1.0}), ValueError,
     "initial: 'g' is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
    (dict(fit=("l",), initial={"M": 1.0}), ValueError,
     "initial: 'M' is not a fitted parameter (('l',))"),
    (dict(initial={3: 1.0}), ValueError,
     "initial: 3 is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
    (dict(initial={"g": 1.0, 3: 1.0}), ValueError,           # names of several types: by str
     "initial: 3 is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
    (dict(initial={("M",): 1.0, "M": 1.0}), ValueError,
     "initial: ('M',) is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
    (dict(initial={"M": float("nan")}), ValueError, "initial['M'] must be finite, got nan"),
    (dict(initial={"M": "1"}), TypeError, "initial['M'] must be a real number, got str"),
    # segment
    (dict(segment=0.0), ValueError, "segment must be > 0.0, got 0.0"),
    (dict(segment=-1), ValueError, "segment must be > 0.0, got -1.0"),
    (dict(segment=1000.0000000000001), ValueError,
     "segment must be <= 1000.0, got 1000.0000000000001"),
    (dict(segment=math.inf), ValueError, "segment must be finite, got inf"),
    (dict(segment="1"), TypeError, "segment must be a real number, got str"),
    # integrator
    (dict(integrator="leapfrog"), ValueError,
     "integrator must be one of 'paper', 'euler', 'semi-implicit', 'rk4'; got 'leapfrog'"),
    # max_iter
    (dict(max_iter=0), ValueError, "max_iter must be an integer in 1..10000, got 0"),
    (dict(max_iter=10_001), ValueError, "max_iter must be an integer in 1..10000, got 10001"),
    (dict(max_iter=5.0), ValueError, "max_iter must be an integer, got 5.0"),
    (dict(max_iter=True), ValueError, "max_iter must be an integer, got True"),
    # theta_offset
    (dict(theta_offset=7.0), ValueError, f"theta_offset must be <= {TWO_PI}, got 7.0"),
    (dict(theta_offset=-7.0), ValueError, f"theta_offset must be >= -{TWO_PI}, got -7.0"),
    (dict(theta_offset=6.283185307179587), ValueError,
     f"theta_offset must be <= {TWO_PI}, got 6.283185307179587"),
    (dict(theta_offset=-6.283185307179587), ValueError,
     f"theta_offset must be >= -{TWO_PI}, got -6.283185307179587"),
    (dict(theta_offset=None), TypeError, "theta_offset must be a real number, got NoneType"),
    # theta_sign
    (dict(theta_sign=2), ValueError, "theta_sign must be 1 or -1, got 2"),
    (dict(theta_sign=0), ValueError, "theta_sign must be 1 or -1, got 0"),
    (dict(theta_sign=-2), ValueError, "theta_sign must be 1 or -1, got -2"),
    (dict(theta_sign=0.5), ValueError, "theta_sign must be 1 or -1, got 0.5"),
    (dict(theta_sign="1"), ValueError, "theta_sign must be 1 or -1, got '1'"),
    (dict(theta_sign=True), ValueError, "theta_sign must be 1 or -1, got True"),
    # actuator
    (dict(actuator="pwm"), ValueError,
     "actuator must be one of 'force', 'voltage', 'command'; got 'pwm'"),
    (dict(actuator=1), ValueError, "actuator must be one of 'force', 'voltage', 'command'; got 1"),
])
def test_a_setting_out_of_its_range_is_refused_by_its_words(kwargs, kind, words):
    _refused(kind, words, Settings, **kwargs)


def test_a_numpy_bool_is_no_theta_sign():
    with pytest.raises(ValueError) as info:
        Settings(theta_sign=np.bool_(True))
    assert re.fullmatch(r"theta_sign must be 1 or -1, got (np\.)?True_?", str(info.value))


# --------------------------------------------------------------------------- settings given
def test_settings_are_an_identification_settings_or_none():
    assert _check_settings(None) == Settings()
    s = Settings(segment=0.25, theta_sign=-1)
    assert _check_settings(s) is s
    _refused(TypeError, "settings must be an IdentificationSettings or None, got dict",
             _check_settings, {"segment": 0.25})
    _refused(TypeError, "settings must be an IdentificationSettings or None, got str",
             _check_settings, "rk4")


# --------------------------------------------------------------------------- through the API
def test_identify_and_validate_refuse_a_bad_log_or_settings_before_any_work():
    t, x, th, u = _log()
    for call in (lambda *a, **k: identify(*a, **k), lambda *a, **k: validate(PAPER, *a, **k)):
        _refused(TypeError, "settings must be an IdentificationSettings or None, got dict",
                 call, t, x, th, u, settings={"segment": 0.25})
        _refused(ValueError, _list_words("u"), call, [t, t], [x, x], [th, th], u)
        _refused(ValueError, "theta is a list of runs but t is one column; give t as a list "
                             "of runs too", call, t, x, [th, th], u)
        _refused(ValueError, f"run 2: column theta, row 6 (sample index 5): {NOT_FINITE}",
                 call, [t, t], [x, x], [th, _with_nan(th, 5)], [u, u])
        _refused(ValueError, _list_words("x_dot"), call, [t, t], [x, x], [th, th], [u, u],
                 x_dot=x)
        _refused(ValueError, "run 1: column theta_dot: has 199 rows, column t has 200",
                 call, [t, t], [x, x], [th, th], [u, u], theta_dot=[th[:-1], None])
