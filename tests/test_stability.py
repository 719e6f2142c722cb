"""analysis.linear.stability against values worked out here: records built by hand and their
text written out, loops whose crossings, margins and closed-loop poles follow from the Routh
array or polynomials written by hand, python-control's ``stability_margins`` and
``disk_margins``, and the argument principle counted on a dense contour.

Equivalent mutants (mutmut 3.8.1 on ``analysis/linear/stability.py``; no input tells them
from the code) are named at the end of this module with the reason.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest

from analysis.linear import stability as st
from analysis.linear.loops import build_loop
from analysis.linear.stability import (Margins, disk_margins, frequency_grid, margins,
                                       margins_rows, margins_table, sampled_margins,
                                       sensitivity_peak, short_verdict)
from controllers import LQR, PID
from plant import PAPER, CartPole

# a unit pendulum: M = m = l = 1, J = 0, g = 2, so theta / u = 1 / (s^2 - 4) (the loop of a
# transfer-function controller C is L = -C P; the cart's double pole at s = 0 stays outside)
UNIT = CartPole(dataclasses.replace(PAPER, M=1.0, m=1.0, l=1.0, J=0.0, g=2.0, mu=0.0, b=0.0,
                                    friction="none", name="unit"))
P_DEN = np.array([1.0, 0.0, -4.0])


def record(**kw):
    """A Margins built by hand (round numbers, so its text can be written out)."""
    base = dict(
        controller="C", loop=None, dt=0.0, gain_margins=(0.5, 4.0),
        gain_margins_db=(-6.0206, 12.0412), gain_margin_frequencies=(math.nan, 3.0),
        phase_margin=45.0, gain_crossover_frequency=2.0, delay_margin=0.25, ms=1.5,
        ms_frequency=2.5, mt=1.25, mt_frequency=1.75, disk_margin=0.5,
        disk_gain_margin_db=4.4370, disk_phase_margin=28.0725,
        phase_crossovers=((3.0, 4.0),), gain_crossovers=((2.0, 45.0),),
        open_loop_poles=np.array([2.0, -2.0, -10.0], dtype=complex), open_loop_rhp_poles=1,
        nyquist_encirclements=-1, nyquist_response=None,
        closed_loop_poles=np.array([-1.0, -2.0 + 3.0j, -2.0 - 3.0j], dtype=complex),
        closed_loop_rhp_poles=0, uncontrolled_modes=np.zeros(0, dtype=complex),
        internal_poles=np.array([-1.0, -2.0 + 3.0j, -2.0 - 3.0j], dtype=complex),
        loop_stable=True, stable=True, consistent=True, verdict="stable")
    base.update(kw)
    return Margins(**base)


# --- the text of a record ---------------------------------------------------------------------
def test_a_records_text_is_every_margin_on_its_own_line():
    assert str(record()).splitlines() == [
        "Margins of C (loop broken at the plant input)",
        "  verdict               stable",
        "  gain margin, lower    0.5 (-6.02 dB)",
        "  gain margin, upper    4 (12.04 dB) at 3 rad/s",
        "  phase margin          45.00 deg at 2 rad/s",
        "  delay margin          250 ms",
        "  Ms = max|S|           1.5 at 2.5 rad/s",
        "  Mt = max|T|           1.25 at 1.75 rad/s",
        "  disk margin           alpha 0.5, 4.44 dB, 28.07 deg",
        "  open-loop poles       [-10, -2, 2] (1 unstable)",
        "  Nyquist count N       -1 (clockwise around -1)",
        "  closed-loop poles     [-2±3j, -1] (0 unstable)",
        "  N + P = Z             -1 + 1 = 0",
        "  internally stable     yes (all 3 poles of the full loop, every plant mode included)"]


def test_a_discrete_records_text_names_dt_the_z_plane_and_an_undecided_count():
    r = record(dt=0.01, gain_margin_frequencies=(0.5, math.nan), consistent=None,
               gain_margins=(0.0, math.inf), gain_margins_db=(-math.inf, math.inf),
               phase_margin=math.inf, gain_crossover_frequency=math.nan,
               delay_margin=math.inf, uncontrolled_modes=np.ones(2, dtype=complex),
               stable=False, internal_poles=np.zeros(5, dtype=complex))
    lines = str(r).splitlines()
    assert lines[0] == "Margins of C (loop broken at the plant input, discrete dt=0.01 s)"
    assert lines[2] == "  gain margin, lower    0 (-inf dB) at 0.5 rad/s"
    assert lines[3] == "  gain margin, upper    inf (inf dB)"
    assert lines[4] == "  phase margin          inf deg at n/a"
    assert lines[5] == "  delay margin          inf ms"
    assert lines[12] == "  N + P = Z             -1 + 1 ? 0"
    assert lines[13] == "  outside the loop      [1, 1] (z-plane: cart modes the controller " \
                        "does not see)"
    assert lines[14] == "  internally stable     no (all 5 poles of the full loop, every " \
                        "plant mode included)"
    assert str(record(consistent=False)).splitlines()[12] == "  N + P = Z             -1 + 1 != 0"
    # whole numbers keep their two decimals where the format says so
    lines = str(record(gain_margins_db=(-6.0, 12.0), phase_margin=45.0,
                       disk_gain_margin_db=4.0, disk_phase_margin=28.0)).splitlines()
    assert lines[2] == "  gain margin, lower    0.5 (-6.00 dB)"
    assert lines[3] == "  gain margin, upper    4 (12.00 dB) at 3 rad/s"
    assert lines[8] == "  disk margin           alpha 0.5, 4.00 dB, 28.00 deg"
    s_plane = str(record(uncontrolled_modes=np.zeros(2, dtype=complex))).splitlines()[13]
    assert s_plane.startswith("  outside the loop      [0, 0] (s-plane: ")


def test_values_print_as_n_a_infinities_or_in_their_format_with_the_unit():
    f = st._fmt_value
    assert f(None) == "n/a" and f(math.nan, " dB") == "n/a"
    assert f(math.inf, " dB") == "inf dB" and f(-math.inf, " dB") == "-inf dB"
    assert f(1.23456) == "1.235" and f(2.5, " ms", "{:.2f}") == "2.50 ms"
    assert f(3) == "3"                                  # an int is a number, not n/a
    assert f(1.23456e-5) == "1.235e-05" and f(2e6, " rad/s") == "2e+06 rad/s"


def test_poles_print_sorted_by_real_part_one_entry_per_conjugate_pair():
    f = st._fmt_poles
    assert f(np.zeros(0, dtype=complex)) == "none"
    assert f([]) == "none"
    assert f(np.array([1.0, -3.0 - 4.0j, -3.0 + 4.0j, -0.0])) == "[-3±4j, 0, 1]"
    # an imaginary part within 1e-9 of the magnitude (or of 1) counts as real
    assert f(np.array([2.0 + 1e-12j, 5e3 + 4e-6j])) == "[2, 5000]"
    assert f(np.array([2.0 + 2.1e-9j])) == "[2±2.1e-09j]"   # above 1e-9 |z|
    assert f(np.array([0.5 + 1.5e-9j, 0.5 - 1.5e-9j])) == "[0.5±1.5e-09j]"
    assert f(np.array([-1.0 + 1e-9j, 4.0 + 4e-9j])) == "[-1, 4]"   # at the bound: real
    # a negative zero prints as 0, on the real axis and off it
    assert f(np.array([complex(-0.0, 2.0), complex(-0.0, -2.0)])) == "[0±2j]"


def test_the_nyquist_cell_reads_as_counted_or_n_a():
    def row(c):
        return SimpleNamespace(consistent=c, nyquist_encirclements=-1, open_loop_rhp_poles=1,
                               closed_loop_rhp_poles=0)
    assert st._nyquist_check(row(None)) == "n/a"
    assert st._nyquist_check(row(True)) == "-1+1=0"
    assert st._nyquist_check(row(False)) == "-1+1!=0"


def test_as_dict_holds_every_scalar_field_and_poles_as_lists():
    r = record(loop="the loop", nyquist_response="the curve")
    d = r.as_dict()
    names = [f.name for f in dataclasses.fields(Margins)]
    assert list(d) == [n for n in names if n not in ("loop", "nyquist_response")]
    assert d["open_loop_poles"] == [2.0, -2.0, -10.0]
    assert type(d["open_loop_poles"]) is list and type(d["uncontrolled_modes"]) is list
    assert d["gain_margins"] == (0.5, 4.0) and d["verdict"] == "stable"
    assert d["phase_margin"] == 45.0 and d["consistent"] is True


# --- the short verdict and the table ----------------------------------------------------------
def test_the_short_verdict_names_the_stable_the_cart_the_marginal_and_the_unstable():
    assert short_verdict(record()) == "stable"
    cart = record(stable=False, uncontrolled_modes=np.zeros(2, dtype=complex))
    assert short_verdict(cart) == "not internally stable: cart s = 0, 0"
    cart_z = record(stable=False, dt=0.001, uncontrolled_modes=np.ones(1, dtype=complex))
    assert short_verdict(cart_z) == "not internally stable: cart z = 1"
    on_axis = np.array([-1.0, 3.0j, -3.0j])
    assert short_verdict(record(stable=False, loop_stable=False,
                                closed_loop_poles=on_axis)) == "marginal: 2 poles on the axis"
    one_on = np.array([-1.0, 0.0])
    assert short_verdict(record(stable=False, loop_stable=False,
                                closed_loop_poles=one_on)) == "marginal: 1 pole on the axis"
    on_circle = np.array([0.5, np.exp(0.3j), np.exp(-0.3j)])
    assert short_verdict(record(stable=False, loop_stable=False, dt=0.01,
                                closed_loop_poles=on_circle)) == \
        "marginal: 2 poles on the unit circle"
    assert short_verdict(record(stable=False, loop_stable=False, closed_loop_rhp_poles=1,
                                closed_loop_poles=np.array([1.0, 3.0j, -3.0j]))) == \
        "unstable: 1 pole Re s > 0"
    assert short_verdict(record(stable=False, loop_stable=False, closed_loop_rhp_poles=2,
                                dt=0.01, closed_loop_poles=np.array([1.5, -1.5, 0.2]))) == \
        "unstable: 2 poles |z| > 1"
    with pytest.raises(TypeError, match=r"^mr must be a Margins, got str$"):
        short_verdict("stable")


def test_a_table_row_holds_each_margin_in_its_format():
    header, rows = margins_rows([record(), record(controller="D", gain_margins=(0.0, math.inf),
                                               gain_margins_db=(-math.inf, math.inf),
                                               consistent=None, ms=math.inf, mt=math.nan)])
    assert header == ("controller", "GM low", "GM low dB", "GM high", "PM deg", "DM ms", "Ms",
                      "Mt", "N+P=Z", "verdict")
    assert rows[0] == ("C", "0.5", "-6.02", "4", "45.00", "250.00", "1.500", "1.250",
                       "-1+1=0", "stable")
    assert rows[1] == ("D", "0", "-inf", "inf", "45.00", "250.00", "inf", "n/a", "n/a",
                       "stable")
    # three significant digits for the gain margins, in e-notation where small or large
    _, (row,) = margins_rows([record(gain_margins=(0.12345, 1.2345e5))])
    assert row[1:4] == ("0.123", "-6.02", "1.23e+05")
    _, (row,) = margins_rows([record(gain_margins=(1.2345e-5, 98765.0))])
    assert (row[1], row[3]) == ("1.23e-05", "9.88e+04")
    assert margins_rows(()) == (header, [])
    assert margins_rows(iter([record()]))[1] == rows[:1]     # any iterable, read once
    with pytest.raises(TypeError, match=r"^results must hold Margins, got int$"):
        margins_rows([record(), 3])


def test_the_table_aligns_names_and_verdicts_left_and_numbers_right():
    lines = margins_table([record(), record(controller="long name", phase_margin=5.0,
                                            stable=False, loop_stable=True,
                                            uncontrolled_modes=np.zeros(2, dtype=complex))])
    lines = lines.splitlines()
    assert lines[0] == ("controller  GM low  GM low dB  GM high  PM deg   DM ms     Ms     Mt   "
                        "N+P=Z  verdict")
    assert lines[2] == ("C              0.5      -6.02        4   45.00  250.00  1.500  "
                        "1.250  -1+1=0  stable")
    assert lines[3] == ("long name      0.5      -6.02        4    5.00  250.00  1.500  "
                        "1.250  -1+1=0  not internally stable: cart s = 0, 0")
    with pytest.raises(TypeError, match="results"):
        margins_table(["x"])


# --- loops written out by hand on the unit pendulum -------------------------------------------
def tf_loop(c_num, c_den=(1.0,)):
    """``L(jw) = -C(jw) / ((jw)^2 - 4)`` from the controller's coefficients."""
    def L(w):
        s = 1j * np.asarray(w, dtype=float)
        return -np.polyval(c_num, s) / (np.polyval(c_den, s) * np.polyval(P_DEN, s))
    return L


