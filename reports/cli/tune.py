"""``cartpole tune``: tune the PID's gains by optimisation from the command line."""
from __future__ import annotations

import json
from pathlib import Path

from plant.storage import atomic_write_bytes
from analysis.tuning.tune import LOCAL_METHODS, METHODS, SearchSettings, tune_pid
from analysis.tuning.objective import (OBJECTIVES, PAPER_INITIAL_GAINS, ROBUST_MODES, margins_ms,
                                       response)
from analysis.scenarios.scenario import VARIABLE_PARAMS, scenario_grid
from controllers import PID

from reports.cli import (add_plant_options, add_quiet_option, add_rollout_options,
                         check_figure_path, check_output_path, plant_from_args, steps_note)


def add_parser(sub) -> None:
    """Register ``cartpole tune``."""
    p = sub.add_parser(
        "tune", help="tune the PID gains by optimisation (the paper's eq. 32 by default)",
        description="Minimise a rollout objective over the PID gains (Kp, Ki, Kd). The "
                    "defaults are the paper's optimisation: RMSE of theta over 15 s from "
                    "theta0 = pi/4 plus 1e-4 (|Kp| + |Ki| + |Kd|), BFGS from (-300, 0, -100). "
                    "Prints a table of gains, objective, evaluations and time.")
    g = p.add_argument_group("problem")
    add_plant_options(g)
    g.add_argument("--objective", choices=OBJECTIVES, default="rmse",
                   help="error measure of theta: rmse/mae (the paper's), ise, iae or itae "
                        "(default: %(default)s)")
    g.add_argument("--gain-weight", type=float, default=1e-4, metavar="W",
                   help="weight of |Kp| + |Ki| + |Kd| (default: %(default)s, the paper's)")
    g.add_argument("--effort-weight", type=float, default=0.0, metavar="W",
                   help="weight per newton of the RMS force (default: 0)")
    g.add_argument("--cart-weight", type=float, default=0.0, metavar="W",
                   help="weight per metre of the largest cart excursion |x| (default: 0)")
    g.add_argument("--filter", type=float, default=None, metavar="N",
                   help="derivative filter coefficient N in rad/s of the tuned PID, used in "
                        "the rollouts and for Ms (default: none, as the paper)")
    g.add_argument("--ms-max", type=float, default=None, metavar="MS",
                   help="penalise a maximum sensitivity Ms above MS, computed on the "
                        "linearised loop of the tuned PID (default: no Ms term)")
    g.add_argument("--ms-weight", type=float, default=1.0, metavar="W",
                   help="weight of the Ms excess max(0, Ms - MS) (default: %(default)s)")
    add_rollout_options(g, "simulated time per rollout")
    o = p.add_argument_group("optimiser")
    o.add_argument("--method", default="BFGS", choices=METHODS,
                   help="optimiser (default: %(default)s, the paper's)")
    o.add_argument("--local-method", default="BFGS", choices=LOCAL_METHODS,
                   help="local method of a multi-start search (default: %(default)s)")
    o.add_argument("--initial-gains", nargs=3, type=float, action="append",
                   metavar=("KP", "KI", "KD"),
                   help="starting gains; repeat for several multi-start starts (default: "
                        "-300 0 -100, the paper's)")
    o.add_argument("--bounds", nargs=6, type=float, default=None,
                   metavar=("KP_LO", "KP_HI", "KI_LO", "KI_HI", "KD_LO", "KD_HI"),
                   help="gain bounds for L-BFGS-B, Nelder-Mead, Powell, multi-start and "
                        "differential evolution (default: the stabilising box)")
    o.add_argument("--n-starts", type=int, default=None, metavar="K",
                   help="multi-start: number of starts, the --initial-gains filled up by a "
                        "Latin-hypercube sample of the bounds (default: the starts given, or "
                        "8 for one)")
    o.add_argument("--popsize", type=int, default=15, metavar="P",
                   help="differential evolution: population multiplier (default: %(default)s)")
    o.add_argument("--maxiter", type=int, default=1000, metavar="G",
                   help="differential evolution: maximum generations (default: %(default)s)")
    o.add_argument("--tol", type=float, default=0.01, metavar="T",
                   help="differential evolution: relative tolerance (default: %(default)s)")
    o.add_argument("--no-polish", action="store_true",
                   help="differential evolution: skip the final L-BFGS-B polish")
    o.add_argument("--refine", choices=("auto", "nelder-mead", "none"), default="auto",
                   help="BFGS/L-BFGS-B: a Nelder-Mead pass from their end point, kept when "
                        "lower; 'auto' refines the non-smooth measures (mae, iae, itae), "
                        "'none' is the paper's exact procedure (default: %(default)s)")
    o.add_argument("--seed", type=int, default=None,
                   help="seed of the random parts (multi-start sample, differential evolution)")
    s = p.add_argument_group("robust tuning (mean or worst case over scenarios)")
    s.add_argument("--scenario-theta0", type=float, nargs="+", default=None, metavar="RAD",
                   help="initial angles of the scenarios (default: only --theta0)")
    s.add_argument("--vary", nargs="+", default=(), metavar="PARAM",
                   choices=VARIABLE_PARAMS,
                   help="plant parameters varied by +-spread, e.g. --vary m M l mu")
    s.add_argument("--spread", type=float, default=0.2, metavar="F",
                   help="relative parameter variation (default: %(default)s, i.e. +-20 %%)")
    s.add_argument("--corners", action="store_true",
                   help="every corner of the parameter box, not one parameter at a time")
    s.add_argument("--scenarios", type=Path, default=None, metavar="FILE",
                   help="scenario TOML file or folder (analysis.scenarios.scenario: [[scenario]] "
                        "tables with name, s0 = [x, x_dot, theta, theta_dot] or theta0, and "
                        "plant parameters such as m = 6.0; robust tuning reads s0 and the "
                        "plant parameters); replaces the options above")
    s.add_argument("--robust", choices=ROBUST_MODES, default="mean",
                   help="aggregate the scenarios by their mean or worst case "
                        "(default: %(default)s)")
    out = p.add_argument_group("output")
    out.add_argument("--json", type=Path, default=None, metavar="FILE",
                     help="write the result (gains, objective, counts, settings) as JSON")
    out.add_argument("--plot", type=Path, default=None, metavar="FILE",
                     help="write the tuned response (angle, cart position, force) to FILE "
                          "(.png, .pdf or .svg)")
    add_quiet_option(out)
    p.set_defaults(func=_main)


