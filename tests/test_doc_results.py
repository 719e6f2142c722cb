"""Every result the documentation states is tied to the run that produces it.

``benchmarks/doc_results.py`` runs what produces each result and writes ``docs/results.md``.
Here the fast part is run again and compared with the page, digit for digit as the page
prints it; and every number another page (or the README) states inline is parsed from that
page with a precise pattern and compared with the result it quotes, at the precision it is
stated with (``5.59`` must be the result to within 0.005). A result that changes therefore
fails here, instead of leaving a stale claim behind. The slow part (minutes) is compared with
the pages that quote it; timings are measured, not tested.
"""
from __future__ import annotations

import importlib.util
import math
import re
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("doc_results",
                                               ROOT / "benchmarks" / "doc_results.py")
doc_results = importlib.util.module_from_spec(_spec)
sys.modules["doc_results"] = doc_results          # dataclasses look their module up there
_spec.loader.exec_module(doc_results)

PAGE = ROOT / "docs" / "results.md"
def half_unit(stated: str) -> float:
    """Half a unit in the last place of a number as written: ``"5.59"`` -> 0.005,
    ``"2e-8"`` -> 5e-9, ``"24"`` -> 0.5."""
    return 0.5 * 10.0 ** Decimal(stated).as_tuple().exponent


def test_half_unit():
    assert half_unit("5.59") == pytest.approx(0.005)
    assert half_unit("2e-8") == pytest.approx(5e-9)
    assert half_unit("1.9e-8") == pytest.approx(5e-10)
    assert half_unit("24") == 0.5
    assert half_unit("-308.0823") == pytest.approx(5e-5)


def holds(how: str, stated: str, value: float) -> bool:
    """Whether ``value`` is what ``stated`` claims, read as ``how`` (``doc_results.CLAIMS``)."""
    claim = float(stated)
    if how == "below":
        return value < claim
    if how == "percent below":
        return 100.0 * value < claim
    if how == "order":
        return abs(math.log10(value / claim)) <= 1.0
    if how == "abs":
        value = abs(value)
    return abs(value - claim) <= half_unit(stated) * (1 + 1e-9)


def stated(page: str, pattern: str) -> tuple:
    """The numbers ``pattern`` captures on ``page``, where it matches exactly once."""
    found = re.findall(pattern, (ROOT / page).read_text())
    assert len(found) == 1, (f"{page}: the claim /{pattern}/ is found {len(found)} times "
                             "(exactly once expected: reword the test with the page)")
    return found[0] if isinstance(found[0], tuple) else (found[0],)


@pytest.fixture(scope="module")
def fresh():
    """The fast results, run now."""
    return doc_results.results()


def test_results_page_is_the_generators_output_now(fresh):
    """Every key of the page's results part, and only those, printed as a run prints it
    now (rerun ``python benchmarks/doc_results.py`` after a change of a result)."""
    part = doc_results.split_parts(PAGE.read_text())["results"]
    printed = doc_results.page_values(part)
    now = {k: r.text for k, r in doc_results.by_key(fresh).items()}
    assert set(printed) == set(now), (sorted(set(printed) ^ set(now)))
    stale = {k: (printed[k], now[k]) for k in now if printed[k] != now[k]}
    assert not stale, f"docs/results.md (page, run now): {stale}"


@pytest.mark.parametrize("page, pattern, keys, how", doc_results.CLAIMS,
                         ids=[f"{c[0]}:{c[2][0]}" for c in doc_results.CLAIMS])
def test_inline_claim_is_the_result(fresh, page, pattern, keys, how):
    numbers = stated(page, pattern)
    results = doc_results.by_key(fresh)
    assert len(numbers) == len(keys)
    for text, key in zip(numbers, keys):
        assert holds(how, text, results[key].value), \
            f"{page} states {text} ({how}) where the run gives {key} = {results[key].value!r}"


@pytest.mark.parametrize("page, pattern, keys, how", doc_results.SLOW_CLAIMS,
                         ids=[f"{c[0]}:{c[2][0]}" for c in doc_results.SLOW_CLAIMS])
def test_slow_claim_quotes_the_results_page(page, pattern, keys, how):
    """A claim of the slow part is the page's printed value, to the precision stated."""
    printed = doc_results.page_values(doc_results.split_parts(PAGE.read_text())["slow"])
    for text, key in zip(stated(page, pattern), keys):
        assert key in printed, f"docs/results.md has no {key}: run the generator with --slow"
        assert holds(how, text, float(printed[key])), \
            f"{page} states {text} where docs/results.md has {key} = {printed[key]}"


