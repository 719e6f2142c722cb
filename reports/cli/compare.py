"""``cartpole compare``: every controller on every scenario, as a metrics table."""
from __future__ import annotations

from pathlib import Path

from reports.cli import (UsageError, add_controller_options, add_mechanism_option,
                         add_params_option, add_quiet_option, add_scenario_option,
                         add_workers_option, check_output_path, controllers_from_args,
                         executor_from_args, mechanism_scenarios, params_from_args,
                         scenarios_on_params, workers_from_args)


def add_parser(sub) -> None:
    """Register ``cartpole compare``."""
    p = sub.add_parser(
        "compare", help="run the controllers over the scenario suite and print the metrics",
        description="Run every controller on every scenario (the standard suite by default) "
                    "and print one row per pair: success (balanced, |theta| < 0.01 rad over "
                    "the last second, on the track, no divergence) and why not, the paper's "
                    "RMSE, 2 %% settling time, peak force, largest |x| and final cart speed. "
                    "A controller that cannot do a scenario runs and fails with its reason; a run "
                    "that cannot be made (a refused design, a rate or a measurement the "
                    "controller cannot work with) is N/A with a one-line reason, neither "
                    "success nor failure. Nothing is skipped.")
    add_scenario_option(p)
    add_params_option(p)
    add_mechanism_option(p)
    add_controller_options(p, "all standard ones and the installed plugins (on a --plant, "
                              "without PID-best, whose gains are tuned on the paper's "
                              "cart-pole)")
    p.add_argument("--only", nargs="+", default=None, metavar="SCENARIO",
                   help="run only the scenarios with these names (e.g. --only paper "
                        "'3 m track')")
    p.add_argument("--csv", type=Path, default=None, metavar="FILE",
                   help="also write every column of every row to FILE (.csv, atomically)")
    p.add_argument("--all-columns", action="store_true",
                   help="print every metric (MAE, overshoot, RMS force, energy, final |x|, "
                        "solver statistics), not only the headline columns")
    add_workers_option(p)
    add_quiet_option(p)
    p.set_defaults(func=_main)


def load_suite(path):
    """The scenarios at ``path`` (default: the shipped suite)."""
    from analysis.scenarios.scenario import load_scenarios
    from analysis import SUITE_DIR

    return load_scenarios(SUITE_DIR if path is None else path)


def _main(args) -> int:
    from analysis.experiments.compare import COLUMNS, HEADLINE, compare
    from analysis.experiments.lineup import only_on, resolve_controllers
    from plant import PAPER, CartPole

    if args.csv is not None and args.csv.suffix.lower() != ".csv":
        raise UsageError(f"--csv must end in .csv; got {args.csv}")
    check_output_path("--csv", args.csv)             # before the work, not after it
    workers = workers_from_args(args)
    choice = controllers_from_args(args)
    if args.plant is not None:
        scenarios = mechanism_scenarios(args)
        params = None
    else:
        params = params_from_args(args)
        scenarios = scenarios_on_params(args, load_suite(args.scenarios))
    if args.only:
        names = {s.name for s in scenarios}
        missing = [n for n in args.only if n not in names]
        if missing:
            raise UsageError(f"--only: no scenario named {missing[0]!r}; have "
                             f"{', '.join(repr(s.name) for s in scenarios)}")
        scenarios = tuple(s for s in scenarios if s.name in args.only)
    if args.plant is not None:
        factories = resolve_controllers(choice, None, best_pid=False)
    else:
        factories = resolve_controllers(choice, CartPole(PAPER if params is None else params))
    with executor_from_args(workers) as executor:
        cmp = compare(factories, scenarios, progress=not args.quiet, executor=executor,
                      only=only_on(factories))
    print(cmp.table(columns=COLUMNS if args.all_columns else HEADLINE))
    counted = cmp.counted()
    n_ok = sum(r.success for r in counted)
    na = sum(not r.applicable for r in cmp.rows)
    repeats = cmp.repeated_scenarios()
    print(f"{n_ok} of {len(counted)} runs succeed"
          + (f"; {na} cannot be made (N/A)" if na else "")
          + ("; counted once: " + ", ".join(f"{b} (repeats {a})" for b, a in repeats.items())
             if repeats else ""))
    if args.csv is not None:
        print(f"wrote {cmp.to_csv(args.csv)}")
    return 0

