"""What a rig measures: :class:`Sensor` and the presets :data:`FULL_STATE` and :data:`ENCODERS`.

A sensor maps the true state to a measurement, ``y = sensor.measure(t, s, rng)``. The
measurement keeps the state's layout (the cart-pole's ``[x, x_dot, theta, theta_dot]``, or a
mechanism's :attr:`~plant.Mechanism.state_names`): an entry the sensor does not measure is
NaN, so a controller that reads only what is measured (the paper's PID reads theta) runs
unchanged, and one that needs more is refused by the harness before any work (see
:func:`missing_outputs`).

Outputs by name, on any plant
-----------------------------
A sensor's outputs are names of its plant's ``state_names``. A sensor made without a plant
speaks the cart-pole's names (:data:`STATE_NAMES`) where it can; one whose outputs name
another plant's states (``Sensor(outputs=("x", "theta1", "theta2"))``) is checked when it
meets its plant: :meth:`Sensor.on` (which the rollout harness, the estimators and
:func:`check_sensor` call) gives the sensor as it measures that plant, or a ``ValueError``
naming the unknown outputs and the plant's state names. A sensor made without ``outputs``
(:data:`FULL_STATE`, :func:`noise_sensor`) measures *every* state of whatever plant it meets;
:meth:`Sensor.encoders` gives a plant's encoders: every coordinate, none of the velocities,
angles quantised at the rod encoder's and positions at the cart encoder's resolution (on the
cart-pole: :data:`ENCODERS` itself).

Each measured output ``i`` is ``q_i(s_i + bias_i + noise_std_i * n_i)`` with ``n_i`` a
standard normal draw from ``rng`` (drawn only when some ``noise_std`` is non-zero, one draw per
state entry, so that noise is reproducible and the fused kernel's compiled measurement draws
the same) and ``q_i`` rounding to the nearest multiple of ``resolution_i`` (0: no
quantisation). ``delay`` (s) is the loop's part: every loop that runs a sensor (the rollout
harness, the Gymnasium env, a :class:`plant.Simulator` driven by hand) keeps the states of the
last ``delay`` in one :class:`DelayLine` and hands the sensor the state of
:meth:`Sensor.delay_steps` plant steps earlier (the initial state before that).

Presets
-------
:data:`FULL_STATE`
    The exact state, undelayed: ``measure`` returns ``s`` unchanged (today's default, every
    result bit-identical), on any plant.
:data:`ENCODERS`
    Cart position and rod angle only, quantised as on a common teaching rig, the Quanser
    IP02 linear servo with its single pendulum (Quanser, *IP01 and IP02 User Manual*, and
    the rig's own set-up scripts, ``config_ip02.m``, which compute the resolutions as below).
    Both encoders are 1024-line optical encoders read in quadrature, 4096 counts per
    revolution. The rod's encoder gives ``2 pi / 4096 = 1.534e-3 rad`` per count. The cart's
    encoder turns with the cart's *position* pinion (56 teeth on a rack of 6.01 teeth per cm,
    so ``1e-2 / 6.01 * 56 = 93.2 mm`` of travel per turn, a pitch radius of 14.83 mm; the
    motor drives the rack through a different, 6.35 mm pinion), giving
    ``93.2 mm / 4096 = 2.275e-5 m`` per count. No velocity is measured.

Scenario files and the command line name a sensor by :data:`PRESET_SENSORS` key or give an
inline table, read by :meth:`Sensor.from_mapping` (:func:`sensor_from` takes either, and with
a plant gives the preset as it measures that plant: ``"encoders"`` on a mechanism is
:meth:`Sensor.encoders` of it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plant.validation import MAGNITUDE_LIMIT, check_name, check_real, check_state

__all__ = ["Sensor", "DelayLine", "FULL_STATE", "ENCODERS", "STATE_NAMES", "PRESET_SENSORS",
           "check_sensor", "noise_sensor", "missing_outputs", "state_names", "sensor_from",
           "plant_state_names",
           "ROD_ENCODER_RESOLUTION", "CART_ENCODER_RESOLUTION"]

#: Names of the state entries, in order: the outputs a sensor may measure.
STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")
#: The rod encoder's quantum (rad): 4096 counts per revolution.
ROD_ENCODER_RESOLUTION = 2.0 * math.pi / 4096
#: The IP02 rack's pitch (m per tooth): 6.01 teeth per cm.
RACK_PITCH = 1e-2 / 6.01
#: Teeth of the IP02's position pinion, the one the cart encoder turns with.
POSITION_PINION_TEETH = 56
#: The cart encoder's quantum (m): 4096 counts per turn of the 56-tooth position pinion on
#: the 6.01 teeth/cm rack, ``2.275e-5 m`` (Quanser's ``K_EC``).
CART_ENCODER_RESOLUTION = RACK_PITCH * POSITION_PINION_TEETH / 4096


#: Smallest non-zero quantisation step: a measurement (at most ~1e151 with noise and bias)
#: divided by it stays a finite float.
MIN_RESOLUTION = 1e-150


def _per_output(name: str, value, n: int, outputs) -> tuple:
    """``value`` as ``n`` finite non-negative floats (a scalar applies to every output)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a number or {n} numbers, got {value!r}")
    vals = np.ravel(np.asarray(value, dtype=object)) if np.ndim(value) else [value]
    if len(vals) == 1:
        vals = list(vals) * n
    if len(vals) != n:
        raise ValueError(f"{name} must be one value or one per output {tuple(outputs)}, got "
                         f"{len(vals)} values")
    return tuple(check_real(f"{name}[{o}]", v, low=0.0, high=MAGNITUDE_LIMIT)
                 for o, v in zip(outputs, vals))


