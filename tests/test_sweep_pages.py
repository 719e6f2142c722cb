"""The sweep pages and the margins summary and appendix pages: page count, size, real text,
each controller in its own colour."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.colors import to_hex

from analysis.linear.stability import margins, sampled_margins
from analysis.robustness.stress import delay_sweep, noise_sweep, push_sweep
from controllers import LQR, PID
from plant import PAPER, CartPole
from reports.document.layout import PAGE_SIZE
from reports.pages.margins import margin_appendix_pages, margins_summary_page, summary_rows
from reports.figures.style import controller_style
from reports.figures.sweeps import SWEEP_HEADER, sweep_pages, sweep_rows

LINEAR = CartPole(dataclasses.replace(PAPER, friction="none", mu=0.0, name="no friction"))


def lqr(plant, dt=None):
    return LQR(plant, dt=dt)


def pid(plant, dt=None):
    return PID(-308.08, -63.55, -94.96, dt=dt)


@pytest.fixture(scope="module")
def sweeps():
    facs = {"LQR": lqr, "PID-RMSE": pid}
    return (delay_sweep(LINEAR, facs, levels=(0.0, 0.02, 0.04)),
            noise_sweep(LINEAR, facs, levels=(0.0, 1.0)),
            push_sweep(LINEAR, facs, levels=(5.0, 20.0)))


def texts(fig):
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        leg = ax.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
    return " ".join(out)


def test_sweep_pages_are_two_pages_of_small_multiples(sweeps):
    pages = sweep_pages(*sweeps)
    assert len(pages) == 2
    for fig in pages:
        assert tuple(fig.get_size_inches()) == pytest.approx(PAGE_SIZE)
    # two families present (PID, LQR): 2 x 3 panels per page
    assert len(pages[0].axes) == 6 and len(pages[1].axes) == 6
    words = texts(pages[0])
    assert "Push, noise and delay sweeps" in words and "loop delay (ms)" in words
    for name in ("LQR", "PID-RMSE"):
        line = next(ln for ax in pages[0].axes for ln in ax.get_lines()
                    if ln.get_label() == name)
        assert to_hex(line.get_color()) == controller_style(name)["color"]


def test_sweep_rows_put_the_failure_beside_the_margin(sweeps):
    delay, noise, push = sweeps
    rows = {r[0]: r for r in sweep_rows(delay, noise, push)}
    assert len(SWEEP_HEADER) == len(rows["LQR"])
    pred = delay.predicted_margin["LQR"] * 1e3
    assert rows["LQR"][1] == f"{pred:.1f}"
    assert rows["LQR"][2] == f"{delay.failure_level['LQR'] * 1e3:.0f}"
    i = noise.row("LQR")
    assert rows["LQR"][4] == f"{noise.force_rms[i, 1]:.1f}"
    assert rows["LQR"][5] == "-"                      # level 4 not run here
    assert rows["LQR"][6] == "20"
    with pytest.raises(TypeError, match="noise"):
        sweep_rows(delay, delay, push)


def test_margins_summary_page_prints_internal_stability():
    named = sampled_margins(CartPole(PAPER), {"PID": pid, "LQR": lqr}, 0.01)
    named["MPC"] = "no linear loop (a nonlinear controller)"
    rows = {r[0]: r for r in summary_rows(named)}
    assert rows["PID"][-1] == "not internally stable: cart z = 1, 1"
    assert rows["LQR"][-1] == "stable"
    assert rows["MPC"][1] == "n/a" and rows["MPC"][-1].startswith("no linear loop")
    m = named["LQR"]
    assert rows["LQR"][5] == f"{m.delay_margin * 1e3:.1f}"
    fig = margins_summary_page(named)
    assert tuple(fig.get_size_inches()) == pytest.approx(PAGE_SIZE)
    words = texts(fig)
    assert "not internally stable: cart z = 1, 1" in words and "|S|" in words
    with pytest.raises(TypeError, match="named"):
        margins_summary_page([("LQR", 1.0)])


def test_appendix_draws_each_distinct_loop_once_on_two_pages():
    plant = CartPole(PAPER)
    named = [("LQR", margins(plant, LQR(plant))), ("LQR-fc", margins(plant, LQR(plant))),
             ("PID", margins(plant, PID(-200.0, -20.0, -100.0))),
             ("MPC", "no linear loop (a nonlinear controller)")]
    pages = margin_appendix_pages(named)
    assert len(pages) == 2
    bode, nyq = pages
    assert len(bode.axes) == 4 and len(nyq.axes) == 2        # 2 loops: LQR = LQR-fc, PID
    assert "LQR = LQR-fc" in texts(nyq)
    line = nyq.axes[0].get_lines()[0]
    assert to_hex(line.get_color()) == controller_style("LQR")["color"]
    assert margin_appendix_pages([("MPC", "no linear loop")]) == []
    assert np.isfinite(bode.axes[0].get_lines()[0].get_ydata()).all()


def test_estimator_note_compares_energy_with_the_full_state_twin():
    from analysis.robustness.stress import noise_sweep
    from controllers import LQG
    from reports.figures.sweeps import estimator_note

    def lqg(plant, dt=None):
        return LQG(plant, dt=dt)

    r = noise_sweep(LINEAR, {"LQR": lqr, "LQG": lqg}, levels=(0.0, 1.0))
    note = estimator_note(r)
    a, b = r.force_rms[r.row("LQG"), 1], r.force_rms[r.row("LQR"), 1]
    assert f"LQG {a:.0f} N vs LQR {b:.0f} N ({(a / b) ** 2:.0f}x the energy)" in note
    assert a > b                       # the Kalman filter's gain on the encoders' noise
    assert estimator_note(r, level=3.0) == ""


def test_a_cost_panel_without_a_completed_run_is_drawn_and_says_so(sweeps):
    """Every delay run failed (its cost NaN, as on a plant where no PID completes): the log
    axis would have no value to place its ticks on (matplotlib raises when it draws); the
    panel stays linear and says why it is empty, and the page renders."""
    import io

    delay, noise, push = sweeps
    failed = dataclasses.replace(delay, cost=np.full_like(delay.cost, np.nan))
    cost_page = sweep_pages(failed, noise, push)[1]
    cost_page.savefig(io.BytesIO(), format="pdf")
    panels = [ax for ax in cost_page.axes if ax.get_title().endswith(": delay")]
    assert len(panels) == 2
    for ax in panels:
        assert ax.get_yscale() == "linear"
        assert [t.get_text() for t in ax.texts] == ["no completed run to draw"]
    noise_panels = [ax for ax in cost_page.axes if ax.get_title().endswith(": noise")]
    assert all(ax.get_yscale() == "log" and not ax.texts for ax in noise_panels)


def test_the_largest_push_is_the_last_of_an_unbroken_run_of_recoveries():
    """Pushes recovered up to 20 N s, then lost: 20. Lost at 5 N s but recovered at 40: no
    push margin, and the lone recovery named apart. A level not run is skipped."""
    from reports.figures.sweeps import largest_push

    levels = [5.0, 10.0, 20.0, 40.0, 80.0]
    assert largest_push(levels, [1] * 5, [1.0, 1.0, 1.0, 0.0, 0.0]) == "20"
    assert largest_push(levels, [1] * 5, [0.0, 0.0, 0.0, 1.0, 0.0]) == "none; 40 only"
    assert largest_push(levels, [1] * 5, [1.0, 0.8, 1.0, 1.0, 0.0]) == "5; 20, 40 only"
    assert largest_push(levels, [1, 0, 1, 1, 1], [1.0, 0.0, 1.0, 1.0, 1.0]) == "80"
    assert largest_push(levels, [1] * 5, [0.0] * 5) == "none"
