"""Physical parameters of the cart-pole and the published presets.

Conventions (shared by the whole toolkit)
-----------------------------------------
State ``s = [x, x_dot, theta, theta_dot]`` in SI units; ``theta = 0`` is upright and the
pendulum's centre of mass sits at ``x_m = x - l sin(theta)``, ``y_m = l cos(theta)``, so a
positive force on the cart raises ``theta_dot`` (the paper's convention). The input ``u`` is the
force (N) the actuator applies to the cart, before friction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from plant.storage import atomic_write_text, read_toml, toml_document
from plant.validation import check_choice, check_name, check_positive, check_real

#: Friction models understood by the equations of motion, with their kernel codes.
FRICTION_MODELS = ("none", "paper", "coulomb", "stiction", "stribeck")
FRICTION_CODES = {name: code for code, name in enumerate(FRICTION_MODELS)}
#: What a rig's actuator takes (:mod:`plant.actuator`): the force itself, a motor voltage,
#: or a normalised command in [-1, 1].
ACTUATORS = ("force", "voltage", "command")
#: The dry-friction parameters each friction model reads (viscous ``b`` is read by all;
#: ``stiction_velocity`` by the three stick-slip models too).
FRICTION_PARAMETERS = {"none": (), "paper": ("mu",), "coulomb": ("mu", "mu_asymmetry"),
                       "stiction": ("mu", "mu_asymmetry", "stiction_ratio"),
                       "stribeck": ("mu", "mu_asymmetry", "stiction_ratio",
                                    "stribeck_velocity")}
#: The largest breakaway force, in Coulomb levels, a plant may have (``stiction_ratio``).
STICTION_RATIO_MAX = 100.0


@dataclass(frozen=True)
class PlantParams:
    """Parameters of a cart with a pendulum on a frictionless pivot.

    ===================== ====== =============================================================
    field                 unit   meaning
    ===================== ====== =============================================================
    ``M``                 kg     cart mass (> 0)
    ``m``                 kg     pendulum mass (> 0)
    ``l``                 m      pivot to pendulum centre of mass (> 0)
    ``J``                 kg m2  pendulum inertia about its centre of mass (>= 0; 0 = point mass)
    ``b``                 N s/m  viscous cart friction (>= 0)
    ``mu``                -      Coulomb friction coefficient (>= 0), normal force (M+m) g
    ``g``                 m/s2   gravity (> 0)
    ``friction``          -      ``"paper"`` (eq. 21 dead zone), ``"coulomb"``,
                                 ``"stiction"``, ``"stribeck"`` or ``"none"``
    ``force_limit``       N      actuator saturation, ``|u| <= force_limit`` (> 0, may be inf)
    ``stiction_velocity`` m/s    dry-friction models: below this speed the cart may stick
    ``stiction_ratio``    -      breakaway force over the Coulomb level (>= 1); read by
                                 ``"stiction"`` and ``"stribeck"``
    ``stribeck_velocity`` m/s    the Stribeck velocity (> 0); read by ``"stribeck"``
    ``mu_asymmetry``      -      asymmetry of the dry friction, in [-1, 1]: the Coulomb level
                                 is ``mu (1 + a) (M+m) g`` moving in ``+x``, ``mu (1 - a)
                                 (M+m) g`` moving in ``-x``; read by ``"coulomb"``,
                                 ``"stiction"`` and ``"stribeck"``
    ``actuator``          -      what the rig's actuator takes: ``"force"`` (N, the default),
                                 ``"voltage"`` (V) or ``"command"`` (normalised, [-1, 1])
    ``k_v``               N/V    the actuator's gain: N per V, or N at full command (> 0;
                                 1 for ``"force"``)
    ``k_e``               N s/m  the motor's back-EMF damping, ``F = k_v V - k_e x_dot``
                                 (>= 0; 0 for ``"force"``)
    ``name``              -      label used in reports
    ===================== ====== =============================================================

    The actuator fields say how a rig's command becomes the force ``u`` (:mod:`plant.actuator`:
    a DC motor and rack ``F = k_v V - k_e x_dot``, or ``F = k_v sat(c) - k_e x_dot`` for a
    normalised command); the equations of motion, and every controller, work in force.

    Friction models: ``"paper"`` applies no force at all while ``|u| < mu (M+m) g`` and
    otherwise ``u - sign(u) mu (M+m) g``, regardless of the cart's velocity (the paper's
    eq. 21). ``"coulomb"`` opposes the cart's velocity with ``mu (M+m) g`` and, below
    ``stiction_velocity``, holds the cart with up to that force (Karnopp's stick-slip model).
    ``"stiction"`` is the same with a breakaway force ``stiction_ratio`` times the Coulomb
    level: a cart at rest needs that much to start, then slides at the Coulomb level.
    ``"stribeck"`` lets the sliding friction decay from the breakaway force at rest to the
    Coulomb level, ``c (1 + (stiction_ratio - 1) exp(-|x_dot| / stribeck_velocity))``. In
    the three dry-friction models ``mu_asymmetry`` skews the levels by direction (the
    breakaway force with them); ``mu`` is their mean. Viscous friction ``-b x_dot`` is
    added in every model. Why stick-slip and not a smooth law, and what a fixed step makes
    of it: :func:`plant.dynamics.accelerations`.

    See Also
    --------
    preset : the published plants
    CartPole : the plant built on them
    analysis.identify : fits them to a logged run
    """

    M: float = 1.0
    m: float = 0.1
    l: float = 0.5
    J: float = 0.0
    b: float = 0.0
    mu: float = 0.0
    g: float = 9.8
    friction: str = "none"
    force_limit: float = math.inf
    stiction_velocity: float = 1e-3
    stiction_ratio: float = 1.0
    stribeck_velocity: float = 0.01
    mu_asymmetry: float = 0.0
    actuator: str = "force"
    k_v: float = 1.0
    k_e: float = 0.0
    name: str = field(default="custom", compare=False)

    def __post_init__(self):
        for name in ("M", "m", "l", "g"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("J", "b", "mu"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low=0.0))
        object.__setattr__(self, "force_limit",
                           check_positive("force_limit", self.force_limit, allow_inf=True))
        object.__setattr__(self, "stiction_velocity",
                           check_positive("stiction_velocity", self.stiction_velocity))
        object.__setattr__(self, "stiction_ratio",
                           check_real("stiction_ratio", self.stiction_ratio, low=1.0,
                                      high=STICTION_RATIO_MAX))
        object.__setattr__(self, "stribeck_velocity",
                           check_positive("stribeck_velocity", self.stribeck_velocity))
        object.__setattr__(self, "mu_asymmetry",
                           check_real("mu_asymmetry", self.mu_asymmetry, low=-1.0, high=1.0))
        check_choice("friction", self.friction, FRICTION_MODELS)
        check_choice("actuator", self.actuator, ACTUATORS)
        object.__setattr__(self, "k_v", check_positive("k_v", self.k_v))
        object.__setattr__(self, "k_e", check_real("k_e", self.k_e, low=0.0))
        if self.actuator == "force" and (self.k_v != 1.0 or self.k_e != 0.0):
            raise ValueError(f"k_v, k_e: a force actuator has k_v = 1 and k_e = 0 (the command "
                             f"is the force); got k_v={self.k_v!r}, k_e={self.k_e!r}; set "
                             "actuator to 'voltage' or 'command'")
        check_name("name", self.name)
        self._check_derived()

    def _check_derived(self) -> None:
        """Refuse parameters whose derived quantities overflow, underflow to zero or lose the
        mass matrix to rounding: the equations of motion, the linearisation, the closed-form
        transfer functions and the LQR weights divide by them."""
        M, m, l, J, b, g = self.M, self.m, self.l, self.J, self.b, self.g
        ml = m * l
        if not ml * 1e-3 > 0.0 or not math.isfinite(ml):   # the kernel divides by m l cos
            raise ValueError(f"m, l: the product m l = {ml!r} must be finite and > 0 "
                             f"(got m={m!r}, l={l!r})")
        total = M + m
        a = J + ml * l
        e = l + J / ml                     # the rod equation's coefficient in the kernel
        det = total * a - ml * ml          # determinant of the mass matrix at theta = 0
        det_kernel = total * e - ml        # the same, divided by m l, as the kernel forms it
        derived = [
            ("M, m", "the total mass M + m", total),
            ("J, m, l", "the pivot inertia J + m l^2", a),
            ("J, m, l", "l + J / (m l)", e),
            ("M, m, l, J", "the mass-matrix determinant (M+m)(J + m l^2) - (m l)^2", det),
            ("M, m, l, J", "the mass-matrix determinant / (m l)", det_kernel),
            ("mu, g, M, m", "the Coulomb force mu (M+m) g", self.mu * g * total),
            ("M, m, g", "(M+m) g", total * g),
            ("M, m, l, g", "(M+m) m g l", total * ml * g),
            ("M, m, l, J, b", "b (J + m l^2)", b * a),
            ("m, l, g, b", "b m g l", b * ml * g),
        ]
        for names, what, v in derived:
            if not math.isfinite(v):
                raise ValueError(f"{names}: {what} overflows ({v!r}); use smaller values")
        for names, what, v in derived[1:5]:
            if not v > 0.0:
                raise ValueError(f"{names}: {what} must be > 0, got {v!r} (the values are "
                                 "too far apart for floating point)")
        # the linear model's coefficients (plant.linearize) divide by the determinant
        for what, v in (("(M+m) m g l", total * ml * g), ("m l", ml), ("J + m l^2", a),
                        ("b (J + m l^2)", b * a), ("m g l", ml * g), ("b m g l", b * ml * g)):
            if not math.isfinite(v / det):
                raise ValueError(f"M, m, l, J: {what} / det(mass matrix) overflows; the "
                                 "parameters are too far apart for floating point")

    # -- derived quantities (never stored twice) ------------------------------------------
    @property
    def total_mass(self) -> float:
        """``M + m`` (kg)."""
        return self.M + self.m

    @property
    def pivot_inertia(self) -> float:
        """Pendulum inertia about the pivot, ``J + m l^2`` (kg m^2)."""
        return self.J + self.m * self.l ** 2

    @property
    def coulomb_force(self) -> float:
        """Magnitude of the dry-friction force ``mu (M+m) g`` (N)."""
        return self.mu * self.g * self.total_mass

    @property
    def friction_code(self) -> int:
        """Integer code of the friction model used by the compiled kernels."""
        return FRICTION_CODES[self.friction]

    def kernel_args(self) -> tuple:
        """The float parameters in the order the equations of motion take them (11)."""
        return (self.M, self.m, self.l, self.J, self.b, self.mu, self.g, self.stiction_velocity,
                self.stiction_ratio, self.stribeck_velocity, self.mu_asymmetry)

    def as_dict(self) -> dict:
        """All fields as a plain dictionary (for reports and JSON)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_toml(self, path) -> "Path":
        """Write the parameters as a TOML plant file, atomically; floats in full precision
        (``repr``), so :meth:`from_toml` returns an equal object.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write (replaced if it exists); missing folders are created, as
            :func:`reports.animation.animate` creates them.

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        ValueError
            When ``path`` is a folder, or a folder on the way is a file.
        """
        from pathlib import Path

        path = Path(path)
        if path.is_dir():
            raise ValueError(f"path {str(path)!r} is a folder; give a file name")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError) as exc:
            raise ValueError(f"path {str(path)!r}: cannot create its folder ({exc})") from exc
        return atomic_write_text(path, self.toml())

    def toml(self) -> str:
        """The TOML text :meth:`to_toml` writes: one ``key = value`` line per field."""
        return toml_document({k: v if isinstance(v, str) else float(v)
                              for k, v in self.as_dict().items()},
                             comment="cart-pole plant parameters (SI units; see "
                                     "plant.PlantParams)")

    @classmethod
    def from_toml(cls, path) -> "PlantParams":
        """Read a plant file written by :meth:`to_toml` (or by hand).

        Parameters
        ----------
        path : str or os.PathLike
            A TOML file of ``key = value`` lines naming fields of :class:`PlantParams`
            (optionally inside a ``[plant]`` table); fields left out take the class's
            defaults, and the name defaults to the file's stem.

        Returns
        -------
        PlantParams

        Raises
        ------
        ValueError
            For a file that is not TOML, an unknown key or a bad value, naming the file and
            the key.
        """
        from pathlib import Path

        path = Path(path)
        doc = read_toml(path, "plant file")
        if set(doc) == {"plant"} and isinstance(doc["plant"], dict):
            doc = doc["plant"]
        names = [f.name for f in fields(cls)]
        for key, value in doc.items():
            if key not in names:
                raise ValueError(f"{path}: unknown key {key!r}; a plant file may set "
                                 f"{', '.join(names)}")
            if isinstance(value, dict):
                raise ValueError(f"{path}: {key} must be a value, not a table")
        doc.setdefault("name", path.stem)
        try:
            return cls(**doc)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from None


