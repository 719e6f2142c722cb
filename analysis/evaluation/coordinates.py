"""What the columns of a run's state are: a plant's named coordinates, as the verdict and the
metrics read them.

A :class:`Coordinates` record is taken from any plant that speaks the plant protocol
(:class:`plant.CartPole`, :class:`plant.Mechanism`): its state names, which coordinates are
angles and which positions, the actuated coordinate and the target equilibrium. The verdict
(:func:`analysis.evaluation.verdict.success`) and the metrics
(:func:`analysis.evaluation.metrics.coordinate_metrics`) measure each coordinate as its
*deviation from the target*, an angle's wrapped to ``[-pi, pi)``. :data:`CART_POLE` is the
cart-pole's record (``x`` the actuated position, ``theta`` the one angle, target 0): a run
judged on it is judged by the cart-pole's own rule, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis.evaluation.verdict import wrap

__all__ = ["Coordinates", "CART_POLE", "coordinates_of", "angle_error"]


@dataclass(frozen=True)
class Coordinates:
    """A plant's named coordinates (frozen).

    Attributes
    ----------
    plant : str
        The plant's name.
    state_names : tuple of str
        Each coordinate followed by its velocity (``"x", "x_dot", ...``).
    angles : tuple of str
        The coordinates that are angles (judged near their target, wrapped).
    positions : tuple of str
        The coordinates that are positions (judged on the track).
    actuated : str
        The coordinate the input acts on (a position there must have settled).
    target : tuple of float
        The target equilibrium, one value per state.
    """

    plant: str
    state_names: tuple
    angles: tuple
    positions: tuple
    actuated: str
    target: tuple

    def __post_init__(self):
        names = tuple(self.state_names)
        for group in ("angles", "positions"):
            for name in getattr(self, group):
                if name not in names:
                    raise ValueError(f"{group}: {name!r} is not among the state names "
                                     f"{', '.join(names)}")
        if self.actuated not in names:
            raise ValueError(f"actuated: {self.actuated!r} is not among the state names "
                             f"{', '.join(names)}")
        if len(self.target) != len(names):
            raise ValueError(f"target must have one value per state ({len(names)}), got "
                             f"{len(self.target)}")
        object.__setattr__(self, "state_names", names)
        object.__setattr__(self, "angles", tuple(self.angles))
        object.__setattr__(self, "positions", tuple(self.positions))
        object.__setattr__(self, "target", tuple(float(v) for v in self.target))

    @property
    def is_cart_pole(self) -> bool:
        """Whether these are laid out as the cart-pole's (:data:`CART_POLE`, whatever the
        plant's name): such a run is judged and measured by the cart-pole's own rule."""
        return (self.state_names, self.angles, self.positions, self.actuated,
                self.target) == (CART_POLE.state_names, CART_POLE.angles, CART_POLE.positions,
                                 CART_POLE.actuated, CART_POLE.target)

    @property
    def n_states(self) -> int:
        """Length of the state."""
        return len(self.state_names)

    @property
    def coordinates(self) -> tuple:
        """The generalised coordinates (angles and positions) in state order."""
        return tuple(n for n in self.state_names if n in self.angles or n in self.positions)

    @property
    def settles(self) -> bool:
        """Whether the actuated coordinate is a position, whose drift the verdict judges (an
        actuated angle is judged near its target like every angle)."""
        return self.actuated in self.positions

    def index(self, name: str) -> int:
        """The state column of ``name``.

        Parameters
        ----------
        name : str
        """
        try:
            return self.state_names.index(name)
        except ValueError:
            raise ValueError(f"name: {name!r} is not a state of {self.plant}; the states are "
                             f"{', '.join(self.state_names)}") from None

    def label(self, name: str) -> str:
        """``name`` as its deviation is printed: ``"theta"`` for a target of 0,
        ``"theta1 - 3.142"`` otherwise.

        Parameters
        ----------
        name : str
        """
        target = self.target[self.index(name)]
        return name if target == 0.0 else f"{name} - {target:.4g}"

    def deviation(self, states, name: str) -> np.ndarray:
        """The deviation of coordinate (or velocity) ``name`` from its target over
        ``states`` (shape (N, n_states)), an angle's wrapped to ``[-pi, pi)``.

        Parameters
        ----------
        states : ndarray
        name : str
        """
        i = self.index(name)
        column = np.asarray(states)[:, i]
        target = self.target[i]
        d = column - target if target != 0.0 else column
        return wrap(d) if name in self.angles else d


#: The cart-pole's coordinates (the hand-written :class:`plant.CartPole` and the shape every
#: 4-state run without a plant is read in).
CART_POLE = Coordinates("cart-pole", ("x", "x_dot", "theta", "theta_dot"), ("theta",),
                        ("x",), "x", (0.0, 0.0, 0.0, 0.0))


def coordinates_of(plant) -> Coordinates:
    """The :class:`Coordinates` of any plant of the plant protocol.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Anything with ``name``, ``state_names``, ``angles``, ``positions``, ``actuated`` and
        ``target``.

    Returns
    -------
    Coordinates
        :data:`CART_POLE` for a plant laid out as the cart-pole (whatever its class).

    Raises
    ------
    TypeError
        For an object without the plant protocol.
    """
    try:
        out = Coordinates(str(plant.name), tuple(plant.state_names), tuple(plant.angles),
                          tuple(plant.positions), str(plant.actuated),
                          tuple(np.asarray(plant.target, dtype=float)))
    except AttributeError as exc:
        raise TypeError(f"plant must speak the plant protocol (state_names, angles, "
                        f"positions, actuated, target), got {type(plant).__name__}: "
                        f"{exc}") from None
    return CART_POLE if out.is_cart_pole else out


def angle_error(states, coords: Coordinates) -> np.ndarray:
    """The largest wrapped angle deviation from the target at each sample,
    ``max_i |wrap(q_i - q_i*)|`` over the angles (for the cart-pole ``|theta|``); zeros for a
    plant without angles.

    Parameters
    ----------
    states : ndarray, shape (N, n_states)
    coords : Coordinates

    Returns
    -------
    ndarray, shape (N,)
    """
    states = np.asarray(states)
    if not coords.angles:
        return np.zeros(states.shape[0])
    dev = [np.abs(coords.deviation(states, a)) for a in coords.angles]
    return dev[0] if len(dev) == 1 else np.max(np.stack(dev), axis=0)
