"""A simulated rig for system identification: an excitation experiment and log files.

:func:`excitation_log` runs the experiment a rig's owner would run to identify the plant:
the rod balanced upright by an LQR while a multisine force, well above the friction dead zone,
shakes the cart; the encoders (:data:`plant.ENCODERS`: x and theta, quantised, no
velocities) record it. :func:`analysis.identification.logfile.write_log` writes such a log as the CSV that
:func:`analysis.identification.logfile.read_log` and ``cartpole identify`` read.
"""
from __future__ import annotations

import math

import numpy as np

from controllers import LQR
from plant import ENCODERS, CartPole, PlantParams, Sensor
from plant.validation import check_int, check_positive

from analysis.simulation.harness import simulate

__all__ = ["excitation_log", "MULTISINE_HZ"]

#: Frequencies (Hz) of the excitation: seven tones spread over the cart-pole's band, none a
#: multiple of another.
MULTISINE_HZ = (0.3, 0.5, 0.8, 1.3, 2.1, 3.4, 5.5)


class _Excited:
    """An LQR plus a multisine force: the excitation experiment's controller."""

    dt = None

    def __init__(self, lqr, amplitude, phases):
        self._lqr = lqr
        self._amp = amplitude / math.sqrt(len(MULTISINE_HZ) / 2.0)   # RMS = amplitude
        self._w = 2.0 * math.pi * np.asarray(MULTISINE_HZ)
        self._phases = phases

    def reset(self):
        self._lqr.reset()

    def __call__(self, t, s):
        return self._lqr(t, s) + self._amp * float(np.sum(np.sin(self._w * t + self._phases)))


def excitation_log(params: PlantParams, t_final: float = 20.0, *, dt: float = 1e-3,
                   amplitude: float | None = None, seed: int = 0, sensor: Sensor = ENCODERS,
                   design: PlantParams | None = None) -> dict:
    """Log an excitation experiment on a simulated rig.

    The rod starts upright and is held there by an LQR designed on ``design`` (its default
    Bryson weights) while a multisine force (:data:`MULTISINE_HZ`, random phases from
    ``seed``) of RMS ``amplitude`` is added to its command. The plant runs with the RK4
    scheme at ``dt``; ``sensor`` measures every sample.

    Parameters
    ----------
    params : PlantParams
        The rig's true plant.
    t_final : float
        Length of the experiment (s), > 0.
    dt : float
        Plant step and log sample time (s), > 0.
    amplitude : float or None
        RMS of the excitation force (N), > 0 (default: twice the Coulomb force
        ``mu (M+m) g``, at least 0.2 (M+m) g).
    seed : int
        Seed of the multisine's phases and of the sensor's noise, >= 0.
    sensor : Sensor
        What the rig measures; it must measure ``x`` and ``theta``.
    design : PlantParams or None
        The plant the LQR is designed on (default: ``params``; a rig's owner would use a
        guess).

    Returns
    -------
    dict
        Columns ``t``, ``x``, ``theta``, ``u`` (N+1 rows; ``u`` on a row is the applied force
        until the next row, the last row repeats it), plus ``completed`` (bool) and
        ``max_abs_x`` (m, of the true cart position).
    """
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
    if not isinstance(sensor, Sensor):
        raise TypeError(f"sensor must be a plant.Sensor, got {type(sensor).__name__}")
    if "x" not in sensor.outputs or "theta" not in sensor.outputs:
        raise ValueError(f"sensor must measure x and theta; it measures {sensor.outputs}")
    t_final = check_positive("t_final", t_final)
    dt = check_positive("dt", dt)
    seed = check_int("seed", seed, 0)
    if amplitude is None:
        amplitude = max(2.0 * params.coulomb_force, 0.2 * params.total_mass * params.g)
    amplitude = check_positive("amplitude", amplitude)
    design = params if design is None else design
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, len(MULTISINE_HZ))
    ctrl = _Excited(LQR(CartPole(design)), amplitude, phases)
    traj = simulate(CartPole(params), ctrl, [0.0, 0.0, 0.0, 0.0], t_final, dt=dt,
                    integrator="rk4", record_info=False)
    y = np.array([sensor.measure(t, s, rng) for t, s in zip(traj.t, traj.s)])
    u = np.append(traj.u, traj.u[-1] if len(traj.u) else 0.0)
    return {"t": np.array(traj.t), "x": y[:, 0], "theta": y[:, 2], "u": u,
            "completed": bool(traj.completed),
            "max_abs_x": float(np.max(np.abs(traj.s[:, 0])))}
