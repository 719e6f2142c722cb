"""plant.Simulator: the plant's own stepping object, against the rollout harness."""
import math

import numpy as np
import pytest

from analysis import simulate
from controllers import PID
from plant import CTMS, PAPER, CartPole, Simulator


class _Replay:
    """A controller that replays recorded forces, one per plant step."""
    dt = None

    def __init__(self, forces):
        self.forces = forces
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, t, s):
        u = self.forces[self.k]
        self.k += 1
        return u


@pytest.mark.parametrize("integrator", ["paper", "euler", "semi-implicit", "rk4"])
def test_simulator_replays_harness_bit_for_bit(integrator):
    plant = CartPole(PAPER)
    traj = simulate(plant, PID(-308.08, -63.55, -94.96), [0, 0, math.pi / 4, 0], 2.0,
                    integrator=integrator)
    sim = Simulator(plant, 1e-3, integrator)
    states = [sim.reset(traj.s[0])]
    for u in traj.u:
        states.append(sim.step(u))
    assert np.array_equal(np.array(states), traj.s)
    assert sim.steps == len(traj.u) and sim.completed
    assert sim.t == pytest.approx(traj.t[-1])


def test_simulator_saturates_and_adds_disturbance():
    plant = CartPole(CTMS)
    lim = 10.0
    plant = plant.with_params(force_limit=lim)
    a, b = Simulator(plant, 1e-3, "rk4"), Simulator(plant, 1e-3, "rk4")
    a.reset([0, 0, 0, 0])
    b.reset([0, 0, 0, 0])
    sa = a.step(1e6)
    sb = b.step(lim)
    assert np.array_equal(sa, sb) and a.applied_force == lim
    c = Simulator(plant, 1e-3, "rk4")
    c.reset([0, 0, 0, 0])
    sc = c.step(lim - 3.0, disturbance=3.0)
    assert np.allclose(sc, sb, rtol=0, atol=1e-15)


def test_simulator_ends_run_on_theta_limit():
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4", theta_limit=0.2)
    sim.reset([0, 0, 0.19, 0])
    while sim.completed:
        s = sim.step(0.0)
    assert sim.status == 2 and abs(s[2]) > 0.2
    assert "theta_limit" in sim.message
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(0.0)
    sim.reset([0, 0, 0, 0])
    assert sim.completed and sim.steps == 0


@pytest.mark.parametrize("kwargs, name", [({"dt": 0.0}, "dt"), ({"dt": math.nan}, "dt"),
                                          ({"integrator": "rk5"}, "integrator"),
                                          ({"theta_limit": -1.0}, "theta_limit")])
def test_simulator_refuses_bad_setup(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Simulator(CartPole(PAPER), **kwargs)


def test_simulator_refuses_bad_input():
    sim = Simulator(CartPole(PAPER))
    with pytest.raises(ValueError, match="s0"):
        sim.reset([0, 0, math.nan, 0])
    sim.reset([0, 0, 0, 0])
    with pytest.raises(ValueError, match="u"):
        sim.step(math.inf)
    with pytest.raises(TypeError):
        Simulator("plant")


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.05, 0.0, -0.3, 0.0),
                                   (0.0, 0.0, 0.3, 0.0, 0.0, 0.0)])
def test_a_mechanisms_run_ends_naming_the_angle_that_crossed_the_limit(start):
    """Uncontrolled, the double pendulum falls; the run ends at the first step where an
    angle is further than theta_limit from its target (found here by stepping the
    mechanism's own derivative with RK4), and the message names that angle; simulate's
    trajectory says the same."""
    from plant.mechanisms import double_cart_pole

    mech = double_cart_pole()
    dt, limit = 1e-3, 0.5
    s, k = np.array(start), 0
    while True:
        k1 = mech.derivative(s, 0.0)
        k2 = mech.derivative(s + dt / 2 * k1, 0.0)
        k3 = mech.derivative(s + dt / 2 * k2, 0.0)
        k4 = mech.derivative(s + dt * k3, 0.0)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        k += 1
        dev = {"theta1": abs(s[2]), "theta2": abs(s[4])}
        if max(dev.values()) > limit:
            break
    crossed = max(dev, key=dev.get)
    sim = Simulator(mech, dt, "rk4", theta_limit=limit)
    sim.reset(start)
    while sim.completed:
        sim.step(0.0)
    assert sim.steps == k and sim.status == 2
    assert sim.message == (f"diverged: |{crossed} - target| exceeded theta_limit at "
                           f"t = {k * dt:.6g} s")
    from plant.simulator import Loop

    class Zero:
        dt = None

        def reset(self):
            pass

        def __call__(self, t, y):
            return 0.0

    tr = simulate(mech, Zero(), start, 5.0, dt, "rk4", loop=Loop(theta_limit=limit))
    assert not tr.completed and tr.message == sim.message


def test_the_cart_poles_run_ending_message_is_unchanged():
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4", theta_limit=0.2)
    sim.reset([0, 0, 0.19, 0])
    while sim.completed:
        sim.step(0.0)
    assert sim.message.startswith("diverged: |theta| exceeded theta_limit at t = ")