@pytest.mark.slow
def test_slow_results_page_is_the_generators_output_now():
    """The slow part (the MPC's swing-up, the MAE tunings: minutes) as a run prints it now."""
    printed = doc_results.page_values(doc_results.split_parts(PAGE.read_text())["slow"])
    slow = doc_results.results(doc_results.SLOW)
    now = {k: r.text for k, r in doc_results.by_key(slow).items()}
    assert printed == now


def test_the_mpc_swing_up_is_a_success_on_the_page():
    printed = doc_results.page_values(doc_results.split_parts(PAGE.read_text())["slow"])
    assert printed["mpc_swingup.success"] == "1"


def test_claims_name_existing_results(fresh):
    """Every key a claim quotes is a result the generator produces (the slow ones too)."""
    fast = set(doc_results.by_key(fresh))
    slow_keys = {k for c in doc_results.SLOW_CLAIMS for k in c[2]}
    assert {k for c in doc_results.CLAIMS for k in c[2]} <= fast
    assert not slow_keys & fast


def test_independent_values(fresh):
    """Results with a hand calculation: the D term per count is |Kd| q / dt with q = 2 pi /
    4096 (the IP02's rod encoder) and dt = 1 ms; the dead zone's reach is mu (M+m) g / |K_x|
    = 0.3 * 10 * 9.8 / |K_x| and equals the LQR's rest offset; the paper's run starts at
    pi/4, so its first peak from rest is pi/4 where the run decays."""
    r = doc_results.by_key(fresh)
    assert r["pid.d_per_count"].value == pytest.approx(94.96 * 2 * math.pi / 4096 / 1e-3,
                                                       rel=1e-12)
    assert r["paper.lqr_rest_x"].value == pytest.approx(-r["paper.lqr_dead_zone_x"].value,
                                                        abs=1e-5)
    assert r["sampled_p.semi-implicit.first_peak"].value == pytest.approx(math.pi / 4,
                                                                          abs=1e-12)
    assert r["swingup.rk4.peak_force"].value == 500.0       # the PAPER preset's limit
    # the D term's first-sample kick is Kd theta0 / dt, whatever the sensor
    kick = 94.96 * (math.pi / 4) / 1e-3
    assert r["pid.full.d_peak"].value == pytest.approx(kick, rel=1e-3)
    assert r["pid.encoders.d_peak"].value == pytest.approx(kick, rel=1e-3)


def test_page_round_trip():
    """What the page prints is what the parser reads back, pipes in the text included."""
    rows = (doc_results.Result("a.b", "max |x| (rk4)", 1.23456, "m", ".3f"),
            doc_results.Result("c-d.e", "count", 94.0, "", ".0f"))
    text = doc_results.render_sections([doc_results.Section("S", "a run", rows)])
    assert "max \\|x\\|" in text
    assert doc_results.page_values(text) == {"a.b": "1.235", "c-d.e": "94"}


def test_page_says_it_is_generated_and_names_the_timings_machine():
    text = PAGE.read_text()
    parts = doc_results.split_parts(text)
    assert set(parts) == set(doc_results.PARTS)
    assert text.startswith(doc_results.HEADER)
    assert "python benchmarks/doc_results.py --timings" in parts["timings"]
    assert re.search(r"measured on .+ cores?, load average", parts["timings"])


def test_split_sections_gives_back_each_rendered_section():
    """A part's sections by heading, each as :func:`render_sections` wrote it."""
    a = doc_results.Section("First", "run a", (doc_results.Result("a.x", "x", 1.0, "m", ".1f"),))
    b = doc_results.Section("Second", "run b", (doc_results.Result("b.y", "y", 2.0, "", ".0f"),))
    part = doc_results.slow_part([a, b])
    sections = doc_results.split_sections(part)
    assert list(sections) == ["First", "Second"]
    assert sections["Second"] == doc_results.render_sections([b])
    assert doc_results.page_values(sections["First"]) == {"a.x": "1.0"}
    # a kept section is printed back unchanged
    assert doc_results.slow_part([sections["First"], b]) == part


def test_rerun_slow_refuses_an_unknown_section_before_any_run():
    with pytest.raises(ValueError, match="unknown.*'nonsense'"):
        doc_results.rerun_slow("", ["nonsense"])


