"""Property-based fuzzing of the sensor, simulator, plant-file, estimator, policy,
identification, log, plugin, MPC and animation APIs (the cases of :mod:`tests.test_fuzz`
cover the plant, PID, LQR, the harness and tuning).

Each case draws keyword arguments where any argument may be a bad or extreme value and sorts
the call into one outcome with :func:`tests.test_fuzz.classify`: ``ok`` (returned, nothing
non-finite where success is claimed), ``clear`` (a ``ValueError``/``TypeError`` naming an
argument), ``other``, ``hang`` or ``nonfinite``. The tests require ``ok`` or ``clear``;
``benchmarks/fuzz_api.py`` counts the outcomes with the same cases and runs the command line.
"""
from __future__ import annotations

import math
import os
import tempfile
from fractions import Fraction

import numpy as np
from hypothesis import strategies as st

from analysis import simulate
from analysis.identification.fit import IdentificationSettings
from analysis.identification.grey_box import identify
from analysis.identification.logfile import read_log
from controllers import ExtendedKalmanFilter, KalmanFilter, PolicyController
from plant import ENCODERS, FULL_STATE, PAPER, CartPole, PlantParams, Sensor, Loop
from tests.flat_options import mpc
from tests.test_fuzz import (BAD_SCALARS, BAD_VECTORS, STATE, Case, _finite, _kwargs, floats,
                             install_tests)

PLANT = CartPole(PAPER)
WORK = tempfile.mkdtemp(prefix="fuzz_api_")
#: Integers too large for a float, and other numbers the float conversion chokes on.
HUGE = [10 ** 400, -10 ** 400, Fraction(10 ** 400, 3), np.array(10 ** 400, dtype=object)]
OUTPUTS = BAD_SCALARS + HUGE + [None, [1.0, 2.0], np.array([1.0]), np.array(2.0), "1.0",
                                True, np.nan, np.inf, [[1.0]], {}]
HUGE_STATES = [[1e308, 0, 0, 0], [0, 0, 1e300, 0], [2e150, 0, 0.1, 0], [0, 1e151, 0, 0]]
SENSORS = [FULL_STATE, ENCODERS, Sensor(noise_std=1e-3), Sensor(resolution=1e-3),
           Sensor(outputs=("theta",), bias=0.01, noise_std=1e-2, resolution=1e-4)]


def _judged(check):
    """``check`` made total: a result it cannot even read (a list holding ``10**400``) is
    itself a bad result."""
    def judged(result):
        try:
            return check(result)
        except Exception as exc:      # noqa: BLE001 - the result is the problem
            return f"unreadable result {result!r:.200} ({type(exc).__name__}: {exc})"
    return judged


def _check_vector(v):
    return None if _finite(v) else f"returned the non-finite {v!r}"


# -- sensors --------------------------------------------------------------------------------
def _measure(kw):
    sensor = kw.pop("sensor", SENSORS[2])
    return sensor, sensor.measure(kw.get("t", 0.0), kw.get("s", np.array([0, 0, 0.1, 0.0])),
                                  kw.get("rng", np.random.default_rng(0)))


def _check_measure(result):
    sensor, y = result
    idx = list(sensor.index)
    return None if _finite(np.asarray(y)[idx]) else f"measurement {y!r} is not finite"


# -- the simulator --------------------------------------------------------------------------
def _simulator(kw):
    from plant import Simulator

    sim = Simulator(kw.get("plant", PLANT), **kw.get("options", {}))
    s = sim.reset(kw.get("s0", [0.0, 0.0, 0.1, 0.0]))
    for _ in range(3):
        if sim.completed:               # still running (a step that ends the run: False)
            s = sim.step(kw.get("u", 1.0), kw.get("disturbance", 0.0))
    return sim, s


def _check_simulator(result):
    sim, s = result
    return None if _finite(s, sim.state, sim.t) else f"non-finite state {s!r}"


# -- estimators -----------------------------------------------------------------------------
KF = KalmanFilter(PLANT, dt=0.01)
EKF = ExtendedKalmanFilter(PLANT, dt=0.01)


def _estimate(kw):
    est = KF if kw.pop("ekf", False) else EKF
    est.reset()
    x = None
    for y in kw.get("ys", [[0.0, np.nan, 0.1, np.nan]]):
        x = est.update(0.0, y, kw.get("u_prev", 0.0))
    return x, dict(est.last_info)


