"""Fuzz the sensor, estimator, policy, plant-file, log, identification, plugin, MPC and
animation APIs and the command line; count the bad outcomes.

The Python APIs are drawn from the cases of ``tests/test_fuzz_api.py`` (hypothesis, each call
bounded by ``tests.test_fuzz.TIME_BOUND`` seconds) and sorted into clear errors, other
exceptions, hangs, silent non-finite results and returns. The command-line runs are fixed
adversarial argument lists of ``python -m reports.cli``, each bounded by ``--cli-timeout``
seconds, judged bad unless they exit 0, or exit 2 with a one-line message and no traceback
(a broken ``--controller`` module must be a failed row, not an error of the run).

Run: ``python benchmarks/fuzz_api.py [--examples N] [--no-cli] [--case NAME]``; exit
status 1 when any call had a bad outcome.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
from collections import Counter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
from fuzz_report import HEADER, OUTCOMES, run_case  # noqa: E402
from tests.test_fuzz import warm_up  # noqa: E402
from tests.test_fuzz_api import CASES  # noqa: E402


def _files(d):
    """The files the command-line runs read: a log, a deep TOML, broken user modules."""
    import math

    def log(header, rows, extra=""):
        return header + "\n" + "".join(f"{i * 0.01},0,{0.1 * math.cos(i / 5)},0{extra}\n"
                                       for i in range(rows))

    files = {
        "log.csv": log("t,x,theta,u", 300),
        "dup.csv": log("t,x,theta,u,t", 300, ",7"),
        "deep.toml": "M = " + "[" * 5000 + "]" * 5000 + "\n",
        "syntax.py": "def f(:\n",
        "raises.py": "raise RuntimeError('broken at import')\n",
        "exits.py": "import sys\nsys.exit(3)\n",
        "big.csv": log("t,x,theta,u", 1_000_001),
    }
    for name, text in files.items():
        with open(os.path.join(d, name), "w", encoding="utf-8") as fh:
            fh.write(text)


#: The scenario file of the compare runs.
PAPER_SCENARIO = os.path.join(ROOT, "reports", "scenarios", "01_paper.toml")
#: The scenario and controller every animate run uses.
ANIM = ["--scenario", "paper", "--controllers", "LQR"]


def cli_runs(d):
    """``(label, argv, expect)``: ``expect`` is a word the one line of an exit-2 run must
    hold (naming what is wrong, before the work), ``"row"`` (exit 0 or 1 with a failed row
    naming the reason) or ``"ok"`` (exit 0 or 1, no traceback)."""
    log = os.path.join(d, "log.csv")
    out = os.path.join(d, "r.toml")
    gif = os.path.join(d, "a.gif")
    usage = [
        ("identify --segment 1e300", ["identify", log, "--out", out, "--segment", "1e300"],
         "segment"),
        ("identify --segment nan", ["identify", log, "--out", out, "--segment", "nan"],
         "segment"),
        ("identify --segment -1", ["identify", log, "--out", out, "--segment", "-1"],
         "segment"),
        ("identify duplicated header", ["identify", os.path.join(d, "dup.csv"), "--out", out],
         "twice"),
        ("identify 10^6 rows", ["identify", os.path.join(d, "big.csv"), "--out", out],
         "rows"),
        ("identify --known deep", ["identify", log, "--out", out, "--known",
                                   os.path.join(d, "deep.toml")], "nested"),
        ("identify --out in a file", ["identify", log, "--out", os.path.join(log, "r.toml")],
         "not a directory"),
        ("identify --out bad suffix", ["identify", log, "--out", os.path.join(d, "r.txt")],
         ".toml"),
        ("simulate --params deep", ["simulate", "--params", os.path.join(d, "deep.toml")],
         "nested"),
        ("animate --fps 0.001", ["animate", *ANIM, "--out", gif, "--fps", "0.001"], "fps"),
        ("animate --fps 1e400", ["animate", *ANIM, "--out", gif, "--fps", "1e400"], "fps"),
        ("animate --width 0", ["animate", *ANIM, "--out", gif, "--width", "0"], "width"),
        ("animate --width huge", ["animate", *ANIM, "--out", gif, "--width", "9" * 400],
         "width"),
        ("robustness --samples 10^12", ["robustness", "--samples", "1" + "0" * 12],
         "--samples"),
        ("robustness --roa-grid 10^8", ["robustness", "--roa", "--roa-grid", "1" + "0" * 8],
         "--roa-grid"),
        ("animate --t-final 1e300", ["animate", *ANIM, "--out", gif, "--t-final", "1e300"],
         "--t-final"),
    ]
    rows = [(f"compare --controller X={m}", ["compare", "--scenarios", PAPER_SCENARIO,
                                             "--quiet", "--controllers", "LQR", "--controller",
                                             f"X={os.path.join(d, m + '.py')}:f"], "row")
            for m in ("syntax", "raises", "exits")]
    ok = [("identify --out new/sub/r.toml", ["identify", log, "--out",
                                             os.path.join(d, "new", "sub", "r.toml"),
                                             "--fit", "m"], "ok")]
    return usage + rows + ok


def judge(expect, proc, timeout):
    """``(outcome, detail)`` of one command-line run."""
    if proc is None:
        return "hang", f"no exit within {timeout} s"
    err = proc.stderr.strip()
    if "Traceback" in err:
        return "other", "traceback: " + err.splitlines()[-1]
    lines = [ln for ln in err.splitlines() if ln.strip() and "%|" not in ln]
    if expect == "ok":
        if proc.returncode in (0, 1):
            return "ok", f"exit {proc.returncode}"
        return "other", f"exit {proc.returncode}: {err[-300:]!r}"
    if expect == "row":
        text = proc.stdout + err
        if proc.returncode in (0, 1) and "could not be loaded" in text:
            return "clear", "a failed row"
        return "other", f"exit {proc.returncode}: {text[-300:]!r}"
    if proc.returncode == 2 and lines and expect in lines[-1]:
        return "clear", lines[-1]
    return "other", f"exit {proc.returncode} (a message naming {expect!r} expected): " \
        f"{err[-300:]!r}"


def run_cli(timeout):
    counts, problems = Counter(), []
    with tempfile.TemporaryDirectory() as d:
        _files(d)
        for label, argv, expect in cli_runs(d):
            try:
                proc = subprocess.run([sys.executable, "-m", "reports.cli", *argv], cwd=ROOT,
                                      capture_output=True, text=True, timeout=timeout)
            except subprocess.TimeoutExpired:
                proc = None
            outcome, detail = judge(expect, proc, timeout)
            counts[outcome] += 1
            print(f"  cli {label:34s} {outcome:6s} {detail[:110]}", file=sys.stderr,
                  flush=True)
            if outcome != "clear" and outcome != "ok":
                problems.append(f"cli {label}: {outcome}: {detail}")
    return counts, problems


def contained(call):
    """``call`` with a ``SystemExit`` it lets out turned into an exception that is counted
    (a user module calling ``sys.exit`` must not end the comparison, nor this count)."""
    def run(kwargs):
        try:
            return call(kwargs)
        except SystemExit as exc:
            raise RuntimeError(f"SystemExit({exc.code!r}) escaped") from exc
    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=None,
                    help="generated calls per case (default: each case's test budget)")
    ap.add_argument("--case", action="append", default=None, help="only this case")
    ap.add_argument("--no-cli", action="store_true", help="skip the command-line runs")
    ap.add_argument("--cli-only", action="store_true", help="only the command-line runs")
    ap.add_argument("--cli-timeout", type=float, default=120.0,
                    help="seconds a command-line run may take (default: %(default)s)")
    args = ap.parse_args(argv)
    rows, problems, total = [], [], Counter()
    if not args.cli_only:
        warm_up()
    for case in CASES:
        if args.cli_only or args.case and case.name not in args.case:
            continue
        case = dataclasses.replace(case, call=contained(case.call))
        counts, first = run_case(case, args.examples or case.max_examples)
        total.update(counts)
        rows.append((case.name, sum(counts.values()), *(counts[o] for o in OUTCOMES)))
        problems.extend(first.values())
        print(f"{case.name:32s} done: {dict(counts)}", file=sys.stderr, flush=True)
    if not args.no_cli:
        counts, cli_problems = run_cli(args.cli_timeout)
        total.update(counts)
        rows.append(("command line", sum(counts.values()), *(counts[o] for o in OUTCOMES)))
        problems.extend(cli_problems)
    from analysis.common.tables import format_table

    rows.append(("total", sum(total.values()), *(total[o] for o in OUTCOMES)))
    print(format_table(rows, HEADER, left=(0,)))
    for p in problems:
        print("\n" + p[:1500])
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
