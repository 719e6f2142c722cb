"""Where a sweep's chunks run: in this process, any ``concurrent.futures.Executor``, or a Dask
cluster.

Every sweep (:func:`analysis.experiments.compare.compare`, :func:`analysis.rollout_batch`'s generic path,
:func:`analysis.robustness.sampled.monte_carlo`, :func:`analysis.robustness.sampled.region_of_attraction`)
cuts its rows into chunks and hands :func:`run_chunks` a function and the chunks; the PDF
renderer hands :func:`run_forked` its pages, which forked workers inherit. This module is the
only place that makes a worker pool. Results come back keyed by chunk, so they do not
depend on the executor, the number of workers or the order in which chunks finish. A chunk
whose worker died is reported, not fatal: the finished chunks are kept and the caller says
what is missing.

A chunk or function that the standard pickle cannot ship to a worker process (a lambda
factory, a class defined inside a function) is shipped with cloudpickle instead, or, where
cloudpickle is not installed, run in this process: either way with the same result.

Dask is an optional extra (``pip install -e ".[dask]"``), imported only when a
``dask.distributed.Client`` (recognised by its ``submit`` and ``gather`` methods) or a scheduler
address is given.
"""
from __future__ import annotations

import math
import os
import pickle
from concurrent.futures import CancelledError, Executor, ProcessPoolExecutor
from concurrent.futures import as_completed as _futures_as_completed
from concurrent.futures.process import BrokenProcessPool

#: Exceptions (by class name) meaning that a worker was lost, not that the work is wrong.
WORKER_LOST = frozenset({"BrokenProcessPool", "KilledWorker", "CancelledError",
                         "CommClosedError", "FutureCancelledError"})

#: Seconds allowed to reach a Dask scheduler before the address counts as unreachable.
CONNECT_TIMEOUT = 5.0


def is_dask_client(obj) -> bool:
    """Whether ``obj`` looks like a ``dask.distributed.Client`` (``submit`` and ``gather``).

    Parameters
    ----------
    obj : object
    """
    return callable(getattr(obj, "submit", None)) and callable(getattr(obj, "gather", None)) \
        and not isinstance(obj, Executor)


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``dask.distributed.Client`` connected to the scheduler at ``address``.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``"tcp://10.0.0.5:8786"``.
    timeout : float
        Seconds to wait for the connection.

    Raises
    ------
    ValueError
        Naming ``executor`` when dask is not installed or the scheduler cannot be reached in
        ``timeout`` seconds.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("executor: a scheduler address needs dask.distributed "
                         "(pip install -e \".[dask]\")") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ValueError(f"executor: cannot reach a Dask scheduler at {address!r} within "
                         f"{timeout:g} s ({type(exc).__name__}: {exc})") from None


def local_cluster(n_workers: int | None = None):
    """A ``dask.distributed.Client`` on a new ``LocalCluster`` of single-threaded worker
    processes (close the client and its ``cluster`` when done).

    Parameters
    ----------
    n_workers : int or None
        Worker processes (default: the number of cores).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError("a Dask LocalCluster (--workers dask) needs dask.distributed "
                         "(pip install -e \".[dask]\")") from None
    cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=":0")
    return Client(cluster, set_as_default=False)


def resolve(executor):
    """``(kind, executor)`` with kind ``"local"``, ``"futures"``, ``"dask"`` or ``"map"``; a
    string is a scheduler address (connected with :func:`connect`).

    Parameters
    ----------
    executor : None, int, str, concurrent.futures.Executor, dask.distributed.Client or object
        ``None``: a local process pool over the cores; an int N >= 2: a local pool of N
        processes; 1: this process (an :class:`InProcess`); any other object with a
        ``map(fn, items)`` method (kind ``"map"``) runs the chunks through it, in order.
    """
    if executor is None:
        return "local", None
    if isinstance(executor, int) and not isinstance(executor, bool):
        if executor < 1:
            raise ValueError(f"executor: a number of worker processes must be >= 1, got "
                             f"{executor}")
        return ("map", InProcess()) if executor == 1 else ("local", executor)
    if isinstance(executor, str):
        return "dask", connect(executor)
    if isinstance(executor, Executor):
        return "futures", executor
    if is_dask_client(executor):
        return "dask", executor
    if callable(getattr(executor, "map", None)):
        return "map", executor
    raise TypeError("executor must be None, a number of processes, a "
                    "concurrent.futures.Executor, a dask.distributed.Client, a scheduler "
                    "address or an object with map(); "
                    f"got {type(executor).__name__}")


def n_workers(kind: str, executor) -> int:
    """How many tasks can run at once (used to size chunks).

    Parameters
    ----------
    kind : str
        As returned by :func:`resolve`.
    executor : object
        As returned by :func:`resolve`.
    """
    if kind == "dask":
        try:
            return max(1, sum(executor.nthreads().values()))
        except Exception:       # an old or remote client without nthreads(): assume a few
            return 4
    if kind == "futures":
        return max(1, getattr(executor, "_max_workers", None) or os.cpu_count() or 1)
    if kind == "map":
        return 1
    return executor or os.cpu_count() or 1


def chunk_bounds(n: int, chunk: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` cutting ``range(n)`` into pieces of at most ``chunk`` rows.

    Parameters
    ----------
    n : int
    chunk : int
    """
    chunk = max(1, int(chunk))
    return [(a, min(n, a + chunk)) for a in range(0, n, chunk)]