def dense_peaks(L, w_lo=1e-4, w_hi=1e4, n=400_001):
    """``max |S|``, ``max |T|`` and ``1 / max |S - 1/2|`` on a dense logarithmic grid."""
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    v = L(w)
    s = 1.0 / (1.0 + v)
    return (np.abs(s).max(), w[np.argmax(np.abs(s))], np.abs(v * s).max(),
            w[np.argmax(np.abs(v * s))], 1.0 / np.abs(s - 0.5).max())


def test_a_loop_with_a_lower_and_an_upper_gain_margin_against_its_routh_array():
    """``C = -4000 (s + 1) / (s + 20)^2``: ``L = 4000 (s + 1) / ((s^2 - 4)(s + 20)^2)``. For
    the loop gain scaled by k (K = 4000 k) the characteristic polynomial is
    ``s^4 + 40 s^3 + 396 s^2 + (K - 160) s + (K - 1600)``; its Routh array has the rows
    ``(1, 396, K - 1600)``, ``(40, K - 160)``, ``((16000 - K) / 40, K - 1600)`` and
    ``(K - 160) - 1600 (K - 1600) / (16000 - K)``: stable iff ``1600 < K < 14560``, i.e.
    ``0.4 < k < 3.64``. At K = 1600 the root is s = 0 (a crossing at w = 0); at K = 14560
    the auxiliary polynomial ``36 s^2 + 12960`` gives ``w = sqrt(360)``."""
    c_num, c_den = [-4000.0, -4000.0], [1.0, 40.0, 400.0]
    c = ct.tf(c_num, c_den)
    m = margins(UNIT, c)
    assert m.loop_stable and not m.stable
    assert m.gain_margins == pytest.approx((0.4, 3.64), rel=1e-12)
    assert m.gain_margin_frequencies == pytest.approx((0.0, math.sqrt(360.0)), rel=1e-12)
    assert m.gain_margins_db == pytest.approx((20 * math.log10(0.4), 20 * math.log10(3.64)),
                                              rel=1e-12)
    assert [w for w, _ in m.phase_crossovers] == pytest.approx([0.0, math.sqrt(360.0)])
    # the phase margin and its crossover: |L| = 1 is, in W = w^2,
    # 4000^2 (W + 1) = (W + 4)^2 (W + 400)^2, a quartic written out here
    quartic = np.polysub(np.polymul(np.polymul([1, 4], [1, 4]), np.polymul([1, 400], [1, 400])),
                         [16e6, 16e6])
    big = [r.real for r in np.roots(quartic) if abs(r.imag) < 1e-9 and r.real > 0]
    assert len(big) == 1 and len(m.gain_crossovers) == 1
    wc = math.sqrt(big[0])
    L = tf_loop(c_num, c_den)
    pm = math.degrees(np.angle(-L(wc)))
    assert m.gain_crossover_frequency == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    assert m.delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    gm, pm_ct, _, wpc, wgc, _ = ct.stability_margins(ct.tf([4000.0, 4000.0],
                                                           np.polymul(P_DEN, c_den)))
    assert pm_ct == pytest.approx(m.phase_margin, rel=1e-9) and wgc == pytest.approx(wc)
    ms, w_ms, mt, w_mt, alpha = dense_peaks(L)
    assert m.ms == pytest.approx(ms, rel=1e-6) and m.ms_frequency == pytest.approx(w_ms, rel=1e-3)
    # |T| rises towards its value at w = 0, T(0) = L(0) / (1 + L(0)) = -2.5 / -1.5 = 5/3,
    # below the logarithmic grid (it starts two decades below the slowest feature): Mt is
    # taken there
    assert mt == pytest.approx(5.0 / 3.0, rel=1e-8)
    assert m.mt == pytest.approx(5.0 / 3.0, rel=1e-12) and m.mt_frequency == 0.0
    assert m.disk_margin == pytest.approx(alpha, rel=1e-6)
    # open loop: 2, -2 and the double pole at -20; P = 1, Z = 0, so N = -1
    np.testing.assert_allclose(np.sort(m.open_loop_poles.real), [-20, -20, -2, 2], atol=1e-6)
    assert (m.open_loop_rhp_poles, m.nyquist_encirclements, m.closed_loop_rhp_poles) == \
        (1, -1, 0)
    np.testing.assert_allclose(np.sort_complex(m.closed_loop_poles),
                               np.sort_complex(np.roots([1, 40, 396, 4000 - 160, 4000 - 1600])),
                               rtol=1e-9)
    np.testing.assert_array_equal(m.uncontrolled_modes, [0, 0])
    np.testing.assert_allclose(np.sort_complex(m.internal_poles), np.sort_complex(
        np.concatenate([np.roots([1, 40, 396, 3840, 2400]), [0, 0]])), rtol=1e-9, atol=1e-12)
    assert m.consistent is True and m.dt == 0.0
    for name in ("open_loop_poles", "closed_loop_poles", "uncontrolled_modes",
                 "internal_poles"):
        arr = getattr(m, name)
        assert arr.dtype == complex and not arr.flags.writeable, name
        with pytest.raises(ValueError):
            arr[0] = 1.0
    assert m.verdict == ("rod loop stable; cart modes 0, 0 uncontrolled: not internally "
                         "stable; Nyquist consistent (N + P = Z)")
    assert m.controller == build_loop(UNIT, c, None).label == f"C(s) = {c.name} on theta"
    # the loop as python-control holds it: unreduced, named, continuous
    np.testing.assert_array_equal(m.loop.num[0][0], [4000.0, 4000.0])
    np.testing.assert_array_equal(m.loop.den[0][0], [1.0, 40.0, 396.0, -160.0, -1600.0])
    assert (m.loop.input_labels, m.loop.output_labels, m.loop.name, m.loop.dt) == \
        (["u_in"], ["u_out"], "L", 0)
    assert m.nyquist_response.sysname == "L"


