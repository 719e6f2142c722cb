"""The report's one look per controller."""
import pytest

from analysis.experiments.lineup import standard_names
from reports.figures.style import COLOURS, SPARE, controller_style, family


def test_every_standard_controller_has_its_own_colour():
    names = standard_names()
    colours = [controller_style(n)["color"] for n in names]
    assert len(set(colours)) == len(names)
    assert not set(SPARE) & set(COLOURS.values())


def test_families_set_the_line_style():
    assert {family(n) for n in ("P", "PD", "PID", "PID-RMSE")} == {"pid"}
    assert family("LQG + KF") == family("LQR") == "lqr"
    assert family("MPC @ 20 Hz") == "mpc"
    assert family("SwingUp-EKF") == "swingup"
    assert family("mine") == "other"
    assert controller_style("LQR")["ls"] != controller_style("MPC")["ls"]


def test_a_variant_is_a_shade_of_its_base_and_a_user_name_is_stable():
    base = controller_style("LQR")["color"]
    variant = controller_style("LQR + KF")["color"]
    assert variant != base
    # lighter: every channel at least the base's
    assert all(int(variant[i:i + 2], 16) >= int(base[i:i + 2], 16) for i in (1, 3, 5))
    assert controller_style("my-ctrl") == controller_style("my-ctrl")
    assert controller_style("my-ctrl")["color"] in SPARE


def test_a_name_must_be_a_string():
    with pytest.raises(TypeError, match="name"):
        controller_style(3)
