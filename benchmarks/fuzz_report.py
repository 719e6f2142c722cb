"""Outcome counts of the fuzz cases of ``tests/test_fuzz.py``, per public function.

Runs every case for ``--examples`` generated calls (default: each case's own test budget
times ``--scale``) and prints a table of outcomes: clear errors (``ValueError``/``TypeError``
naming an argument), other exceptions, hangs (no return within ``TIME_BOUND`` seconds of
wall-clock time: a measurement of this machine, which the tests do not make), silent
non-finite results, and successful calls; then one example of each bad outcome.

Run: ``python benchmarks/fuzz_report.py [--scale 1] [--case NAME] [--examples N]``.
Exit status 1 when any call had a bad outcome.
"""
from __future__ import annotations

import argparse
import os
import sys
from collections import Counter

from hypothesis import HealthCheck, given, settings

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.test_fuzz import CASES, TIME_BOUND, classify, warm_up  # noqa: E402

OUTCOMES = ("clear", "other", "hang", "nonfinite", "ok")
HEADER = ("function", "calls", "clear errors", "other exceptions", "hangs",
          "silent non-finite", "returned")


def run_case(case, n_examples):
    """Counter of outcomes and the first detail of each bad outcome."""
    counts, first = Counter(), {}

    @settings(max_examples=n_examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(kwargs=case.strategy)
    def probe(kwargs):
        outcome, detail = classify(case, kwargs, TIME_BOUND)
        counts[outcome] += 1
        if outcome not in ("ok", "clear") and outcome not in first:
            first[outcome] = f"{case.name}(**{kwargs!r}): {detail}"

    probe()
    return counts, first


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0,
                    help="generated calls per case, as a multiple of its test budget")
    ap.add_argument("--examples", type=int, default=None,
                    help="generated calls per case (overrides --scale)")
    ap.add_argument("--case", action="append", default=None,
                    help="only this case (repeatable), e.g. simulate")
    args = ap.parse_args(argv)
    rows, problems, total = [], [], Counter()
    warm_up()
    for case in CASES:
        if args.case and case.name not in args.case:
            continue
        n = args.examples or max(1, int(case.max_examples * args.scale))
        counts, first = run_case(case, n)
        total.update(counts)
        rows.append((case.name, sum(counts.values()), *(counts[o] for o in OUTCOMES)))
        problems.extend(first.values())
        print(f"{case.name:24s} done: {dict(counts)}", file=sys.stderr, flush=True)
    widths = [max(len(str(r[i])) for r in rows + [HEADER]) for i in range(len(HEADER))]
    line = lambda r: "  ".join(str(v).rjust(w) if i else str(v).ljust(w)  # noqa: E731
                               for i, (v, w) in enumerate(zip(r, widths)))
    print(line(HEADER))
    for r in rows:
        print(line(r))
    print(line(("total", sum(total.values()), *(total[o] for o in OUTCOMES))))
    for p in problems:
        print("\n" + p[:2000])
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