def test_a_biproper_loop_crosses_at_zero_and_at_infinity_with_every_peak_by_hand():
    """``C = 0.5 s^2 - s - 5``: ``L = -(0.5 s^2 - s - 5) / (s^2 - 4)``, ``1 + L = (0.5 s^2 + s
    + 1) / (s^2 - 4)``. Scaled by k the closed loop is ``(1 - k/2) s^2 + k s + (5k - 4)``:
    stable iff ``0.8 < k < 2``, the lower crossing at w = 0 (L(0) = -1.25), the upper at w =
    inf (L(inf) = -0.5). ``|L| = 1`` is ``0.75 W^2 + 2 W - 9 = 0`` (W = w^2), PM the angle of
    ``-L = (W/2 + 5 + jw) / (W + 4)``. ``|S|^2 = (W + 4)^2 / (1 + W^2 / 4)`` peaks at W = 1
    (Ms = sqrt(20)); ``|T|^2 = (W^2 + 24 W + 100) / (W^2 + 4)`` at ``W^2 + 8 W - 4 = 0``."""
    m = margins(UNIT, ct.tf([0.5, -1.0, -5.0], [1.0]))
    assert m.loop_stable
    assert m.gain_margins == pytest.approx((0.8, 2.0), rel=1e-12)
    assert m.gain_margin_frequencies[0] == 0.0 and m.gain_margin_frequencies[1] == math.inf
    assert m.gain_margins_db == pytest.approx((20 * math.log10(0.8), 20 * math.log10(2.0)))
    assert sorted(m.phase_crossovers) == [(0.0, pytest.approx(0.8)), (math.inf, 2.0)]
    W = (-2.0 + math.sqrt(4.0 + 27.0)) / 1.5
    wc = math.sqrt(W)
    pm = math.degrees(math.atan2(wc, W / 2 + 5))
    assert m.gain_crossover_frequency == pytest.approx(wc, rel=1e-12)
    assert m.phase_margin == pytest.approx(pm, rel=1e-12)
    assert m.delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-12)
    assert m.ms == pytest.approx(math.sqrt(20.0), rel=1e-12)
    assert m.ms_frequency == pytest.approx(1.0, rel=1e-6)
    wt2 = -4.0 + math.sqrt(20.0)
    assert m.mt == pytest.approx(math.sqrt((wt2 ** 2 + 24 * wt2 + 100) / (wt2 ** 2 + 4)),
                                 rel=1e-12)
    assert m.mt_frequency == pytest.approx(math.sqrt(wt2), rel=1e-6)
    assert sensitivity_peak(UNIT, ct.tf([0.5, -1.0, -5.0], [1.0])) == pytest.approx(
        math.sqrt(20.0), rel=1e-12)
    alpha = dense_peaks(tf_loop([0.5, -1.0, -5.0]))[4]
    assert m.disk_margin == pytest.approx(alpha, rel=1e-6)
    np.testing.assert_allclose(np.sort_complex(m.closed_loop_poles),
                               np.sort_complex(np.roots([0.5, 1.0, 1.0])), rtol=1e-12)
    assert (m.open_loop_rhp_poles, m.nyquist_encirclements, m.closed_loop_rhp_poles) == \
        (1, -1, 0)


def test_a_loop_whose_gain_stays_above_one_tolerates_no_delay():
    """``C = -2 (s^2 + s + 3)``: ``L = 2 (s^2 + s + 3) / (s^2 - 4)``, closed loop ``3 s^2 + 2 s
    + 2``. ``|L(inf)| = 2``: any delay makes ``1 + L e^{-s tau}`` vanish at some high
    frequency, so the delay margin is 0. Two gain crossovers, ``3 W^2 - 28 W + 20 = 0``; the
    phase margin is the one nearer 0 (the angle of ``-L = 2 (3 - W + jw) / (W + 4)``). One
    phase crossing, at w = 0 (L(0) = -1.5), none at w = inf (L(inf) = +2)."""
    m = margins(UNIT, ct.tf([-2.0, -2.0, -6.0], [1.0]))
    assert m.loop_stable and m.delay_margin == 0.0
    roots = sorted((28.0 + sg * math.sqrt(28.0 ** 2 - 240.0)) / 6.0 for sg in (-1, 1))
    pms = [math.degrees(math.atan2(math.sqrt(W), 3.0 - W)) for W in roots]
    assert [w for w, _ in m.gain_crossovers] == pytest.approx([math.sqrt(W) for W in roots])
    assert [p for _, p in m.gain_crossovers] == pytest.approx(pms, rel=1e-9)
    assert m.phase_margin == pytest.approx(pms[0], rel=1e-9)          # 21.7 deg, not 152.2
    assert m.gain_crossover_frequency == pytest.approx(math.sqrt(roots[0]), rel=1e-9)
    assert m.gain_margins[0] == pytest.approx(1 / 1.5) and m.gain_margins[1] == math.inf
    assert m.gain_margins_db[1] == math.inf
    assert math.isnan(m.gain_margin_frequencies[1]) and m.gain_margin_frequencies[0] == 0.0
    assert m.phase_crossovers == ((0.0, pytest.approx(1 / 1.5)),)
    # S = (s^2 - 4) / (3 s^2 + 2 s + 2) -> 1/3 at w = inf; T -> 2/3
    L = tf_loop([-2.0, -2.0, -6.0])
    ms, _, mt, _, alpha = dense_peaks(L)
    assert m.ms == pytest.approx(ms, rel=1e-6) and m.mt == pytest.approx(mt, rel=1e-6)
    assert m.disk_margin == pytest.approx(alpha, rel=1e-6)


def test_a_loop_above_one_at_every_frequency_has_no_crossover_and_no_delay_margin():
    """``C = -2 (s^2 + 3 s + 5)``: ``|L|^2 = 4 (W^2 - W + 25) / (W + 4)^2 > 1`` for every W
    (``3 W^2 - 12 W + 84`` has no real root), closed loop ``3 s^2 + 6 s + 6``: stable, no
    gain crossover (PM = inf), and ``|L(inf)| = 2``: delay margin 0. With ``|L(inf)| = 1``
    exactly (``C = -(s^2 + s + 5)``, closed loop ``2 s^2 + s + 1``), ``1 + L e^{-s tau}`` is
    of neutral type with roots approaching the axis for every tau > 0: also 0, although
    one gain crossover (``17 W = 9``) exists."""
    m = margins(UNIT, ct.tf([-2.0, -6.0, -10.0], [1.0]))
    assert m.loop_stable and m.gain_crossovers == ()
    assert m.phase_margin == math.inf and math.isnan(m.gain_crossover_frequency)
    assert m.delay_margin == 0.0
    # the same C written over a denominator 0.1: L = 0.2 (s^2 + s + 3) / (0.1 (s^2 - 4)) keeps
    # |L(inf)| = 2 (the leading coefficients' ratio, not their product 0.02)
    scaled = margins(UNIT, ct.tf([-0.2, -0.2, -0.6], [0.1]))
    assert scaled.loop_stable and scaled.delay_margin == 0.0
    one = margins(UNIT, ct.tf([-1.0, -1.0, -5.0], [1.0]))
    assert one.loop_stable and len(one.gain_crossovers) == 1
    assert one.gain_crossovers[0][0] == pytest.approx(math.sqrt(9.0 / 17.0), rel=1e-12)
    assert one.delay_margin == 0.0

def test_an_unstable_and_a_marginal_loop_report_no_margins_and_say_why():
    """``C = 8``: ``1 + L = (s^2 - 12) / (s^2 - 4)``, a closed-loop pole at +sqrt(12);
    ``C = -8``: ``s^2 + 4``, poles at +-2j on the axis."""
    u = margins(UNIT, ct.tf([8.0], [1.0], 0))
    assert not u.loop_stable and not u.stable and u.closed_loop_rhp_poles == 1
    for v in (*u.gain_margins, *u.gain_margins_db, *u.gain_margin_frequencies, u.phase_margin,
              u.gain_crossover_frequency, u.delay_margin, u.ms_frequency, u.mt_frequency):
        assert math.isnan(v)
    assert u.ms == u.mt == math.inf
    assert (u.disk_margin, u.disk_gain_margin_db, u.disk_phase_margin) == (0.0, 0.0, 0.0)
    assert u.verdict == ("unstable: 1 closed-loop pole(s) in the right half-plane; cart modes "
                         "0, 0 uncontrolled: not internally stable; Nyquist consistent "
                         "(N + P = Z)")
    assert (u.nyquist_encirclements, u.open_loop_rhp_poles) == (0, 1) and u.consistent is True
    assert sensitivity_peak(UNIT, ct.tf([8.0], [1.0], 0)) == math.inf
    mg = margins(UNIT, ct.tf([-8.0], [1.0], 0))
    assert not mg.loop_stable and mg.consistent is None and mg.closed_loop_rhp_poles == 0
    assert mg.verdict == ("marginally stable: 2 closed-loop pole(s) on the imaginary axis; "
                          "cart modes 0, 0 uncontrolled: not internally stable")
    assert math.isnan(mg.phase_margin) and mg.ms == math.inf
    # the contour passes through the closed-loop poles +-2j: the count is python-control's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = ct.nyquist_response(ct.tf([8.0], [1.0, 0.0, -4.0]), warn_encirclements=False,
                                  warn_nyquist=False).count
    assert mg.nyquist_encirclements == ref
    assert sensitivity_peak(UNIT, ct.tf([-8.0], [1.0], 0)) == math.inf
    assert short_verdict(mg) == "marginal: 2 poles on the axis"


