"""``cartpole simulate``: one controller, one rollout, from the command line."""
from __future__ import annotations

from pathlib import Path

from analysis.harness import simulate
from analysis.metrics import compute_metrics
from controllers.pid import PAPER_GAIN_SETS

from . import (add_plant_options, add_rollout_options, check_figure_path, check_output_path,
               plant_from_args, steps_note)


def add_parser(sub) -> None:
    """Register ``cartpole simulate``."""
    p = sub.add_parser(
        "simulate", help="simulate one PID rollout and plot or save it",
        description="Simulate the PID on the rod angle (the paper's sign convention: error = "
                    "theta, so stabilising gains are negative) and print its metrics; "
                    "optionally write a plot and/or the trajectory as .npz.")
    p.add_argument("--gains", nargs=3, type=float, metavar=("KP", "KI", "KD"),
                   default=PAPER_GAIN_SETS["RMSE"],
                   help="PID gains (default: the paper's RMSE-optimised gains)")
    add_rollout_options(p)
    p.add_argument("--x0", type=float, default=0.0, metavar="M",
                   help="initial cart position in m (default: 0)")
    add_plant_options(p)
    p.add_argument("--filter", type=float, default=None, metavar="N",
                   help="derivative filter coefficient N in rad/s (default: none, as the paper)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="write the response (angle, cart position, force) to FILE (.png/.pdf)")
    p.add_argument("--npz", type=Path, default=None, metavar="FILE",
                   help="write the trajectory to FILE (.npz)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from controllers import PID

    plant = plant_from_args(args)
    params = plant.params
    check_figure_path("--plot", args.plot)
    check_output_path("--npz", args.npz)
    pid = PID(*args.gains, dt=args.dt, derivative_filter=args.filter)
    note = steps_note(args.t_final, args.dt)
    if note:
        print(note)
    traj = simulate(plant, pid, [args.x0, 0.0, args.theta0, 0.0], args.t_final, dt=args.dt,
                    integrator=args.integrator, theta_limit=args.theta_limit)
    m = compute_metrics(traj)
    print(f"plant {params.name}, integrator {args.integrator}, gains {tuple(args.gains)}, "
          f"theta0 {args.theta0:.4f} rad: {traj.message}")
    for key, val in m.as_dict().items():
        print(f"  {key:22s} {val}")
    if args.plot is not None:
        from reports.figures import response_figure, save_figure
        save_figure(response_figure(traj, title=f"PID {tuple(args.gains)}"), args.plot)
        print(f"wrote {args.plot}")
    if args.npz is not None:
        traj.to_npz(args.npz)
        print(f"wrote {args.npz}")
    return 0 if traj.success else 1