def chunk_size(n: int, workers: int, *, per_worker: int = 4, smallest: int = 1,
               largest: int | None = None) -> int:
    """Rows per chunk: about ``per_worker`` chunks per worker (load balance), so that per-task
    overhead stays small against the work of a chunk.

    Parameters
    ----------
    n : int
        Rows.
    workers : int
        Tasks that run at once.
    per_worker : int
        Chunks per worker.
    smallest, largest : int
        Bounds on the chunk size.
    """
    size = max(smallest, math.ceil(n / max(1, workers * per_worker)))
    return size if largest is None else min(size, largest)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system reports it).

    Returns
    -------
    int
    """
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                          # pragma: no cover - not Linux
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether :func:`run_forked` can fork workers here: the ``fork`` start method exists
    and this process is not itself a daemonic worker.

    Returns
    -------
    bool
    """
    import multiprocessing

    return ("fork" in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon)


def _forked_worker(work, claim, conn) -> None:
    """A forked process: ``work(claim())`` to ``conn``, or ``None`` on any error (the parent
    then does what is missing)."""
    try:
        conn.send(work(claim()))
    except BaseException:                   # noqa: BLE001 - the parent redoes the items
        try:
            conn.send(None)
        except BaseException:               # noqa: BLE001
            pass
    finally:
        conn.close()


def run_forked(work, n_items: int, workers: int) -> list:
    """Run ``work(indices)`` in this process and in ``workers - 1`` forked ones, each taking
    the next unclaimed item of ``range(n_items)`` when it is free (for items whose costs
    differ widely and that cannot be pickled, such as matplotlib figures: a forked process
    inherits them).

    Parameters
    ----------
    work : callable
        ``work(indices) -> result``, where ``indices`` is an iterator of the item indices
        this process claims; the result must pickle (it comes back through a pipe).
    n_items : int
        How many items there are.
    workers : int
        Processes in all, this one included (see :func:`can_fork`).

    Returns
    -------
    list
        This process's result first, then each forked worker's, ``None`` where a worker
        failed or died (its claimed items are then missing from every result).

    See Also
    --------
    run_chunks : the pool for picklable chunks.
    """
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    counter = ctx.Value("l", 0)

    def claim():
        while True:
            with counter.get_lock():
                i = counter.value
                counter.value += 1
            if i >= n_items:
                return
            yield i

    procs = []
    try:
        for _ in range(workers - 1):
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_forked_worker, args=(work, claim, send), daemon=True)
            proc.start()
            send.close()
            procs.append((proc, recv))
        results = [work(claim())]
        for proc, recv in procs:
            try:
                got = recv.recv()
            except (EOFError, OSError):
                got = None
            proc.join()
            results.append(got)
    finally:
        for proc, recv in procs:
            if proc.is_alive():
                proc.terminate()
                proc.join()
            recv.close()
    return results


def _picklable(obj) -> bool:
    try:
        pickle.dumps(obj)
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