def _check_estimate(result):
    x, info = result
    if not _finite(x):
        return f"estimate {x!r} is not finite"
    if not _finite(list(info.values())):
        return f"last_info {info!r} is not finite"
    return None


# -- policies and user controllers ----------------------------------------------------------
class _User:
    """A user's controller: a fixed command, ``last_info`` and ``reads``."""

    def __init__(self, out=0.0, info=None, dt=None):
        self.out, self.info, self.dt = out, {} if info is None else info, dt

    def reset(self):
        pass

    def __call__(self, t, s):
        return self.out

    @property
    def last_info(self):
        return self.info

    def __repr__(self):
        return f"_User(out={self.out!r}, info={self.info!r})"


def _policy(kw):
    ctrl = PolicyController(lambda obs: kw.get("action", [0.5]), **kw.get("options", {}))
    return ctrl(0.0, kw.get("s", [0.0, 0.0, 0.1, 0.0]))


def _check_action(u):
    return None if isinstance(u, float) else f"returned a {type(u).__name__}"


def _loop(kw):
    ctrl = _User(kw.get("output", 1.0), kw.get("info", {"a": 1.0}))
    loop = Loop(disturbance=kw.get("disturbance"), compute_delay=kw.get("compute_delay", 0.0))
    return simulate(PLANT, ctrl, [0, 0, 0.1, 0], 0.01, loop=loop, record_info=True)


def _check_traj(tr):
    if tr.completed and not _finite(tr.t, tr.s, tr.u):
        return "non-finite arrays in a completed trajectory"
    return None


INFOS = [{"a": v} for v in OUTPUTS] + [[1.0], "abc", None, 3.0, {"solve_time": 10 ** 400},
                                       {"solve_time": "x"}, {"solve_time": math.inf}]


# -- plant files and logs -------------------------------------------------------------------
def _path(rel):
    return os.path.join(WORK, rel)


def _plant_file(kw):
    params = PlantParams(name=kw.get("name", "rig"))
    out = params.to_toml(_path(kw.get("path", "p.toml")))
    back = PlantParams.from_toml(out)
    return None if back == params else f"read back {back!r} from {params!r}"


TOML_TEXTS = ["M = 1.0\n", "M = [" * 5000 + "]" * 5000 + "\n", "x = {a = " * 3000 + "1"
              + "}" * 3000 + "\n", "M = 1e400\n", "M = nan\n", "M = 'a'\n", "M = true\n",
              "[plant]\nM = 2.0\n", "M = 10000000000000000000000000000\n", "\x00", "name = 3\n",
              "M = 1.0\nM = 2.0\n", "friction = 'paper\u0001'\n", "name = 'a\\u0001b'\n"]