# --- state feedback, continuous and sampled ---------------------------------------------------
def test_a_continuous_lqr_keeps_the_return_difference_inequality():
    """Kalman's identity for an LQR: ``|1 + L(jw)| >= 1`` at every w, so ``Ms = 1`` (the
    limit at w = inf, L strictly proper), the lower gain margin at most 1/2, no upper one, a
    phase margin of at least 60 degrees; every plant mode is in the loop."""
    from .reference import linear_model

    plant = CartPole(PAPER)
    ctrl = LQR(plant)
    m = margins(plant, ctrl)
    assert m.stable and m.loop_stable and m.uncontrolled_modes.size == 0
    assert m.ms == 1.0 and m.ms_frequency == math.inf
    assert 0.0 < m.gain_margins[0] <= 0.5 and m.gain_margins[1] == math.inf
    assert m.phase_margin >= 60.0
    A, B = linear_model(PAPER)
    K = np.asarray(ctrl.K, dtype=float).reshape(1, -1)
    np.testing.assert_allclose(np.sort_complex(m.closed_loop_poles),
                               np.sort_complex(np.linalg.eigvals(A - B @ K)), rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(m.internal_poles),
                               np.sort_complex(np.linalg.eigvals(A - B @ K)), rtol=1e-8)
    assert m.verdict == ("stable (internally: all 4 closed-loop poles in the open left "
                         "half-plane); Nyquist consistent (N + P = Z)")
    assert short_verdict(m) == "stable"


def test_a_discrete_lqrs_crossings_lie_where_its_loop_on_the_unit_circle_is_real_or_unit():
    """``L(z) = K (zI - Ad)^-1 Bd`` on ``z = exp(j w dt)``, Ad and Bd the zero-order hold of
    the reference model: at each phase crossover L is real and ``k = -1 / L``; at the gain
    crossover ``|L| = 1`` and the phase margin is the angle of ``-L``; the upper crossing sits
    at the Nyquist frequency pi / dt, where z = -1."""
    from .reference import linear_model, zoh

    dt = 0.02
    plant = CartPole(PAPER)
    ctrl = LQR(plant, dt=dt)
    m = margins(plant, ctrl)
    A, B = zoh(*linear_model(PAPER), dt)
    K = np.asarray(ctrl.K, dtype=float).reshape(1, -1)

    def L(w):
        z = np.exp(1j * w * dt)
        return complex((K @ np.linalg.solve(z * np.eye(4) - A, B))[0, 0])

    assert m.dt == dt and m.stable
    assert (m.loop.dt, m.loop.name, m.loop.input_labels) == (dt, "L", ["u_in"])
    assert m.nyquist_response.sysname == "L_w"          # counted on the bilinear image
    assert len(m.phase_crossovers) == 2 and m.phase_crossovers[-1][0] == pytest.approx(
        math.pi / dt, rel=1e-12)
    for w, k in m.phase_crossovers:
        v = L(w)
        assert abs(v.imag) < 1e-7 * abs(v) and k == pytest.approx(-1.0 / v.real, rel=1e-7)
    assert m.gain_margins == pytest.approx(tuple(k for _, k in m.phase_crossovers))
    assert m.gain_margin_frequencies == pytest.approx(tuple(w for w, _ in m.phase_crossovers))
    (wc, pm), = m.gain_crossovers
    assert abs(L(wc)) == pytest.approx(1.0, rel=1e-8)
    assert pm == pytest.approx(math.degrees(np.angle(-L(wc))), rel=1e-8)
    assert m.delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(m.closed_loop_poles),
                               np.sort_complex(np.linalg.eigvals(A - B @ K)), rtol=1e-8)
    assert np.all(np.abs(m.closed_loop_poles) < 1.0)
    np.testing.assert_allclose(np.sort(m.open_loop_poles.real),
                               np.sort(np.linalg.eigvals(A).real), atol=1e-6)
    assert m.open_loop_rhp_poles == 1 and m.nyquist_encirclements == -1
    assert m.verdict == ("stable (internally: all 4 closed-loop poles inside the unit circle); "
                         "Nyquist consistent (N + P = Z)")
    ws = [w for w in (m.ms_frequency, m.mt_frequency)]
    assert all(0 < w <= math.pi / dt * (1 + 1e-12) for w in ws)
    # the disk margin on the unit circle: alpha = 1 / max |S - 1/2|, S = 1 / (1 + L(z)),
    # on a dense grid up to the Nyquist frequency (a grid's maximum lies at or below the peak)
    wg = np.linspace(1e-3, math.pi / dt, 20_001)
    zs = np.exp(1j * wg * dt)
    lv = (K @ np.linalg.solve(zs[:, None, None] * np.eye(4) - A, B))[:, 0, 0]
    alpha = 1.0 / np.abs(1.0 / (1.0 + lv) - 0.5).max()
    assert m.disk_margin == pytest.approx(alpha, rel=1e-4)


def test_a_sampled_pid_on_theta_names_the_carts_modes_at_z_equal_1():
    from analysis.linear.loops import SampledPID

    plant = CartPole(PAPER)
    good = margins(plant, SampledPID(PID(-200.0, -20.0, -100.0, dt=0.01)))
    np.testing.assert_array_equal(good.uncontrolled_modes, [1.0, 1.0])
    assert good.loop_stable and not good.stable
    assert good.verdict == ("rod loop stable; cart modes z = 1, 1 uncontrolled: not internally "
                            "stable; Nyquist consistent (N + P = Z)")
    assert short_verdict(good) == "not internally stable: cart z = 1, 1"
    bad = margins(plant, SampledPID(PID(200.0, 20.0, 100.0, dt=0.01)))
    assert bad.closed_loop_rhp_poles == int(np.sum(np.abs(bad.closed_loop_poles) > 1.0)) == 1
    assert bad.verdict == ("unstable: 1 closed-loop pole(s) in the exterior of the unit circle; "
                           "cart modes z = 1, 1 uncontrolled: not internally stable; Nyquist "
                           "consistent (N + P = Z)")
    assert short_verdict(bad) == "unstable: 1 pole |z| > 1"
    assert math.isnan(bad.delay_margin) and bad.ms == math.inf



def test_an_lqr_about_the_hanging_rest_has_no_lower_gain_margin_and_an_undecided_count():
    """Linearised hanging down (the dry friction is not in the linear model), the open loop
    has the cart's double pole at 0 and the undamped swing at +-4.43j: nothing
    unstable, so no phase crossover below k = 1 (lower margin 0, -inf dB) and, with poles on
    the imaginary axis off s = 0, a Nyquist contour that passes through them: undecided."""
    from plant import linearize

    plant = CartPole(PAPER)
    ctrl = LQR(plant, s_ref=[0.0, 0.0, math.pi, 0.0])
    m = margins(plant, ctrl)
    sys = linearize(plant, s_eq=[0.0, 0.0, math.pi, 0.0])
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    K = np.asarray(ctrl.K, dtype=float).reshape(1, -1)
    ol = np.linalg.eigvals(A)
    assert np.all(np.abs(ol.real) < 1e-9) and np.sum(np.abs(ol) > 1e-6) == 2
    # k L is stable for every k in (0, 1] (and above: the LQR's upper margin is infinite)
    for k in np.logspace(-4, 3, 57):
        assert np.all(np.linalg.eigvals(A - k * B @ K).real < 0), k
    assert m.stable and m.open_loop_rhp_poles == 0 and m.closed_loop_rhp_poles == 0
    assert m.gain_margins == (0.0, math.inf) and m.gain_margins_db == (-math.inf, math.inf)
    assert all(math.isnan(w) for w in m.gain_margin_frequencies)
    assert m.consistent is None
    assert m.verdict == ("stable (internally: all 4 closed-loop poles in the open left "
                         "half-plane); Nyquist count undecided (L has a pole or zero on the "
                         "contour): the verdict rests on the closed-loop poles")
    assert "N + P = Z             0 + 0 ? 0" in str(m)
    assert margins_rows([m])[1][0][1:3] == ("0", "-inf") and \
        margins_rows([m])[1][0][8] == "n/a"

def test_the_verdict_names_a_wrong_count_and_the_discrete_boundary(monkeypatch):
    """The paper's LQR (P = 1, Z = 0, N = -1 by the argument principle) with the count made
    2: N + P = 3 != Z, which the verdict must call inconsistent. Sampled at 20 ms with one
    closed-loop pole counted on the boundary, the verdict names the unit circle, and no
    margin is given."""
    plant = CartPole(PAPER)
    monkeypatch.setattr(st, "_nyquist_count", lambda lp, rn, rd: 2.0)
    m = margins(plant, LQR(plant))
    assert (m.nyquist_encirclements, m.consistent) == (2, False)
    assert m.verdict == ("stable (internally: all 4 closed-loop poles in the open left "
                         "half-plane); Nyquist INCONSISTENT (N + P != Z)")
    monkeypatch.undo()
    monkeypatch.setattr(st, "_closed_loop_counts", lambda lp: (0, 1))
    d = margins(plant, LQR(plant, dt=0.02))
    assert not d.loop_stable and not d.stable and d.consistent is None
    assert d.verdict == "marginally stable: 1 closed-loop pole(s) on the unit circle"
    assert math.isnan(d.phase_margin) and d.ms == math.inf


