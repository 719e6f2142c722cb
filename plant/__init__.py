"""The plant: the cart-pole's parameters, equations of motion (written once), integrators,
linearisation, sensors and simulator; and any planar mechanism from its Lagrangian
(:class:`Mechanism`, with the library in :mod:`plant.mechanisms`)."""
from plant.dynamics import INTEGRATORS, casadi_dynamics, casadi_step
from plant.mechanisms.lagrangian import Actuation, Mechanism
from plant.linearization import (cart_tf, check_equilibrium, discretize, is_equilibrium, linearize,
                        pendulum_tf, tf_coefficients)
from plant.model import CartPole
from plant.params import CTMS, FRICTION_MODELS, GYM, PAPER, PRESETS, PlantParams, preset
from plant.sensors import ENCODERS, FULL_STATE, Sensor
from plant.simulator import Loop, Simulator

__all__ = ["CartPole", "Mechanism", "Actuation", "Simulator", "Loop", "Sensor", "FULL_STATE", "ENCODERS", "PlantParams", "PAPER", "CTMS", "GYM", "PRESETS", "preset",
           "FRICTION_MODELS", "INTEGRATORS", "casadi_dynamics", "casadi_step", "linearize",
           "pendulum_tf", "cart_tf",
           "tf_coefficients", "discretize", "is_equilibrium", "check_equilibrium"]
