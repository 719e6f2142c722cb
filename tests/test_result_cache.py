"""The result cache: a cached best-PID search and paper reproduction equal the computed ones
exactly; a corrupted, foreign or unreadable entry is recomputed, never an error; the key
follows the inputs; bypassing reads and writes nothing; the pages say where numbers came
from; ``cartpole report --no-cache`` reaches the builder."""
import json
import os

import pytest

from analysis.common import result_cache
from analysis.experiments.lineup import _best_pid_gains, best_pid_gains, best_pid_source
from plant import PAPER, CartPole


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    _best_pid_gains.cache_clear()
    yield tmp_path / result_cache.SUBFOLDER
    _best_pid_gains.cache_clear()


def _entries(root):
    return sorted(p.relative_to(root).parts[0] for p in root.rglob("*.json")) \
        if root.exists() else []


def test_entries_round_trip_exactly_and_bad_ones_are_recomputed(cache):
    calls = []
    value = (0.1 + 0.2, -308.0812345678901, 1e-300, float("inf"))

    def compute():
        calls.append(1)
        return value

    def decode(v):
        return tuple(float(x) for x in v)

    got, hit = result_cache.cached("demo", ("a", 1), compute, encode=list, decode=decode)
    assert got == value and hit is None and len(calls) == 1
    got, hit = result_cache.cached("demo", ("a", 1), compute, encode=list, decode=decode)
    assert got == value and len(calls) == 1                         # bit for bit
    assert hit.kind == "demo" and len(hit.key) == 64
    assert hit.note.startswith("from the cache of ") and hit.note.endswith(hit.key[:12])
    path = cache / "demo" / f"{hit.key}.json"
    assert path.exists() and oct(path.stat().st_mode & 0o777) != "0o600"
    # another input, another key
    result_cache.cached("demo", ("a", 2), compute, encode=list, decode=decode)
    assert len(calls) == 2 and len(list((cache / "demo").iterdir())) == 2
    for bad in (b"{not json", b"", json.dumps({"kind": "demo", "key": "other", "created":
                                                "2026-01-01T00:00:00", "value": []}).encode(),
                json.dumps({"kind": "demo", "key": hit.key, "created": "2026-01-01T00:00:00",
                            "value": "garbage"}).encode(), b"\xff\xfe"):
        path.write_bytes(bad)
        got, again = result_cache.cached("demo", ("a", 1), compute, encode=list,
                                         decode=decode)
        assert got == value and again is None                      # recomputed, rewritten
        assert result_cache.load("demo", hit.key) is not None
    path.unlink()
    path.mkdir()                                                   # unreadable and unwritable
    got, again = result_cache.cached("demo", ("a", 1), compute, encode=list, decode=decode)
    assert got == value and again is None


def test_bypassed_reads_and_writes_nothing(cache):
    with result_cache.bypassed():
        assert not result_cache.enabled()
        result_cache.cached("demo", ("b",), lambda: [1.0])
        assert result_cache.load("demo", result_cache.result_key("demo", "b")) is None
    assert result_cache.enabled() and _entries(cache) == []
    with result_cache.bypassed(False):
        assert result_cache.enabled()


def test_the_key_follows_inputs_code_and_version(monkeypatch):
    k = result_cache.result_key("best-pid", PAPER, "differential_evolution", 0)
    assert k == result_cache.result_key("best-pid", PAPER, "differential_evolution", 0)
    assert k != result_cache.result_key("best-pid", PAPER, "differential_evolution", 1)
    from dataclasses import replace

    assert k != result_cache.result_key("best-pid", replace(PAPER, mu=0.31),
                                        "differential_evolution", 0)
    monkeypatch.setattr(result_cache, "package_version", lambda: "9.9.9")
    assert k != result_cache.result_key("best-pid", PAPER, "differential_evolution", 0)
    monkeypatch.setattr(result_cache, "code_digest", lambda: "0" * 64)
    assert k != result_cache.result_key("best-pid", PAPER, "differential_evolution", 0)


