"""Benchmark: the Gymnasium env and its vector form beside Gymnasium's own CartPole-v1.

Measured in one process, each the median of ``--repeats`` timed runs after a warm-up:

* the single env, :class:`plant.env.CartPoleLagrangianEnv` on the ``"gym"`` preset with one
  plant step per env step (``control_dt=None``), against ``CartPole-v1`` (both unwrapped,
  the bare ``step``; resetting when an episode ends), with a fixed action;
* the vector env, :class:`plant.env.CartPoleLagrangianVectorEnv` with ``--num-envs`` plants
  (plant steps per second: env steps times the number of plants), on the calling thread
  and on numba's threads (``parallel=False`` and ``True``), against CartPole-v1's own vector
  form (``make_vec(..., vectorization_mode="vector_entry_point")``, numpy) and Gymnasium's
  ``SyncVectorEnv`` of CartPole-v1 (and of the single env).

The vector env is first checked equal to ``SyncVectorEnv`` of single envs to the bit on a
short run with random actions and resets.

Run: ``python benchmarks/bench_env.py [--repeats N] [--num-envs N]``. Prints medians and
ratios; the machine's load changes the numbers, not much the ratios, except for numba's
threads: on cores busy with other work, OpenMP threads that spin while they wait for each
other lose most of their time (``OMP_WAIT_POLICY=passive`` makes them sleep instead).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numba
import numpy as np

from plant.env import CartPoleLagrangianEnv, CartPoleLagrangianVectorEnv, EpisodeSettings


class Rate(float):
    """Steps per second of wall-clock time, with :attr:`cpu`, steps per second of the
    process's CPU time (all its threads): on a machine shared with other work, the rate a
    core gives when the process has it."""

    cpu: float


def _rate(steps: int, wall: float, cpu: float) -> Rate:
    r = Rate(steps / wall)
    r.cpu = steps / cpu
    return r


def single_rate(env, action, steps: int) -> Rate:
    """Env steps per second of ``env.step(action)`` (reset at an episode's end)."""
    env.reset(seed=0)
    step, reset = env.step, env.reset
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
    return _rate(steps, time.perf_counter() - t0, time.process_time() - c0)


def vector_rate(envs, actions, steps: int) -> Rate:
    """Sub-env steps per second (vector steps times ``num_envs``); the vector env
    autoresets."""
    envs.reset(seed=0)
    step = envs.step
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        step(actions)
    return _rate(steps * envs.num_envs, time.perf_counter() - t0, time.process_time() - c0)


def median_rate(fn, repeats: int) -> Rate:
    """The medians of ``repeats`` runs of ``fn`` (after a warm-up), wall and CPU apart."""
    fn()                                     # warm-up (compilation, caches)
    runs = [fn() for _ in range(repeats)]
    r = Rate(statistics.median(runs))
    r.cpu = statistics.median(x.cpu for x in runs)
    return r


def check_equal(n: int = 16, steps: int = 300) -> None:
    """The vector env against SyncVectorEnv of single envs, to the bit."""
    kw = dict(preset="gym", control_dt=None,
              episode=EpisodeSettings(x_threshold=2.4, theta_threshold=0.21,
                                      max_episode_steps=60))
    vec = CartPoleLagrangianVectorEnv(n, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: CartPoleLagrangianEnv(**kw)] * n)
    a, b = vec.reset(seed=1)[0], sync.reset(seed=1)[0]
    assert np.array_equal(a, b)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        act = rng.uniform(-12.0, 12.0, (n, 1))
        for x, y in zip(vec.step(act)[:4], sync.step(act)[:4]):
            assert np.array_equal(np.asarray(x).view(np.uint8), np.asarray(y).view(np.uint8))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=20000, help="single-env steps per run")
    args = ap.parse_args(argv)
    n, reps = args.num_envs, args.repeats
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"cores seen by numba: {cores}; load average {os.getloadavg()[0]:.2f}; "
          f"gymnasium {gym.__version__}; numba {numba.__version__}")
    check_equal()
    print("vector env == SyncVectorEnv of single envs, to the bit: ok")

    ours = CartPoleLagrangianEnv("gym", control_dt=None)
    theirs = gym.make("CartPole-v1").unwrapped
    run_ours = lambda: single_rate(ours, np.array([0.0]), args.steps)      # noqa: E731
    run_theirs = lambda: single_rate(theirs, 1, args.steps)               # noqa: E731
    run_ours(), run_theirs()                                              # warm-up
    pairs = [(run_ours(), run_theirs()) for _ in range(reps)]   # interleaved: the same load
    med = lambda xs: statistics.median(xs)                                # noqa: E731
    print(f"\nsingle env (env steps/s, median of {reps}, interleaved; per wall-clock s | per "
          "CPU s)")
    print(f"  CartPoleLagrangianEnv('gym', control_dt=None)  {med(p[0] for p in pairs):12,.0f}"
          f" | {med(p[0].cpu for p in pairs):12,.0f}")
    print(f"  CartPole-v1                                    {med(p[1] for p in pairs):12,.0f}"
          f" | {med(p[1].cpu for p in pairs):12,.0f}")
    print(f"  CartPole-v1 / ours = {med(p[1] / p[0] for p in pairs):.2f}x | "
          f"{med(p[1].cpu / p[0].cpu for p in pairs):.2f}x (medians of the runs' ratios; "
          "the goal: <= 2x)")

    zeros = np.zeros((n, 1))
    vsteps = max(50, 2_000_000 // n)
    rates = {}
    for parallel in (False, True):
        vec = CartPoleLagrangianVectorEnv(n, "gym", control_dt=None, parallel=parallel)
        rates[parallel] = median_rate(lambda: vector_rate(vec, zeros, vsteps), reps)
    auto = CartPoleLagrangianVectorEnv(n, "gym", control_dt=None).parallel   # the default
    gvec = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    r_gvec = median_rate(lambda: vector_rate(gvec, np.ones(n, dtype=np.int64), vsteps), reps)
    ssteps = max(5, 20_000 // n)
    gsync = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")
    r_gsync = median_rate(lambda: vector_rate(gsync, np.ones(n, dtype=np.int64), ssteps),
                          reps)
    osync = gym.make_vec("plant.env:CartPoleLagrangian-v0", num_envs=n,
                         vectorization_mode="sync", preset="gym", control_dt=None)
    r_osync = median_rate(lambda: vector_rate(osync, zeros, ssteps), reps)
    print(f"\nvector envs, {n} plants (plant steps/s, median of {reps}; per wall-clock s | "
          f"per CPU s of all threads); numba threading layer {numba.threading_layer()}, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', '(unset)')}")
    rows = [("CartPoleLagrangianVectorEnv, calling thread", rates[False]),
            (f"CartPoleLagrangianVectorEnv, {cores} threads", rates[True]),
            ("CartPole-v1 vector_entry_point (numpy)", r_gvec),
            ("SyncVectorEnv of CartPole-v1", r_gsync),
            ("SyncVectorEnv of CartPoleLagrangianEnv", r_osync)]
    for label, r in rows:
        print(f"  {label:44s} {r:14,.0f} | {r.cpu:14,.0f}")
    best = rates[auto]
    print(f"  default (parallel={auto}): {best / 5e6:.2f} x the goal of 5e6 plant steps/s "
          f"({best.cpu / 5e6:.2f} x per CPU s); {best / r_gvec:.2f} x CartPole-v1's vector "
          f"env; {best / r_osync:.0f} x our SyncVectorEnv; threads / calling thread = "
          f"{rates[True] / rates[False]:.2f}")


if __name__ == "__main__":
    main()
