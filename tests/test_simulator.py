"""plant.Simulator: the plant's own stepping object, against the rollout harness."""
import math

import numpy as np
import pytest

from analysis import simulate
from controllers import PID
from plant import CTMS, PAPER, CartPole, Simulator
from plant.simulator import CommandQueue, Loop, hold_steps
from plant.validation import MAGNITUDE_LIMIT

from .reference import ZeroForce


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

    tr = simulate(mech, ZeroForce(), start, 5.0, dt, "rk4", loop=Loop(theta_limit=limit))
    assert not tr.completed and tr.message == sim.message


def test_the_cart_poles_run_ending_message_is_unchanged():
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4", theta_limit=0.2)
    sim.reset([0, 0, 0.19, 0])
    while sim.completed:
        sim.step(0.0)
    assert sim.message.startswith("diverged: |theta| exceeded theta_limit at t = ")


# -- mutation tests (docs/testing.md): each pins a behaviour the tests above left open --------
# Equivalent mutants of plant/simulator.py (no input tells them from the code):
# - CommandQueue.submit: ``pending[-1][0] > due`` made ``>=``: at equality both branches set
#   ``due`` to the same value.
# - Simulator.reset: ``self._crossed = ""`` made ``None``: it is read only as a truth value.
# - Simulator.step: the last ``return S[0].copy()`` made ``S[1].copy()``: the line before
#   copied ``S[1]`` into ``S[0]``.
# - compiled_entry: ``entry if callable(entry)`` made ``entry if callable(entry) or True``:
#   numba's entry points are callable (the test above calls one).
# - Simulator.__init__: the angle indices' ``dtype=int`` dropped or made ``None``: a list of
#   ints gives an int array either way (every mechanism has angles); ``_S`` with a third row
#   and ``_acc`` with a third entry, which nothing reads; ``_crossed = None`` (a truth value).
# - Simulator.__init__: a mechanism's ``self._fcode = 0`` made ``None`` or ``1``: the friction
#   code is read only by the cart-pole's compiled step, which a mechanism refuses.


def test_the_command_queue_keeps_the_order_whatever_the_commands_value():
    """A negative command due later still holds back a newer one due earlier: the queue
    compares due steps, not forces."""
    q = CommandQueue()
    q.submit(0, 3, -100.0)        # due at 3
    q.submit(1, 1, 20.0)          # due at 2 by itself, held back to 3
    assert [q.applied(k, 7.0) for k in range(3)] == [7.0, 7.0, 7.0]
    assert q.applied(3, 7.0) == 20.0 and not q
    # a large command due first does not hold back the next one due later
    q.submit(0, 1, 100.0)         # due at 1
    q.submit(1, 1, 20.0)          # due at 2
    assert [q.applied(k, 7.0) for k in (0, 1, 2)] == [7.0, 100.0, 20.0] and not q


def test_a_mechanisms_state_at_the_magnitude_limit_is_still_finite():
    """Entries up to +-1e150 inclusive are a finite run; the double cart-pole at rest upright
    with its cart at exactly 1e150 stays there (x does not enter the dynamics)."""
    from plant.mechanisms import double_cart_pole

    sim = Simulator(double_cart_pole(), 1e-3, "rk4")
    sim.reset([MAGNITUDE_LIMIT, 0, 0, 0, 0, 0])
    s = sim.step(0.0)
    assert sim.completed and s[0] == MAGNITUDE_LIMIT and sim.steps == 1


def test_a_mechanisms_angle_limit_is_measured_from_its_target():
    """The acrobot balances at theta1 = pi: at rest there, it is 0 from its target, well
    inside a 0.5 rad limit (its distance from 0 would be pi)."""
    from plant.mechanisms import acrobot

    mech = acrobot()
    sim = Simulator(mech, 1e-3, "rk4", theta_limit=0.5)
    sim.reset(mech.target)
    for _ in range(10):
        s = sim.step(0.0)
    assert sim.completed and abs(s[0] - math.pi) < 1e-12


def test_a_mechanism_exactly_at_its_angle_limit_goes_on():
    """The limit is exceeded, not reached: the double cart-pole hanging at rest (both angles
    pi, an equilibrium) is pi from its upright target, and a limit of pi lets it run."""
    from plant.mechanisms import double_cart_pole

    sim = Simulator(double_cart_pole(), 1e-3, "rk4", theta_limit=math.pi)
    sim.reset([0, 0, math.pi, 0, math.pi, 0])
    for _ in range(5):
        s = sim.step(0.0)
    assert s[2] == math.pi and s[4] == math.pi
    assert sim.completed and sim.steps == 5


