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
    s_plane = str(record(uncontrolled_modes=np.zeros(2, dtype=complex))).splitlines()[13]
    assert s_plane.startswith("  outside the loop      [0, 0] (s-plane: ")


def test_values_print_as_n_a_infinities_or_in_their_format_with_the_unit():
    f = st._fmt_value
    assert f(None) == "n/a" and f(math.nan, " dB") == "n/a"
    assert f(math.inf, " dB") == "inf dB" and f(-math.inf, " dB") == "-inf dB"
    assert f(1.23456) == "1.235" and f(2.5, " ms", "{:.2f}") == "2.50 ms"
    assert f(3) == "3"                                  # an int is a number, not n/a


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