# --- the margins of a line-up at one sample time ----------------------------------------------
class _NoLoop:
    def __call__(self, t, s):
        return 0.0


class _NonlinearLoop:
    dt = 0.02

    def linear_loop(self, derivative_filter=None):
        raise ValueError("nonlinear")


def test_sampled_margins_reads_each_controller_as_it_runs_at_dt_or_says_why_not():
    from analysis.linear.loops import SampledPID

    plant = CartPole(PAPER)
    calls = []

    def pid(p, dt):
        calls.append(("pid", p, dt))
        return PID(-200.0, -20.0, -100.0, dt=dt)

    def lqr(p, dt):
        calls.append(("lqr", p, dt))
        return LQR(p, dt=dt)

    def mpc(p, dt):
        raise AssertionError("a factory without a linear loop is not built")
    mpc.offers_linear_loop = False

    def broken(p, dt):
        raise RuntimeError("no design at this rate")

    out = sampled_margins(plant, {"pid": pid, "lqr": lqr, "mpc": mpc, "broken": broken,
                                  "nl": lambda p, dt: _NoLoop(),
                                  "nonlinear": lambda p, dt: _NonlinearLoop()}, 0.02)
    assert list(out) == ["pid", "lqr", "mpc", "broken", "nl", "nonlinear"]
    assert calls == [("pid", plant, 0.02), ("lqr", plant, 0.02)]
    assert out["mpc"] == "no linear loop (a nonlinear controller)"
    assert out["nl"] == "no linear loop (a nonlinear controller)"
    assert out["broken"] == "not built at 50 Hz: RuntimeError"
    assert out["nonlinear"] == "no linear loop (its law or its estimator is nonlinear)"
    # the PID as the sampled law it runs (discrete, cart at z = 1), the LQR as designed
    assert isinstance(out["pid"], Margins) and out["pid"].dt == 0.02
    np.testing.assert_array_equal(out["pid"].uncontrolled_modes, [1.0, 1.0])
    ref = margins(plant, SampledPID(PID(-200.0, -20.0, -100.0, dt=0.02)))
    assert out["pid"].phase_margin == ref.phase_margin
    assert out["pid"].phase_margin != margins(plant, PID(-200.0, -20.0, -100.0)).phase_margin
    assert isinstance(out["lqr"], Margins) and out["lqr"].dt == 0.02 and out["lqr"].stable
    assert out["lqr"].phase_margin == margins(plant, LQR(plant, dt=0.02)).phase_margin
    for bad in (0.0, -0.01, math.nan):
        with pytest.raises(ValueError, match=r"^dt must be "):
            sampled_margins(plant, {"pid": pid}, bad)
    assert sampled_margins(plant, (), 0.01) == {}
    assert sampled_margins(plant, [("pid", pid)], 0.01)["pid"].dt == 0.01



# --- the helpers, each against values worked out by hand --------------------------------------
def test_poles_are_counted_unstable_or_on_the_boundary_with_a_relative_tolerance():
    # s-plane: |Re| <= 1e-6 max(1, |p|) is on the axis
    poles = np.array([2e-6, -2e-6, 1e-6, 5e-4 + 1000j, 2e-3 + 1000j, 5j, -3.0, 0.0])
    assert st._count_unstable(poles, 0.0) == (2, 4)
    assert st._count_unstable(np.zeros(0), 0.0) == (0, 0)
    # z-plane through w = (z - 1) / (z + 1): on the circle iff |Re w| <= 1e-6 |w|
    z = np.array([1.0, 1.0 - 1e-6, 1.5, np.exp(0.3j), np.exp(-0.3j), -0.5, 1.0 + 1e-7])
    assert st._count_unstable(z, 0.01) == (2, 3)
    counts = st._count_unstable([1.5, -2.0], 0.01)
    assert counts == (2, 0) and all(type(c) is int for c in counts)


def test_the_closed_loop_is_decided_by_routh_on_den_plus_num_in_continuous_time():
    hurwitz = SimpleNamespace(dt=0.0, den=np.array([1.0, 0.0, -4.0]),
                              num=np.array([3.0, 8.0]), cl_poles=np.array([7.0]))
    assert st._closed_loop_counts(hurwitz) == (0, 0)         # s^2 + 3 s + 4: Hurwitz
    not_hurwitz = SimpleNamespace(dt=0.0, den=np.array([1.0, 0.0, -4.0]),
                                  num=np.array([-3.0, 8.0]),
                                  cl_poles=np.array([1.5 + 1.3j, 1.5 - 1.3j]))
    assert st._closed_loop_counts(not_hurwitz) == (2, 0)     # then the poles are counted
    overflow = SimpleNamespace(dt=0.0, den=np.array([1.0, 0.0, -4.0]),
                               num=np.array([math.inf, 8.0]), cl_poles=np.array([-1.0, 2.0]))
    assert st._closed_loop_counts(overflow) == (1, 0)
    cancelled = SimpleNamespace(dt=0.0, den=np.array([1.0, 2.0, 1.0]),
                                num=np.array([-1.0, 0.0, 0.0]), cl_poles=np.array([-0.5, 0.0]))
    # 1 + L = (2 s + 1) / (s + 1)^2: the characteristic polynomial loses its leading term and
    # is 2 s + 1, Hurwitz (the other closed-loop pole went to infinity)
    assert st._closed_loop_counts(cancelled) == (0, 0)
    # a static loop L = 2: 1 + L = 3 has no root at all
    static = SimpleNamespace(dt=0.0, den=np.array([1.0]), num=np.array([2.0]),
                             cl_poles=np.zeros(0))
    assert st._closed_loop_counts(static) == (0, 0)
    # a discrete loop is counted on its eigenvalues, whatever its polynomial in z
    discrete = SimpleNamespace(dt=0.01, den=np.array([1.0, 0.0, -4.0]),
                               num=np.array([3.0, 8.0]), cl_poles=np.array([1.5, 0.2, 1.0]))
    assert st._closed_loop_counts(discrete) == (1, 1)


def test_the_crossings_of_loops_written_out():
    # L = 27 / (s + 1)^3: Im L = 0 at w = sqrt(3), L = 27 / (2 e^{j pi/3})^3 = -27/8, so
    # k = 8/27; |L| = 1 at (1 + w^2)^3 = 729, w = 2 sqrt(2)
    pcs, gcs = st._crossings(np.array([27.0]), np.array([1.0, 3.0, 3.0, 1.0]))
    assert len(pcs) == 1 and pcs[0][0] == pytest.approx(math.sqrt(3.0), rel=1e-12)
    assert pcs[0][1] == pytest.approx(8.0 / 27.0, rel=1e-12)
    assert len(gcs) == 1 and gcs[0][0] == pytest.approx(2 * math.sqrt(2.0), rel=1e-12)
    assert gcs[0][1] == pytest.approx(27.0 / (1.0 + 2j * math.sqrt(2.0)) ** 3, rel=1e-12)
    assert type(pcs[0][0]) is float and type(pcs[0][1]) is float and type(gcs[0][0]) is float
    # L = -6 / ((s + 1)(s + 2)): real only at w = 0, L(0) = -3
    pcs, gcs = st._crossings(np.array([-6.0]), np.array([1.0, 3.0, 2.0]))
    assert pcs == [(0.0, pytest.approx(1.0 / 3.0, rel=1e-15))]
    # |L|^2 = 36 / ((1 + W)(4 + W)) = 1: W^2 + 5 W - 32 = 0
    assert [w for w, _ in gcs] == pytest.approx([math.sqrt((-5 + math.sqrt(153.0)) / 2)])
    # L = (1 - 2 s) / (s + 1): L(0) = 1 > 0 is no crossing, L(inf) = -2 one at w = inf
    pcs, gcs = st._crossings(np.array([-2.0, 1.0]), np.array([1.0, 1.0]))
    assert pcs == [(math.inf, 0.5)] and gcs == []
    # L = (1 + 2 s) / (s + 1) is positive at both ends: no crossing
    assert st._crossings(np.array([2.0, 1.0]), np.array([1.0, 1.0]))[0] == []
    # L = -1 / (s (s^2 + 4)): imaginary on the whole axis; at w = 2 an open-loop pole, skipped
    pcs, _ = st._crossings(np.array([-1.0]), np.array([1.0, 0.0, 4.0, 0.0]))
    assert pcs == []
    # several crossings come sorted by frequency
    pcs, _ = st._crossings(np.array([4000.0, 4000.0]),
                           np.polymul([1.0, 0.0, -4.0], [1.0, 40.0, 400.0]))
    assert [w for w, _ in pcs] == pytest.approx([0.0, math.sqrt(360.0)])
    assert [k for _, k in pcs] == pytest.approx([0.4, 3.64])
    # L = +-0.5 ((s - 1) / (s + 1))^3, the phase 3 (pi - 2 atan w): real at w = 1/sqrt(3)
    # (+-0.5, phase 2 pi) and sqrt(3) (-+0.5, phase pi); only the negative ones are
    # crossings, k = 2, with L(0) = -+0.5 and L(inf) = +-0.5
    a, b = 0.5 * np.poly([1.0, 1.0, 1.0]), np.poly([-1.0, -1.0, -1.0])
    assert st._crossings(a, b)[0] == [(0.0, 2.0), (pytest.approx(math.sqrt(3.0)), 2.0)]
    assert st._crossings(-a, b)[0] == [
        (pytest.approx(1.0 / math.sqrt(3.0)), pytest.approx(2.0)), (math.inf, 2.0)]
    # L = -1 / ((s^2 + 1)(s + 1)^3): the axis pole at w = 1 is skipped, the crossing at
    # sqrt(3) beyond it is kept: (1 - 3)(1 + j sqrt(3))^3 = 16, L = -1/16, k = 16
    pcs, _ = st._crossings(np.array([-1.0]), np.polymul([1.0, 0.0, 1.0], b))
    assert pcs == [(0.0, 1.0), (pytest.approx(math.sqrt(3.0)), pytest.approx(16.0))]
    # a zero at the origin (L(0) = 0) or on the axis (L(j) = 0) is no crossing:
    # s / (s + 1)^2 is real only at w = 1 (L = 1/2), (s^2 + 1) / (s + 1)^3 at 1 (0) and
    # sqrt(3) (L = -2 / -8 = 1/4)
    assert st._crossings(np.array([1.0, 0.0]), np.array([1.0, 2.0, 1.0]))[0] == []
    assert st._crossings(np.array([1.0, 0.0, 1.0]), b)[0] == []


