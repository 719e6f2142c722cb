"""Benchmark: the MPC's wall-clock deadline under a stress of hard starts.

The stress (:func:`hard_starts`): ``n`` closed loops of the default SQP MPC (20 x 50 ms,
IPOPT retry), each from a random far-off initial state (``|x| <= 1`` m, ``|x_dot| <= 2``
m/s, ``|theta| <= 1.2`` rad, ``|theta_dot| <= 3`` rad/s) on a plant whose ``M``, ``m`` and
``l`` are drawn within +-30 % of the paper's, while the MPC is designed on the paper's
plant. Each loop runs 2 s (40 calls) at 1 ms, RK4. Drawn from ``default_rng([seed, i])``.

Reported, without a deadline and with ``deadline = dt = 50 ms``: the calls, the calls longer
than 50 ms (the deadline misses), the longest call, its excess over the deadline, the
longest call in CPU (thread) time and the calls over 50 ms of CPU, and the runs that kept
the rod up (``|theta| < pi/2`` throughout).

Run: ``python benchmarks/bench_deadline.py [n]`` (default 30).
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import simulate  # noqa: E402
from controllers import MPC, MPCSettings  # noqa: E402
from plant import PAPER, CartPole, Loop  # noqa: E402
from timing import Timed  # noqa: E402

NOMINAL = CartPole(PAPER)
LOW = np.array([-1.0, -2.0, -1.2, -3.0])


def hard_starts(n, seed=0):
    """``n`` pairs ``(plant, s0)``: perturbed plants and far-off initial states.

    Parameters
    ----------
    n : int
    seed : int
    """
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        s0 = rng.uniform(LOW, -LOW)
        f = rng.uniform(0.7, 1.3, size=3)
        plant = NOMINAL.with_params(M=PAPER.M * f[0], m=PAPER.m * f[1], l=PAPER.l * f[2])
        out.append((plant, s0))
    return out


def stress(deadline, n, t_final=2.0, seed=0):
    """Wall-clock and CPU times (s) of every call, and the runs that kept the rod up.

    Parameters
    ----------
    deadline : float or None
    n : int
    t_final : float
    seed : int
    """
    timed = Timed(MPC(NOMINAL, settings=MPCSettings(deadline=deadline)))
    up = 0
    for plant, s0 in hard_starts(n, seed):
        tr = simulate(plant, timed, s0, t_final, integrator="rk4",
                      loop=Loop(theta_limit=math.pi / 2))
        up += int(tr.completed)
    return np.array(timed.wall), np.array(timed.cpu), up


def main(n=30):
    """Print the table.

    Parameters
    ----------
    n : int
    """
    limit = 0.05
    print(f"{n} hard starts, 2 s each, default SQP MPC (dt = 50 ms)")
    print(f"{'deadline':>10} {'calls':>6} {'> 50 ms':>8} {'longest':>9} {'excess':>9} "
          f"{'cpu max':>9} {'cpu > 50':>8} {'up':>4} {'wall':>7}")
    for deadline in (None, limit):
        t0 = time.perf_counter()
        st, cpu, up = stress(deadline, n)
        wall = time.perf_counter() - t0
        print(f"{'none' if deadline is None else f'{deadline * 1e3:g} ms':>10} {st.size:>6} "
              f"{int(np.sum(st > limit)):>8} {st.max() * 1e3:>7.1f}ms "
              f"{(st.max() - limit) * 1e3:>7.1f}ms {cpu.max() * 1e3:>7.1f}ms "
              f"{int(np.sum(cpu > limit)):>8} {up:>4} {wall:>6.1f}s")
    print(f"load average: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall-clock "
          "times stretch under load; CPU time is the solver's own work)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
