"""Stability analysis of the paper's PID and an LQR with python-control objects.

Copy this file and edit it. Run ``python margins_example.py [OUTDIR]``; with OUTDIR it also
writes a Bode plot and a Nyquist plot there.
"""
import math
import sys
from pathlib import Path

import control as ct
import numpy as np

from analysis import margins, simulate
from analysis.linear.loops import closed_loop_system, loop_transfer_function
from controllers import LQR, PID
from plant import PAPER, CartPole, cart_tf, discretize, linearize, pendulum_tf
from reports.figures.plots import save_figure
from reports.figures.margins import bode_figure, nyquist_figure

plant = CartPole(PAPER)

# 1. The linear model: a control.StateSpace with named states, and the closed-form TFs.
sys_lin = linearize(plant)                     # x, x_dot, theta, theta_dot; input u
print(sys_lin)
P = pendulum_tf(plant)                         # theta/u = 0.2 / (s^2 - 19.6)
print("theta/u =", P, "\nx/u =", cart_tf(plant))
print("open-loop poles:", np.round(sys_lin.poles(), 4))
print("ZOH model at 10 ms:", discretize(sys_lin, 0.01).A.round(4), sep="\n")

# 2. The paper's PID as a transfer function, and its loop L = -C P.
pid = PID(-308.08, -63.55, -94.96)
L = loop_transfer_function(plant, pid)
print("L(s) =", L)
# python-control's own margins give one gain margin and do not check stability:
print("control.stability_margins:", ct.stability_margins(L)[:2])
# the full suite: both gain margins, PM, delay margin, Ms/Mt, Nyquist count and verdict
print(margins(plant, pid))
print(margins(plant, pid, derivative_filter=100.0))

# 3. The LQR on the same linearisation; its loop is K (sI - A)^-1 B.
lqr = LQR(plant)                               # default Q, R: Bryson's rule
print("K =", lqr.K.round(2), " closed-loop poles:", np.round(lqr.closed_loop_poles, 3))
mr_lqr = margins(plant, lqr)
print(mr_lqr)

# 4. Closed loops as control.StateSpace: the PID's loop leaves the cart's modes at s = 0.
cl_pid = closed_loop_system(plant, PID(-308.08, -63.55, -94.96, derivative_filter=100.0))
cl_lqr = closed_loop_system(plant, lqr)
print("closed-loop poles, PID:", np.round(cl_pid.poles(), 3))
print("closed-loop poles, LQR:", np.round(cl_lqr.poles(), 3))
resp = ct.initial_response(cl_lqr, T=np.linspace(0, 5, 501), X0=[0, 0, 0.1, 0])
print("linear LQR response from 0.1 rad: final x = %.2e m" % resp.outputs[0, -1])

# 5. The nonlinear plant (with the paper's dead zone) from 45 degrees, both controllers.
for name, ctrl in (("PID", pid), ("LQR", lqr)):
    tr = simulate(plant, ctrl, [0, 0, math.pi / 4, 0], 15.0)
    print(f"{name}: final x = {tr.s[-1, 0]:.3f} m, final theta = {tr.s[-1, 2]:.2e} rad")

if len(sys.argv) > 1:
    out = Path(sys.argv[1])
    save_figure(bode_figure(mr_lqr), out / "lqr_bode.png")
    save_figure(nyquist_figure(margins(plant, pid)), out / "pid_nyquist.png")
    print("wrote", out / "lqr_bode.png", "and", out / "pid_nyquist.png")
