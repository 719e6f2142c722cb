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

from plant.env import CartPoleLagrangianEnv, CartPoleLagrangianVectorEnv


def single_rate(env, action, steps: int) -> float:
    """Env steps per second of ``env.step(action)`` (reset at an episode's end)."""
    env.reset(seed=0)
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
    return steps / (time.perf_counter() - t0)


def vector_rate(envs, actions, steps: int) -> float:
    """Sub-env steps per second (vector steps times ``num_envs``); the vector env
    autoresets."""
    envs.reset(seed=0)
    step = envs.step
    t0 = time.perf_counter()
    for _ in range(steps):
        step(actions)
    return steps * envs.num_envs / (time.perf_counter() - t0)


def median_rate(fn, repeats: int) -> float:
    fn()                                     # warm-up (compilation, caches)
    return statistics.median(fn() for _ in range(repeats))


def check_equal(n: int = 16, steps: int = 300) -> None:
    """The vector env against SyncVectorEnv of single envs, to the bit."""
    kw = dict(preset="gym", control_dt=None, x_threshold=2.4, theta_threshold=0.21,
              max_episode_steps=60)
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
    r_ours = statistics.median(p[0] for p in pairs)
    r_gym = statistics.median(p[1] for p in pairs)
    ratio = statistics.median(p[1] / p[0] for p in pairs)
    print("\nsingle env (env steps/s, median of %d, interleaved)" % reps)
    print(f"  CartPoleLagrangianEnv('gym', control_dt=None)  {r_ours:12,.0f}")
    print(f"  CartPole-v1                                    {r_gym:12,.0f}")
    print(f"  CartPole-v1 / ours = {ratio:.2f}x (median of the runs' ratios; the goal: <= 2x)")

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
    print(f"\nvector envs, {n} plants (plant steps/s, median of {reps}); numba threading "
          f"layer {numba.threading_layer()}, OMP_WAIT_POLICY="
          f"{os.environ.get('OMP_WAIT_POLICY', '(unset)')}")
    print(f"  CartPoleLagrangianVectorEnv, calling thread   {rates[False]:14,.0f}")
    print(f"  CartPoleLagrangianVectorEnv, {cores} threads        {rates[True]:14,.0f}")
    print(f"  CartPole-v1 vector_entry_point (numpy)       {r_gvec:14,.0f}")
    print(f"  SyncVectorEnv of CartPole-v1                 {r_gsync:14,.0f}")
    print(f"  SyncVectorEnv of CartPoleLagrangianEnv       {r_osync:14,.0f}")
    best = rates[auto]
    print(f"  default (parallel={auto}): {best / 5e6:.2f} x the goal of 5e6 plant steps/s; "
          f"{best / r_gvec:.2f} x CartPole-v1's vector env; {best / r_osync:.0f} x our "
          f"SyncVectorEnv; threads / calling thread = {rates[True] / rates[False]:.2f}")


if __name__ == "__main__":
    main()
