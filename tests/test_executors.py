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
def test_a_failing_worker_gives_none_and_its_items_are_missing():
    parent = os.getpid()

    def work(indices):
        got = []
        for i in indices:
            if os.getpid() != parent:
                raise RuntimeError("refused in a worker")
            got.append(i)
        return got

    results = run_forked(work, 30, 2)
    assert results[1] is None
    assert len(results[0]) in (29, 30)           # the worker claimed at most one, then failed
    assert set(results[0]) <= set(range(30)) and len(set(results[0])) == len(results[0])


def test_one_process_runs_here_and_the_core_count_is_the_affinity():
    assert run_forked(lambda idx: list(idx), 5, 1) == [[0, 1, 2, 3, 4]]
    assert usable_cores() == len(os.sched_getaffinity(0))
    assert can_fork() == FORK