@pytest.mark.parametrize("make, error, words", [
    (lambda: Simulator(CartPole(PAPER), 0.0), ValueError, "dt must be > 0.0, got 0.0"),
    (lambda: Simulator(CartPole(PAPER), theta_limit=0.0), ValueError,
     "theta_limit must be > 0.0, got 0.0"),
    (lambda: Simulator(CartPole(PAPER), integrator=3), ValueError,
     "integrator must be one of 'paper', 'euler', 'semi-implicit', 'rk4'; got 3"),
    (lambda: Simulator(CartPole(PAPER), integrator="rk5"), ValueError,
     "integrator must be one of 'paper', 'euler', 'semi-implicit', 'rk4'; got 'rk5'"),
])
def test_the_simulators_refusals_in_their_words(make, error, words):
    with pytest.raises(error) as info:
        make()
    assert str(info.value) == words


def test_the_papers_scheme_is_refused_for_a_mechanism_in_its_words():
    from plant.mechanisms import acrobot

    with pytest.raises(ValueError) as info:
        Simulator(acrobot(), 1e-3, "paper")
    assert str(info.value) == "integrator must be one of 'euler', 'semi-implicit', 'rk4'; got 'paper'"


def test_a_steps_refusals_name_the_argument():
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4")
    sim.reset([0, 0, 0, 0])
    with pytest.raises(ValueError) as info:
        sim.step(math.inf)
    assert str(info.value) == "u must be finite, got inf"
    with pytest.raises(ValueError) as info:
        sim.step(0.0, disturbance=math.nan)
    assert str(info.value) == "disturbance must be finite, got nan"
    for falsy in ("", None, []):                 # falsy, and still not a force
        with pytest.raises(TypeError) as info:
            sim.step(0.0, disturbance=falsy)
        assert str(info.value).startswith("disturbance must be a real number, got ")
    with pytest.raises(ValueError) as info:
        sim.reset([0, 0, math.nan, 0])
    assert str(info.value) == "s0 must be finite, got [0.0, 0.0, nan, 0.0]"
    assert sim.steps == 0 and sim.completed


def _steps_to_cross(ref, params, s, limit, dt):
    """Steps of a hand RK4 on the reference physics until |theta| exceeds ``limit``."""
    s, k = np.array(s, dtype=float), 0
    while abs(s[2]) <= limit:
        k1 = ref.deriv(params, s, 0.0)
        k2 = ref.deriv(params, s + dt / 2 * k1, 0.0)
        k3 = ref.deriv(params, s + dt / 2 * k2, 0.0)
        k4 = ref.deriv(params, s + dt * k3, 0.0)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        k += 1
    return k


def test_an_ended_runs_message_and_refusal_give_the_time_in_words(ref):
    """The rod falls from 0.19 rad past 0.2 rad at the step found by a hand RK4 of the
    reference physics; the message and the refusal to go on say when."""
    k = _steps_to_cross(ref, PAPER, [0, 0, 0.19, 0], 0.2, 1e-3)
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4", theta_limit=0.2)
    sim.reset([0, 0, 0.19, 0])
    assert sim.message == "completed" and sim.status == 0
    while sim.completed:
        sim.step(0.0)
    assert sim.steps == k and sim.status == 2
    assert sim.t == pytest.approx(k * 1e-3, rel=1e-12)
    words = f"diverged: |theta| exceeded theta_limit at t = {k * 1e-3:.6g} s"
    assert sim.message == words
    with pytest.raises(RuntimeError) as info:
        sim.step(0.0)
    assert str(info.value) == (f"the simulator's run has ended ({words}); call reset(s0) "
                               "to start another")


def test_a_non_finite_step_keeps_the_last_finite_state():
    """From x_dot = 1e150 a step of 1 s moves x to ~1e150 (and 4 s beyond): the run ends
    with status 1, the state and the step count as before the step."""
    sim = Simulator(CartPole(CTMS), 4.0, "euler")
    s0 = [0.0, MAGNITUDE_LIMIT, 0.0, 0.0]
    sim.reset(s0)
    s = sim.step(0.0)
    assert sim.status == 1 and not sim.completed
    assert np.array_equal(s, s0) and np.array_equal(sim.state, s0) and sim.steps == 0
    assert sim.message == ("diverged: the state became non-finite (or left +-1e150) "
                           "at t = 0 s")


