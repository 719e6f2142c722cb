"""Linear analysis of a loop: the loop broken at the plant input (:mod:`~analysis.linear.loops`),
its margins and internal stability (:mod:`~analysis.linear.stability`), the PID's stabilising
region by Routh-Hurwitz (:mod:`~analysis.linear.routh`) and the polynomial arithmetic beneath
them (:mod:`~analysis.linear.polynomials`)."""
from analysis.linear.routh import pid_stability_region
from analysis.linear.stability import Margins, margins

__all__ = ["Margins", "margins", "pid_stability_region"]
