"""Mechanisms from their Lagrangian: the compiled rollout against the hand-written kernel,
numba against CasADi's C code, and the cost of deriving and compiling a mechanism.

Prints, for a 15 s rollout at dt = 1 ms with RK4 and a constant small input (medians of
repeated runs in this one process, as ratios):

* the derived cart-pole's generated-numba rollout over the hand-written kernel's
  (:data:`plant.dynamics.step_kernel` in a numba loop) on the same run (target <= 1.3);
* the double pendulum's over the derived cart-pole's (target <= 2);
* the same rollouts as CasADi-generated C (the step ``mapaccum``-ed over the run, compiled
  with gcc into the shared cache), over the numba ones, where gcc exists;
* derivation plus compilation of each library mechanism in a fresh process with empty
  caches (first time, target <= 10 s) and again with the caches filled, wall and CPU time
  (the rollouts are timed in CPU time of this process, see :func:`interleaved_times`).

Run: ``python benchmarks/bench_mechanisms.py [--repeat 15] [--no-cold]``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from plant import PlantParams  # noqa: E402
from plant.dynamics import INTEGRATOR_CODES, step_kernel  # noqa: E402
from plant.mechanisms import cart_pole, double_cart_pole  # noqa: E402

T_FINAL, DT = 15.0, 1e-3
N = int(round(T_FINAL / DT))


@numba.njit(cache=True, nogil=True)
def hand_rollout(S, U, p, friction, integrator, dt):
    """The hand-written cart-pole kernel stepped over a run (the reference)."""
    ax = ath = 0.0
    for k in range(U.shape[0]):
        x, xd, th, thd, ax, ath = step_kernel(S[k, 0], S[k, 1], S[k, 2], S[k, 3], ax, ath,
                                              U[k], p, friction, integrator, dt)
        S[k + 1, 0] = x
        S[k + 1, 1] = xd
        S[k + 1, 2] = th
        S[k + 1, 3] = thd
    return U.shape[0]


def interleaved_times(fns, repeat):
    """Per round, each of ``fns`` timed once, in turn; returns an array (repeat, len(fns))
    of seconds of this process's CPU time (``time.process_time``: on a machine shared with
    other work a rollout preempted mid-run is not charged for the wait, which wall time
    would charge the longer rollouts more often)."""
    for fn in fns:
        fn()                                # compile / warm
    times = np.empty((repeat, len(fns)))
    for r in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.process_time()
            fn()
            times[r, i] = time.process_time() - t0
    return times


def ratio(times, i, j):
    """Median over rounds of the time of ``i`` over that of ``j`` in the same round."""
    return float(np.median(times[:, i] / times[:, j]))


def c_rollout(mech):
    """A callable running the CasADi step as generated C over the whole run, or None."""
    import casadi as ca

    from plant import _codegen

    if shutil.which(os.environ.get("CC", "gcc")) is None:
        return None
    step = mech.casadi_step("rk4", DT)
    roll = step.mapaccum("roll", N)
    key = _codegen.problem_key(roll.serialize(), "bench-mechanism-rollout")

    def generate(path):
        folder, name = os.path.split(path)
        gen = ca.CodeGenerator(name)
        gen.add(roll)
        gen.generate(os.path.join(folder, ""))

    lib, _ = _codegen.build(f"bench_{mech.name}_rollout", key, generate)
    f = ca.external("roll", str(lib))
    s0 = mech.target + 0.05
    u = np.full((1, N), 0.01)
    return lambda: f(s0, u)


def cold_start(factory: str, caches: Path) -> tuple[float, float]:
    """``(wall, cpu)`` seconds to import the package, derive and compile ``factory()`` and
    take one step and one derivative, in a new process."""
    code = ("import time; t0, c0 = time.perf_counter(), time.process_time(); "
            "import plant.mechanisms as pm; "
            f"m = pm.{factory}(); m.rollout(m.target, [0.0], 1e-3); m.derivative(m.target, 0.0); "
            "print(time.perf_counter() - t0, time.process_time() - c0)")
    env = dict(os.environ, CARTPOLE_CACHE_DIR=str(caches / "cartpole"),
               NUMBA_CACHE_DIR=str(caches / "numba"))
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True)
    wall, cpu = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="timed rounds of the rollouts")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the derivation and compilation timings in fresh processes")
    args = ap.parse_args(argv)

    hand = PlantParams(M=5.0, m=5.0, l=1.0, J=0.0, g=9.8, friction="none")
    derived, double = cart_pole(), double_cart_pole()
    u = np.full(N, 0.01)
    S_hand = np.zeros((N + 1, 4))
    S_hand[0] = [0.0, 0.0, 0.05, 0.0]
    p_hand = hand.kernel_args()
    hand_run = lambda: hand_rollout(S_hand, u, p_hand, hand.friction_code,  # noqa: E731
                                    INTEGRATOR_CODES["rk4"], DT)

    def numba_run(mech):
        mod = mech.kernels("rk4")
        S = np.zeros((N + 1, mech.n_states))
        S[0] = mech.target + 0.05 * (np.arange(mech.n_states) % 2 == 0)
        p = mech.params.vector()
        return lambda: mod.rollout(S, u, p, DT)

    runs = [hand_run, numba_run(derived), numba_run(double)]
    names = ["hand-written cart-pole kernel", "derived cart-pole (numba)",
             "derived double pendulum (numba)"]
    c_runs = [c_rollout(derived), c_rollout(double)]
    if all(run is not None for run in c_runs):
        runs += c_runs
        names += ["derived cart-pole (generated C)", "derived double pendulum (generated C)"]
    times = interleaved_times(runs, args.repeat)
    S_chk = derived.rollout([0.0, 0.0, 0.05, 0.0], u, DT)
    print(f"15 s at 1 ms, RK4 ({N} steps); {args.repeat} rounds, each rollout once per round; "
          "medians of CPU time:")
    for i, name in enumerate(names):
        print(f"  {name:40s} {np.median(times[:, i]) * 1e3:8.2f} ms")
    print(f"  derived cart-pole / hand-written kernel     {ratio(times, 1, 0):5.2f}  "
          "(target <= 1.3)")
    print(f"  double pendulum / derived cart-pole         {ratio(times, 2, 1):5.2f}  "
          "(target <= 2)")
    if len(runs) == 5:
        print(f"  generated C / numba: cart-pole {ratio(times, 3, 1):5.2f}, double pendulum "
              f"{ratio(times, 4, 2):5.2f}")
    else:
        print("  generated C: skipped (no C compiler on PATH)")
    print(f"  same run, largest state difference derived vs hand-written: "
          f"{np.max(np.abs(S_chk - S_hand)):.2e}")
    if args.no_cold:
        return
    print("derivation and compilation, in a new process (first: empty caches):")
    for name in ("cart_pole", "double_cart_pole", "furuta", "acrobot"):
        with tempfile.TemporaryDirectory(prefix="bench-mech-") as tmp:
            first = cold_start(name, Path(tmp))
            again = cold_start(name, Path(tmp))
        print(f"  {name:17s} first {first[0]:6.2f} s (CPU {first[1]:5.2f} s)   cached "
              f"{again[0]:6.2f} s (CPU {again[1]:5.2f} s)  (target <= 10 s)")


if __name__ == "__main__":
    main()
