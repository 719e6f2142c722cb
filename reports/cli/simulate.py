"""``cartpole simulate``: one controller, one rollout, from the command line."""
from __future__ import annotations

from pathlib import Path

from plant import Loop

from analysis.simulation.harness import simulate
from analysis.evaluation.metrics import compute_metrics
from controllers.pid import PAPER_GAIN_SETS

from reports.cli import (UsageError, add_plant_options, add_rollout_options, check_figure_path,
               check_output_path, plant_from_args, steps_note)

CONTROLLERS = ("pid", "lqr", "mpc", "swingup")
MPC_SOLVERS = ("sqp", "ipopt", "rti")


def add_parser(sub) -> None:
    """Register ``cartpole simulate``."""
    p = sub.add_parser(
        "simulate", help="simulate one controller (PID, LQR, MPC, swing-up) and plot or save it",
        description="Simulate one controller on the nonlinear plant and print its metrics; "
                    "optionally write a plot and/or the trajectory as .npz. The PID acts on "
                    "the rod angle in the paper's sign convention (error = theta, so "
                    "stabilising gains are negative); LQR and MPC are designed on the plant's "
                    "linearisation / its own CasADi model; swingup pumps energy from hanging "
                    "(--theta0 3.14159) and hands over to an LQR near upright.")
    p.add_argument("--controller", choices=CONTROLLERS, default="pid",
                   help="which controller (default: %(default)s)")
    p.add_argument("--gains", nargs=3, type=float, metavar=("KP", "KI", "KD"),
                   default=PAPER_GAIN_SETS["RMSE"],
                   help="PID gains (default: the paper's RMSE-optimised gains)")
    p.add_argument("--filter", type=float, default=None, metavar="N",
                   help="PID derivative filter coefficient N in rad/s (default: none, as the "
                        "paper)")
    p.add_argument("--friction-compensation", action="store_true",
                   help="pid/lqr: invert the plant's dry friction (the law plans the net "
                        "force); MPC and swing-up always do")
    p.add_argument("--horizon", type=int, default=20, metavar="N",
                   help="mpc: prediction horizon in steps (default: %(default)s)")
    p.add_argument("--mpc-dt", type=float, default=0.05, metavar="S",
                   help="mpc: sample time in s, a whole multiple of --dt (default: "
                        "%(default)s)")
    p.add_argument("--x-max", type=float, default=None, metavar="M",
                   help="mpc: track limit |x| <= M as a state constraint (default: none)")
    p.add_argument("--solver", choices=MPC_SOLVERS, default="sqp",
                   help="mpc: sqp (SQP with qrqp, default), ipopt (reference) or rti "
                        "(real-time iteration)")
    p.add_argument("--codegen", action="store_true",
                   help="mpc: generate and compile C code for the solver (needs a C "
                        "compiler; cached between runs)")
    add_rollout_options(p)
    p.add_argument("--x0", type=float, default=0.0, metavar="M",
                   help="initial cart position in m (default: 0)")
    add_plant_options(p)
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="write the response (angle, cart position, force) to FILE (.png/.pdf)")
    p.add_argument("--npz", type=Path, default=None, metavar="FILE",
                   help="write the trajectory to FILE (.npz)")
    p.add_argument("--gif", type=Path, default=None, metavar="FILE",
                   help="write an animation of the run to FILE (.gif, 20 frames per "
                        "simulated second; see cartpole animate)")
    p.set_defaults(func=_main)


def _build(args, plant):
    """The controller the options describe, and a label for the output."""
    from controllers import LQR, MPC, PID, SwingUp

    kind = args.controller
    mpc_only = [opt for opt, on in (("--x-max", args.x_max is not None),
                                    ("--codegen", args.codegen)) if on]
    if kind != "mpc" and mpc_only:
        raise UsageError(f"{', '.join(mpc_only)} {'applies' if len(mpc_only) == 1 else 'apply'}"
                         " to --controller mpc only")
    if kind != "pid" and args.filter is not None:
        raise UsageError("--filter applies to --controller pid only")
    if kind == "pid":
        comp = plant.params if args.friction_compensation else None
        ctrl = PID(*args.gains, dt=args.dt, derivative_filter=args.filter,
                   friction_compensation=comp)
        return ctrl, f"PID {tuple(args.gains)}" + (" + friction compensation" if comp else "")
    if kind == "lqr":
        ctrl = LQR(plant, friction_compensation=args.friction_compensation)
        return ctrl, "LQR" + (" + friction compensation" if args.friction_compensation else "")
    if kind == "mpc":
        ctrl = MPC(plant, horizon=args.horizon, dt=args.mpc_dt, x_max=args.x_max,
                   solver=args.solver, codegen=args.codegen)
        track = "" if args.x_max is None else f", |x| <= {args.x_max:g} m"
        return ctrl, (f"MPC ({args.solver}, N = {args.horizon} x {args.mpc_dt:g} s{track}"
                      f"{', codegen' if args.codegen else ''})")
    return SwingUp(plant), "SwingUp (energy pumping, then LQR)"


def _main(args) -> int:
    plant = plant_from_args(args)
    params = plant.params
    check_figure_path("--plot", args.plot)
    check_output_path("--npz", args.npz)
    if args.gif is not None and args.gif.suffix.lower() != ".gif":
        raise UsageError(f"--gif must end in .gif; got {args.gif}")
    check_output_path("--gif", args.gif)
    ctrl, label = _build(args, plant)
    note = steps_note(args.t_final, args.dt)
    if note:
        print(note)
    traj = simulate(plant, ctrl, [args.x0, 0.0, args.theta0, 0.0], args.t_final, dt=args.dt,
                    integrator=args.integrator, loop=Loop(theta_limit=args.theta_limit))
    m = compute_metrics(traj)
    print(f"plant {params.name}, integrator {args.integrator}, {label}, "
          f"theta0 {args.theta0:.4f} rad: {traj.message}")
    for key, val in m.as_dict().items():
        print(f"  {key:22s} {val}")
    if "solve_time" in traj.info:
        import numpy as np

        st = np.asarray(traj.info["solve_time"])
        print(f"  {'mpc solve time':22s} median {np.median(st) * 1e3:.3f} ms, "
              f"max {st.max() * 1e3:.3f} ms")
    if args.plot is not None:
        from reports.figures.plots import response_figure, save_figure
        save_figure(response_figure(traj, title=label), args.plot)
        print(f"wrote {args.plot}")
    if args.npz is not None:
        traj.to_npz(args.npz)
        print(f"wrote {args.npz}")
    if args.gif is not None:
        from reports.animation import animate
        res = animate({label: traj}, args.gif, plant=plant)
        print(f"wrote {args.gif} ({res.frames} frames, {res.bytes / 1024:.0f} kB)")
    return 0 if traj.completed else 1
