"""Energy-based swing-up (Astrom & Furuta) handing over to an LQR near upright.

Swing phase. The pendulum's energy about the pivot, zero when it rests upright,

    E = (J + m l^2) theta'^2 / 2 + m g l (cos(theta) - 1)

changes as ``dE/dt = m l cos(theta) theta' x''`` (the rod's equation of motion), so the cart
acceleration

    a_E = sat_{a_max}( k_E g (E_0 - E) / (m g l) * sign(theta' cos(theta)) )

pumps ``E`` towards ``E_0 = 0`` (Astrom & Furuta 2000). A PD term on the cart,
``a_x = -w^2 (x - x_ref) - 2 zeta w x'``, keeps the cart on a finite track. The wanted
acceleration ``a = a_E + a_x`` is turned into the net force by the plant's own cart equation
(the rod's reaction included), ``F = (M+m) a - m l cos(theta) theta'' + m l theta'^2 sin(theta)
+ b x'`` with ``theta''`` from the rod equation at ``x'' = a``; the dry friction is inverted
(:mod:`controllers.friction`) and the result saturated at the force limit.

From exact rest hanging down (``theta' cos(theta) = 0``) the pump's direction is undefined;
the controller then takes ``sign(0) = +1``, i.e. it starts by accelerating the cart in the
``+x`` direction, which sets the rod swinging (a real actuator would do the same: any first
push breaks the symmetry).

Balance phase. Once ``|wrap(theta)| < catch_angle`` the LQR (designed on the same plant, with
friction compensation when the plant has dry friction) takes over; the controller returns to
the swing phase only if ``|wrap(theta)|`` exceeds ``release_angle`` (hysteresis, no chatter).
"""
from __future__ import annotations

import math
from types import MappingProxyType

from plant.validation import check_positive, check_real
from plant.model import CartPole, check_plant

from controllers.friction import FrictionCompensation
from controllers.lqr import LQR
from controllers.pid import wrap_angle

INFO_KEYS = ("mode", "energy", "u_unsat")
MODE_SWING, MODE_BALANCE = 0, 1