#: The paper's cart-pole: point mass on a massless rod, dead-zone friction, |u| <= 500 N.
PAPER = PlantParams(M=5.0, m=5.0, l=1.0, J=0.0, b=0.0, mu=0.3, g=9.8,
                    friction="paper", force_limit=500.0, name="paper")

#: University of Michigan "Control Tutorials for MATLAB and Simulink" inverted pendulum.
CTMS = PlantParams(M=0.5, m=0.2, l=0.3, J=0.006, b=0.1, mu=0.0, g=9.8,
                   friction="none", force_limit=math.inf, name="ctms")

#: Gymnasium CartPole-v1: 0.1 kg uniform pole of half-length 0.5 m (J = m (2 l)^2 / 12),
#: no friction; its actuator is bang-bang +-10 N, kept here as the force limit.
GYM = PlantParams(M=1.0, m=0.1, l=0.5, J=0.1 * 1.0 ** 2 / 12.0, b=0.0, mu=0.0, g=9.8,
                  friction="none", force_limit=10.0, name="gym")

PRESETS = {"paper": PAPER, "ctms": CTMS, "gym": GYM}


def preset(name: str) -> PlantParams:
    """Look a preset up by (case-insensitive) name: ``"paper"``, ``"ctms"`` or ``"gym"``.

    See Also
    --------
    PlantParams : the parameters a preset holds
    """
    if not isinstance(name, str) or name.lower() not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(map(repr, PRESETS))}; got {name!r}")
    return PRESETS[name.lower()]