def test_reset_clears_the_applied_force_and_the_crossed_angle():
    from plant.mechanisms import double_cart_pole

    sim = Simulator(CartPole(PAPER), 1e-3, "rk4")
    sim.reset([0, 0, 0, 0])
    sim.step(12.5)
    assert sim.applied_force == 12.5
    sim.reset([0, 0, 0, 0])
    assert sim.applied_force == 0.0 and sim.steps == 0 and sim.t == 0.0
    mech = Simulator(double_cart_pole(), 1e-3, "rk4", theta_limit=0.5)
    mech.reset([0, 0, 0.45, 0, 0.0, 0])
    while mech.completed:
        mech.step(0.0)
    assert mech.describe(2) == "diverged: |theta1 - target| exceeded theta_limit"
    assert mech.describe(1) == "diverged: the state became non-finite (or left +-1e150)"
    assert mech.describe(0) == "completed"
    mech.reset([0, 0, 0, 0, 0, 0])
    assert mech.describe(2) == "diverged: |theta| exceeded theta_limit"
    assert mech.describe(1) == "diverged: the state became non-finite (or left +-1e150)"


def test_the_simulators_description_and_arguments():
    """The read-only description and the arguments handed to the compiled step: the plant's
    kernel_args, friction code, the integrator's index in INTEGRATORS, dt, theta_limit."""
    from plant import INTEGRATORS

    plant = CartPole(PAPER).with_params(force_limit=80.0)
    sim = Simulator(plant, 2e-3, "semi-implicit", theta_limit=1.5)
    assert sim.plant is plant and sim.dt == 2e-3 and sim.integrator == "semi-implicit"
    assert sim.force_limit == 80.0
    assert sim.saturate(100.0) == 80.0 and sim.saturate(-100.0) == -80.0
    assert sim.saturate(-3.0) == -3.0
    p, fcode, icode, dt, limit = sim.advance_arguments
    assert np.array_equal(p, plant.params.kernel_args()) and fcode == plant.params.friction_code
    assert icode == INTEGRATORS.index("semi-implicit") == 2 and dt == 2e-3 and limit == 1.5
    c = sim.packed_arguments()
    want = np.concatenate([[0.0, 0.0], plant.params.kernel_args(),
                           [plant.params.friction_code, 2.0, 2e-3, 1.5]])
    assert c.shape == (17,) and np.array_equal(c, want)
    assert Simulator(plant).advance_arguments[4] == math.inf
    huge = CartPole(PAPER).with_params(force_limit=math.inf)
    assert Simulator(huge).force_limit == MAGNITUDE_LIMIT


def test_a_mechanism_offers_no_compiled_cart_pole_arguments():
    from plant.mechanisms import acrobot

    sim = Simulator(acrobot(), 1e-3, "rk4")
    for what, call in (("advance_arguments", lambda: sim.advance_arguments),
                       ("packed_arguments", sim.packed_arguments)):
        with pytest.raises(ValueError) as info:
            call()
        assert str(info.value) == (f"{what}: the compiled cart-pole step runs a CartPole "
                                   "only; step a acrobot mechanism with Simulator.step")


def test_a_mechanisms_disturbance_adds_to_the_saturated_input():
    """On a mechanism, as on the cart-pole: 2 N of command and 3 N of disturbance move it
    exactly as 5 N of command (the sum is formed before the step)."""
    from plant.mechanisms import double_cart_pole

    mech = double_cart_pole()
    a, b = Simulator(mech, 1e-3, "rk4"), Simulator(mech, 1e-3, "rk4")
    a.reset([0, 0, 0.1, 0, 0, 0])
    b.reset([0, 0, 0.1, 0, 0, 0])
    sa, sb = a.step(2.0, disturbance=3.0), b.step(5.0)
    assert np.array_equal(sa, sb) and a.applied_force == 2.0
    assert sa[1] > 0            # pushed in +x


def test_the_cart_pole_at_the_magnitude_limit_and_at_its_angle_limit_goes_on():
    """``advance``'s two checks are strict: a cart at rest at exactly x = 1e150 is still a
    finite run, and the rod hanging at rest (theta = pi, an equilibrium) with a limit of pi
    has not exceeded it."""
    sim = Simulator(CartPole(CTMS), 1e-3, "rk4")
    sim.reset([MAGNITUDE_LIMIT, 0, 0, 0])
    s = sim.step(0.0)
    assert sim.completed and s[0] == MAGNITUDE_LIMIT
    sim = Simulator(CartPole(CTMS), 1e-3, "rk4", theta_limit=math.pi)
    sim.reset([0, 0, math.pi, 0])
    for _ in range(5):
        s = sim.step(0.0)
    assert sim.completed and s[2] == math.pi and sim.steps == 5


