"""Experiments as data: one :class:`Scenario` type, read from and written to TOML.

A scenario is one experiment: which plant is simulated (a preset and parameter overrides), which
plant the controller is designed on (model mismatch), the initial state, duration, plant step and
integrator, the controller's sample time, the sensor (or sensor noise and delay), disturbance
forces on the cart, and the limits of the success test (a finite track, a rod-angle limit).

The same type serves robust PID tuning (:func:`analysis.tuning.tune.scenario_grid`), which reads only
``s0`` and ``params`` (applied to the plant being tuned) and takes the rollout settings from
:func:`analysis.tune_pid`, and the robustness sweeps (:func:`analysis.robustness.sweeps.sweep_settings`),
which apply ``params`` to their nominal plant and sample around it.

TOML form (one scenario per file, or several under ``[[scenario]]``)::

    name = "push"
    description = "why this experiment, and why this duration"
    preset = "paper"                     # or a plant file beside this one: "rig.toml"
    # plant = "double_cart_pole"         # or a mechanism: a library name or "module:function"
    s0 = [0.0, 0.0, 0.05, 0.0]          # or theta0 = 0.05 (cart at rest at x = 0)
    t_final = 15.0
    track = 3.0
    sensor = "encoders"                  # or "full_state", or {outputs = ["theta"], ...}

    [params]                             # the simulated plant differs from the preset
    m = 6.5

    [model_params]                       # the controller's design model differs from that
    m = 5.0

    [[disturbances]]
    kind = "impulse"
    time = 5.0
    magnitude = 20.0                     # N s
    duration = 0.1

Plant parameter names (``m = 6.0``) at the top level of a table are shorthand for entries of
``[params]`` (the flat form of the robust-tuning scenario files).

A scenario on a mechanism names it with ``plant`` instead of a ``preset``: a function of the
library :mod:`plant.mechanisms` (``"cart_pole"``, ``"double_cart_pole"``, ``"furuta"``,
``"acrobot"``) or a user's ``"module:function"`` (or ``"path/to/file.py:function"``)
returning a plant. ``[params]`` and ``[model_params]`` then name that plant's own parameters
(``m1 = 0.6``), ``s0`` holds its whole state (in the order of its ``state_names``) or a table
of named entries, the others at the target (``s0 = {theta1 = 0.1, theta2 = 0.1}``), and the
integrator is ``"rk4"`` unless given (the paper's scheme is the cart-pole's own)::

    name = "balance"
    plant = "double_cart_pole"
    s0 = {theta1 = 0.1, theta2 = 0.1}
    t_final = 10.0

    [params]
    m2 = 0.9
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from plant import CartPole, PlantParams, Sensor
from plant.dynamics import INTEGRATORS
from plant.params import PRESETS
from plant.sensors import PRESET_SENSORS, sensor_from, noise_sensor
from plant.storage import read_toml, toml_document
from plant.simulator import Loop
from plant.validation import check_real, check_state
from plant.model import check_plant
from plant.disturbances import Disturbance, DisturbanceForce, FrozenDict, _opt_positive, _real
from analysis.evaluation.verdict import DEFAULT_TRACK

__all__ = ["Scenario", "load_scenarios", "DEFAULT_S0", "base_params", "on_plant",
           "named_plant", "LIBRARY_PLANTS", "mechanism_suite"]

#: Initial state used where a scenario leaves ``s0`` unset (the paper's: theta0 = pi/4).
DEFAULT_S0 = (0.0, 0.0, math.pi / 4, 0.0)
#: Plant parameters a scenario may override (every PlantParams field but its label).
#: The standard scenario suite shipped with the package (``analysis/scenarios/suite/*.toml``):
#: what ``cartpole compare`` and ``cartpole report`` run by default.
SUITE_DIR = Path(__file__).resolve().parent / "suite"

PARAM_FIELDS = tuple(f.name for f in fields(PlantParams) if f.name != "name")
#: The mechanisms a scenario's ``plant`` may name by itself: the functions of
#: :mod:`plant.mechanisms`' library.
LIBRARY_PLANTS = ("cart_pole", "double_cart_pole", "furuta", "acrobot")
#: The integrator of a scenario on a mechanism that names none.
MECHANISM_INTEGRATOR = "rk4"

_PLANTS: dict = {}          # spec -> plant, per process (a derivation is made once)


_PROTOCOL = ("state_names", "angles", "positions", "actuated", "target", "with_params",
             "derivative")


def named_plant(spec):
    """The plant a scenario's ``plant`` names: a library mechanism (:data:`LIBRARY_PLANTS`,
    built with its default parameters) or what a user's ``"module:function"`` (or
    ``"path/to/file.py:function"``) returns, called without arguments; made once per process.
    A plant object (a :class:`plant.Mechanism` built in Python) is returned as it is.

    Parameters
    ----------
    spec : str or plant

    Returns
    -------
    plant.Mechanism or plant.CartPole
        Anything that speaks the plant protocol (``state_names``, ``angles``, ``positions``,
        ``actuated``, ``target``, ``with_params``, ``derivative``).

    Raises
    ------
    ValueError
        For an unknown name, a spec that cannot be loaded, a function that raises or returns
        something that is not a plant, naming ``plant`` and the spec.
    """
    if not isinstance(spec, str) and all(hasattr(spec, a) for a in _PROTOCOL):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"plant must be a mechanism's name ({', '.join(LIBRARY_PLANTS)}) or "
                         f"'module:function', got {spec!r}")
    if spec in _PLANTS:
        return _PLANTS[spec]
    if spec in LIBRARY_PLANTS:
        import plant.mechanisms as library

        made = getattr(library, spec)()
    elif ":" in spec:
        from analysis.experiments.plugins import ModuleImportError, load_spec

        try:
            fn = load_spec(spec, what="plant")
        except (ValueError, ModuleImportError) as exc:
            text = str(exc)             # "plant spec ...: why" already names the key
            raise ValueError(text if text.startswith("plant") else f"plant: {text}") from None
        try:
            made = fn()
        except Exception as exc:
            raise ValueError(f"plant: {spec} raised {type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
        missing = [a for a in _PROTOCOL if not hasattr(made, a)]
        if missing:
            raise ValueError(f"plant: {spec} returned a {type(made).__name__}, not a plant "
                             f"(it lacks {', '.join(missing)}; return a plant.Mechanism)")
    else:
        raise ValueError(f"plant: unknown plant {spec!r}; the library has "
                         f"{', '.join(LIBRARY_PLANTS)} (or give 'module:function')")
    _PLANTS[spec] = made
    return made


def _mechanism_overrides(key, value, base) -> FrozenDict:
    """``params``/``model_params`` of a scenario on a mechanism: its own parameter names,
    checked by applying them (``base.with_params``)."""
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a table of plant parameters, got "
                         f"{type(value).__name__}")
    names = tuple(base.params)
    for k in value:
        if k not in names:
            raise ValueError(f"{key}: unknown parameter {k!r} of {base.name}; allowed "
                             f"{', '.join(names)}")
    try:
        base.with_params(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{key}: {exc}") from None
    return FrozenDict({k: float(v) for k, v in value.items()})


def _mechanism_state(value, plant) -> tuple:
    """``s0`` of a scenario on a mechanism: its whole state, or a table of named entries
    (the others at the target)."""
    names = tuple(plant.state_names)
    if isinstance(value, Mapping):
        s = np.array(plant.target, dtype=float)
        for k, v in value.items():
            if k not in names:
                raise ValueError(f"s0: unknown state {k!r} of {plant.name}; the states are "
                                 f"{', '.join(names)}")
            s[names.index(k)] = check_real(f"s0[{k!r}]", v)
        value = s
    return tuple(float(v) for v in check_state("s0", value, len(names)))


def _overrides(key, value, base: PlantParams) -> FrozenDict:
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a table of plant parameters, got "
                         f"{type(value).__name__}")
    for k in value:
        if k not in PARAM_FIELDS:
            raise ValueError(f"{key}: unknown plant parameter {k!r}; allowed "
                             f"{', '.join(PARAM_FIELDS)}")
    try:
        replace(base, **value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{key}: {exc}") from None
    return FrozenDict({k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                           else v) for k, v in value.items()})


@dataclass(frozen=True)
class Scenario:
    """One experiment (frozen, validated on construction).

    Attributes
    ----------
    name : str
        Short label, unique within a suite (a table row, a page title).
    description : str
        What the experiment shows and why its settings (duration, limits) were chosen.
    preset : {"paper", "ctms", "gym"} or str
        The published parameter set the simulated plant starts from (:data:`plant.PRESETS`),
        or the path of a plant file (``*.toml``, :meth:`plant.PlantParams.to_toml`; in a
        scenario file, relative to that file's folder). Left at ``"paper"`` when
        ``mechanism`` is set.
    mechanism : str, plant or None
        The plant when it is not a cart-pole preset (TOML key ``plant``): a library
        mechanism (:data:`LIBRARY_PLANTS`) or a user's ``"module:function"`` returning a
        plant (:func:`named_plant`), or in Python the plant object itself (a scenario that
        then has no TOML form, and whose runs stay in this process when the plant does not
        pickle); ``params`` and ``model_params`` then name its parameters and ``s0`` its
        state. ``None``: the cart-pole of ``preset``.
    params : Mapping[str, float or str]
        Plant parameters replaced in the simulated plant (absolute values), e.g.
        ``{"m": 6.5, "mu": 0.6}``. Robust tuning applies them to the plant being tuned.
    model_params : Mapping[str, float or str]
        Parameters replaced in the controller's design model, on top of the simulated plant:
        empty means the controller knows the plant exactly; ``{"m": 5.0}`` with
        ``params = {"m": 6.5}`` designs for 5 kg what is simulated with 6.5 kg.
    s0 : tuple of floats or None
        Initial state ``[x, x_dot, theta, theta_dot]`` (a mechanism's in the order of its
        ``state_names``; given as a mapping, named entries with the others at the target);
        ``None`` leaves it to the caller (:func:`analysis.tune_pid`'s ``s0``;
        :data:`DEFAULT_S0` elsewhere). A scenario on a mechanism needs one.
    t_final : float
        Simulated time (s), > 0.
    dt : float
        Plant step (s), > 0 and <= ``t_final``.
    integrator : {"paper", "euler", "semi-implicit", "rk4"} or None
        Update scheme of the simulated plant (``"paper"``: the paper's, the cart-pole's
        only); ``None``: ``"paper"`` on a cart-pole preset, ``"rk4"`` on a mechanism.
    controller_dt : float or None
        Controller sample time (s), a whole multiple of ``dt``; ``None`` keeps each
        controller's own. Applied by *rebuilding*: :func:`analysis.experiments.compare.compare` calls the
        controller factory with ``dt=controller_dt``, so a PID integrates and differentiates
        with its real sample time and an LQR is designed in discrete time for it; the harness
        then holds each output for that long.
    noise_std : tuple of floats
        Standard deviation of additive Gaussian sensor noise per state entry (>= 0; a single
        number applies to every entry).
    noise_seed : int or None
        Seed of the noise generator (reproducible runs); ``None`` for fresh noise.
    delay : float
        Measurement delay (s), >= 0, rounded to whole plant steps.
    sensor : plant.Sensor or None
        What the controllers measure (:class:`plant.Sensor`; its noise seeded by
        ``noise_seed``). In TOML a preset name, ``sensor = "encoders"`` or ``"full_state"``
        (:data:`plant.sensors.PRESET_SENSORS`), or a table ``sensor = {outputs = ["x",
        "theta"], resolution = [2.3e-5, 1.5e-3], noise_std = [0, 1e-3], bias = [0, 0],
        delay = 0.0}``. ``None``: the exact full state with ``noise_std`` and ``delay``; a
        sensor carries its own noise and delay, so it cannot be combined with those two.
    disturbances : tuple of Disturbance
        External forces on the cart (impulses, steps, pulses), each starting before
        ``t_final``.
    track : float
        Half-length (m) of the cart's track: success needs ``|x| <= track`` throughout.
        Default :data:`analysis.evaluation.verdict.DEFAULT_TRACK` (+-5 m): every experiment judges the
        cart. ``inf`` (or ``None``, stored as ``inf``) is an unlimited track, the paper's
        rod-only criterion.
    theta_limit : float or None
        Stop a run as diverged once ``|theta|`` exceeds it (rad); ``None``: never (needed
        for a swing-up from hanging).
    compute_delay : float, "measured" or None
        The controller computer's latency (:func:`analysis.simulate`'s ``compute_delay``):
        seconds, or ``"measured"`` (each call's own ``solve_time``); ``None``: none.

    See Also
    --------
    load_scenarios : reads scenarios from TOML
    compare : runs controllers over scenarios
    """

    name: str = ""
    description: str = ""
    preset: str = "paper"
    mechanism: object = None
    params: Mapping = field(default_factory=dict)
    model_params: Mapping = field(default_factory=dict)
    s0: tuple | None = None
    t_final: float = 15.0
    dt: float = 1e-3
    integrator: str | None = None
    controller_dt: float | None = None
    noise_std: tuple = (0.0,)
    noise_seed: int | None = None
    delay: float = 0.0
    sensor: Sensor | None = None
    disturbances: tuple = ()
    track: float | None = DEFAULT_TRACK
    theta_limit: float | None = None
    compute_delay: float | str | None = None

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"{key} must be a string, got {getattr(self, key)!r}")
        if not isinstance(self.preset, str) or not (self.preset.lower() in PRESETS
                                                     or _is_plant_file(self.preset)):
            raise ValueError(f"preset must be one of {', '.join(map(repr, PRESETS))} or a "
                             f"plant file (*.toml); got {self.preset!r}")
        if not _is_plant_file(self.preset):
            set_("preset", self.preset.lower())
        if self.mechanism is not None:
            base = named_plant(self.mechanism)
            if self.preset != "paper":
                raise ValueError(f"plant: give either a cart-pole preset ({self.preset!r}) "
                                 f"or a plant ({base.name!r}), not both")
            set_("params", _mechanism_overrides("params", self.params, base))
            set_("model_params", _mechanism_overrides(
                "model_params", self.model_params, base.with_params(**self.params)))
            if self.s0 is None:
                raise ValueError(f"s0: a scenario on {base.name!r} needs its initial "
                                 f"state ({len(base.state_names)} values: "
                                 f"{', '.join(base.state_names)}, or a table of them)")
            set_("s0", _mechanism_state(self.s0, base))
            if self.integrator is None:
                set_("integrator", MECHANISM_INTEGRATOR)
            elif self.integrator == "paper":
                raise ValueError("integrator: 'paper' is the cart-pole's own scheme; a "
                                 "mechanism takes 'euler', 'semi-implicit' or 'rk4'")
            n_states = len(base.state_names)
        else:
            base = base_params(self.preset)
            set_("params", _overrides("params", self.params, base))
            set_("model_params", _overrides("model_params", self.model_params,
                                            replace(base, **self.params)))
            if self.s0 is not None:
                set_("s0", tuple(float(v) for v in check_state("s0", self.s0)))
            if self.integrator is None:
                set_("integrator", "paper")
            n_states = 4
        set_("t_final", _opt_positive("t_final", self.t_final))
        set_("dt", _opt_positive("dt", self.dt))
        if self.t_final is None or self.dt is None:
            raise ValueError("t_final and dt must be numbers, not None")
        if self.dt > self.t_final:
            raise ValueError(f"dt must be <= t_final, got dt={self.dt} > "
                             f"t_final={self.t_final}")
        if not isinstance(self.integrator, str) or self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}; "
                             f"got {self.integrator!r}")
        cdt = _opt_positive("controller_dt", self.controller_dt)
        if cdt is not None:
            ratio = cdt / self.dt
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
                raise ValueError(f"controller_dt must be a whole multiple of dt={self.dt}, "
                                 f"got {cdt}")
        set_("controller_dt", cdt)
        try:
            noise = np.broadcast_to(np.asarray(self.noise_std, dtype=float), (n_states,))
        except (TypeError, ValueError):
            raise ValueError(f"noise_std must be one number or {n_states} numbers, got "
                             f"{self.noise_std!r}") from None
        if isinstance(self.noise_std, (bool, str)) or not np.all(np.isfinite(noise)) \
                or np.any(noise < 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {self.noise_std!r}")
        set_("noise_std", tuple(float(v) for v in noise))
        seed = self.noise_seed
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                                 or seed < 0):
            raise ValueError(f"noise_seed must be a non-negative integer, got {seed!r}")
        set_("delay", _real("delay", self.delay, low=0.0))
        set_("sensor", _scenario_sensor(self.sensor, self.noise_std, self.delay,
                                        base if self.mechanism is not None else None))
        if self.mechanism is not None and self.sensor is None:
            try:
                self.run_sensor
            except (TypeError, ValueError) as exc:
                raise ValueError(f"noise_std: the full-state noise sensor of "
                                 f"{base.name!r} cannot be made: {exc}") from None
        if isinstance(self.disturbances, (str, Mapping)) or not isinstance(
                self.disturbances, Sequence):
            raise ValueError("disturbances must be a list of tables (kind, time, magnitude, "
                             "duration)")
        items = []
        for i, d in enumerate(self.disturbances):
            try:
                if isinstance(d, Mapping):
                    unknown = set(d) - {f.name for f in fields(Disturbance)}
                    if unknown:
                        raise ValueError(f"unknown key {sorted(unknown)[0]!r}; allowed kind, "
                                         "time, magnitude, duration")
                    d = Disturbance(**d)
                elif not isinstance(d, Disturbance):
                    raise ValueError(f"must be a Disturbance or a table, got "
                                     f"{type(d).__name__}")
                if d.time >= self.t_final:
                    raise ValueError(f"time: {d.time} is not before t_final={self.t_final}")
            except (TypeError, ValueError) as exc:
                raise ValueError(f"disturbances[{i}]: {exc}") from None
            items.append(d)
        set_("disturbances", tuple(items))
        track = _opt_positive("track", self.track, allow_inf=True)
        set_("track", math.inf if track is None else track)
        set_("theta_limit", _opt_positive("theta_limit", self.theta_limit, allow_inf=True))
        if self.compute_delay is not None and self.compute_delay != "measured":
            set_("compute_delay", _real("compute_delay", self.compute_delay, low=0.0))

    # -- the plants ------------------------------------------------------------------------
    def plant(self):
        """The simulated plant: the preset's :class:`plant.CartPole` with ``params``
        applied, or the named mechanism's (:func:`named_plant`) with its ``params``."""
        if self.mechanism is not None:
            base = named_plant(self.mechanism)
            return base.with_params(**self.params) if self.params else base
        base = base_params(self.preset)
        p = replace(base, **self.params)
        if self.params:       # a plain label: python-control rejects '.' in system names
            label = base.name if _is_plant_file(self.preset) else self.preset
            p = replace(p, name=f"{label}-modified")
        return CartPole(p)

    def controller_plant(self):
        """The design model of the controllers: the simulated plant with ``model_params``."""
        plant = self.plant()
        return plant.with_params(**self.model_params) if self.model_params else plant

    @property
    def mismatch(self) -> bool:
        """Whether the design model differs from the simulated plant."""
        return self.controller_plant().params != self.plant().params

    @property
    def noisy(self) -> bool:
        """Whether the measurements are noisy, delayed or otherwise not the exact state, or
        the computer has a latency (the fused kernel applies a measurement stage itself)."""
        return (any(v > 0 for v in self.noise_std) or self.delay > 0
                or (self.sensor is not None and not self.sensor.exact)
                or self.compute_delay is not None)

    @property
    def needs_harness(self) -> bool:
        """Whether even a compiled law needs the generic harness: a ``compute_delay`` or
        disturbances, which the fused kernel does not model (it has the sensor stage)."""
        return self.compute_delay is not None or bool(self.disturbances)

    @property
    def run_sensor(self):
        """The :class:`plant.Sensor` a run of this scenario measures with: ``sensor``, or the
        full state with ``noise_std`` and ``delay`` (:func:`plant.sensors.noise_sensor`; on
        a mechanism the same sensor of its own states, one ``noise_std`` entry per state),
        or ``None`` for the exact, undelayed state."""
        if self.sensor is not None:
            return self.sensor
        if not any(self.noise_std) and not self.delay:
            return None                 # the exact state (as noise_sensor says), any plant
        if self.mechanism is None:
            return noise_sensor(self.noise_std, self.delay)
        states = named_plant(self.mechanism).state_names
        return Sensor(noise_std=self.noise_std, delay=self.delay, name="noise_std/delay",
                      states=states)

    def initial_state(self) -> tuple:
        """``s0``, or :data:`DEFAULT_S0` when unset."""
        return self.s0 if self.s0 is not None else DEFAULT_S0

    def disturbance(self):
        """The ``disturbance(t)`` callable for :func:`analysis.simulate`, or ``None``."""
        return DisturbanceForce(self.disturbances, self.dt) if self.disturbances else None

    def simulate(self, controller, record_info: bool = True):
        """Roll ``controller`` out on :meth:`plant` with every setting of this scenario.

        The controller's own ``dt`` sets its sampling (see ``controller_dt``).
        ``record_info=False`` records no diagnostics, and a controller that offers a compiled
        law then runs in the fused kernel unless :attr:`needs_harness`
        (:func:`analysis.simulation.batch.simulate_compiled`: the same states and forces to the bit).
        """
        from analysis.simulation.harness import simulate

        args = (self.plant(), controller, self.initial_state(), self.t_final, self.dt,
                self.integrator)
        kw = dict(sensor=self.run_sensor, seed=self.noise_seed)
        if record_info is False and not self.needs_harness and self.mechanism is None:
            from analysis.simulation.batch import simulate_compiled

            traj = simulate_compiled(*args, **kw, loop=Loop(theta_limit=self.theta_limit))
            if traj is not None:
                return traj
        loop = Loop(compute_delay=self.compute_delay, disturbance=self.disturbance(),
                    theta_limit=self.theta_limit)
        return simulate(*args, **kw, loop=loop, record_info=record_info)

    # -- serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A plain dictionary in the TOML form (fields left ``None`` are omitted)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name == "mechanism":
                if not isinstance(v, str):
                    raise ValueError(f"plant: a scenario on a plant object ({v.name}) has no "
                                     "TOML form; name the plant as 'module:function'")
                out["plant"] = v
                continue
            if f.name in ("params", "model_params"):
                v = dict(v)
            elif f.name == "disturbances":
                v = [d.to_dict() for d in v]
            elif f.name == "sensor":
                on = None if self.mechanism is None else named_plant(self.mechanism)
                v = next((k for k in PRESET_SENSORS if sensor_from(k, plant=on) == v),
                         None) or v.to_dict()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    def to_toml(self) -> str:
        """This scenario as a TOML document (:meth:`from_mapping` reads it back equal)."""
        d = self.to_dict()
        tables = {k: d.pop(k) for k in ("params", "model_params") if d[k]}
        if isinstance(d.get("sensor"), dict):
            tables["sensor"] = d.pop("sensor")
        arrays = {"disturbances": d.pop("disturbances")}
        d.pop("params", None)
        d.pop("model_params", None)
        return toml_document(d, tables, arrays)

    @classmethod
    def from_mapping(cls, table: Mapping, source=None) -> "Scenario":
        """A scenario from one table of the TOML form.

        Parameters
        ----------
        table : Mapping
            Keys are the field names; besides, ``theta0`` (rad) is shorthand for
            ``s0 = [0, 0, theta0, 0]``, and plant parameter names at the top level
            (``m = 6.0``) are shorthand for entries of ``params``.
        source : str or Path, optional
            Where the table came from, named in error messages.

        Raises
        ------
        ValueError
            For an unknown key or a bad value, naming the key (and ``source``).
        """
        where = f"{source}: " if source is not None else ""
        if not isinstance(table, Mapping):
            raise ValueError(f"{where}a scenario must be a table, got {type(table).__name__}")
        t = dict(table)
        label = t.get("name", "")
        where += f"scenario {label!r}: " if label else ""
        names = {f.name for f in fields(cls)} - {"mechanism"} | {"plant"}
        if "plant" in t:
            t["mechanism"] = t.pop("plant")
        params = t.pop("params", {})
        if isinstance(params, Mapping):
            params = dict(params)
        for key in list(t):
            if key in names or key in ("theta0", "mechanism"):
                continue
            if key in PARAM_FIELDS and "mechanism" not in t:
                if isinstance(params, dict):
                    if key in params:
                        raise ValueError(f"{where}{key}: given both at the top level and in "
                                         "[params]")
                    params[key] = t.pop(key)
                continue
            raise ValueError(f"{where}unknown key {key!r}; allowed: "
                             f"{', '.join(sorted(names | {'theta0'}))} or a plant parameter "
                             f"({', '.join(PARAM_FIELDS)})")
        preset = t.get("preset")
        if isinstance(preset, str) and _is_plant_file(preset) and source is not None \
                and not Path(preset).is_absolute():
            t["preset"] = str(Path(source).parent / preset)    # beside the scenario file
        if "theta0" in t and "mechanism" in t:
            raise ValueError(f"{where}theta0: the cart-pole's shorthand; a scenario on a plant "
                             "gives s0 (its whole state, or a table of named entries)")
        if "theta0" in t:
            th = t.pop("theta0")
            if "s0" in t:
                raise ValueError(f"{where}theta0: give either theta0 or s0, not both")
            try:
                t["s0"] = (0.0, 0.0, check_real("theta0", th), 0.0)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}theta0: {exc}") from None
        try:
            return cls(params=params, **t)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}{exc}") from None


