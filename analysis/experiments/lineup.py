"""The standard line-up: which controllers the comparison, the report and robustness run.

Every standard controller is one :class:`Entry` of :data:`LINEUP`: its name, how its factory
is made, what it stands for (the report's legend: what it reads, which friction model and
force limit it knows), and which reduced sets it belongs to (the ``--quick`` report, the
report's robustness pages); an entry may run on named scenarios only (``scenarios``, see
:func:`only_on`). Adding a controller to the line-up is one entry there.

Fairness. Every controller of a scenario drives the same simulated actuator (the plant's
``force_limit`` saturates every command). What the controllers *know* differs, and the
descriptions say it: the PIDs read theta only and know no model; LQR knows the linearised
model but not the dry friction; LQR-fc adds the dead-zone compensation; the MPC plans on the
nonlinear model with the friction dead zone inverted exactly, so its fair baseline is
LQR-fc, not LQR. Factories are frozen module-level classes, so they pickle into worker processes.

A factory is called ``factory(plant)`` or ``factory(plant, dt=...)`` (a scenario's controller
sample time: the controller is rebuilt for that rate); model-based controllers are designed on
the plant they are given.

:func:`resolve_controllers` is the one place where a caller's choice of controllers (names of
this line-up, names of installed plugins, ``module:callable`` specs, a user's factories and
classes; see :mod:`analysis.experiments.plugins`) becomes the ``name -> factory`` mapping that
:func:`analysis.experiments.compare.compare` and the report run.
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from controllers.pid import PAPER_GAIN_SETS

__all__ = ["Entry", "LINEUP", "best_pid_gains", "best_pid_source", "standard_names",
           "standard_controllers", "quick_names", "robustness_names", "pid_gain_sets",
           "CONTROLLER_DESCRIPTIONS", "resolve_controllers",
           "plugin_names", "controller_description", "only_on", "pid_factory",
           "default_names", "canonical_name", "LINEUP_DT", "MPC_RTI", "STUDY_NAMES",
           "study_controllers", "Setup", "controller_setup"]


from controllers.factories import (LINEUP_QP_ITER, Factory, fixed_pid, lineup_mpc,
                                   lineup_offset_free_mpc, observed_swing_up)
from controllers.estimators.observed import LQG
from controllers.lqr import LQR
from controllers.mpc.controller import SWINGUP_OPTIONS, MPCSettings
from controllers.swingup import SwingUp


@functools.lru_cache(maxsize=8)
def _best_pid_gains(params, use_cache) -> tuple:
    from plant import CartPole

    from analysis.common import result_cache
    from analysis.tuning.tune import tune_pid

    def search():
        res = tune_pid(CartPole(params), method="differential_evolution", seed=0)
        return tuple(float(g) for g in res.gains)

    with result_cache.bypassed(not use_cache):
        return result_cache.cached("best-pid", (params, "differential_evolution", 0), search,
                                   encode=list, decode=lambda v: tuple(map(float, v[:3])))


def best_pid_gains(plant) -> tuple:
    """"Our best PID": a global search on the paper's objective (eq. 32 from pi/4, 15 s),
    ``tune_pid(plant, method="differential_evolution", seed=0)``, kept per parameter set for
    the life of the process and between runs in the result cache
    (:mod:`analysis.common.result_cache`; a few seconds for the paper's plant when computed).

    Parameters
    ----------
    plant : CartPole
    """
    from analysis.common.result_cache import enabled

    return _best_pid_gains(plant.params, enabled())[0]


def best_pid_source(plant):
    """Where :func:`best_pid_gains` of ``plant`` came from: a
    :class:`analysis.common.result_cache.CacheHit`, or ``None`` when it was computed in this run.

    Parameters
    ----------
    plant : CartPole
    """
    from analysis.common.result_cache import enabled

    return _best_pid_gains(plant.params, enabled())[1]


# ---------------------------------------------------------------------------------------------
# the line-up
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Entry:
    """One standard controller.

    Attributes
    ----------
    name : str
        Its name in tables and on the command line.
    description : str
        What it stands for (the report's legend).
    gains : callable or None
        ``gains(plant) -> (Kp, Ki, Kd)`` for a fixed-gain PID on theta (its factory is then a
        :func:`pid_factory`, and the report marks it in the Routh-Hurwitz region); ``None``
        for a controller designed per scenario.
    factory : object or None
        The factory of a controller designed per scenario (``None`` for a PID).
    quick : bool
        Part of the ``--quick`` report.
    robustness : bool
        Part of the report's robustness pages (they run in the fused kernel, so only
        controllers with a compiled law belong there).
    tuned : bool
        Its factory needs a tuning run (seconds): left out when the caller asks for none.
    scenarios : tuple of str
        Run only on the scenarios of these names (empty: on every scenario); a controller
        made for one task (the MPC's swing-up settings) is not run, and counted, elsewhere.
    default : bool
        Part of the default set (:func:`default_names`: the report, ``cartpole compare``
        without ``--controllers``); ``False`` for an entry that runs only when named.
    model : str
        The model it is designed on: ``"none"``, ``"linearised"`` or ``"nonlinear"``.
    friction : bool
        It knows the dry-friction model (and compensates it).
    force_limit : bool
        It knows the force limit (plans within it); without, the actuator clips its output.
    estimator : str
        Its own estimator (``"KF"``, ``"EKF"``, ...; ``""`` none): the one it always runs
        behind, whatever the sensor.
    """

    name: str
    description: str
    gains: Callable | None = None
    factory: object = None
    quick: bool = False
    robustness: bool = False
    tuned: bool = False
    scenarios: tuple = ()
    default: bool = True
    model: str = "none"
    friction: bool = False
    force_limit: bool = False
    estimator: str = ""

    def make(self, plant):
        """The factory (a PID's gains are read, and tuned where needed, on ``plant``).

        Parameters
        ----------
        plant : CartPole
        """
        return pid_factory(self.gains(plant)) if self.gains is not None else self.factory


def _paper(key):
    return lambda plant: PAPER_GAIN_SETS[key]


#: The line-up's controller sample time (s) wherever a scenario sets none: every controller of
#: a comparison runs at one rate, 100 Hz (the shipped suite states it, ``controller_dt`` in
#: each scenario; the 20 Hz scenario runs everyone at 20 Hz). A controller that needs another
#: rate is a named variant (``"MPC @ 20 Hz"``), outside the default set. The paper's own PID
#: at every 1 ms plant step is on the reproduction pages, not in the comparison.
LINEUP_DT = 0.01


#: The line-up's MPC solver: the real-time iteration (one Gauss-Newton SQP step per sample,
#: :mod:`controllers.mpc.rti`) with generated C code. At 100 Hz on the paper's run it takes a
#: fifth of the converged SQP's time per call (median 0.17 ms against 0.83 ms, same run, one
#: process) and, as one QP per sample by design, is never cut at its deadline, so its runs do
#: not depend on the machine's load (the SQP's, cut at a 10 ms deadline, do).
MPC_RTI = MPCSettings(solver="rti", codegen=True)


def pid_factory(gains) -> Factory:
    """The factory of the paper's PID on theta with fixed gains (:func:`fixed_pid`).

    Parameters
    ----------
    gains : sequence of 3 floats
        ``(Kp, Ki, Kd)``.
    """
    return Factory(fixed_pid, {"gains": tuple(float(g) for g in gains)})


def _mpc(options=None, **kw) -> Factory:
    return Factory(lineup_mpc, options or {}, run_cost=10.0, offers_linear_loop=False,
                   estimator="EKF", **kw)

_PID_KNOWS = ("reads theta only; knows no model, no friction and no force limit (the "
              "actuator clips its output)")
_LQR_KNOWS = ("reads the full state; designed on the linearised design model (M, m, l, J, "
              "viscous b), Bryson's-rule weights")
_RATE = "at the scenario's controller rate"
_MPC = (f"controllers.MPC, real-time iteration with generated code, {_RATE} (prediction step "
        "= sample time; a 1 s window up to 50 steps: 0.5 s at 100 Hz, 1 s at 20 Hz), a "
        "deadline equal to its sample time (misses and fallbacks counted), QPs bounded at "
        f"{LINEUP_QP_ITER} iterations")
_MPC_KNOWS = ("reads the full state; plans on the nonlinear design model within the plant's "
              "force limit (unbounded where the plant has none, as the others) and inverts the "
              "friction dead zone exactly (friction compensation built in: compare it with "
              "LQR-fc)")

#: The standard controllers, in report order.
LINEUP = (
    Entry("P", "the paper's manual P, (Kp, Ki, Kd) = (-200, 0, 0) on theta; " + _PID_KNOWS,
          _paper("P")),
    Entry("PD", "the paper's manual PD, (-200, 0, -100); " + _PID_KNOWS, _paper("PD")),
    Entry("PID", "the paper's manual PID, (-200, -20, -100); " + _PID_KNOWS, _paper("PID"),
          quick=True),
    Entry("PID-RMSE", "the paper's RMSE-optimised PID, (-308.08, -63.55, -94.96); "
          + _PID_KNOWS, _paper("RMSE"), quick=True, robustness=True),
    Entry("PID-MAE", "the paper's MAE-optimised PID, (-289.57, -77.18, -60.65); " + _PID_KNOWS,
          _paper("MAE"), robustness=True),
    Entry("PID-best", "our best PID: differential evolution on the paper's eq. 32 (seed 0); "
          + _PID_KNOWS, best_pid_gains, tuned=True),
    Entry("LQR", "LQR; " + _LQR_KNOWS + f"; a discrete design {_RATE}; does not know the dry "
          "friction (its dead zone leaves a limit cycle); saturates at the force limit",
          factory=Factory(LQR, estimator="KF"), quick=True, robustness=True,
          model="linearised"),
    Entry("LQR-fc", "the LQR plus dry-friction compensation: knows the friction model and "
          "adds mu (M+m) g in the direction of its command; " + _LQR_KNOWS + "; the fair "
          "baseline of the MPC",
          factory=Factory(LQR, {"friction_compensation": True}, estimator="KF"), quick=True,
          robustness=True, model="linearised", friction=True),
    Entry("LQR-integral", "the LQR with integral action on the cart position (an integrator "
          "state on x, so the cart returns to x = 0 against a constant force); "
          + _LQR_KNOWS + f"; a discrete design {_RATE}; run only when named",
          factory=Factory(LQR, {"integral_action": True}), default=False,
          model="linearised"),
    Entry("LQG", f"LQG: reads the encoders (x, theta) only; the discrete LQR {_RATE} behind "
          "a steady-state Kalman filter; knows the linearised design model, not the dry "
          "friction (on an encoder sensor it is the LQR's row, LQR + KF)",
          factory=Factory(LQG, default_dt=0.01), quick=True, robustness=True,
          model="linearised", estimator="KF"),
    Entry("LQG-fc", "the LQG with the LQR's dry-friction compensation: reads the encoders "
          "(x, theta) only, knows the friction model",
          factory=Factory(LQG, {"friction_compensation": True}, default_dt=0.01),
          robustness=True, model="linearised", friction=True, estimator="KF"),
    Entry("MPC", f"{_MPC}; {_MPC_KNOWS}", factory=_mpc({"settings": MPC_RTI}),
          model="nonlinear", friction=True, force_limit=True),
    Entry("MPC-track", "the MPC with the cart constrained to |x| <= 3 m (the same run as "
          "the MPC wherever the constraint never binds)",
          factory=_mpc({"settings": MPC_RTI, "x_max": 3.0}), quick=True,
          model="nonlinear", friction=True, force_limit=True),
    Entry("MPC @ 20 Hz", "the MPC at its own 20 Hz (20 steps of 50 ms, 1 s ahead) whatever the "
          "scenario's rate, with a 50 ms deadline; run only when named",
          factory=_mpc({"settings": MPC_RTI}, sample_time=0.05), default=False,
          model="nonlinear", friction=True, force_limit=True),
    Entry("MPC-EKF @ 50 Hz", "offset-free MPC (converged SQP, 50 x 20 ms) at its own 50 Hz "
          "behind an EKF that also estimates a constant force on the cart; reads the "
          "encoders (x, theta) only; plans on the nonlinear design model and inverts the dead "
          "zone; a 20 ms deadline cuts its SQP, so its runs depend on the machine and its "
          "load; run only when named (its SQP is too slow for 100 Hz in real time)",
          factory=Factory(lineup_offset_free_mpc, sample_time=0.02,
                          run_cost=30.0, offers_linear_loop=False), default=False,
          model="nonlinear", friction=True, force_limit=True, estimator="EKF + disturbance"),
    Entry("MPC-swingup", "the MPC with its documented swing-up settings (60 steps of 50 ms "
          "= 3 s ahead at its own 20 Hz, Q = diag(10, 1, 100, 1), R = 1e-3, |x| <= 3 m, 300 "
          "IPOPT iterations for the cold start, no deadline); friction inverted as the MPC; "
          "run on the swing-up only, and only when named: its first samples from hanging "
          "need IPOPT solves of minutes",
          factory=_mpc({**SWINGUP_OPTIONS, "deadline": False}, sample_time=0.05),
          scenarios=("swing-up",), default=False,
          model="nonlinear", friction=True, force_limit=True),
    Entry("SwingUp", f"controllers.SwingUp {_RATE}: energy pumping, then LQR-fc catches the "
          "rod (below 0.8 rad); reads the full state, knows the friction model and the force "
          "limit (the same run as LQR-fc wherever it never has to swing and the whole state "
          "is measured; behind a sensor of fewer states it runs behind the EKF, LQR-fc behind "
          "the KF)",
          factory=Factory(SwingUp, estimator="EKF"), quick=True,
          model="nonlinear", friction=True, force_limit=True),
    Entry("SwingUp-EKF", "the swing-up controller behind an EKF on the nonlinear design "
          "model; reads the encoders (x, theta) only, knows the friction model and the force "
          "limit; run only when named (on an encoder sensor it is the SwingUp's row, "
          "SwingUp + EKF)", factory=Factory(observed_swing_up), default=False,
          model="nonlinear", friction=True, force_limit=True, estimator="EKF"),
)


def _by_name() -> dict:
    return {e.name: e for e in LINEUP}


#: What each standard controller name stands for (the report's legend).
CONTROLLER_DESCRIPTIONS = {e.name: e.description for e in LINEUP}


def standard_names() -> tuple:
    """Names of the standard controllers, in report order (without designing or tuning
    anything)."""
    return tuple(e.name for e in LINEUP)


def canonical_name(name: str) -> str:
    """The line-up's spelling of a controller name, matched without regard to case
    (``"pid-rmse"`` -> ``"PID-RMSE"``).

    Parameters
    ----------
    name : str
        A name of :data:`LINEUP`, in any case.

    Raises
    ------
    ValueError
        ``name`` is no line-up name (the message lists them).
    TypeError
        ``name`` is not a string.
    """
    if not isinstance(name, str):
        raise TypeError(f"controller name must be a string, got {type(name).__name__}")
    folded = {n.casefold(): n for n in standard_names()}
    try:
        return folded[name.casefold()]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; the line-up's names are "
                         f"{', '.join(standard_names())} (any case)") from None


def default_names() -> tuple:
    """Names of the default set (every entry but those run only when named), in report
    order."""
    return tuple(e.name for e in LINEUP if e.default)


def quick_names() -> tuple:
    """Names of the ``--quick`` report's controllers, in report order."""
    return tuple(e.name for e in LINEUP if e.quick)


def robustness_names() -> tuple:
    """Names of the controllers of the report's robustness pages, in report order."""
    return tuple(e.name for e in LINEUP if e.robustness)


#: The robustness study's default set (:func:`analysis.monte_carlo`, the sweeps and
#: ``cartpole robustness`` without ``--controllers``): the paper's RMSE and MAE PIDs, the LQR
#: and the LQR with integral action on the cart position.
STUDY_NAMES = ("PID-RMSE", "PID-MAE", "LQR", "LQR-integral")


def study_controllers() -> dict:
    """Name -> factory of the robustness study's default set (:data:`STUDY_NAMES`),
    picklable, so they also run in worker processes."""
    return standard_controllers(None, names=STUDY_NAMES)


def standard_controllers(plant, *, best_pid: bool = True, names=None) -> dict:
    """The controller set of the report, as picklable factories.

    The PIDs run fixed gains: the paper's manual P, PD and PID, its RMSE- and MAE-optimised
    gains (:data:`controllers.pid.PAPER_GAIN_SETS`) and "our best PID"
    (:func:`best_pid_gains` on ``plant``). The model-based controllers are designed per
    scenario on its design model: LQR, LQR with dry-friction compensation, MPC, MPC with the
    3 m track limit ``x_max = 3.0``, and SwingUp (see :data:`LINEUP`).

    Parameters
    ----------
    plant : CartPole
        The plant "our best PID" is tuned on (the paper's plant in the report).
    best_pid : bool
        Include the tuned controllers ("our best PID") when ``names`` is None (its tuning
        takes a few seconds, once per process). ``names=None`` gives the default set
        (:func:`default_names`, with or without the tuned ones).
    names : sequence of str or None
        Only these (validated against :func:`standard_names`), in this order.

    Returns
    -------
    dict
        Name -> factory, in the order of the report's tables.

    See Also
    --------
    compare : runs them over scenarios
    """
    by_name = _by_name()
    if names is None:
        chosen = [e for e in LINEUP if e.default and (best_pid or not e.tuned)]
    else:
        chosen = []
        for n in names:
            if n not in by_name:
                raise ValueError(f"controllers: unknown controller {n!r}; available here: "
                                 f"{', '.join(standard_names())}")
            chosen.append(by_name[n])
    return {e.name: e.make(plant) for e in chosen}


def only_on(names) -> dict:
    """``name -> scenario names`` of the entries among ``names`` that run on named
    scenarios only (:attr:`Entry.scenarios`); for ``compare(..., only=...)``.

    Parameters
    ----------
    names : iterable of str
    """
    by_name = _by_name()
    return {n: by_name[n].scenarios for n in names if n in by_name and by_name[n].scenarios}


def pid_gain_sets(names, plant) -> dict:
    """``name -> (Kp, Ki, Kd)`` of the fixed-gain PIDs among ``names`` (other names, and
    names outside the line-up, are left out).

    Parameters
    ----------
    names : iterable of str
    plant : CartPole
        The plant a tuned PID's gains belong to.
    """
    by_name = _by_name()
    return {n: tuple(by_name[n].gains(plant)) for n in names
            if n in by_name and by_name[n].gains is not None}


# ---------------------------------------------------------------------------------------------
# a caller's choice of controllers: names, plugins, specs, factories
# ---------------------------------------------------------------------------------------------
def plugin_names() -> tuple:
    """Names of the controllers installed packages add through the entry-point group
    ``cartpole.controllers`` (:data:`analysis.experiments.plugins.ENTRY_POINT_GROUP`), without loading
    them; a name of the standard line-up is not a plugin's (the standard one wins)."""
    from analysis.experiments.plugins import plugin_entry_points

    std = set(standard_names())
    return tuple(n for n in plugin_entry_points() if n not in std)


def _default_plant(plant):
    if plant is not None:
        return plant
    from plant import PAPER, CartPole

    return CartPole(PAPER)


def _plugin_factory(name, ep, plant):
    """A plugin's factory: its object wrapped in a :class:`analysis.experiments.plugins.UserFactory` (an
    :class:`Entry` keeps its description), or an ``UnloadableFactory`` saying why not."""
    from analysis.experiments.plugins import UnloadableFactory, UserFactory

    try:
        obj = ep.load()
    except Exception as exc:
        return UnloadableFactory(name, f"{type(exc).__name__}: {exc}".splitlines()[0]), None
    if isinstance(obj, Entry):
        try:
            fac = obj.make(_default_plant(plant))
        except Exception as exc:
            return UnloadableFactory(name, f"{type(exc).__name__}: {exc}".splitlines()[0]), obj
        if not callable(fac):
            return UnloadableFactory(name, "its Entry has no factory"), obj
        return UserFactory(target=fac, description=obj.description), obj
    if not callable(obj):
        return UnloadableFactory(name, f"{ep.value} is a {type(obj).__name__}, not a "
                                       "factory or a Controller class"), None
    return UserFactory(target=obj, description=f"plugin {ep.value}"), None




def _user_value(where, value):
    from analysis.experiments.plugins import ModuleImportError, UnloadableFactory, UserFactory, load_spec

    if isinstance(value, (Factory, UserFactory, UnloadableFactory)):
        return value
    if isinstance(value, str):
        try:
            load_spec(value)                # a bad spec is a ValueError before any work
        except ModuleImportError as exc:    # a broken module: its rows fail with the reason
            return UnloadableFactory(value, str(exc))
        return UserFactory(spec=value)
    if callable(value):
        return UserFactory(target=value)
    raise ValueError(f"{where} must be a factory, a Controller class, a controller name or "
                     f"a 'module:callable' spec; got {type(value).__name__}")


def resolve_controllers(controllers=None, plant=None, *, quick: bool = False,
                        best_pid: bool = True) -> dict:
    """The ``name -> factory`` mapping of a caller's choice of controllers.

    Parameters
    ----------
    controllers : None, mapping or sequence
        * ``None``: the default line-up (:func:`default_names`; with ``quick``, the
          ``--quick`` set; without ``best_pid``, no tuned entry) followed by every installed
          plugin (:func:`plugin_names`; with ``quick``, a plugin that is an :class:`Entry`
          joins only if its ``quick`` is set).
        * A mapping ``name -> value``, in the order given, where a value is a factory
          (``factory(plant)``, optionally ``dt=``) or a Controller class (see
          :func:`analysis.experiments.plugins.build_controller`), or a string: a standard name, a plugin's
          name, or a ``"module:callable"`` / ``"path/to/file.py:callable"`` spec.
        * A sequence of strings: shorthand for ``{s: s}``, where an item ``"NAME=spec"``
          means ``{NAME: spec}`` (the command line's ``--controller``).
    plant : CartPole or None
        The plant a tuned PID ("PID-best") is tuned on (default: the paper's).
    quick : bool
        See ``controllers=None``.
    best_pid : bool
        See ``controllers=None``.

    Returns
    -------
    dict
        Name -> factory. The standard controllers get their line-up factories; every other
        value becomes an :class:`analysis.experiments.plugins.UserFactory` (a plugin that fails to load,
        an ``UnloadableFactory``: its rows fail with the reason).

    Raises
    ------
    ValueError
        An empty choice, an unknown name, a repeated name, or a spec that cannot be loaded
        (named in the message).
    TypeError
        ``controllers`` is a single string, or not a mapping or sequence.
    """
    from collections.abc import Mapping

    from analysis.experiments.plugins import parse_controller_option, plugin_entry_points

    eps = {n: ep for n, ep in plugin_entry_points().items() if n not in set(standard_names())}
    by_name = _by_name()
    if controllers is None:
        pairs = [(e.name, e.name) for e in LINEUP
                 if e.default and (e.quick if quick else (best_pid or not e.tuned))]
        pairs += [(n, n) for n in eps]
    elif isinstance(controllers, (str, bytes)):
        raise TypeError(f"controllers must be a mapping or a sequence of names, not a single "
                        f"string ({controllers!r}: give [{controllers!r}])")
    elif isinstance(controllers, Mapping):
        pairs = list(controllers.items())
    else:
        try:
            items = list(controllers)
        except TypeError:
            raise TypeError("controllers must be a mapping name -> factory or a sequence of "
                            f"names, got {type(controllers).__name__}") from None
        pairs = []
        for item in items:
            if not isinstance(item, str):
                raise TypeError(f"controllers: a sequence holds names (str), got "
                                f"{type(item).__name__}; give a mapping for factories")
            if "=" in item:
                pairs.append(parse_controller_option(item))
            else:
                known = {n.casefold(): n for n in by_name}
                item = known.get(item.casefold(), item) if item not in eps else item
                pairs.append((item, item))
    if not pairs:
        raise ValueError("controllers must name at least one controller")
    out = {}
    for name, value in pairs:
        if not isinstance(name, str) or not name.strip():
            raise ValueError(f"controllers: a name must be a non-empty string, got {name!r}")
        if name in out:
            raise ValueError(f"controllers: the name {name!r} is given twice")
        if isinstance(value, str) and value in by_name:
            e = by_name[value]
            plant = _default_plant(plant) if e.tuned else plant
            out[name] = e.make(plant)
            continue
        if isinstance(value, str) and value in eps:
            fac, entry = _plugin_factory(value, eps[value], plant)
            if controllers is None and quick and entry is not None and not entry.quick:
                continue
            out[name] = fac
            continue
        if isinstance(value, str) and ":" not in value:
            known = standard_names() + tuple(eps)
            raise ValueError(f"controllers: unknown controller {value!r}; available here: "
                             f"{', '.join(known)} (or NAME=module:callable)")
        out[name] = _user_value(f"controllers[{name!r}]", value)
    return out


def controller_description(name: str, factory) -> str:
    """What a controller stands for (the report's legend): the line-up's description of a
    standard name, a user's factory's own ``description``, else the name.

    Parameters
    ----------
    name : str
    factory : callable
    """
    own = getattr(factory, "description", None)
    if isinstance(own, str) and own:
        return own
    return CONTROLLER_DESCRIPTIONS.get(name, name)


# ---------------------------------------------------------------------------------------------
# what each controller of a comparison is
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setup:
    """What one controller of a comparison is (:func:`controller_setup`).

    Attributes
    ----------
    controller : str
        Its name.
    rate_hz : tuple of float
        Its controller rates (Hz) over the scenarios it ran on, the most common first
        (``inf``: every plant step).
    rate : str
        The same in words, with the scenarios of each exception (``"100 Hz; 20 Hz on 20 Hz"``).
    measures : str
        The states it was fed (:attr:`analysis.experiments.compare.Row.measures` without the sensor's
        name), with the scenarios of each exception (``"full state; x, theta on encoders"``).
    model : str
        The model it is designed on (``"none"``, ``"linearised"``, ``"nonlinear"``;
        ``"unknown"`` for a controller outside the line-up).
    friction, force_limit : bool or None
        It knows the dry-friction model, the force limit (``None``: unknown).
    estimator : str
        The estimator in front of it (``"none"``, ``"KF"``, ``"EKF"``, ...), with the scenarios
        where the comparison put one there (:attr:`analysis.experiments.compare.Row.estimator`).
    """

    controller: str
    rate_hz: tuple
    rate: str
    measures: str
    model: str
    friction: bool | None
    force_limit: bool | None
    estimator: str


def _grouped(pairs) -> list:
    """``[(value, [scenario, ...]), ...]`` of ``(scenario, value)`` pairs, the most common
    value first (ties in order of appearance)."""
    groups: dict = {}
    for sc, v in pairs:
        groups.setdefault(v, []).append(sc)
    return sorted(groups.items(), key=lambda kv: -len(kv[1]))


def _in_words(groups, fmt=str) -> str:
    if not groups:
        return "-"
    head = fmt(groups[0][0])
    rest = [f"{fmt(v)} on {', '.join(scs)}" for v, scs in groups[1:]]
    return "; ".join([head] + rest)


def _hz(dt) -> float:
    import math

    return math.inf if not (isinstance(dt, float) and dt == dt) else 1.0 / dt


def _hz_text(hz) -> str:
    return "every plant step" if hz == float("inf") else f"{hz:.4g} Hz"


def controller_setup(comparison) -> tuple:
    """Per controller of a comparison: its rate, what it measures, what it knows (model,
    friction model, force limit) and the estimator in front of it, read from the
    comparison's rows (what ran) and the line-up's entries (what it knows).

    Parameters
    ----------
    comparison : analysis.experiments.compare.Comparison
        Its rows that were run (``applicable``) give the rates, measurements and
        estimators; N/A rows are left out.

    Returns
    -------
    tuple of Setup
        In the comparison's controller order.
    """
    by_name = _by_name()
    out = []
    for name in comparison.controllers:
        rows = [r for r in comparison.rows if r.controller == name and r.applicable]
        rates = _grouped((r.scenario, _hz(r.controller_dt)) for r in rows)
        # the states it is fed (the sensor's name and noise are the scenario's, stated there)
        measures = _grouped((r.scenario, (r.measures or "-").split(" (")[0]) for r in rows)
        e = by_name.get(name)
        own = (e.estimator if e is not None else "") or "none"
        est = _grouped((r.scenario, r.estimator or own) for r in rows)
        if e is None:
            model, friction, limit = "unknown", None, None
        else:
            model, friction, limit = e.model, e.friction, e.force_limit
        out.append(Setup(controller=name, rate_hz=tuple(v for v, _ in rates),
                         rate=_in_words(rates, _hz_text), measures=_in_words(measures),
                         model=model, friction=friction, force_limit=limit,
                         estimator=_in_words(est) if est else own))
    return tuple(out)