@pytest.mark.parametrize("entry, s0, dt, u, l", [
    # x: moves from the limit by a further 1e150 in 1 s (no force, no friction: x'' = 0)
    (0, [MAGNITUDE_LIMIT, MAGNITUDE_LIMIT, 0.0, 0.0], 1.0, 0.0, 0.3),
    # x_dot: 0.6e150 N gives x'' of 1.2e150 and, on a 3 m rod, theta'' of 0.4e150
    (1, [0.0, 0.0, 0.0, 0.0], 1.0, 0.6 * MAGNITUDE_LIMIT, 3.0),
    # theta: a rod spinning at 1e150 rad/s (upright, so no angular acceleration) for 2 s
    (2, [0.0, 0.0, 0.0, MAGNITUDE_LIMIT], 2.0, 0.0, 0.3),
    # theta_dot: on the 0.3 m rod theta'' is 2.5 times x'': the rod's speed alone leaves
    (3, [0.0, 0.0, 0.0, 0.0], 1.0, 0.3 * MAGNITUDE_LIMIT, 0.3),
])
def test_every_entry_of_the_state_is_held_to_the_magnitude_limit(entry, s0, dt, u, l):
    """One Euler step from rest upright, by hand on the linear equations at theta = 0
    (exact there: sin 0 = 0, cos 0 = 1), leaves only ``entry`` beyond 1e150: status 1."""
    plant = CartPole(CTMS).with_params(force_limit=MAGNITUDE_LIMIT, b=0.0, l=l)
    sim = Simulator(plant, dt, "euler")
    sim.reset(s0)
    p = plant.params
    ml, a = p.m * p.l, p.J + p.m * p.l ** 2
    xdd = u / (p.M + p.m - ml * ml / a)
    new = np.array(s0) + dt * np.array([s0[1], xdd, s0[3], ml * xdd / a])
    assert abs(new[entry]) > MAGNITUDE_LIMIT                       # the hand step leaves it
    assert all(abs(v) <= MAGNITUDE_LIMIT for i, v in enumerate(new) if i != entry)
    sim.step(u)
    assert sim.status == 1 and np.array_equal(sim.state, s0)


def test_compiled_entry_skips_the_dispatcher_and_steps_as_it_does():
    """A fresh signature is compiled, and the entry returned is not the dispatcher but
    steps the same; anything numba cannot type falls back to the dispatcher itself."""
    import numba

    from plant.simulator import advance_packed, compiled_entry

    @numba.njit
    def twice(a):
        return 2.0 * a

    entry = compiled_entry(twice, 1.5)
    assert entry is not twice and callable(entry) and entry(1.5) == 3.0
    assert compiled_entry(twice, 1.5) is not twice          # the signature now compiled

    def plain(a):
        return a

    assert compiled_entry(plain, 1.0) is plain               # no overloads: the function
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4")
    c = sim.packed_arguments()
    S1, S2 = np.zeros((2, 4)), np.zeros((2, 4))
    S1[0] = S2[0] = [0.0, 0.0, 0.3, 0.0]
    step = compiled_entry(advance_packed, S1, 0, 0.0, c)
    assert step is not advance_packed
    assert step(S1, 0, 40.0, c.copy()) == advance_packed(S2, 0, 40.0, c.copy()) == 0
    assert np.array_equal(S1, S2) and S1[1, 1] > 0