def state_names(name: str, names, item: str = "state", choices: str = "the states",
                entry: str = "state", states: tuple = STATE_NAMES) -> tuple:
    """``names`` as a tuple of state names, each once and in state order, or a
    ``ValueError`` naming ``name`` (what a sensor measures, what a controller reads).

    Parameters
    ----------
    name : str
        The parameter, for the message.
    names : iterable of str
    item, choices, entry : str
        Words of the message: an unknown ``item``, the allowed ``choices``, each ``entry``.
    states : tuple of str
        The plant's state names, in order (default the cart-pole's :data:`STATE_NAMES`).
    """
    names = tuple(names)
    for n in names:
        if n not in states:
            raise ValueError(f"{name}: unknown {item} {n!r}; {choices} are "
                             f"{', '.join(states)}")
    index = [states.index(n) for n in names]
    if not names or index != sorted(set(index)):
        raise ValueError(f"{name} must name each {entry} once, in state order {states}, "
                         f"got {names!r}")
    return names


def _names(name: str, value, what: str) -> tuple:
    """``value`` as a non-empty tuple of distinct non-empty strings, or a ``TypeError`` /
    ``ValueError`` naming ``name``."""
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise TypeError(f"{name} must be a sequence of {what}, got {value!r}")
    names = tuple(value)
    for n in names:
        if not isinstance(n, str) or not n:
            raise TypeError(f"{name} must be a sequence of {what}, got {value!r}")
    if not names or len(set(names)) != len(names):
        raise ValueError(f"{name} must name each {what[:-1] if what.endswith('s') else what} "
                         f"once, got {names!r}")
    return names


def plant_state_names(plant) -> tuple:
    """The state names of ``plant`` (its ``state_names``, the plant protocol), or a
    ``TypeError`` naming ``plant``.

    Parameters
    ----------
    plant : CartPole or Mechanism
    """
    names = getattr(plant, "state_names", None)
    if names is None or isinstance(names, str) or not hasattr(names, "__iter__"):
        raise TypeError(f"plant must be a plant with state_names (a CartPole or a "
                        f"Mechanism), got {type(plant).__name__}")
    return tuple(names)


