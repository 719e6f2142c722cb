"""A rig's actuator: how its command becomes the force on the cart, and back.

Controllers compute the force ``u`` (N) the equations of motion take; a rig's amplifier takes
a voltage or a normalised command. :class:`plant.PlantParams` records which
(``actuator``, ``k_v``, ``k_e``):

``"force"``
    the command is the force.
``"voltage"``
    a DC motor driving the cart through a rack and pinion, in the form of a Quanser IP02's
    documentation: ``F = k_v V - k_e x_dot`` (``k_v`` in N/V, the motor's torque constant,
    gearbox and pinion radius over the armature resistance; ``k_e`` in N s/m, the back-EMF's
    damping of the cart).
``"command"``
    a normalised command ``c`` (a PWM duty cycle, a DAC fraction) saturated to [-1, 1]:
    ``F = k_v sat(c) - k_e x_dot`` (``k_v`` the force at full command).

:func:`applied_force` is the rig's direction (a log's command column to the force),
:func:`actuator_command` the controller's (a force to the command that applies it).
"""
from __future__ import annotations

import numpy as np

from plant.params import PlantParams

__all__ = ["applied_force", "actuator_command", "ACTUATOR_UNITS"]

#: The unit of each actuator's command.
ACTUATOR_UNITS = {"force": "N", "voltage": "V", "command": "1 (normalised, [-1, 1])"}


def _check(params) -> PlantParams:
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
    return params


def applied_force(params: PlantParams, command, x_dot=0.0):
    """The force the actuator applies to the cart for a command.

    Parameters
    ----------
    params : PlantParams
        The plant, whose ``actuator``, ``k_v`` and ``k_e`` say how.
    command : float or array_like
        The command in the actuator's units (:data:`ACTUATOR_UNITS`).
    x_dot : float or array_like
        The cart's velocity (m/s), for the back-EMF.

    Returns
    -------
    float or ndarray
        The force (N): the command itself for ``"force"``; ``k_v V - k_e x_dot`` for
        ``"voltage"``; ``k_v sat(c) - k_e x_dot`` for ``"command"``.
    """
    p = _check(params)
    c = np.asarray(command, dtype=float)
    if p.actuator == "force":
        f = c
    else:
        if p.actuator == "command":
            c = np.clip(c, -1.0, 1.0)
        f = p.k_v * c - p.k_e * np.asarray(x_dot, dtype=float)
    return float(f) if f.ndim == 0 else f


def actuator_command(params: PlantParams, force, x_dot=0.0):
    """The command that applies a force: the inverse of :func:`applied_force`.

    Parameters
    ----------
    params : PlantParams
        The plant, whose ``actuator``, ``k_v`` and ``k_e`` say how.
    force : float or array_like
        The force (N) a controller asks for.
    x_dot : float or array_like
        The cart's velocity (m/s) (its estimate), for the back-EMF.

    Returns
    -------
    float or ndarray
        The command in the actuator's units: ``(F + k_e x_dot) / k_v``, saturated to
        [-1, 1] for ``"command"`` (a force beyond ``k_v`` is not reachable).
    """
    p = _check(params)
    f = np.asarray(force, dtype=float)
    if p.actuator == "force":
        c = f
    else:
        c = (f + p.k_e * np.asarray(x_dot, dtype=float)) / p.k_v
        if p.actuator == "command":
            c = np.clip(c, -1.0, 1.0)
    return float(c) if c.ndim == 0 else c