def _scenario_sensor(value, noise_std, delay, plant=None):
    """The ``sensor`` field: a :class:`plant.Sensor` from a preset name or a table (or
    ``None``), refused beside a non-zero ``noise_std`` or ``delay``; on a mechanism
    (``plant``), as it measures that plant (``"encoders"``: its own encoders)."""
    try:
        sensor = sensor_from(value, plant=plant)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith("sensor") else f"sensor: {msg}") from None
    if sensor is not None and (any(noise_std) or delay):
        raise ValueError("sensor: give the noise and delay in the sensor's table, not as "
                         "noise_std/delay beside it")
    return sensor


def _is_plant_file(preset: str) -> bool:
    return isinstance(preset, str) and preset.lower().endswith(".toml")


def base_params(preset: str) -> PlantParams:
    """The plant a scenario's ``preset`` names: a preset of :data:`plant.PRESETS`, or the
    plant file at that path (read once per process and version; a ``ValueError`` naming the
    file when it is missing or bad).

    Parameters
    ----------
    preset : str
        A preset name or the path of a ``*.toml`` plant file.

    Returns
    -------
    PlantParams
    """
    if not _is_plant_file(preset):
        return PRESETS[preset.lower()]
    path = Path(preset).resolve()
    if not path.is_file():
        raise ValueError(f"preset: no such plant file {preset}")
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)      # an edited file is read again
    if key not in _PLANT_FILES:
        _PLANT_FILES[key] = PlantParams.from_toml(path)
    return _PLANT_FILES[key]