def test_hold_steps_at_its_bounds():
    """Whole multiples to a relative 1e-6 of the ratio (absolute below one step), at most
    ``most`` steps inclusive; the words name the parameter, dt, the period and the ratio."""
    assert hold_steps("p", 0.005, 1e-3, most=5) == 5                     # at the bound
    with pytest.raises(ValueError) as info:
        hold_steps("p", 0.006, 1e-3, most=5)
    assert str(info.value) == "p must be at most 5 plant steps of dt=0.001, got 0.006"
    assert hold_steps("p", 1.0 * (1 + 0.9e-6), 0.1) == 10                 # inside 1e-6 of 10
    with pytest.raises(ValueError) as info:
        hold_steps("p", 1.0 * (1 + 1.1e-6), 0.1)                         # outside
    assert str(info.value) == ("p must be a whole multiple of the plant step dt=0.1 s, got "
                               "1 s (10 steps)")
    with pytest.raises(ValueError) as info:
        hold_steps("p", 0.0005, 1e-3)                                    # half a step
    assert str(info.value) == ("p must be a whole multiple of the plant step dt=0.001 s, got "
                               "0.0005 s (0.5 steps)")
    assert hold_steps("p", 1e-3 * (1 + 0.9e-6), 1e-3) == 1
    with pytest.raises(ValueError, match="whole multiple"):
        hold_steps("p", 1e-3 * (1 + 1.5e-6), 1e-3)                        # 1e-6 of one step
    with pytest.raises(ValueError) as info:                              # an infinite ratio
        hold_steps("p", 1e300, 1e-10)
    assert str(info.value).endswith("(inf steps)")
    with pytest.raises(ValueError) as info:
        hold_steps("control_dt", -0.01, 1e-3)
    assert str(info.value) == "control_dt must be > 0.0, got -0.01"


@pytest.mark.parametrize("kwargs, error, words", [
    ({"compute_delay": "fast"}, ValueError,
     "compute_delay must be None, a latency (s) >= 0 or 'measured', got 'fast'"),
    ({"compute_delay": -1}, ValueError, "compute_delay must be >= 0.0, got -1.0"),
    ({"compute_delay": math.inf}, ValueError, "compute_delay must be finite, got inf"),
    ({"disturbance": 3.0}, TypeError,
     "disturbance must be a callable disturbance(t) -> force, or None"),
    ({"theta_limit": 0}, ValueError, "theta_limit must be > 0.0, got 0.0"),
])
def test_the_loops_refusals_in_their_words(kwargs, error, words):
    with pytest.raises(error) as info:
        Loop(**kwargs)
    assert str(info.value) == words


def test_the_loop_stores_its_checked_values():
    loop = Loop(compute_delay=1, theta_limit=2)
    assert loop.compute_delay == 1.0 and type(loop.compute_delay) is float
    assert loop.theta_limit == 2.0 and type(loop.theta_limit) is float
    assert Loop(compute_delay=0).compute_delay == 0.0
    assert Loop(compute_delay="measured").compute_delay == "measured"
    assert Loop(theta_limit=math.inf).theta_limit == math.inf
    assert Loop(disturbance=math.sin).disturbance is math.sin
    assert Loop() == Loop(compute_delay=None, disturbance=None, theta_limit=None)


def test_a_fresh_simulator_has_taken_no_step():
    from plant.mechanisms import double_cart_pole

    for sim in (Simulator(CartPole(PAPER)), Simulator(double_cart_pole(), 1e-3, "rk4")):
        assert sim.steps == 0 and sim.t == 0.0 and sim.applied_force == 0.0
        assert sim.status == 0 and sim.completed and sim.message == "completed"
        assert sim.describe(2) == "diverged: |theta| exceeded theta_limit"
    default = Simulator(CartPole(PAPER))
    assert default.dt == 1e-3 and default.integrator == "paper"
    assert default.advance_arguments[4] == math.inf              # no theta limit


def test_a_mechanisms_input_is_saturated_at_its_force_limit():
    """The double cart-pole's cart force limit (40 N here): a 1000 N command moves it as
    40 N does, and a 1e200 N limit is held to 1e150."""
    from plant.mechanisms import double_cart_pole

    mech = double_cart_pole(force_limit=40.0)
    a, b = Simulator(mech, 1e-3, "rk4"), Simulator(mech, 1e-3, "rk4")
    assert a.force_limit == 40.0 and a.saturate(-1000.0) == -40.0
    a.reset([0, 0, 0.1, 0, 0, 0])
    b.reset([0, 0, 0.1, 0, 0, 0])
    assert np.array_equal(a.step(1000.0), b.step(40.0)) and a.applied_force == 40.0
    assert Simulator(double_cart_pole(force_limit=1e200), 1e-3, "rk4").force_limit \
        == MAGNITUDE_LIMIT
    assert a.state.shape == (6,) and a.plant is mech


def test_an_infinite_theta_limit_is_no_limit():
    sim = Simulator(CartPole(PAPER), 1e-3, "rk4", theta_limit=math.inf)
    assert sim.advance_arguments[4] == math.inf
    sim.reset([0, 0, 3.0, 0])
    for _ in range(200):
        sim.step(0.0)
    assert sim.completed and sim.steps == 200
