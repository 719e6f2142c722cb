"""Planar mechanisms from their Lagrangian, and a library of classic ones.

:class:`~plant.mechanisms.lagrangian.Mechanism` (exported as ``plant.Mechanism``) derives the
equations of motion of a mechanism with one actuated input from its kinetic and potential
energy, once, symbolically with CasADi, and makes from that derivation the CasADi model and
step and a compiled step generated from it (:mod:`plant.mechanisms.codegen`). The library
(:mod:`plant.mechanisms.library`) builds the classic ones: :func:`cart_pole`,
:func:`double_cart_pole`, :func:`furuta` and :func:`acrobot`.
"""
from plant.mechanisms.library import acrobot, cart_pole, double_cart_pole, furuta

__all__ = ["cart_pole", "double_cart_pole", "furuta", "acrobot"]