def test_the_frequency_grid_spans_two_decades_beyond_every_feature():
    # features: the zero at -10, the poles at +-2, the closed-loop pole -1, crossings 0.5
    # and 300 (0 and inf are no features): 0.005 .. 3e4 rad/s, at least 4000 points
    g = frequency_grid(np.array([1.0, 10.0]), np.array([1.0, 0.0, -4.0]),
                       np.array([-1.0 + 0j]), [0.5, math.inf, 0.0, 300.0], 0.0)
    assert g.size == 4000 and g[0] == pytest.approx(0.005) and g[-1] == pytest.approx(3e4)
    np.testing.assert_allclose(np.diff(np.log10(g)), math.log10(6e6) / 3999, rtol=1e-9)
    # a wide span: 400 points a decade, 1e-6 .. 1e7 rad/s = 13 decades
    g = frequency_grid(np.array([1.0]), np.array([1.0, 1.0]), np.zeros(0), [1e-4, 1e5], 0.0)
    assert g.size == 5200 and g[0] == pytest.approx(1e-6) and g[-1] == pytest.approx(1e7)
    # roots at the origin are no features; nothing left: 1e-2 .. 1e3
    g = frequency_grid(np.array([1.0]), np.array([1.0, 0.0, 0.0]), np.zeros(1), [], 0.0)
    assert g.size == 4000 and g[0] == pytest.approx(1e-2) and g[-1] == pytest.approx(1e3)
    # a first-order numerator's zero (-1e4) or denominator's pole (-1e-3) is the only feature
    g = frequency_grid(np.array([1.0, 1e4]), np.array([1.0, 0.0, 0.0]), np.zeros(0), [], 0.0)
    assert g[0] == pytest.approx(1e2) and g[-1] == pytest.approx(1e6)
    g = frequency_grid(np.array([1.0]), np.array([1.0, 1e-3]), np.zeros(0), [], 0.0)
    assert g[0] == pytest.approx(1e-5) and g[-1] == pytest.approx(1e-1)
    # discrete, dt = 0.01: a pole at z = 0.5 is a feature at ln 2 / dt = 69.3 rad/s, the pole
    # e^{0.3j} one at 0.3 / dt = 30 rad/s (its angle, not its radius), z = 1 none; the grid
    # ends at pi / dt and starts at the lower of 30 / 100 and (pi / dt) / 1e4
    g = frequency_grid(np.array([1.0]), np.poly([0.5, np.exp(0.3j), np.exp(-0.3j), 1.0]).real,
                       np.zeros(0), [], 0.01)
    assert g[-1] == pytest.approx(math.pi / 0.01) and g[0] == pytest.approx(math.pi / 0.01 / 1e4)
    assert g.size == 4000
    g = frequency_grid(np.array([1.0]), np.poly([1.0 - 1e-8, 0.5]), np.zeros(0), [], 0.01)
    assert g[0] == pytest.approx(1e-6 / 100, rel=1e-6) and g[-1] == pytest.approx(math.pi / 0.01)
    assert g.size == int(400 * math.log10(math.pi / 0.01 / 1e-8)) == 4198


def test_a_peak_is_refined_between_the_grids_neighbours_or_taken_at_infinity():
    def bump(w):
        return 2.0 / (1.0 + (np.log(w) - math.log(3.0)) ** 2)

    grid = np.logspace(-1, 2, 31)
    best, w = st._peak(bump, grid, None)
    assert best == pytest.approx(2.0, rel=1e-12) and w == pytest.approx(3.0, rel=1e-5)
    assert st._peak(bump, grid, 2.5) == (2.5, math.inf)       # the limit at w = inf is higher
    assert st._peak(bump, grid, 2.0)[1] == math.inf           # a tie goes to the limit
    best, w = st._peak(bump, grid, 1.0)
    assert best == pytest.approx(2.0, rel=1e-12) and w == pytest.approx(3.0, rel=1e-5)
    # a peak next to either end is refined too, between its two neighbours
    for w_peak in (1.1 * grid[1], 0.9 * grid[-2]):
        def near_end(w, w_peak=w_peak):
            return 2.0 / (1.0 + 50.0 * (np.log(w) - math.log(w_peak)) ** 2)
        i = int(np.argmax(near_end(grid)))
        assert i in (1, grid.size - 2) and near_end(grid)[i] < 1.99
        best, w = st._peak(near_end, grid, None)
        assert best == pytest.approx(2.0, rel=1e-12) and w == pytest.approx(w_peak, rel=1e-5)
    # a flat top: the refinement finds no higher value, and the grid's point is kept
    def flat(w):
        return np.minimum(1.0, 1.5 - np.abs(np.log(w) - math.log(3.0)))

    i = int(np.argmax(flat(grid)))
    assert flat(grid)[i] == flat(grid)[i + 1] == 1.0
    assert st._peak(flat, grid, None) == (1.0, float(grid[i]))
    # a rising function peaks at the grid's end, where there is nothing to refine; a falling
    # one at w = 0, below the logarithmic grid (1 there, 1 / 1.1 at its first point)
    assert st._peak(lambda w: w, grid, None) == (100.0, 100.0)
    assert st._peak(lambda w: 1.0 / (1.0 + w), grid, None) == (1.0, 0.0)
    assert st._peak(lambda w: 1.0 / (1.0 + w), grid, 1.0) == (1.0, math.inf)   # a tie


def test_sensitivity_peaks_take_the_limits_at_infinity_of_a_biproper_loop():
    """``L = (2 s + 1) / (s + 1)``: ``S = (s + 1) / (3 s + 2)`` falls from 1/2 to 1/3,
    ``T = (2 s + 1) / (3 s + 2)`` rises from 1/2 to its limit 2/3 at w = inf."""
    grid = np.logspace(-4, 4, 4001)
    (ms, w_ms), (mt, w_mt) = st._sensitivity_peaks(np.array([2.0, 1.0]), np.array([1.0, 1.0]),
                                                   0.0, grid)
    assert (ms, w_ms) == (0.5, 0.0)                      # S(0) = 1 / 2, below the grid
    assert mt == pytest.approx(2.0 / 3.0, rel=1e-15) and w_mt == math.inf
    # L = (1 - s/2) / (s + 3): S = (s + 3) / (s/2 + 4) rises from 3/4 to its limit 2
    (ms, w_ms), _ = st._sensitivity_peaks(np.array([-0.5, 1.0]), np.array([1.0, 3.0]), 0.0,
                                          grid)
    assert (ms, w_ms) == (2.0, math.inf)
    # strictly proper L = 1 / (s + 2): |S| -> 1 and T -> 0 at w = inf
    (ms, w_ms), (mt, w_mt) = st._sensitivity_peaks(np.array([1.0]), np.array([1.0, 2.0]),
                                                   0.0, grid)
    assert (ms, w_ms) == (1.0, math.inf)
    assert mt == pytest.approx(1.0 / 3.0, rel=1e-15) and w_mt == 0.0   # T(0) = 1 / 3
    # discrete L = 0.5 / (z - 0.5), dt = 0.1: S = (z - 0.5) / z, |S| = |z - 0.5| peaks at
    # z = -1 (1.5) on the grid's end pi / dt; T = 0.5 / z has |T| = 0.5 everywhere
    g = np.linspace(0.1, math.pi / 0.1, 2001)
    (ms, w_ms), (mt, _) = st._sensitivity_peaks(np.array([0.5]), np.array([1.0, -0.5]), 0.1, g)
    assert ms == pytest.approx(1.5, rel=1e-12) and w_ms == pytest.approx(math.pi / 0.1)
    assert mt == pytest.approx(0.5, rel=1e-12)


@pytest.mark.parametrize("num,den,dt", [
    ([2.0], [1.0, 1.0], 0.0), ([0.5], [1.0, 1.0], 0.0), ([10.0], [1.0, 1.0, 0.0], 0.0),
    ([4000.0, 4000.0], list(np.polymul([1.0, 0.0, -4.0], [1.0, 40.0, 400.0])), 0.0),
    ([0.5], [1.0, -0.5], 0.1), ([0.3, 0.1], [1.0, -1.2, 0.5], 0.05),
], ids=["2/(s+1)", "0.5/(s+1)", "integrator", "unit-pendulum", "z-first-order", "z-second"])
def test_disk_margins_equal_python_controls_on_a_grid_of_their_own(num, den, dt):
    grid = np.logspace(-3, math.log10(0.999 * math.pi / dt) if dt else 3, 3001)
    kw = {"dt": dt} if dt else {}
    with np.errstate(all="ignore"):
        ref = ct.disk_margins(ct.tf(num, den, **kw), grid, skew=0.0)
        ours = disk_margins(num, den, dt, grid)
    np.testing.assert_allclose(ours, [float(v) for v in ref], rtol=1e-9)
    assert all(type(v) is float for v in ours)