_PLANT_FILES: dict = {}


def on_plant(scenarios, plant_file, default: str = "paper") -> tuple:
    """The scenarios with every one on the ``default`` preset moved onto the plant file:
    their simulated plant (and design model) start from it, their overrides still apply.

    Parameters
    ----------
    scenarios : sequence of Scenario
    plant_file : str or os.PathLike
        A plant file (:meth:`plant.PlantParams.to_toml`).
    default : str
        The preset replaced (the suite's nominal plant).

    Returns
    -------
    tuple of Scenario
    """
    path = str(plant_file)
    base_params(path)                       # a bad file fails here, before any run
    return tuple(replace(sc, preset=path) if sc.preset == default else sc
                 for sc in scenarios)


#: The deflection (rad) of the generated balance scenario of a user's plant
#: (:func:`mechanism_suite`): every angle not actuated starts this far from its target.
BALANCE_DEFLECTION = 0.1


def mechanism_suite(spec: str) -> tuple:
    """The scenarios ``cartpole compare --plant`` and ``cartpole report --plant`` run on a
    plant: the shipped suite of a library mechanism (``suite/<name>/*.toml``: balance from
    a small angle, a push, sensor noise where the sensor model measures the plant's states,
    a model mismatch), or, for a user's ``"module:function"``, one generated scenario:
    balance for 10 s from :data:`BALANCE_DEFLECTION` rad on every angle that is not
    actuated (on every angle when all are), controllers at 100 Hz, stopped when an angle
    leaves its target by more than pi/2.

    Parameters
    ----------
    spec : str
        As :func:`named_plant` takes it.

    Returns
    -------
    tuple of Scenario
    """
    plant = named_plant(spec)
    if isinstance(spec, str) and spec in LIBRARY_PLANTS:
        return load_scenarios(SUITE_DIR / spec)
    free = [a for a in plant.angles if a != plant.actuated] or list(plant.angles)
    s0 = np.array(plant.target, dtype=float)
    for a in free:
        s0[plant.state_index(a)] += BALANCE_DEFLECTION
    return (Scenario(name="balance", mechanism=spec, s0=tuple(s0), t_final=10.0,
                     controller_dt=0.01, theta_limit=math.pi / 2,
                     description=f"The generated balance task of {plant.name}: "
                                 f"{', '.join(free) or 'no angle'} {BALANCE_DEFLECTION:g} rad "
                                 "from the target, at rest; controllers at 100 Hz, RK4 at "
                                 "1 ms, 10 s."),)