def _read_scenarios(path: Path):
    from analysis.scenarios.scenario import load_scenarios

    return list(load_scenarios(path))


def _main(args) -> int:
    plant = plant_from_args(args)
    params = plant.params
    check_figure_path("--plot", args.plot)
    check_output_path("--json", args.json)
    s0 = (0.0, 0.0, args.theta0, 0.0)
    if args.scenarios is not None:
        scenarios = _read_scenarios(args.scenarios)
    elif args.scenario_theta0 is not None or args.vary:
        angles = args.scenario_theta0 if args.scenario_theta0 is not None else [args.theta0]
        scenarios = scenario_grid(plant, theta0=angles, vary=args.vary, spread=args.spread,
                                  corners=args.corners)
    else:
        scenarios = None
    bounds = None
    if args.bounds is not None:
        b = args.bounds
        bounds = [(b[0], b[1]), (b[2], b[3]), (b[4], b[5])]
    pid = PID(0.0, 0.0, 0.0, dt=args.dt, derivative_filter=args.filter)
    extra = {}
    if args.ms_max is not None:
        extra = dict(ms=margins_ms(plant, pid), ms_max=args.ms_max)
    initial = args.initial_gains if args.initial_gains else [PAPER_INITIAL_GAINS]
    note = steps_note(args.t_final, args.dt)
    if note:
        print(note)
    search = SearchSettings(local_method=args.local_method, n_starts=args.n_starts,
                            popsize=args.popsize, maxiter=args.maxiter, tol=args.tol,
                            polish=not args.no_polish,
                            refine=None if args.refine == "none" else args.refine)
    res = tune_pid(plant, s0=s0, t_final=args.t_final, dt=args.dt, objective=args.objective,
                   gain_weight=args.gain_weight, initial_gains=initial, method=args.method,
                   bounds=bounds, integrator=args.integrator, theta_limit=args.theta_limit,
                   effort_weight=args.effort_weight, cart_weight=args.cart_weight, pid=pid,
                   ms_weight=args.ms_weight, scenarios=scenarios, robust=args.robust,
                   seed=args.seed, search=search, progress=not args.quiet, **extra)
    from analysis.common.tables import format_table

    header = ("method", "objective", "Kp", "Ki", "Kd", "f", "nfev", "nit", "time (s)",
              "success")
    row = (res.method, res.objective, f"{res.gains[0]:.4f}", f"{res.gains[1]:.4f}",
           f"{res.gains[2]:.4f}", f"{res.fun:.6f}", str(res.nfev), str(res.nit),
           f"{res.elapsed:.3f}", str(res.success))
    print(f"plant {params.name}, {len(scenarios) if scenarios else 1} scenario(s)"
          + (f" ({args.robust})" if scenarios else ""))
    print(format_table([row], header))
    print(res.message)
    traj = response(plant, res.gains, s0, args.t_final, args.dt, integrator=args.integrator,
                    pid=pid)
    print(f"tuned response from theta0 = {args.theta0:.4f} rad: final x = "
          f"{traj.s[-1, 0]:.3f} m, final x_dot = {traj.s[-1, 1]:.3f} m/s, final theta = "
          f"{traj.s[-1, 2]:.3g} rad ({traj.message})")
    if args.json is not None:
        doc = res.as_dict()
        doc["settings"] = {
            "plant": params.as_dict(), "s0": list(s0), "t_final": args.t_final, "dt": args.dt,
            "integrator": args.integrator, "gain_weight": args.gain_weight,
            "effort_weight": args.effort_weight, "cart_weight": args.cart_weight,
            "derivative_filter": args.filter, "ms_max": args.ms_max,
            "ms_weight": args.ms_weight, "theta_limit": args.theta_limit,
            "scenarios": [{"name": sc.name, "s0": sc.s0, "params": dict(sc.params)}
                          for sc in (scenarios or ())],
            "robust": args.robust, "seed": args.seed}
        doc["response"] = {"final_x": float(traj.s[-1, 0]), "final_x_dot": float(traj.s[-1, 1]),
                           "final_theta": float(traj.s[-1, 2]), "completed": traj.completed}
        atomic_write_bytes(args.json, (json.dumps(doc, indent=2) + "\n").encode())
        print(f"wrote {args.json}")
    if args.plot is not None:
        from reports.figures.plots import response_figure, save_figure

        title = (f"{res.method} on {res.objective}: (Kp, Ki, Kd) = "
                 f"({res.gains[0]:.2f}, {res.gains[1]:.2f}, {res.gains[2]:.2f}), "
                 f"f = {res.fun:.5f}")
        save_figure(response_figure(traj, title=title), args.plot)
        print(f"wrote {args.plot}")
    return 0