def test_disk_margins_of_a_loop_with_no_frequency_are_infinite():
    assert disk_margins([1.0], [1.0, 1.0], 0.0, []) == (math.inf, math.inf, math.inf)
    # a single frequency near the phase crossover of L = 8 / (s + 1)^3 (L(j sqrt 3) = -1)
    s = 1.0 / (1.0 + 8.0 / (1.0 + 1.7j) ** 3)
    alpha = 1.0 / abs(s - 0.5)
    g_min, g_max = (1 - alpha / 2) / (1 + alpha / 2), (1 + alpha / 2) / (1 - alpha / 2)
    v = (1 + g_min * g_max) / (g_min + g_max)
    assert alpha < 2.0
    got = disk_margins(8.0, [1.0, 3.0, 3.0, 1.0], 0.0, 1.7)
    assert got[0] == pytest.approx(alpha, rel=1e-12)
    assert got[1] == pytest.approx(20 * math.log10(min(1 / g_min, g_max)), rel=1e-12)
    assert got[2] == pytest.approx(math.degrees(math.acos(v)), rel=1e-12)


def test_an_improper_loop_is_refused_naming_derivative_filter_and_factors_s_cancel():
    improper = SimpleNamespace(num=np.array([1.0, 0.0, 0.0]), den=np.array([1.0, 1.0]), dt=0.0)
    with pytest.raises(ValueError) as err:
        st._proper_loop(improper)
    assert str(err.value) == (
        "derivative_filter: the loop L = -C P is improper (more zeros than poles), so |S|, "
        "|T| and the delay margin are not defined; give the derivative a filter N "
        "(derivative_filter) or roll the controller off")
    # (s^2 + s) / (s^3 + 2 s^2): one factor s cancels
    rn, rd, k = st._proper_loop(SimpleNamespace(num=np.array([1.0, 1.0, 0.0]),
                                                den=np.array([1.0, 2.0, 0.0, 0.0]), dt=0.0))
    np.testing.assert_array_equal(rn, [1.0, 1.0])
    np.testing.assert_array_equal(rd, [1.0, 2.0, 0.0])
    assert k == 1
    # a discrete loop keeps its polynomials (z = 0 is no special point)
    num, den = np.array([1.0, 0.0]), np.array([1.0, -0.5, 0.0])
    out = st._proper_loop(SimpleNamespace(num=num, den=den, dt=0.1))
    assert out[0] is num and out[1] is den and out[2] == 0
    biproper = SimpleNamespace(num=np.array([2.0, 1.0]), den=np.array([1.0, 1.0]), dt=0.0)
    assert st._proper_loop(biproper)[0].size == 2


def test_sensitivity_peak_is_the_ms_of_margins_and_refuses_an_improper_loop():
    plant = CartPole(PAPER)
    for ctrl in (PID(-200.0, -20.0, -100.0), LQR(plant, dt=0.02),
                 PID(-200.0, -20.0, -100.0, derivative_filter=50.0)):
        assert sensitivity_peak(plant, ctrl) == margins(plant, ctrl).ms
    assert sensitivity_peak(plant, PID(-200.0, -20.0, -100.0), derivative_filter=20.0) == \
        margins(plant, PID(-200.0, -20.0, -100.0), derivative_filter=20.0).ms
    with pytest.raises(ValueError, match="derivative_filter"):
        sensitivity_peak(plant, ct.tf([-1.0, 0.0, 0.0, 0.0], [1.0]))
    assert sensitivity_peak(plant, PID(200.0, 20.0, 100.0)) == math.inf


# --- the encirclement count: N = Z - P (the argument principle) -------------------------------
def rhp(poly):
    r = np.roots(poly) if np.asarray(poly).size > 1 else np.zeros(0)
    return int(np.sum(r.real > 0))


def test_the_encirclement_count_is_z_minus_p_for_loops_written_out():
    loop = SimpleNamespace(dt=0.0)
    cases = [
        ([4000.0, 4000.0], np.polymul([1.0, 0.0, -4.0], [1.0, 40.0, 400.0])),   # N = -1
        ([8.0], [1.0, 0.0, -4.0]),            # -> s^2 + 4 on the axis: undecided
        ([-8.0], [1.0, 0.0, -4.0]),           # s^2 - 12: Z = 1, P = 1, N = 0
        ([27.0], [1.0, 3.0, 3.0, 1.0]),       # s^3 + 3 s^2 + 3 s + 28: Z = 2, P = 0
        ([2.0], [1.0, 3.0, 3.0, 1.0]),        # stable both ways: N = 0
        ([5.0, 1.0], [1.0, -1.0, 0.0]),       # pole at 0 indented: s^2 + 4 s + 1, P = 1
        ([1.0, 3.0, 2.0], [1.0, 1.0, 3.0, 1.0]),   # stable open and closed: N = 0
        ([2.0, -1.0, 0.5], [1.0, 2.0, -1.0, -2.0]),   # P = 1, a zero pair in the RHP
    ]
    counted = []
    for num, den in cases:
        num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
        n = st._nyquist_count(loop, num, den)
        cl = np.polyadd(den, num)
        if np.any(np.abs(np.roots(cl).real) < 1e-9):
            assert math.isnan(n)
            continue
        assert n == pytest.approx(rhp(cl) - rhp(den), abs=1e-9), (num, den)
        counted.append(round(n))
    assert counted == [-1, 0, 2, 0, -1, 0, 0]          # Z - P by the Routh array, by hand


def test_the_count_is_undecided_where_a_root_lies_on_the_contour():
    loop = SimpleNamespace(dt=0.0)
    # a zero of L at +-j on the axis (but not 1 + L's): the contour meets it
    assert math.isnan(st._nyquist_count(loop, np.array([1.0, 0.0, 1.0]),
                                        np.array([1.0, 3.0, 3.0, 1.0])))
    # 1 + L = (s^2 + 3 s) / (...): a closed-loop root at s = 0
    assert math.isnan(st._nyquist_count(loop, np.array([1.0, -1.0]), np.array([1.0, 2.0, 1.0])))
    # a zero of L at s = 0 is no root on the contour (it is not a pole): decided
    n = st._nyquist_count(loop, np.array([2.0, 0.0]), np.array([1.0, 3.0, 2.0]))
    assert n == pytest.approx(0.0, abs=1e-9)


def test_the_count_holds_whatever_the_loops_frequency_scale():
    """The contour lies three decades beyond every root: scaling s by 1e4 or 1e-4 leaves N."""
    loop = SimpleNamespace(dt=0.0)
    for a in (1e-4, 1.0, 1e4):
        # L(s / a) for L = 4000 (s + 1) / ((s^2 - 4)(s + 20)^2): same encirclements
        num = np.array([4000.0 / a, 4000.0])
        den = np.polymul([1.0 / a ** 2, 0.0, -4.0], [1.0 / a ** 2, 40.0 / a, 400.0])
        assert st._nyquist_count(loop, num, den) == pytest.approx(-1.0, abs=1e-9), a
    # L = (s + 1) / (s - 1e-7): the unstable pole is three decades inside the others (the
    # zero -1, the closed-loop root 2 s + 1 - 1e-7 = 0); P = 1, Z = 0, so N = -1, which a
    # contour indented around 0 wider than 1e-7 would miss (first-order polynomials all)
    assert st._nyquist_count(loop, np.array([1.0, 1.0]), np.array([1.0, -1e-7])) == \
        pytest.approx(-1.0, abs=1e-9)
    # a constant loop L = 1/2 has no root at all and never encircles -1
    assert st._nyquist_count(loop, np.array([0.5]), np.array([1.0])) == pytest.approx(0.0)
    # L = 0 on a double integrator: the closed loop s^2 has its roots on the contour
    assert math.isnan(st._nyquist_count(loop, np.array([0.0]), np.array([1.0, 0.0, 0.0])))


def test_the_count_of_discrete_loops_is_z_minus_p_on_the_unit_circle():
    from analysis.linear.loops import SampledPID

    from .reference import linear_model

    plant = CartPole(PAPER)
    A, B = linear_model(PAPER)
    for ctrl, z in ((LQR(plant, dt=0.02), 0), (LQR(plant, dt=1e-4), 0),
                    (SampledPID(PID(200.0, 20.0, 100.0, dt=0.01)), 1),
                    (SampledPID(PID(-200.0, -20.0, -100.0, dt=0.01)), 0)):
        lp = build_loop(plant, ctrl, None)
        rn, rd, _ = st._proper_loop(lp)
        assert int(np.sum(np.abs(lp.cl_poles) > 1.0)) == z
        # P = 1: the pendulum's exp(sqrt(a) dt) > 1, whatever the sampling
        assert st._nyquist_count(lp, rn, rd) == pytest.approx(z - 1, abs=1e-9)


