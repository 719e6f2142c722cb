"""The report's pages: the comparison report's assembly (:mod:`~reports.pages.comparison`),
the answer and matrix (:mod:`~reports.pages.summary`), the set-up, scenario, MPC, margins and
user pages, the findings, and the paper's reproduction (:mod:`~reports.pages.reproduction`)."""