def test_every_line_of_the_consistency_table_is_a_claim():
    """One claim per plant and model of ``bench_estimation_consistency`` (the dry-friction
    plants without the over-confident model), each naming every number of its line."""
    bench = doc_results.consistency_bench
    claims = [c for c in doc_results.SLOW_CLAIMS if c[0] == "docs/estimation-consistency.md"
              and c[2][0].startswith("nees.") and not c[2][0].startswith("nees.seeds.")]
    dry = sum(1 for p in bench.PLANTS.values() if not (p.friction == "none" or p.mu == 0.0))
    assert len(claims) == len(bench.PLANTS) * len(bench.MODELS) - dry
    assert {len(c[2]) for c in claims} == {3, 13}


def test_the_seed_table_is_claimed_line_by_line_as_the_benchmark_prints_it():
    """The consistent model's table over the seeds: a claim per frictionless plant and
    filter, each reading every seed's mean, the count in band and the mean of the means, in
    that order, from a table of made-up results printed by ``seed_table``."""
    bench = doc_results.consistency_bench
    claims = doc_results._seed_claims("page")
    assert len(claims) == 4
    results, want = {}, []
    for i, plant in enumerate(("PAPER, mu = 0", "CTMS, b = 0")):
        for j, f in enumerate(("KF", "EKF")):
            means = [3.9 + 0.01 * (10 * i + 5 * j + s) for s in range(len(bench.SEEDS))]
            cs = [bench.Consistency(m, 1000, 10.0, 100.0, 3.8 + 0.2 * (s % 4 == 3), 4.2, 0.05)
                  for s, m in enumerate(means)]
            results[(plant, f)] = cs
            inside = sum(c.consistent for c in cs)
            want.append(means + [inside, sum(means) / len(means)])
    text = bench.seed_table(results)
    for (_, pattern, keys, _), values in zip(claims, want):
        found = re.findall(pattern, text)
        assert len(found) == 1, pattern
        assert [float(x) for x in found[0]] == pytest.approx(values, abs=0.0051), keys
        assert len(keys) == len(bench.SEEDS) + 2


def test_the_consistency_tests_marks_agree_with_the_page():
    """``test_the_filters_are_consistent_on_the_encoders`` expects a failure exactly where
    the page's default model is outside its band (the frictionless plants of the test)."""
    printed = doc_results.page_values(doc_results.split_parts(PAGE.read_text())["slow"])
    from tests import test_estimators as te

    marks = {}
    parametrize = next(m for m in te.test_the_filters_are_consistent_on_the_encoders.pytestmark
                       if m.name == "parametrize")
    for param in parametrize.args[1]:
        make, plant = param.values
        key = "paper_mu0" if plant is te.PAPER_FRICTIONLESS else "ctms_b0"
        f = "kf" if make is te.KalmanFilter else "ekf"
        marks[(key, f)] = any(m.name == "xfail" for m in param.marks)
    for (key, f), expected_failure in marks.items():
        p = f"nees.{key}.default.{f}."
        inside = float(printed[p + "lo"]) <= float(printed[p + "mean"]) <= float(printed[p + "hi"])
        assert inside != expected_failure, (key, f, printed[p + "mean"])


def test_the_worked_example_states_its_fit_as_the_page_has_it():
    """docs/identification.md's worked example: every parameter within the share it states
    of the simulated rig's (``reports.examples.rig_log.RIG``), and the true ``l`` and ``b``
    outside their 95 % intervals (the intervals assume white noise), from the page's printed
    estimates and standard errors."""
    from reports.examples.rig_log import RIG

    printed = doc_results.page_values(doc_results.split_parts(PAGE.read_text())["slow"])
    (share,) = stated("docs/identification.md", r"Every parameter comes back within "
                                                 rf"{doc_results.NUMBER} %")
    errors = {n: abs(float(printed[f"worked.{n}.estimate"]) / getattr(RIG, n) - 1.0)
              for n in ("M", "m", "l", "mu", "b")}
    assert max(errors.values()) < float(share) / 100.0, errors
    assert max(errors.values()) > 0.5 * float(share) / 100.0     # and not loosely so
    for n in ("l", "b"):
        off = abs(float(printed[f"worked.{n}.estimate"]) - getattr(RIG, n))
        assert off > 1.96 * float(printed[f"worked.{n}.stderr"]), n


@pytest.mark.slow
def test_the_worked_example_prints_what_the_page_shows():
    """docs/identification.md's worked-example output is what its commands print now, line
    for line: the intervals, every column of the comparison and the verdicts' reasons too,
    not only the numbers the claims read."""
    page = (ROOT / "docs" / "identification.md").read_text()
    blocks = [b for b in re.findall(r"```text\n(.*?)```", page, flags=re.S)
              if b.startswith("wrote log.csv:")]
    assert len(blocks) == 1, "docs/identification.md: the worked example's output block"
    shown = [line.rstrip() for line in blocks[0].splitlines()]
    assert shown == [line.rstrip() for line in doc_results.worked_output().splitlines()]