def _one_or_each(name: str, values: tuple, outputs: tuple, plant_name: str):
    """A per-output setting of a sensor that measures every state, for a plant with other
    states: its one value when all are equal, else a ``ValueError`` naming ``name``."""
    if len(set(values)) <= 1:
        return values[0] if values else 0.0
    raise ValueError(f"{name}: {len(values)} values, one per {', '.join(outputs)}, do not fit "
                     f"the {plant_name} plant; give one value for every state (or a sensor "
                     "with that plant's outputs)")


@dataclass(frozen=True)
class Sensor:
    """A rig's measurement of the state, frozen and validated.

    Parameters
    ----------
    outputs : tuple of str or None
        The measured entries, names of the plant's ``state_names`` in state order, each once
        (a list is accepted and stored as a tuple); on the cart-pole any of ``"x"``,
        ``"x_dot"``, ``"theta"``, ``"theta_dot"``. ``None`` (the default): every state of
        the plant it meets (stored as the cart-pole's four names until it meets another).
    resolution : float or sequence of float
        Quantisation step per output (its unit: m, m/s, rad, rad/s); 0 for none, else at
        least :data:`MIN_RESOLUTION` (1e-150).
    noise_std : float or sequence of float
        Standard deviation of additive Gaussian noise per output; 0 for none.
    bias : float or sequence of float
        A constant offset per output (any sign); 0 for none.
    delay : float
        Measurement delay (s), >= 0: the harness hands the sensor the state of ``delay``
        earlier (rounded to whole plant steps; the initial state before that).
    name : str
        A label for tables and legends.
    states : tuple of str or None
        The state names of the plant the outputs index into (what :meth:`on` sets);
        ``None``: the cart-pole's :data:`STATE_NAMES` where the outputs are among them, else
        not yet known (the sensor is checked when it meets its plant).

    Raises
    ------
    ValueError
        For a repeated output, one out of order or unknown (among ``states``, or among the
        cart-pole's names when every output is one of them), or a negative, NaN or infinite
        resolution, noise or delay, naming the field.

    See Also
    --------
    Simulator : the plant it measures
    controllers.KalmanFilter : estimates the state from its output

    Examples
    --------
    >>> from plant.mechanisms import double_cart_pole
    >>> Sensor.encoders(double_cart_pole()).outputs
    ('x', 'theta1', 'theta2')
    >>> FULL_STATE.on(double_cart_pole()).full_state
    True
    """

    outputs: tuple | None = None
    resolution: tuple | float = 0.0
    noise_std: tuple | float = 0.0
    bias: tuple | float = 0.0
    delay: float = 0.0
    name: str = "sensor"
    states: tuple | None = None
    _index: tuple = field(init=False, repr=False, compare=False)
    _plan: tuple = field(init=False, repr=False, compare=False)
    _every: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        put = object.__setattr__
        states = self.states
        named = states is not None
        if named:
            states = _names("states", states, "state names")
            if states == STATE_NAMES:
                states = None               # the cart-pole's: the default
        put(self, "states", states)
        every = self.outputs is None
        put(self, "_every", every)
        known = STATE_NAMES if states is None else states
        if every:
            outputs = known
        else:
            outputs = _names("outputs", self.outputs, "state names")
            if named or all(o in STATE_NAMES for o in outputs):
                outputs = state_names("outputs", outputs, "output", "the measurable outputs",
                                      "measured entry", known)
        index = (tuple(known.index(o) for o in outputs)
                 if all(o in known for o in outputs) else None)
        n = len(outputs)
        put(self, "outputs", outputs)
        put(self, "_index", index)
        resolution = _per_output("resolution", self.resolution, n, outputs)
        for o, q in zip(outputs, resolution):
            if 0.0 < q < MIN_RESOLUTION:     # |y| / q would overflow: no rig resolves that
                raise ValueError(f"resolution[{o}] must be 0 (none) or at least "
                                 f"{MIN_RESOLUTION:g}, got {q!r}")
        put(self, "resolution", resolution)
        put(self, "noise_std", _per_output("noise_std", self.noise_std, n, outputs))
        if isinstance(self.bias, (str, bytes)):
            raise TypeError(f"bias must be a number or {n} numbers, got {self.bias!r}")
        bias = np.ravel(np.asarray(self.bias, dtype=object)) if np.ndim(self.bias) \
            else [self.bias]
        if len(bias) == 1:
            bias = list(bias) * n
        if len(bias) != n:
            raise ValueError(f"bias must be one value or one per output {outputs}, got "
                             f"{len(bias)} values")
        put(self, "bias", tuple(
            check_real(f"bias[{o}]", b, low=-MAGNITUDE_LIMIT, high=MAGNITUDE_LIMIT)
            for o, b in zip(outputs, bias)))
        put(self, "delay", check_real("delay", self.delay, low=0.0, high=MAGNITUDE_LIMIT))
        check_name("name", self.name)
        put(self, "_plan", None if index is None else self._make_plan(len(known)))

    # -- the plant it meets --------------------------------------------------------------
    @classmethod
    def encoders(cls, plant, *, angle_resolution: float = None,
                 position_resolution: float = None, name: str = "encoders") -> "Sensor":
        """The encoders of ``plant``: every generalised coordinate, quantised, no velocity.

        Parameters
        ----------
        plant : CartPole or Mechanism
            Its ``coordinates``, ``angles`` and ``positions`` (the plant protocol).
        angle_resolution : float or None
            Quantum (rad) of an angle's encoder; default :data:`ROD_ENCODER_RESOLUTION`
            (4096 counts per revolution).
        position_resolution : float or None
            Quantum (m) of a position's encoder; default :data:`CART_ENCODER_RESOLUTION`
            (the IP02 cart's).
        name : str
            The sensor's label.

        Returns
        -------
        Sensor
            On the cart-pole, equal to :data:`ENCODERS`.

        Raises
        ------
        TypeError
            For a ``plant`` without the plant protocol's coordinates.
        """
        names = plant_state_names(plant)
        try:
            coords, angles = tuple(plant.coordinates), set(plant.angles)
        except AttributeError:
            raise TypeError(f"plant must be a plant with coordinates and angles (a CartPole "
                            f"or a Mechanism), got {type(plant).__name__}") from None
        qa = ROD_ENCODER_RESOLUTION if angle_resolution is None else angle_resolution
        qp = CART_ENCODER_RESOLUTION if position_resolution is None else position_resolution
        qa = check_real("angle_resolution", qa, low=0.0)
        qp = check_real("position_resolution", qp, low=0.0)
        return cls(outputs=coords, resolution=tuple(qa if c in angles else qp for c in coords),
                   name=name, states=names)

    def on(self, plant) -> "Sensor":
        """This sensor as it measures ``plant``: its outputs among the plant's
        ``state_names`` (itself when it already speaks them).

        Parameters
        ----------
        plant : CartPole or Mechanism

        Raises
        ------
        ValueError
            For an output that is not one of the plant's states, or out of the plant's
            state order, naming the outputs and the plant's states; for a sensor of every
            state whose per-output settings differ (one per cart-pole state) on a plant with
            other states.
        TypeError
            For a ``plant`` without ``state_names``.
        """
        names = plant_state_names(plant)
        if names == (STATE_NAMES if self.states is None else self.states) and \
                self._index is not None:
            return self
        label = getattr(plant, "name", type(plant).__name__)
        if self._every:
            fields = {key: _one_or_each(key, getattr(self, key), self.outputs, label)
                      for key in ("resolution", "noise_std", "bias")}
            return Sensor(outputs=None, delay=self.delay, name=self.name, states=names,
                          **fields)
        unknown = [o for o in self.outputs if o not in names]
        if unknown:
            raise ValueError(f"sensor {self.name!r}: the output(s) {', '.join(unknown)} are "
                             f"not states of the {label} plant, whose states are "
                             f"{', '.join(names)} (a plant's encoders: Sensor.encoders(plant))")
        return Sensor(outputs=self.outputs, resolution=self.resolution,
                      noise_std=self.noise_std, bias=self.bias, delay=self.delay,
                      name=self.name, states=names)

    def _bound(self) -> None:
        if self._index is None:
            raise ValueError(f"sensor {self.name!r}: its outputs {', '.join(self.outputs)} "
                             "are not the cart-pole's states; give it its plant first, "
                             "sensor.on(plant)")

    def _make_plan(self, n: int) -> tuple:
        """What :meth:`measure` does, worked out once for a state of ``n`` entries:
        ``(identity, noise (n,) or None, (bias index, bias) or None, (quantised index,
        quantum) or None, measured index or None for the full state)``."""
        idx = self._index
        noise = None
        if any(self.noise_std):
            noise = np.zeros(n)
            noise[list(idx)] = self.noise_std
        pick = lambda vals: [(i, v) for i, v in zip(idx, vals) if v != 0.0]  # noqa: E731
        b = pick(self.bias)
        q = pick(self.resolution)
        bias = (np.array([i for i, _ in b]), np.array([v for _, v in b])) if b else None
        quant = (np.array([i for i, _ in q]), np.array([v for _, v in q])) if q else None
        part = None if len(idx) == n else np.array(idx)
        identity = noise is None and bias is None and quant is None and part is None
        return identity, noise, bias, quant, part, n

    # -- what it measures ----------------------------------------------------------------
    @property
    def index(self) -> tuple:
        """State indices of the measured outputs (in the order of its plant's
        ``state_names``); a ``ValueError`` before the sensor knows its plant (:meth:`on`)."""
        self._bound()
        return self._index

    @property
    def state_names(self) -> tuple:
        """The state names its outputs index into: its plant's (the cart-pole's by
        default)."""
        return STATE_NAMES if self.states is None else self.states

    @property
    def full_state(self) -> bool:
        """True when every state entry is measured."""
        return self._every or (self._index is not None and
                               len(self._index) == len(self.state_names))

    @property
    def exact(self) -> bool:
        """True for the exact full state: no noise, bias, quantisation or delay."""
        return self.passthrough and self.delay == 0.0

    @property
    def passthrough(self) -> bool:
        """True when :meth:`measure` returns the state it is handed unchanged: the full
        state with no noise, bias or quantisation (a delay is the harness's part)."""
        if self._plan is None:
            return False
        return self._plan[0]

    @property
    def noisy(self) -> bool:
        """True when some output has noise (``measure`` then draws from ``rng``)."""
        return any(self.noise_std)

    def delay_steps(self, dt: float) -> int:
        """The delay in whole plant steps of ``dt``: ``round(delay / dt)`` (ties to even).

        Parameters
        ----------
        dt : float
            Plant step (s), > 0.
        """
        return int(round(self.delay / dt))

    def measure(self, t: float, s: np.ndarray, rng: np.random.Generator | None = None, *,
                checked: bool = True) -> np.ndarray:
        """The measurement of the state ``s`` (shape (4,), or the plant's ``(n,)``) at
        time ``t``.

        Parameters
        ----------
        t : float
            Time (s); the presets do not depend on it.
        s : ndarray (4,) or (n,)
            The (already delayed) true state, in the order of :attr:`state_names`: finite,
            each entry within
            ``+-MAGNITUDE_LIMIT`` (:func:`plant.validation.check_state`).
        rng : numpy.random.Generator or None
            Source of the noise; needed only when :attr:`noisy`. A seed (an int) is refused:
            it would draw the same noise at every call.
        checked : bool
            ``False`` skips the check of ``s`` for a caller that guarantees it (a float64
            array of the state's length within the limit: the rollout harness's own
            states).

        Returns
        -------
        ndarray (4,) or (n,)
            In the state's layout, NaN where not measured. For a :attr:`passthrough`
            sensor, ``s`` itself.

        Raises
        ------
        ValueError
            For a state of another shape, a non-finite one or one beyond the magnitude
            limit.
            Also for a noisy sensor given ``rng=None``, and for a sensor that does not know
            its plant yet (:meth:`on`).
        TypeError
            For a noisy sensor given an ``rng`` that is not a ``numpy.random.Generator``.
        """
        plan = self._plan
        if plan is None:
            self._bound()
        identity, noise, bias, quant, part, n = plan
        if checked and (s.__class__ is not np.ndarray or s.shape != (n,) or
                        s.dtype != np.float64 or not np.abs(s).max() <= MAGNITUDE_LIMIT):
            s = check_state("s", s, n)      # a copy as floats, or the error (NaN too)
        if identity:
            return s
        if noise is not None:
            if rng is None:
                raise ValueError("rng must be a numpy Generator for a noisy sensor")
            if not isinstance(rng, np.random.Generator):
                raise TypeError("rng must be a numpy.random.Generator for a noisy sensor "
                                "(e.g. numpy.random.default_rng(42)), got "
                                f"{type(rng).__name__}")
            y = s + noise * rng.standard_normal(n)     # n draws a sample, in state order
        else:
            y = np.array(s, dtype=float)
        if bias is not None:
            y[bias[0]] += bias[1]
        if quant is not None:
            qi, qv = quant
            y[qi] = qv * np.round(y[qi] / qv)
        if part is not None:
            out = np.full(n, np.nan)
            out[part] = y[part]
            y = out
        return y

    def kernel_args(self) -> tuple:
        """What :meth:`measure` does, as 16 floats in the state's layout for a compiled loop:
        per state entry the noise standard deviation, then the bias, the quantum (0: none)
        and 1.0 where measured (0.0 where :meth:`measure` gives NaN). Entries that are not
        measured have no noise, bias or quantum; a compiled measurement that applies the
        noise to all four entries (``s + std * n``, 4 draws a sample, when :attr:`noisy`),
        then a non-zero bias, then a non-zero quantum (``q * rint(y / q)``) and NaN where
        not measured gives :meth:`measure`'s result to the bit. The compiled loop is the
        cart-pole's: a sensor of another plant's states is a ``ValueError``."""
        if self.states is not None or self._index is None:
            raise ValueError(f"sensor {self.name!r}: the compiled measurement is the "
                             f"cart-pole's; this sensor measures {', '.join(self.outputs)} "
                             f"of a plant with states {', '.join(self.state_names)}")
        noise, bias, res, meas = [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4
        for i, sd, b, q in zip(self._index, self.noise_std, self.bias, self.resolution):
            noise[i], bias[i], res[i], meas[i] = float(sd), float(b), float(q), 1.0
        return (*noise, *bias, *res, *meas)

    # -- plain data ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The fields as plain lists and floats (the inline-table form of a scenario file);
        :meth:`from_mapping` reads it back equal. A sensor of every state has no
        ``outputs`` key; one bound to a plant other than the cart-pole has ``states``."""
        out = {"outputs": list(self.outputs), "resolution": list(self.resolution),
               "noise_std": list(self.noise_std), "bias": list(self.bias),
               "delay": self.delay, "name": self.name}
        if self._every:
            del out["outputs"]
        if self.states is not None:
            out["states"] = list(self.states)
        return out

    @classmethod
    def from_mapping(cls, table) -> "Sensor":
        """A sensor from a table with any of the keys ``outputs``, ``resolution``,
        ``noise_std``, ``bias``, ``delay``, ``name`` and ``states`` (the others keep their
        defaults).

        Parameters
        ----------
        table : Mapping
            For example ``{"outputs": ["x", "theta"], "resolution": [2.3e-5, 1.5e-3]}``.

        Raises
        ------
        ValueError
            For an unknown key (listing the allowed ones) or a bad value, naming it.
        """
        from collections.abc import Mapping

        if not isinstance(table, Mapping):
            raise ValueError(f"sensor must be a table, got {type(table).__name__}")
        allowed = ("outputs", "resolution", "noise_std", "bias", "delay", "name", "states")
        for key in table:
            if key not in allowed:
                raise ValueError(f"sensor: unknown key {key!r}; allowed: {', '.join(allowed)}")
        kw = dict(table)
        if "name" not in kw:
            kw["name"] = "sensor"
        try:
            return cls(**kw)
        except TypeError as exc:
            raise ValueError(f"sensor: {exc}") from None


def check_sensor(sensor, dt: float, most_steps: int | None = None, plant=None) -> Sensor:
    """``sensor`` (as it measures ``plant``, :meth:`Sensor.on`) when it is a :class:`Sensor`
    whose delay is at most ``most_steps`` plant steps of ``dt``; else a ``TypeError`` or
    ``ValueError`` naming ``sensor``. The one check of the sensor every loop (harness,
    batch, env) runs before any work.

    Parameters
    ----------
    sensor : Sensor
    dt : float
        Plant step (s), > 0.
    most_steps : int or None
        Longest delay in plant steps (``None``: any; a loop that keeps a bounded history
        checks its own capacity, :class:`DelayLine`).
    plant : CartPole, Mechanism or None
        The plant it measures (``None``: the sensor as it is, the cart-pole's names).
    """
    if not isinstance(sensor, Sensor):
        raise TypeError(f"sensor must be a plant.Sensor (e.g. plant.FULL_STATE or "
                        f"plant.ENCODERS), got {type(sensor).__name__}")
    if most_steps is not None and not sensor.delay / dt <= most_steps:
        raise ValueError(f"sensor.delay must be at most {most_steps} steps of dt={dt}, got "
                         f"{sensor.delay}")
    return sensor if plant is None else sensor.on(plant)


def noise_sensor(noise_std=0.0, delay=0.0) -> Sensor | None:
    """The full-state sensor with Gaussian ``noise_std`` per state entry and a ``delay`` (s),
    named ``"noise_std/delay"``; ``None`` (the exact, undelayed state) when both are zero.
    The one reading of a scenario's (or a sampled plant's) ``noise_std`` and ``delay``.

    Parameters
    ----------
    noise_std : float or sequence of 4 floats
        Standard deviation per state entry, >= 0.
    delay : float
        Measurement delay (s), >= 0.

    Raises
    ------
    ValueError, TypeError
        For a bad value, naming ``noise_std`` or ``delay`` (as :class:`Sensor` does).
    """
    sensor = Sensor(noise_std=noise_std, delay=delay, name="noise_std/delay")
    return sensor if sensor.noisy or sensor.delay else None


class DelayLine:
    """The delay stage of a sensor: the state ``steps`` plant steps ago (the initial state
    before that), kept in a ring of the last states that is written in place, never rolled.

    Parameters
    ----------
    steps : int
        The delay in plant steps, >= 0 (:meth:`Sensor.delay_steps`).
    ring : ndarray (size, 4), optional
        Where the states live; by default ``steps + 1`` rows of zeros. A loop that keeps
        every state anyway (the harness's history, ``size`` above the run's length) passes
        that array and never calls :meth:`record`. A delay that the ring cannot hold (more
        than ``size - 1`` steps) reads row 0 throughout a run shorter than ``size`` steps:
        the initial state, as a longer delay would.

    Notes
    -----
    :meth:`record` writes the state after plant step ``k`` to row ``k % size`` and
    :meth:`at` reads row ``max(0, k - steps) % size``; the vector env's compiled step writes
    its rings (one per plant) with the same arithmetic.
    """

    __slots__ = ("steps", "ring", "size")

    def __init__(self, steps: int, ring: np.ndarray | None = None):
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"steps must be an integer >= 0, got {steps!r}")
        self.steps = int(steps)
        self.ring = np.zeros((self.steps + 1, 4)) if ring is None else ring
        self.size = self.ring.shape[-2]

    def reset(self, s0) -> None:
        """Start a run from ``s0`` (its state at step 0)."""
        self.ring[..., 0, :] = s0

    def record(self, k: int, s) -> None:
        """Keep ``s``, the state after plant step ``k``."""
        self.ring[k % self.size] = s

    def row(self, k):
        """The ring's row that holds the delayed state at step ``k`` (an int, or an int
        array for rings stacked along a first axis)."""
        if isinstance(k, np.ndarray):
            return np.maximum(k - self.steps, 0) % self.size
        return max(0, k - self.steps) % self.size

    def at(self, k: int) -> np.ndarray:
        """The state the sensor is handed at plant step ``k`` (a view into the ring)."""
        return self.ring[max(0, k - self.steps) % self.size]


def missing_outputs(reads, sensor: Sensor) -> tuple:
    """The names in ``reads`` (what a controller needs) that ``sensor`` does not measure.

    Parameters
    ----------
    reads : sequence of str
        State names a controller reads (of the sensor's plant, :attr:`Sensor.state_names`).
    sensor : Sensor
    """
    return tuple(r for r in reads if r not in sensor.outputs)


#: The exact full state, undelayed (bit-identical to a run without a sensor), of any plant.
FULL_STATE = Sensor(name="full state")
#: Cart and rod encoders of a Quanser IP02-class rig: x and theta only, quantised (a
#: mechanism's encoders: :meth:`Sensor.encoders`).
ENCODERS = Sensor(outputs=("x", "theta"),
                  resolution=(CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION),
                  name="encoders")
#: Sensors by the name a scenario file or the command line gives.
PRESET_SENSORS = {"full_state": FULL_STATE, "encoders": ENCODERS}


def sensor_from(value, plant=None) -> Sensor | None:
    """A :class:`Sensor` from a preset name (:data:`PRESET_SENSORS`), a table
    (:meth:`Sensor.from_mapping`), a sensor (returned as it is) or ``None``.

    Parameters
    ----------
    value : None, str, Mapping or Sensor
    plant : CartPole, Mechanism or None
        The plant it will measure: the sensor is returned as it measures that plant
        (:meth:`Sensor.on`), a table's outputs checked against its state names; the preset
        ``"encoders"`` is then the plant's encoders (:meth:`Sensor.encoders`,
        :data:`ENCODERS` on the cart-pole). ``None``: the cart-pole (a table's outputs are
        checked against its names; a preset or a sensor is returned as it is).

    Raises
    ------
    ValueError
        For an unknown preset name (listing the names), a bad table, or outputs that are
        not the plant's states.
    """
    if value is None:
        return None
    if isinstance(value, str):
        key = value.lower().replace("-", "_").replace(" ", "_")
        if key not in PRESET_SENSORS:
            raise ValueError(f"sensor must be one of {', '.join(map(repr, PRESET_SENSORS))} "
                             f"or a table, got {value!r}")
        if key == "encoders" and plant is not None:
            return Sensor.encoders(plant)
        value = PRESET_SENSORS[key]
    if not isinstance(value, Sensor):
        from collections.abc import Mapping

        if isinstance(value, Mapping) and "states" not in value:
            names = STATE_NAMES if plant is None else plant_state_names(plant)
            value = {**value, "states": names}      # checked on the plant's names now
        value = Sensor.from_mapping(value)
    return value if plant is None else value.on(plant)
