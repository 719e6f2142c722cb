"""The fast mutation check that runs in CI: the one-line bugs that once passed the whole suite
(the issue of "tests that bite" planted them), each planted again in a copy of the tree, must
make the test written for it fail.

Mutation testing proper (mutmut, docs/testing.md) takes hours; this takes a minute and keeps
the six worst survivors dead: a refactor that moves the code a bug is planted in makes
:func:`_plant` fail loudly (its text must be found exactly once), so the list is kept up to
date with the code rather than silently checking nothing. The unchanged copy runs the same
tests first and must pass them, so a failure under a bug is the bug's, not the copy's.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: ``(id, file, the code as it is, the code with the bug, the test that must catch it)``.
BUGS = (
    ("cheapest-is-max", "analysis/experiments/compare.py",
     "key=lambda vc: (vc[0], self.controllers.index(vc[1])))",
     "key=lambda vc: (-vc[0], self.controllers.index(vc[1])))",
     "tests/test_compare.py::test_the_cheapest_successful_run_is_the_minimum_of_the_successes"),
    ("kf-innovation-unwrapped", "controllers/estimators/kalman.py",
     "e2 = wrap_angle(z2 - o[r + 2] - p2)",
     "e2 = (z2 - o[r + 2] - p2)",
     "tests/test_estimators.py::test_the_kf_moves_the_angle_the_short_way_across_pi"),
    ("lqr-integral-current-error", "controllers/lqr.py",
     "z_new = self._z + h * self._e_prev",
     "z_new = self._z + h * e",
     "tests/test_lqr.py::test_the_integral_accumulates_the_previous_samples_error"),
    ("batch-mask-at-tolerance", "analysis/evaluation/verdict.py",
     "completed & ~(tail < criterion.tolerance)",
     "completed & ~(tail <= criterion.tolerance)",
     "tests/test_verdict.py::test_the_batch_masks_judge_the_tolerance_strictly_as_the_verdict_does"),
    ("lower-gain-margin-min", "analysis/linear/stability.py",
     "k_lo, w_lo = max(below) if below else (0.0, nan)",
     "k_lo, w_lo = min(below) if below else (0.0, nan)",
     "tests/test_margins.py::"
     "test_conditionally_stable_loop_takes_the_nearest_crossings_and_the_phase_mod_360"),
    ("delay-margin-phase-not-reduced", "analysis/linear/stability.py",
     "taus = [math.radians(p % 360.0) / w for w, p in pms]",
     "taus = [math.radians(p) / w for w, p in pms]",
     "tests/test_margins.py::"
     "test_conditionally_stable_loop_takes_the_nearest_crossings_and_the_phase_mod_360"),
)

_COPIED = ("plant", "controllers", "analysis", "reports", "tests", "benchmarks")


def _copy_tree(dest: Path) -> None:
    for name in _COPIED:
        shutil.copytree(ROOT / name, dest / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def _plant(tree: Path, file: str, old: str, new: str) -> None:
    path = tree / file
    text = path.read_text()
    assert text.count(old) == 1, (f"{file}: the code the bug is planted in is not found once "
                                  f"(found {text.count(old)} times): {old!r}; update BUGS")
    path.write_text(text.replace(old, new))


def _pytest(tree: Path, tests, numba_cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(numba_cache), PYTHONDONTWRITEBYTECODE="1",
               MPLBACKEND="Agg")
    env.pop("PYTHONPATH", None)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *tests], cwd=tree, env=env, capture_output=True, text=True)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A copy of the packages and tests, checked to pass the killing tests unchanged and to
    be the one imported (the copy's own ``plant`` package)."""
    dest = tmp_path_factory.mktemp("planted")
    _copy_tree(dest)
    cache = tmp_path_factory.mktemp("numba")
    tests = sorted({bug[4] for bug in BUGS})
    ok = _pytest(dest, tests, cache)
    assert ok.returncode == 0, ok.stdout[-3000:] + ok.stderr[-2000:]
    where = subprocess.run([sys.executable, "-c", "import plant; print(plant.__file__)"],
                           cwd=dest, capture_output=True, text=True, check=True,
                           env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert Path(where.stdout.strip()).resolve().is_relative_to(dest.resolve())
    return dest, cache


def test_each_bug_is_found_once_in_the_code():
    """Every bug's original text is in today's code exactly once (fast: no copy)."""
    for name, file, old, new, test in BUGS:
        assert (ROOT / file).read_text().count(old) == 1, (name, file, old)
        assert old != new
        test_file, test_name = test.split("::")
        assert f"def {test_name}(" in (ROOT / test_file).read_text(), (name, test)


@pytest.mark.slow
@pytest.mark.parametrize("bug", BUGS, ids=[b[0] for b in BUGS])
def test_a_planted_bug_fails_the_test_written_for_it(tree, bug):
    dest, cache = tree
    name, file, old, new, test = bug
    original = (dest / file).read_text()
    try:
        _plant(dest, file, old, new)
        run = _pytest(dest, [test], cache)
    finally:
        (dest / file).write_text(original)
    out = run.stdout + run.stderr
    assert run.returncode == 1 and "1 failed" in out, (name, run.returncode, out[-3000:])