def test_the_consistency_claims_read_the_benchmarks_own_table():
    """The claims' patterns read the table as ``bench_estimation_consistency.table`` prints
    it: on a table of made-up rows, each claim finds its line once and reads back every
    number of it, in the order of its keys."""
    bench = doc_results.consistency_bench
    rows, values = [], {}
    for i, (name, params) in enumerate(bench.PLANTS.items()):
        frictionless = params.friction == "none" or params.mu == 0.0
        for j, model in enumerate(bench.MODELS):
            if not frictionless and model == "RN / 4":
                continue
            v = 10 * i + j
            kf = bench.Consistency(3.0 + v / 100, 1000, 10.0, 100.0 + v, 3.5, 4.5, 0.01 * j)
            ekf = bench.Consistency(4.0 + v / 100, 1000, 10.0, 200.0 + v, 3.6, 4.4, 0.0)
            rows.append(bench.Row(name, model, (1.0, 2.0 + v), 50.0 + v, 1.5 if frictionless
                                  else None, kf if frictionless else None,
                                  ekf if frictionless else None))
            values[(name, model)] = ([1.0, 2.0 + v] + ([1.5, kf.mean, kf.n_eff, 3.5, 4.5,
                                                         ekf.mean, ekf.n_eff, 3.6, 4.4,
                                                         100 * kf.beyond]
                                                        if frictionless else []) + [50.0 + v])
    text = bench.table(rows)
    claims = doc_results._consistency_claims("page")
    expected = list(values.values())
    assert len(claims) == len(expected)
    for (_, pattern, keys, _), want in zip(claims, expected):
        found = re.findall(pattern, text)
        assert len(found) == 1, pattern
        assert [float(x) for x in found[0]] == pytest.approx(want, abs=0.051), keys


def test_every_line_of_the_coloured_quantisation_tables_is_a_claim():
    """``bench_coloured_quantisation``'s tables on docs/estimation-consistency.md: per plant,
    its line of measured statistics and a line per rod factor (the default's and each kind
    of increment's), every number of each a claim; read back from a table of made-up values
    as the benchmark prints it, each claim finds its line once and in the order of its keys."""
    bench = doc_results.colour_bench
    page = list(doc_results._colour_claims("docs/estimation-consistency.md"))
    assert set(page) <= set(doc_results.SLOW_CLAIMS)
    assert len(page) == len(bench.PLANTS) * (2 + len(bench.INCREMENTS))
    stats, rows, expected = {}, [], []
    for i, name in enumerate(bench.PLANTS):
        r = np.array([0.81, 0.28, -0.01, 0.18]) + i / 100
        rm = np.array([0.89, 0.56, 0.33, 0.07]) + i / 100
        pred = np.array([1.0, 1.01, 0.998, 1.004]) + i / 1000
        act = np.array([0.99, 0.98, 0.74, 0.9]) + i / 100
        stats[name] = bench.Measured(0.45 + i / 100, 0.77 - i / 100, 1.57 + i / 100, r, rm,
                                     pred, act)
        expected.append([0.45 + i / 100, 77 - i, 1.57 + i / 100, *r, *rm, *pred, *act])
        for j, model in enumerate(("default",) + bench.INCREMENTS):
            kf = consistency_record(3.8 + j / 10 + i / 100, 3.85, 4.15)
            ekf = consistency_record(3.9 + j / 10 + i / 100, 3.84, 4.16)
            rows.append(bench.Row(name, model, 10.0 + j + i, kf, ekf))
            expected.append([10.0 + j + i, kf.mean, 3.85, 4.15, ekf.mean, 3.84, 4.16])
    text = bench.table(stats, rows)
    claims = doc_results._colour_claims("page")
    assert len(claims) == len(expected)
    for (_, pattern, keys, _), want in zip(claims, expected):
        found = re.findall(pattern, text)
        assert len(found) == 1, pattern
        assert len(found[0]) == len(keys)
        assert [float(x) for x in found[0]] == pytest.approx(want, abs=0.006), keys


def consistency_record(mean, lo, hi):
    """A ``Consistency`` of the given mean and band (the other fields made up)."""
    return doc_results.consistency_bench.Consistency(mean, 1000, 10.0, 100.0, lo, hi, 0.05)