@pytest.mark.slow
def test_cached_best_pid_equals_the_global_search(cache):
    from analysis.tuning.tune import tune_pid

    plant = CartPole(PAPER)
    computed = best_pid_gains(plant)
    assert best_pid_source(plant) is None and _entries(cache) == ["best-pid"]
    _best_pid_gains.cache_clear()
    cached = best_pid_gains(plant)
    hit = best_pid_source(plant)
    assert hit is not None and hit.kind == "best-pid"
    direct = tune_pid(plant, method="differential_evolution", seed=0).gains
    assert cached == computed == tuple(float(g) for g in direct)      # exactly
    # --no-cache: computed again, not read
    _best_pid_gains.cache_clear()
    with result_cache.bypassed():
        assert best_pid_gains(plant) == computed and best_pid_source(plant) is None
    # the design page says where the gains came from
    from analysis.experiments.lineup import standard_controllers
    from reports.pages.comparison import _best_pid_note

    factories = standard_controllers(plant, names=["PID", "PID-best"])
    assert _best_pid_note(plant, factories) == f"PID-best's gains {hit.note}"
    assert _best_pid_note(plant, {"PID": factories["PID"]}) == ""


@pytest.mark.slow
def test_cached_reproduction_equals_the_computed_one(cache):
    from analysis.tuning.objective import PAPER_RMSE_GAINS, evaluate_objective
    from analysis.tuning.tune import tune_pid
    from reports.pages import reproduction_tuning as reproduce_tuning
    from reports.pages.comparison import _reproduction_pages

    computed, hit = reproduce_tuning.optimisations()
    assert hit is None and _entries(cache) == ["paper-tuning"]
    cached, hit = reproduce_tuning.optimisations()
    assert hit is not None and cached == computed                    # every number exactly
    plant = CartPole(PAPER)
    res = tune_pid(plant, objective="rmse")
    assert tuple(cached["rmse"]["gains"]) == tuple(float(g) for g in res.gains)
    assert cached["rmse"]["fun"] == res.fun and cached["rmse"]["nfev"] == res.nfev
    assert cached["global"]["paper_f"] == float(evaluate_objective(plant, PAPER_RMSE_GAINS)[0])
    source = []
    rows = reproduce_tuning.run(None, progress=False, source=source)
    assert source == [hit]
    with result_cache.bypassed():
        fresh = reproduce_tuning.run(None, progress=False, source=source)
    assert source[-1] is None
    timeless = [{k: v for k, v in r.items() if k != "our time (s)"}
                for r in rows]
    assert timeless == [{k: v for k, v in r.items() if k != "our time (s)"}
                        for r in fresh]
    # the reproduction page names the cache entry its optimised gains came from
    tables, figs, _ = _reproduction_pages(False, False)
    words = " ".join(t.get_text() for t in tables[0].texts)
    assert hit.note in " ".join(words.split())
    from tests.test_layout import layout

    assert layout(tables[0])[0] == []               # the longer note pushes the table down


def test_report_no_cache_flag_reaches_the_builder(monkeypatch, tmp_path):
    import reports.pages.comparison as comparison
    from reports.cli import main

    seen = {}

    class Stop(Exception):
        pass

    def fake(out, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(comparison, "build_report", fake)
    for argv, cache, workers in ((["--no-cache"], False, None), ([], True, None),
                                 (["--workers", "1"], True, 1), (["--workers", "3"], True, 3)):
        with pytest.raises(Stop):
            main(["report", "--quick", "--quiet", "--out", str(tmp_path / "r.pdf"), *argv])
        settings = seen["settings"]
        assert settings.cache is cache and settings.render_workers == workers
        assert settings.executor == workers              # the scenarios run on as many
    for bad in ("0", "two", "dask", "tcp://host:8786"):   # no Dask for the report
        assert main(["report", "--workers", bad, "--out", str(tmp_path / "r.pdf")]) == 2
    assert not os.path.exists(tmp_path / "r.pdf")
