"""``cartpole simulate``: one controller, one rollout, from the command line."""
from __future__ import annotations

from pathlib import Path

from plant import Loop

from analysis.simulation.harness import simulate
from analysis.evaluation.metrics import compute_metrics
from reports.cli import (UsageError, add_plant_options, add_rollout_options, check_figure_path,
               check_output_path, plant_from_args, steps_note)

MPC_SOLVERS = ("sqp", "ipopt", "rti")


def add_parser(sub) -> None:
    """Register ``cartpole simulate``."""
    from analysis.experiments.lineup import standard_names

    p = sub.add_parser(
        "simulate", help="simulate one controller of the line-up (PID, LQR, MPC, swing-up, "
                         "...) and plot or save it",
        description="Simulate one controller of the standard line-up on the nonlinear plant "
                    "and print its metrics; optionally write a plot and/or the trajectory as "
                    ".npz. The PIDs act on the rod angle in the paper's sign convention "
                    "(error = theta, so stabilising gains are negative) and run every plant "
                    "step; LQR and MPC are designed on the plant's linearisation / its own "
                    "CasADi model; SwingUp pumps energy from hanging (--theta0 3.14159) and "
                    "hands over to an LQR near upright.")
    p.add_argument("--controller", default="PID-RMSE", metavar="NAME",
                   help="which controller, by its line-up name (" + ", ".join(standard_names())
                        + "; any case; default: %(default)s)")
    p.add_argument("--gains", nargs=3, type=float, metavar=("KP", "KI", "KD"), default=None,
                   help="a PID's gains in place of its own (default: the named PID's, the "
                        "paper's RMSE-optimised gains for PID-RMSE)")
    p.add_argument("--filter", type=float, default=None, metavar="N",
                   help="PID derivative filter coefficient N in rad/s (default: none, as the "
                        "paper)")
    p.add_argument("--friction-compensation", action="store_true",
                   help="PID/LQR: invert the plant's dry friction (the law plans the net "
                        "force); MPC and swing-up always do")
    p.add_argument("--horizon", type=int, default=None, metavar="N",
                   help="MPC: prediction horizon in steps (default: the named MPC's)")
    p.add_argument("--mpc-dt", type=float, default=None, metavar="S",
                   help="MPC: sample time in s, a whole multiple of --dt (default: the named "
                        "MPC's own)")
    p.add_argument("--x-max", type=float, default=None, metavar="M",
                   help="MPC: track limit |x| <= M as a state constraint (default: the named "
                        "MPC's)")
    p.add_argument("--solver", choices=MPC_SOLVERS, default=None,
                   help="MPC: sqp (SQP with qrqp), ipopt (reference) or rti (real-time "
                        "iteration); default: the named MPC's")
    p.add_argument("--codegen", action="store_true",
                   help="MPC: generate and compile C code for the solver (needs a C "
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
    from dataclasses import replace

    from analysis.experiments.lineup import standard_controllers
    from controllers.factories import fixed_pid, lineup_mpc
    from controllers.lqr import LQR
    from controllers.mpc.controller import MPCSettings

    from reports.cli import lineup_names

    name = lineup_names("--controller", [args.controller])[0]
    factory = standard_controllers(plant, names=[name])[name]
    design = getattr(factory, "design", None)
    kind = "pid" if design is fixed_pid else "lqr" if design is LQR else \
        "mpc" if design is lineup_mpc else "other"
    given = {"--gains": args.gains is not None, "--filter": args.filter is not None,
             "--friction-compensation": args.friction_compensation,
             "--horizon": args.horizon is not None, "--mpc-dt": args.mpc_dt is not None,
             "--x-max": args.x_max is not None, "--solver": args.solver is not None,
             "--codegen": args.codegen}
    applies = {"--gains": ("pid",), "--filter": ("pid",),
               "--friction-compensation": ("pid", "lqr"), "--horizon": ("mpc",),
               "--mpc-dt": ("mpc",), "--x-max": ("mpc",), "--solver": ("mpc",),
               "--codegen": ("mpc",)}
    words = {("pid",): "the PIDs", ("pid", "lqr"): "the PIDs and the LQRs",
             ("mpc",): "the MPCs"}
    for opt, on in given.items():
        if on and kind not in applies[opt]:
            raise UsageError(f"{opt} applies to {words[applies[opt]]} of the line-up only, "
                             f"not to --controller {name}")
    if kind == "pid":
        from controllers import PID

        gains = tuple(args.gains) if args.gains is not None else factory.options["gains"]
        comp = plant.params if args.friction_compensation else None
        ctrl = PID(*gains, dt=args.dt, derivative_filter=args.filter,
                   friction_compensation=comp)
        return ctrl, f"{name} {gains}" + (" + friction compensation" if comp else "")
    if kind == "lqr" and args.friction_compensation:
        factory = factory.with_options(friction_compensation=True)
        return factory(plant), f"{name} + friction compensation"
    if kind == "mpc":
        opts = {}
        settings = factory.options.get("settings") or MPCSettings()
        if args.solver is not None or args.codegen:
            settings = replace(settings, solver=args.solver or settings.solver,
                               codegen=args.codegen or (settings.codegen
                                                        and args.solver != "ipopt"))
        opts["settings"] = settings
        if args.horizon is not None:
            opts["horizon"] = args.horizon
        if args.x_max is not None:
            opts["x_max"] = args.x_max
        ctrl = factory.with_options(**opts)(plant, dt=args.mpc_dt)
        track = "" if ctrl.x_max is None else f", |x| <= {ctrl.x_max:g} m"
        return ctrl, (f"{name} ({ctrl.solver}, N = {ctrl.horizon} x {ctrl.dt:g} s{track}"
                      f"{', codegen' if ctrl.codegen else ''})")
    return factory(plant), name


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