def test_the_delay_margin_can_sit_at_a_crossover_with_a_negative_phase_margin():
    """The biproper loop above times a lightly damped resonance, ``w0^2 / (s^2 + 2 zeta w0 s +
    w0^2)`` (w0 = 100, zeta = 0.05): ``|L|`` rises above 1 again near w0, with the phase of
    ``-L`` between 0 and -180 degrees. Three gain crossovers; the one at 122 rad/s has PM =
    -165 deg, which a delay closes after ``(PM mod 360) / w = 195 deg / 122 rad/s = 28 ms``,
    sooner than the others. The crossings are bracketed on a dense grid here, and the delay
    checked on the closed loop with a 12th-order Pade approximation."""
    from scipy.optimize import brentq

    w0, zeta = 100.0, 0.05
    c_num, c_den = np.array([0.5, -1.0, -5.0]) * w0 ** 2, np.array([1.0, 2 * zeta * w0, w0 ** 2])
    m = margins(UNIT, ct.tf(c_num, c_den))
    L = tf_loop(c_num, c_den)
    w = np.logspace(-2, 4, 400_001)
    mag = np.abs(L(w)) - 1.0
    gcs = []
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        wc = brentq(lambda x: abs(L(x)) - 1.0, w[i], w[i + 1], xtol=1e-14)
        gcs.append((wc, math.degrees(np.angle(-L(wc)))))
    assert len(gcs) == 3 and [pm < 0 for _, pm in gcs] == [False, True, True]
    assert [x for x, _ in m.gain_crossovers] == pytest.approx([x for x, _ in gcs], rel=1e-9)
    assert [p for _, p in m.gain_crossovers] == pytest.approx([p for _, p in gcs], rel=1e-7)
    taus = [math.radians(pm % 360.0) / wc for wc, pm in gcs]
    assert min(taus) == taus[2] and gcs[2][1] < -90.0
    assert m.delay_margin == pytest.approx(taus[2], rel=1e-9)
    assert m.phase_margin == pytest.approx(gcs[1][1], rel=1e-7)      # the smallest |PM|
    assert m.phase_margin < 0 and m.loop_stable                     # stable all the same
    assert m.gain_crossover_frequency == pytest.approx(gcs[1][0], rel=1e-9)
    den = np.polymul(P_DEN, c_den)
    for factor, ok in ((0.98, True), (1.02, False)):
        num_d, den_d = ct.pade(m.delay_margin * factor, 12)
        cl = np.polyadd(np.polymul(den, den_d), -np.polymul(c_num, num_d))
        assert bool(np.all(np.roots(cl).real < 0)) is ok, factor
    # the gain margins: the closed loop k L stays stable strictly between them
    lo, hi = m.gain_margins

    def stable_at(k):
        return bool(np.all(np.roots(np.polyadd(den, -k * c_num)).real < 0))

    assert stable_at(lo * 1.001) and not stable_at(lo * 0.999)
    assert stable_at(hi * 0.999) and not stable_at(hi * 1.001)


# --- equivalent mutants -------------------------------------------------------------------
# mutmut 3.8.1 names; each changes nothing any input can show:
# - Margins.__str__ 28, 44, 58, 98, 108: a format "{:.2F}" for "{:.2f}" differs only on inf
#   and NaN, which _fmt_value prints before any format is applied.
# - _fmt_value 11, 16, 21: dropping the tests for inf and -inf, or testing +inf twice:
#   "{:.4g}" and the other lower-case formats print inf as "inf" and -inf as "-inf" too.
# - _sensitivity_peaks 43: the w = inf limit of |S| as |rd[0] / clp[0]| also for a strictly
#   proper loop, where clp = rd + rn has rd's leading coefficient: the same 1.0.
# - _peak 24, 28, 38: minimize_scalar without a method, or "BOUNDED": SciPy takes the
#   bounded method whenever bounds are given, and lower-cases the method's name.
# - _closed_loop_counts 24, 26; _frozen 3, 5: np.asarray / np.array without dtype=complex:
#   _count_unstable converts to complex itself, and every array _frozen is given is complex
#   already (the poles come from np.roots or eigvals cast to complex, the cart's modes are
#   built complex).
# - _count_unstable 20, 39: "Re >= 0" for "Re > 0" among the poles not on the boundary: a
#   real part of exactly 0 is always on it.
# - _count_unstable 3, 5: np.asarray(poles) without dtype=complex: real poles give the same
#   real parts, |p| and w (z = -1 is on the circle either way, w = -inf).
# - margins 12: python-control's tf with dt=0 for a continuous loop is the continuous loop.
# - margins 48, 51, 58, 60, 63: the structural poles or the empty roots built without
#   dtype=complex, np.roots called on a constant den_rest (it returns no roots): _frozen
#   makes them complex, and the roots of a constant are none either way.
# - margins 42: the reduced loop built without its dt: it is read only for a continuous
#   loop's Nyquist curve (a discrete loop's is drawn from its bilinear image).
# - _fmt_poles 9, 11: sorted() without the key; numpy orders complex scalars by real then
#   imaginary part, the key's own order (the poles are always an ndarray there).
# - _fmt_poles 26: "z.imag >= 0" for "> 0": an imaginary part of exactly 0 took the real
#   branch before.
# - margins_rows 49, 62, 70, 76, 82: "{:.2F}" / "{:.3F}" for the lower-case formats, as
#   above (non-finite values never reach the format).
# - sampled_margins 12: getattr(fac, "offers_linear_loop", None) for True: only "is False"
#   is tested, which neither default is.
# - sensitivity_peak 25, 27: np.asarray(cl_poles) without dtype=complex: frequency_grid
#   converts each pole with complex() itself.
# - margins 71, 73, 361, 363, 366, 368: the closed-loop poles or the uncontrolled modes
#   without dtype=complex: _count_unstable, frequency_grid and _frozen make them complex,
#   and they are concatenated with complex arrays.
# - margins 128, 131: "k <= 1" / "k >= 1" at a phase crossing: k = 1 puts -1 on the
#   Nyquist curve, a closed-loop pole on the boundary, and the loop is then not stable, so
#   the branch that reads k is not reached.
# - margins 173: np.errstate(divide=None) around math.log10 calls guarded by k > 0 (no
#   numpy division inside); margins 190: math.log10(nan) is nan, the value of the else.
# - margins 253, 254, 256-259: nyquist_response's warning flags changed, inside a block
#   that ignores every warning.
# - frequency_grid 5, 7, 10, 12: np.roots of a constant polynomial is empty, as the [] of
#   the else.
# - disk_margins 4, 6, 10, 12, 16, 18: the coefficients and frequencies read without
#   dtype=float: real loops (float or integer arrays) give the same values.
# - disk_margins 44-47: the np.errstate arguments: warnings only, the values are the same.
# - _nyquist_count 10: the boundary factor s written 2 s: the phase of cl / den shifts by a
#   constant, which the change along the path does not see (num's roots only widen it).
# - _nyquist_count 32, 35, 37, 38: roots of constants (none), the empty fallback's dtype, a
#   root 0 in the fallback (dropped as rest = roots != 0).
# - _nyquist_count 65, 72: the radii taken when no root is off 0, where cl and den are
#   constants (or s^k, undecided first): the phase is constant on any radius.
# Left (not killed, not equivalent):
# - margins 61, 62, 64, 65, 66: den_rest's roots skipped when it has a single root, or its
#   empty array built otherwise: every loop of the library's plants keeps the rod's two poles
#   there, so no test can build one.
# - margins 101: the Nyquist frequency of a w = inf crossing as 2/dt atan(inf) instead of
#   pi/dt: equal to the bit at the sample times tried (0.001 to 0.1 s), at most an ulp off.
# - margins 170: min() of no delay candidates for a stable loop that never reaches unit
#   gain (a discrete loop, or an open-loop-stable plant): no test builds one.
# - margins 277, 278: a count accepted at exactly 1e-3 from an integer, or within 1.001:
#   the refined contour gives integers to far better than 1e-3 on every loop tested.
# - _crossings 42, 44, 46, 51, 52, 53: the tolerance of the open-loop-pole-on-the-axis test
#   (< for <=, / dscale, the powers of w): the axis poles tested evaluate to 0 or far below
#   any of these thresholds; _crossings 88: L(inf) = 0 needs a numerator with a zero leading
#   coefficient, which margins never passes (its polynomials are trimmed).
# - frequency_grid 15, 23: roots of magnitude exactly 1e-9, |log z| exactly 1e-12.
# - disk_margins 85, 95, 96, 102, 103, 107, 108, 113, 114, 116, 123, 125: python-control's
#   rules at the disk's edges (|v| >= 1 only where 1 + L = 0 on the grid, g_max = inf at
#   alpha = 2 exactly, an all-infinite gain margin) and the clip bounds of v, which differs
#   from [-1, 1] by rounding only; 85: 2 / g_min for 1 / g_min = g_max up to rounding. No
#   grid of the tests lands on these edges.
# - _nyquist_count 11, 12, 41, 44-48, 50-53, 64, 71, 76: the boundary factor s + 1 (zero
#   net phase on the path), num's zeros left out, the discrete roots' images in w off by a
#   factor, the radii 1001 for 1000: they move the contour's radii or the NaN test only,
#   and every loop tested has its roots far inside. 85-89: the discrete delta map z -> d
#   changed; it shows only for a closed-loop pole beyond z = -1 (its delta image in the left
#   half-plane), which no test has. 103, 105, 119, 126, 131, 139-141, 144, 150, 156, 157,
#   165-167: the path's density, its refinement and acceptance and the large arc's shape:
#   the winding number is the same on every loop tested, whose phase the first path
#   resolves.
