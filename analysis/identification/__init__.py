"""System identification from logged runs: the grey-box fit on the plant's own model and
its check on a held-out run (:func:`identify`, :func:`validate`,
:mod:`~analysis.identification.grey_box`; the cart-pole's fit and the method,
:mod:`~analysis.identification.fit`; a mechanism's, :mod:`~analysis.identification.mechanism_fit`),
the log format (:mod:`~analysis.identification.logfile`),
the comparison of friction models (:mod:`~analysis.identification.friction`) and a simulated
excitation experiment that writes such a log (:mod:`~analysis.identification.excitation`)."""
from analysis.identification.fit import (IdentifiabilityWarning, Identification,
                                         IdentificationSettings, ModelFitWarning, Validation)
from analysis.identification.grey_box import identify, validate

__all__ = ["identify", "validate", "Identification", "IdentificationSettings", "Validation",
           "IdentifiabilityWarning", "ModelFitWarning"]