class SwingUp:
    """Energy-pumping swing-up with an LQR catch (module notes).

    Parameters
    ----------
    plant : CartPole
        Parameters for the energy, the force conversion, the friction compensation, the
        force limit and the LQR design (the plant object itself is not kept). Another
        plant (a :class:`plant.Mechanism`) is a ``TypeError`` saying so: the energy law is
        the cart-pole's.
    energy_gain : float
        ``k_E`` (> 0), dimensionless: the pump acceleration per unit of missing normalised
        energy ``(E_0 - E) / (m g l)``, in units of ``g``.
    max_accel : float or None
        Saturation ``a_max`` of the pump acceleration (m/s^2, > 0); default ``0.5 g``.
    cart_frequency : float
        ``w`` (rad/s, > 0) of the cart's PD regulation during the swing.
    cart_damping : float
        ``zeta`` (> 0) of that regulation.
    x_ref : float
        Cart position to stay around and to balance at (m).
    catch_angle : float
        Hand over to the LQR below this ``|wrap(theta)|`` (rad, > 0). The default 0.8 rad
        lets the LQR catch a rod released from up to 45 degrees (it balances from there on
        its own) and still catches the swung-up rod.
    release_angle : float
        Return to the swing above this ``|wrap(theta)|`` (rad, > ``catch_angle``).
    lqr : LQR or None
        The balancing controller; default ``LQR(plant, s_ref=[x_ref, 0, 0, 0],
        friction_compensation=True, dt=dt)``; a given one must have this ``dt``.
    dt : float or None
        Sample time (s): ``None`` runs every plant step (continuous LQR design); a sample
        time makes the default LQR a discrete design and the harness holds the output.

    See Also
    --------
    LQR : the balancing controller it hands over to
    MPC : swings up by optimisation

    Notes
    -----
    ``last_info``: ``mode``
    (0 swing, 1 balance), ``energy`` (J, ``E`` above) and ``u_unsat`` (the force before
    saturation).

    Examples
    --------
    >>> import math
    >>> from plant import CartPole, PAPER
    >>> ctrl = SwingUp(CartPole(PAPER))
    >>> u = ctrl(0.0, [0.0, 0.0, math.pi, 0.0])    # from rest: the first push is along +x
    >>> bool(u > 0), ctrl.last_info["mode"]
    (True, 0.0)
    """

    def __init__(self, plant, *, energy_gain=1.0, max_accel=None, cart_frequency=1.0,
                 cart_damping=0.7, x_ref=0.0, catch_angle=0.8, release_angle=1.2, lqr=None,
                 dt=None):
        if not isinstance(plant, CartPole) and hasattr(plant, "state_names"):
            name = getattr(plant, "name", type(plant).__name__)
            raise TypeError(f"plant: SwingUp's energy law is the cart-pole's (one rod's "
                            f"energy pumped by the cart's force); it does not apply to the "
                            f"{name} plant")
        check_plant(plant)
        p = plant.params
        self._p = p
        self._ke = check_positive("energy_gain", energy_gain)
        self._a_max = (0.5 * p.g if max_accel is None
                       else check_positive("max_accel", max_accel))
        self._w = check_positive("cart_frequency", cart_frequency)
        self._zeta = check_positive("cart_damping", cart_damping)
        self._x_ref = check_real("x_ref", x_ref)
        self._catch = check_positive("catch_angle", catch_angle)
        self._release = check_positive("release_angle", release_angle)
        if not self._release > self._catch:
            raise ValueError(f"release_angle must exceed catch_angle ({self._catch}), got "
                             f"{self._release}")
        if self._release >= math.pi:
            raise ValueError(f"release_angle must be < pi, got {self._release}")
        self._dt = None if dt is None else check_positive("dt", dt)
        if lqr is None:
            lqr = LQR(plant, s_ref=[self._x_ref, 0.0, 0.0, 0.0], friction_compensation=True,
                      dt=self._dt)
        elif not isinstance(lqr, LQR):
            raise TypeError(f"lqr must be an LQR or None, got {type(lqr).__name__}")
        elif lqr.dt != self._dt:
            raise ValueError(f"lqr must be designed for the swing-up's sample time dt="
                             f"{self._dt!r}, got an LQR with dt={lqr.dt!r}")
        self._lqr = lqr
        self._comp = FrictionCompensation(p)
        self._lim = p.force_limit
        self._mode = MODE_SWING
        self._info = dict.fromkeys(INFO_KEYS, 0.0)
        self._info_view = MappingProxyType(self._info)

    dt = property(lambda self: self._dt, doc="Sample time (s), ``None`` for every plant step.")

    def energy(self, s) -> float:
        """Pendulum energy about the pivot (J), zero at rest upright.

        Parameters
        ----------
        s : array_like of 4
            State.

        Returns
        -------
        float
        """
        p = self._p
        return (0.5 * p.pivot_inertia * s[3] * s[3]
                + p.m * p.g * p.l * (math.cos(s[2]) - 1.0))

    def __call__(self, t: float, s) -> float:
        th = wrap_angle(float(s[2]))
        if self._mode == MODE_SWING and abs(th) < self._catch:
            self._mode = MODE_BALANCE
        elif self._mode == MODE_BALANCE and abs(th) > self._release:
            self._mode = MODE_SWING
        e = self.energy(s)
        if self._mode == MODE_BALANCE:
            u = self._lqr(t, s)
            raw = self._lqr.last_info["u_unsat"]
        else:
            raw = u = self._swing(s, e)
            u = min(max(u, -self._lim), self._lim)
        info = self._info
        info["mode"] = float(self._mode)
        info["energy"] = e
        info["u_unsat"] = raw
        return u

    def _swing(self, s, e) -> float:
        p = self._p
        mgl = p.m * p.g * p.l
        x, xd, th, thd = float(s[0]), float(s[1]), float(s[2]), float(s[3])
        sn, cs = math.sin(th), math.cos(th)
        direction = thd * cs
        sgn = 1.0 if direction >= 0.0 else -1.0          # sign(0) = +1: the first push
        a_e = self._ke * p.g * (0.0 - e) / mgl * sgn
        a_e = min(max(a_e, -self._a_max), self._a_max)
        a = a_e - self._w ** 2 * (x - self._x_ref) - 2.0 * self._zeta * self._w * xd
        ml = p.m * p.l
        thdd = (mgl * sn + ml * cs * a) / p.pivot_inertia       # rod equation at x'' = a
        force = p.total_mass * a - ml * cs * thdd + ml * thd * thd * sn + p.b * xd
        return self._comp(force, xd)

    def reset(self) -> None:
        """Back to the swing phase; reset the LQR."""
        self._mode = MODE_SWING
        self._lqr.reset()
        self._info.update(dict.fromkeys(INFO_KEYS, 0.0))

    @property
    def last_info(self):
        """Read-only mapping: ``mode``, ``energy``, ``u_unsat`` of the last call."""
        return self._info_view

    mode = property(lambda self: self._mode, doc="0 swing, 1 balance.")
    lqr = property(lambda self: self._lqr, doc="The balancing LQR.")
    catch_angle = property(lambda self: self._catch, doc="Hand-over angle (rad).")
    release_angle = property(lambda self: self._release, doc="Release angle (rad).")
    force_limit = property(lambda self: self._lim, doc="Output saturation (N).")

    def __repr__(self) -> str:
        return (f"SwingUp({self._p.name}, energy_gain={self._ke!r}, "
                f"max_accel={self._a_max!r})")
