"""The interface every controller implements, and the optional seams it may offer.

A controller implements :class:`Controller`. It may also offer, never must:

* a *compiled law* (:class:`OffersCompiledLaw`): the function the fused batch kernel runs,
  written once and called by the controller itself as well;
* a *linear loop* (:class:`OffersLinearLoop`): a transfer function on one measured state, a
  state-feedback gain, or a dynamic output feedback on several measured states (an
  observer-based controller), which the margin analysis reads.

Analysis code asks for a seam; it never branches on a controller's class.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """A feedback law ``u = controller(t, s)``.

    Attributes
    ----------
    dt : float or None
        Sample period (s). The rollout harness calls the controller every ``dt`` seconds and
        holds its output in between (zero-order hold); ``None`` means every plant step.
    last_info : Mapping[str, float], optional
        Read-only diagnostics of the last call (P/I/D terms, solver status, ...). The harness
        records them per step; a controller without it records none.
    reads : tuple of str, optional
        The state names the controller needs (from ``plant.sensors.STATE_NAMES``); absent
        means the full state. The harness refuses a sensor that does not measure them.

    See Also
    --------
    PID : the paper's controller
    LQR : state feedback
    MPC : model predictive control
    analysis.simulate : runs any Controller in closed loop

    Notes
    -----
    Time is passed in; nothing reads a wall clock. A controller holds no plant object for
    simulation and keeps no history. Only ``dt``, ``reset`` and ``__call__`` are required
    (``isinstance(obj, Controller)`` checks those three), so a newcomer's three-member class
    is a Controller.
    """

    dt: float | None

    def reset(self) -> None:
        """Clear integrators, filters and warm starts."""

    def __call__(self, t: float, s: np.ndarray) -> float:
        """Force command (N) for the measured state ``s`` at time ``t``."""


# --------------------------------------------------------------------------------------------
# Optional seams: what a controller may offer the analysis (never demanded)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A controller's law as the fused batch kernel runs it.

    The law is a plain Python function of floats and float arrays, written once: the
    controller's own ``__call__`` runs it, and the batch kernel compiles it with numba::

        u, memory = law(t, x, x_dot, theta, theta_dot, gains, options, memory)

    ``memory`` is a tuple of ``memory_size`` floats (zeros at the start of a rollout); the law
    returns the updated tuple (no state is mutated, so the kernel keeps it in registers).

    Attributes
    ----------
    law : callable
        The function above; numba-compilable (no Python objects, no exceptions).
    gains : ndarray (k,)
        Per-rollout parameters: a batch may give each rollout its own row.
    options : ndarray
        Parameters shared by every rollout of a batch.
    memory_size : int
        Length of the memory tuple (at least 1).
    sample_time : float or None
        The controller's ``dt``.
    sources : tuple of str
        Files the law's source lives in (a compiled kernel is rebuilt when they change).
    """

    law: Callable
    gains: np.ndarray
    options: np.ndarray
    memory_size: int
    sample_time: float | None
    sources: tuple[str, ...]

    def __post_init__(self):
        for name in ("gains", "options"):
            arr = np.array(getattr(self, name), dtype=float).ravel()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "memory_size", max(1, int(self.memory_size)))


@dataclass(frozen=True, eq=False)
class OutputFeedbackLoop:
    """A linear loop ``u = C(s) y`` on one measured state ``y = s[measured_index]``.

    Attributes
    ----------
    num, den : ndarray
        Coefficients of ``C(s)``, highest power first (``num`` may have the higher degree:
        an ideal derivative is improper).
    measured_index : int
        0 x, 1 x_dot, 2 theta, 3 theta_dot.
    label : str
        Short description for tables and figures.
    """

    num: np.ndarray
    den: np.ndarray
    measured_index: int
    label: str


@dataclass(frozen=True, eq=False)
class StateFeedbackLoop:
    """A linear loop ``u = -K (s - s_ref) [- k_i z]``, ``z`` the integral of ``x - x_ref``.

    Attributes
    ----------
    K : ndarray (1, 4)
        State gain.
    s_ref : ndarray (4,)
        Equilibrium the plant is linearised about.
    dt : float or None
        Sample time of a discrete design (the loop is then ``L(z)`` on the ZOH plant).
    integral_gain : float or None
        ``k_i`` under integral action on the cart position, else ``None``.
    label : str
        Short description for tables and figures.
    """

    K: np.ndarray
    s_ref: np.ndarray
    dt: float | None
    integral_gain: float | None
    label: str


@dataclass(frozen=True, eq=False)
class DynamicOutputFeedbackLoop:
    """A linear dynamic loop ``u = C(z) y`` on several measured states, ``y = s[index] -
    s_ref[index]`` (an observer-based controller such as LQG).

    Attributes
    ----------
    controller : control.StateSpace
        ``C``: inputs the measured deviations (in ``measured_index`` order), one output
        ``u``; discrete with sample time ``dt`` (continuous when ``dt`` is ``None``).
    measured_index : tuple of int
        State indices of the measured outputs (0 x, 1 x_dot, 2 theta, 3 theta_dot).
    s_ref : ndarray (4,)
        Equilibrium the plant is linearised about.
    dt : float or None
        Sample time of the controller (the loop is then ``L(z)`` on the ZOH plant).
    label : str
        Short description for tables and figures.

    Notes
    -----
    Broken at the plant input, the loop is the SISO ``L = -C P`` with ``P`` the plant from
    ``u`` to ``y``.
    """

    controller: object
    measured_index: tuple
    s_ref: np.ndarray
    dt: float | None
    label: str


@runtime_checkable
class OffersCompiledLaw(Protocol):
    """A controller the fused batch kernel can run (see :class:`CompiledLaw`)."""

    def compiled_law(self) -> CompiledLaw | None:
        """The law for the kernel, or ``None`` when this configuration has none."""


@runtime_checkable
class OffersLinearLoop(Protocol):
    """A controller whose linear loop the margin analysis can read."""

    def linear_loop(self, derivative_filter=None) -> (OutputFeedbackLoop | StateFeedbackLoop
                                                      | DynamicOutputFeedbackLoop):
        """The loop; ``derivative_filter`` (rad/s) overrides a derivative's filter N."""


def compiled_law_of(controller) -> CompiledLaw | None:
    """``controller.compiled_law()`` where offered, else ``None``.

    Parameters
    ----------
    controller : Controller
    """
    offer = getattr(controller, "compiled_law", None)
    return offer() if callable(offer) else None