def _read_file(path: Path) -> list[Scenario]:
    data = read_toml(path, "scenario file")
    if "scenario" in data:
        tables = data.pop("scenario")
        if data:
            raise ValueError(f"{path}: unknown key {sorted(data)[0]!r} beside the "
                             "[[scenario]] tables (put it inside one)")
        if not isinstance(tables, list) or not tables:
            raise ValueError(f"{path}: scenario must be an array of tables ([[scenario]])")
    else:
        tables = [data]
    return [Scenario.from_mapping(t, source=path) for t in tables]


def load_scenarios(path) -> tuple[Scenario, ...]:
    """Read scenarios from a TOML file or from every ``*.toml`` in a folder (sorted by name).

    A file holds one scenario (keys at the top level) or several (``[[scenario]]`` tables).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    tuple of Scenario

    Raises
    ------
    ValueError
        For a missing path, an empty folder, unparsable TOML, an unknown key, a bad value or
        a repeated scenario name, naming the file (and the key).

    See Also
    --------
    Scenario : one experiment
    compare : runs controllers over them
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.toml"))
        if not files:
            raise ValueError(f"{path}: no .toml scenario files in this folder")
    elif path.is_file():
        files = [path]
    else:
        raise ValueError(f"{path}: no such scenario file or folder")
    out, seen = [], {}
    for f in files:
        for sc in _read_file(f):
            if sc.name and sc.name in seen:      # unnamed ones (robust tuning) may repeat
                raise ValueError(f"{f}: name: scenario {sc.name!r} already defined in "
                                 f"{seen[sc.name]}")
            seen[sc.name] = f
            out.append(sc)
    return tuple(out)


#: Plant parameters a robust-tuning scenario grid may vary.
VARIABLE_PARAMS = ("M", "m", "l", "J", "b", "mu", "g")


def scenario_grid(plant, theta0=(math.pi / 4,), vary=(), spread=0.2,
                  corners=False) -> tuple[Scenario, ...]:
    """Scenarios for robust tuning: initial angles times plant parameter variations.

    Parameters
    ----------
    plant : CartPole
        The nominal plant (its values are scaled).
    theta0 : sequence of float
        Initial rod angles (rad); the cart starts at rest at ``x = 0``.
    vary : sequence of str
        Plant parameters to vary, e.g. ``("m", "M", "l", "mu")``.
    spread : float
        Relative variation, in ``[0, 1)``: each varied parameter takes ``(1 -/+ spread)``
        times its nominal value.
    corners : bool
        ``False``: nominal plus one parameter at a time at each extreme (``1 + 2 k`` plants);
        ``True``: nominal plus every corner of the box (``1 + 2^k`` plants).

    Returns
    -------
    tuple of Scenario
    """
    check_plant(plant)
    angles = np.atleast_1d(np.asarray(theta0, dtype=float))
    if angles.ndim != 1 or angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError("theta0 must be a non-empty sequence of finite angles (rad)")
    spread = check_real("spread", spread, low=0.0, high=1.0, high_open=True)
    names = list(vary)
    for name in names:
        if name not in VARIABLE_PARAMS:
            raise ValueError(f"vary: {name!r} is not a variable plant parameter; allowed "
                             f"{', '.join(map(repr, VARIABLE_PARAMS))}")
    if len(set(names)) != len(names):
        raise ValueError(f"vary must not repeat a parameter, got {names}")
    nominal = plant.params
    variants = [{}]
    if names:
        if corners:
            for signs in np.ndindex(*(2,) * len(names)):
                variants.append({n: getattr(nominal, n) * (1 + spread * (2 * s - 1))
                                 for n, s in zip(names, signs)})
        else:
            for n in names:
                for sgn in (-1, 1):
                    variants.append({n: getattr(nominal, n) * (1 + sgn * spread)})
    out = []
    for th in angles:
        for var in variants:
            label = ", ".join(f"{k}={v:.4g}" for k, v in var.items()) or "nominal"
            out.append(Scenario(s0=(0.0, 0.0, float(th), 0.0), params=var,
                                name=f"theta0={th:.4f}, {label}"))
    return tuple(out)
