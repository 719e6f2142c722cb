"""System identification from a logged run: the grey-box fit on the plant's own model
(:func:`identify`, :mod:`~analysis.identification.fit`), the log format
(:mod:`~analysis.identification.logfile`) and a simulated excitation experiment that writes
such a log (:mod:`~analysis.identification.excitation`)."""
from analysis.identification.fit import (IdentifiabilityWarning, Identification,
                                         ModelFitWarning, identify)

__all__ = ["identify", "Identification", "IdentifiabilityWarning", "ModelFitWarning"]
