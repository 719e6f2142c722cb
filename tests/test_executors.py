"""analysis.common.executors: the forked pool that shares unpicklable items (the PDF pages)."""
import multiprocessing
import os

import pytest

from analysis.common.executors import can_fork, run_forked, usable_cores

FORK = "fork" in multiprocessing.get_all_start_methods()


def _claim_all(items):
    """The worker's pid and the items it claimed (each made slower than the last)."""
    def work(indices):
        got = []
        for i in indices:
            got.append((i, items[i]()))
        return os.getpid(), got
    return work


@pytest.mark.skipif(not FORK, reason="needs fork")
def test_every_item_is_claimed_once_and_an_unpicklable_item_reaches_the_workers():
    items = [(lambda k=k: k * k) for k in range(40)]    # lambdas: the standard pickle refuses
    results = run_forked(_claim_all(items), len(items), 3)
    assert len(results) == 3 and all(r is not None for r in results)
    assert results[0][0] == os.getpid()
    assert len({pid for pid, _ in results}) == 3           # three processes took part
    claimed = [i for _, got in results for i, _ in got]
    assert sorted(claimed) == list(range(40))              # each exactly once
    assert all(v == i * i for _, got in results for i, v in got)


@pytest.mark.skipif(not FORK, reason="needs fork")
def test_a_failing_worker_gives_none():
    parent = os.getpid()

    def work(indices):
        if os.getpid() != parent:
            raise RuntimeError("refused in a worker")
        return list(indices)

    results = run_forked(work, 30, 3)
    assert results[1:] == [None, None]
    assert results[0] == list(range(30))     # the workers claimed nothing before failing


def test_one_process_runs_here_and_the_core_count_is_the_affinity():
    assert run_forked(lambda idx: list(idx), 5, 1) == [[0, 1, 2, 3, 4]]
    assert usable_cores() == len(os.sched_getaffinity(0))
    assert can_fork() == FORK


def _square(chunk):
    return [v * v for v in chunk]


def test_a_number_of_processes_is_an_executor():
    from analysis.common.executors import InProcess, n_workers, resolve, run_chunks

    kind, ex = resolve(1)
    assert kind == "map" and isinstance(ex, InProcess)
    assert resolve(3) == ("local", 3) and n_workers("local", 3) == 3
    assert n_workers("local", None) == (os.cpu_count() or 1)
    chunks = [list(range(k, k + 3)) for k in range(0, 12, 3)]
    expected = [[v * v for v in c] for c in chunks]
    for executor in (None, 1, 2):
        assert run_chunks(_square, chunks, executor) == (expected, {})
    with pytest.raises(ValueError, match="executor: a number of worker processes must be >= 1"):
        resolve(0)
    with pytest.raises(TypeError, match="executor must be"):
        resolve(True)