def _call_shipped(payload: bytes):
    """Worker side of a cloudpickled task: ``fn(chunk)``."""
    import cloudpickle

    fn, chunk = cloudpickle.loads(payload)
    return fn(chunk)


def shippable(fn, chunks):
    """``(fn, chunks, in_parent)`` for a process pool: unchanged where the standard pickle
    ships them; else ``_call_shipped`` with cloudpickled ``(fn, chunk)`` payloads, or, without
    cloudpickle (or for an object it cannot ship either), ``in_parent = True``: run them in
    this process.

    Parameters
    ----------
    fn : callable
    chunks : list
    """
    if _picklable(fn) and all(_picklable(c) for c in chunks):
        return fn, chunks, False
    try:
        import cloudpickle

        return _call_shipped, [cloudpickle.dumps((fn, c)) for c in chunks], False
    except Exception:       # no cloudpickle, or an object it cannot ship either
        return fn, chunks, True


def _lost(exc) -> bool:
    return type(exc).__name__ in WORKER_LOST or isinstance(exc, (BrokenProcessPool,
                                                                 CancelledError))


def run_chunks(fn, chunks, executor=None, *, kind=None, progress=None, sizes=None):
    """Run ``fn(chunk)`` for every chunk; return ``(results, lost)``.

    Parameters
    ----------
    fn : callable
        Function of one chunk (top-level ones pickle best; see :func:`shippable`).
    chunks : sequence
        The chunks.
    executor : None, concurrent.futures.Executor, dask.distributed.Client or object with map
        ``None`` runs the chunks in a local process pool over the cores.
    kind : str or None
        As :func:`resolve` returns (``None``: resolved here).
    progress : tqdm or None
        Advanced by ``sizes[i]`` (default 1) as chunk ``i`` finishes.
    sizes : sequence of int or None
        Rows per chunk, for the progress bar.

    Returns
    -------
    results : list
        ``fn(chunks[i])`` at index ``i``, ``None`` where the chunk was lost.
    lost : dict
        Chunk index -> the name of the exception that lost it (a worker died, the pool broke,
        the task was cancelled). Any other error raised by ``fn`` propagates.
    """
    chunks = list(chunks)
    if kind is None:
        kind, executor = resolve(executor)
    results = [None] * len(chunks)
    lost = {}
    sizes = [1] * len(chunks) if sizes is None else list(sizes)
    if not chunks:
        return results, lost
    if kind == "map":
        for i, res in enumerate(executor.map(fn, chunks)):
            results[i] = res
            if progress is not None:
                progress.update(sizes[i])
        return results, lost
    if kind == "local" or isinstance(executor, ProcessPoolExecutor):
        fn, chunks, in_parent = shippable(fn, chunks)
        if in_parent:
            return run_chunks(fn, chunks, InProcess(), kind="map", progress=progress,
                              sizes=sizes)
    own = None
    if kind == "local":
        own = executor = ProcessPoolExecutor(max_workers=min(len(chunks),
                                                             executor or os.cpu_count() or 1))
        kind = "futures"
    try:
        if kind == "dask":
            from distributed import as_completed as dask_as_completed

            futures = [executor.submit(fn, c, pure=False) for c in chunks]
            index = {f.key: i for i, f in enumerate(futures)}
            # the client's own loop: as_completed would otherwise look for a default client
            done_iter = dask_as_completed(futures, loop=getattr(executor, "loop", None))
        else:
            futures = [executor.submit(fn, c) for c in chunks]
            index = {id(f): i for i, f in enumerate(futures)}
            done_iter = _futures_as_completed(futures)
        for fut in done_iter:
            i = index[fut.key if kind == "dask" else id(fut)]
            try:
                results[i] = fut.result()
            except BaseException as exc:                 # noqa: BLE001 - sorted below
                if not _lost(exc):
                    for other in futures:
                        other.cancel()
                    raise
                lost[i] = type(exc).__name__
            if progress is not None:
                progress.update(sizes[i])
    finally:
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)
    return results, lost


class InProcess:
    """An executor that runs the chunks one after the other in this process (what a single
    worker means)."""

    def map(self, fn, items):
        """``fn`` of each item, in order, lazily.

        Parameters
        ----------
        fn : callable
        items : iterable
        """
        return map(fn, items)
