"""The page that states what each controller of a comparison is: its rate, what it measures,
what it knows (model, friction model, force limit) and the estimator in front of it, as one
table (the content is :func:`analysis.experiments.lineup.controller_setup`)."""
from __future__ import annotations

from analysis.experiments.lineup import controller_setup

from reports.document.layout import table_pages

__all__ = ["setup_page", "setup_rows", "SETUP_HEADER", "SETUP_NOTE"]

#: Column titles of the set-up table.
SETUP_HEADER = ("controller", "rate", "measures", "model", "friction model", "force limit",
                "estimator")


def _compact(measures: str) -> str:
    """What a controller reads, without the scenarios' sensor qualifiers (the scenarios
    table says which sensor each scenario has): ``"full state or x, theta"``."""
    import re

    seen = []
    for part in measures.split("; "):
        what = re.sub(r" \([^)]*\)$", "", part.split(" on ")[0])
        if what not in seen:
            seen.append(what)
    return " or ".join(seen)


def _known(value) -> str:
    return "?" if value is None else ("knows" if value else "no")


#: What the set-up table's columns mean.
SETUP_NOTE = ("Every controller drives the same actuator (the plant's force limit clips every "
              "command). rate: the controller's sample rate, one per scenario for the whole "
              "line-up; measures: what it reads (the scenarios say which sensor gives "
              "it); model: what it is designed on; estimator: "
              "the filter in front of it (put there by the comparison where the sensor lacks "
              "what a full-state controller reads); \"X on A, B\": in scenarios A and B.")


def setup_rows(comparison) -> list:
    """One row of strings per controller of ``comparison`` (columns :data:`SETUP_HEADER`).

    Parameters
    ----------
    comparison : analysis.experiments.compare.Comparison
    """
    return [(s.controller, s.rate, _compact(s.measures), s.model, _known(s.friction),
             _known(s.force_limit), s.estimator) for s in controller_setup(comparison)]


def setup_page(comparison, title: str = "Controllers: rate, measurements, knowledge, "
               "estimator") -> list:
    """The set-up table of ``comparison``'s controllers on as many pages as it needs (one for
    the line-up).

    Parameters
    ----------
    comparison : analysis.experiments.compare.Comparison
    title : str
        Page title.

    Returns
    -------
    list of matplotlib.figure.Figure
    """
    return table_pages(setup_rows(comparison), SETUP_HEADER, title=title, note=SETUP_NOTE)