def _read_plant(kw):
    path = _path("read.toml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(kw.get("text", "M = 1.0\n"))
    return PlantParams.from_toml(path)


def _log_text(header, rows):
    return header + "\n" + "".join(f"{i * 0.01},0,{0.1 * math.cos(i / 5)},0\n"
                                   for i in range(rows))


LOG_TEXTS = [_log_text("t,x,theta,u", 60), _log_text("t,x,theta,u,t", 60)
             .replace(",0\n", ",0,9\n"), _log_text("t,t,theta,u", 60),
             _log_text("t,x,theta,u", 3), "t,x,theta,u\n0,1e400,0,0\n",
             "t,x,theta,u\n0,nan,0,0\n", "", "\ufeff" + _log_text("t,x,theta,u", 60),
             _log_text("t , x,theta ,u", 60), _log_text("T,X,THETA,U", 60)]


def _read_log(kw):
    path = _path("log.csv")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(kw.get("text", LOG_TEXTS[0]))
    return read_log(path)


def _check_log(log):
    return None if all(_finite(v) for v in log.values()) else "non-finite log columns"


def _identify(kw):
    n = kw.pop("n", 200)
    t = np.arange(n) * 0.01
    log = dict(t=t, x=0.01 * np.sin(t), theta=0.1 * np.cos(3 * t), u=np.zeros(n))
    for k in ("x", "theta", "u"):
        if k in kw:
            log[k] = kw.pop(k)
    settings = IdentificationSettings(**{"fit": ("m",), "max_iter": 3, **kw})
    return identify(log["t"], log["x"], log["theta"], log["u"], settings=settings)


def _check_identification(ident):
    return _check_vector(list(ident.params.as_dict()[k] for k in ("M", "m", "l", "mu", "b")))


# -- MPC, animation, plugins ----------------------------------------------------------------
def _mpc(kw):
    return mpc(PLANT, **{"horizon": 5, **kw})


def _animate(kw):
    from reports.animation import animate

    tr = simulate(PLANT, _User(0.0), [0, 0, 0.1, 0], 0.1)
    return animate(tr, _path(kw.pop("out", "a.gif")), **kw)


PLUGIN_SOURCES = {"syntax": "def f(:\n", "raises": "raise RuntimeError('broken at import')\n",
                  "exits": "import sys\nsys.exit(3)\n", "exits0": "raise SystemExit\n",
                  "ok": "from controllers import PID\ndef f(plant, dt=None):\n"
                        "    return PID(-200.0, -20.0, -100.0)\n",
                  "keyerror": "raise KeyError('k')\n", "noname": "x = 1\n"}


def _plugin(kw):
    from analysis.experiments.lineup import resolve_controllers

    which = kw.get("module", "ok")
    path = _path(f"plug_{which}.py")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(PLUGIN_SOURCES[which])
    spec = f"{path}:{kw.get('attr', 'f')}"
    factory = resolve_controllers([f"X={spec}"])["X"]
    try:
        return factory(PLANT)
    except RuntimeError as exc:     # the failed row of a module that could not be loaded
        if "could not be loaded" not in str(exc):
            raise
        return exc


CASES = [
    Case("Sensor.measure", ("t", "s", "rng"),
         _kwargs({"sensor": (st.sampled_from(SENSORS), SENSORS),
                  "t": (floats(0, 1), BAD_SCALARS),
                  "s": (STATE[0], BAD_VECTORS + HUGE_STATES),
                  "rng": (st.sampled_from([None, 0, 42, np.random.default_rng(1)]),
                          ["seed", 1.5, True, -1, 10 ** 400, np.random.RandomState(0)])},
                 k=3),
         _measure, _judged(_check_measure), 120),
    Case("Simulator", ("plant", "dt", "integrator", "theta_limit", "s0", "u", "disturbance"),
         _kwargs({"plant": (st.just(PLANT), [PAPER, None, "paper"]),
                  "options": (st.sampled_from([{}, {"dt": 1e-3, "integrator": "rk4"}]),
                              [{"dt": 10 ** 400}, {"dt": 0.0}, {"integrator": "RK4"},
                               {"theta_limit": math.nan}, {"dt": 1e300}]),
                  "s0": STATE, "u": (floats(-100, 100), OUTPUTS),
                  "disturbance": (floats(-10, 10), BAD_SCALARS + HUGE)}, k=3),
         _simulator, _judged(_check_simulator), 60),
    Case("KalmanFilter/EKF.update", ("y", "u_prev"),
         _kwargs({"ekf": (st.booleans(), [True]),
                  "ys": (st.lists(st.sampled_from([[0.0, np.nan, 0.1, np.nan],
                                                   [0.01, np.nan, -0.1, np.nan]]),
                                  min_size=1, max_size=3),
                         [[[1e308, np.nan, 0.1, np.nan]], [[0, np.nan, 1e300, np.nan]],
                          [[0, 0, 0.1, 0], [1e200, np.nan, 0, np.nan]],
                          [[np.nan, np.nan, 0.1, np.nan]], [[10 ** 400, 0, 0, 0]],
                          [[0.0, 0.1]], [None], [[2e150, np.nan, 0, np.nan]]]),
                  "u_prev": (floats(-10, 10), BAD_SCALARS + HUGE)}, k=3),
         _estimate, _judged(_check_estimate), 80),
    Case("PolicyController", ("policy", "s", "action", "dt", "action_scale", "name", "reads"),
         _kwargs({"action": (st.sampled_from([0.5, [0.5], np.array([0.5])]), OUTPUTS),
                  "s": (st.just([0.0, 0.0, 0.1, 0.0]), BAD_VECTORS + HUGE_STATES),
                  "options": (st.just({}), [{"dt": 10 ** 400}, {"action_scale": 10 ** 400},
                                            {"name": 3}, {"reads": "x"}])}, k=3),
         _policy, _judged(_check_action), 80),
    Case("simulate (a user's controller)", ("controller", "disturbance", "last_info",
                                            "solve_time", "compute_delay"),
         _kwargs({"output": (floats(-5, 5), OUTPUTS),
                  "info": (st.just({"a": 1.0}), INFOS),
                  "disturbance": (st.sampled_from([None, lambda t: 0.1]),
                                  [lambda t: 10 ** 400, lambda t: None, lambda t: "1",
                                   lambda t: True, lambda t: [1.0, 2.0]]),
                  "compute_delay": (st.sampled_from([0.0, "measured"]), ["measured"])}, k=3),
         _loop, _judged(_check_traj), 80),
    Case("PlantParams.to_toml", ("name", "path"),
         _kwargs({"name": (st.text(alphabet=st.characters(min_codepoint=32,
                                                          max_codepoint=126), max_size=6),
                           ["a\x01b", "a\x7fb", "a\nb", "\x00", "\ud800", "tab\there"]),
                  "path": (st.just("p.toml"), ["new/sub/p.toml", "", "."])}, k=3),
         _plant_file, _judged(lambda r: r), 60),
    Case("PlantParams.from_toml", ("path", "M", "name", "friction", "x", _path("read.toml")),
         _kwargs({"text": (st.just("M = 1.0\n"), TOML_TEXTS)}, k=2),
         _read_plant, _judged(lambda p: None if _finite([p.M, p.m, p.l]) else "non-finite"), 40),
    Case("read_log", ("path", "t", "x", "theta", "u"),
         _kwargs({"text": (st.just(LOG_TEXTS[0]), LOG_TEXTS)}, k=2),
         _read_log, _judged(_check_log), 40),
    Case("identify", ("t", "x", "theta", "u", "segment", "max_iter", "fit", "n", "M", "m",
                      "l"),
         _kwargs({"segment": (st.sampled_from([0.5, 1.0]), BAD_SCALARS + [1e300, 1e-300]),
                  "max_iter": (st.just(3), [0, 10 ** 400, 2.5, True]),
                  "fit": (st.sampled_from([("m",), ("M", "m")]), [(), ("q",), "m", None]),
                  "n": (st.just(200), [10 ** 6 + 1]),
                  "u": (st.just(np.zeros(200)), [np.full(200, 10 ** 400, dtype=object),
                                                 np.full(200, 1e300)])}, k=4),
         _identify, _judged(_check_identification), 25),
    Case("MPC", ("horizon", "substeps", "max_iter", "qp_max_iter", "solver_options",
                 "retry", "dt"),
         _kwargs({"horizon": (st.sampled_from([3, 5]), [10 ** 400, 10 ** 9, 0, 2.5]),
                  "substeps": (st.sampled_from([None, 1]), [10 ** 400, 10 ** 9, 0]),
                  "max_iter": (st.sampled_from([None, 10]), [10 ** 400, 10 ** 12, 0]),
                  "qp_max_iter": (st.sampled_from([None, 50]), [10 ** 400, 10 ** 12]),
                  "solver_options": (st.sampled_from([None, {}]),
                                     [{"bogus_key": 1}, {"max_iter": 10 ** 400}, {1: 2},
                                      {"max_iter": "many"}, "opts"])}, k=6),
         _mpc, _judged(lambda m: None), 30),
    Case("animate", ("fps", "speed", "panel_size", "out", "labels", "track"),
         _kwargs({"fps": (st.sampled_from([10.0, 20.0]), BAD_SCALARS + [0.001, 1e-300]),
                  "speed": (st.just(1.0), [0.0, 1e-300, 10 ** 400, math.nan]),
                  "panel_size": (st.sampled_from([(160, None), (160, 120)]),
                                 [(320,), 320, (10 ** 400, None), (0, None), ("a", None),
                                  (1e9, 1e9), (None, None, None)]),
                  "out": (st.just("a.gif"), ["new/sub/a.gif", "a.txt"])}, k=4),
         _animate, _judged(lambda a: None), 25),
    Case("--controller X=module:f", ("controller", "spec", "module", "X"),
         _kwargs({"module": (st.just("ok"), list(PLUGIN_SOURCES)),
                  "attr": (st.just("f"), ["g"])}, k=2),
         _plugin, _judged(lambda c: None), 20),
]


install_tests(CASES, globals())
