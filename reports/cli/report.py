"""``cartpole report``: the whole comparison as one printable PDF."""
from __future__ import annotations

from pathlib import Path

from reports.cli import (UsageError, add_controller_options, add_mechanism_option,
                         add_params_option, add_quiet_option, add_scenario_option,
                         add_workers_option, check_output_path, controllers_from_args,
                         executor_from_args, mechanism_scenarios, params_from_args,
                         workers_from_args)


def add_parser(sub) -> None:
    """Register ``cartpole report``."""
    from plant.sensors import PRESET_SENSORS

    p = sub.add_parser(
        "report", help="write the comparison report (one PDF)",
        description="Run every controller on every scenario, rerun the paper's reproduction, "
                    "and write one PDF: a main part of at most 12 pages that answers (the "
                    "recommendation and its caveats, the set-up, one results matrix, the "
                    "paper's run, robustness, stability margins, the MPC, the paper's "
                    "reproduction, limitations), then an appendix (design data, each "
                    "scenario once with its metrics, Bode and Nyquist plots, the Routh "
                    "region, the robustness study in detail, the paper's figures 2-7, the "
                    "findings). Every page has one size; the PDF has an outline and a "
                    "contents page whose entries link. Written atomically: an interrupted "
                    "run leaves no partial file. Prints the wall time per section.")
    add_scenario_option(p)
    add_params_option(p)
    add_mechanism_option(p)
    p.add_argument("--out", type=Path, default=Path("comparison.pdf"), metavar="FILE",
                   help="the PDF to write (default: %(default)s in the current folder)")
    p.add_argument("--appendix", type=Path, default=None, metavar="FILE",
                   help="write the appendix to this PDF of its own instead of after the "
                        "main part in --out")
    p.add_argument("--quick", action="store_true",
                   help="a fast check: only the scenarios 'paper', '3 m track' and "
                        "'swing-up' (or the first three of --scenarios), each cut to 5 s; "
                        "only PID, PID-RMSE, LQR, LQR-fc, MPC-track and SwingUp; a small "
                        "robustness study; no live re-tuning, so no paper-vs-ours gains "
                        "table and no PID-best; no Bode/Nyquist figures (the margin table "
                        "stays); a coarser Routh grid")
    add_controller_options(p, "all standard ones, or the quick set with --quick, and the "
                              "installed plugins")
    p.add_argument("--robustness-samples", type=int, default=None, metavar="N",
                   help="sampled plants (and about as many region-of-attraction cells) for "
                        "a controller of yours without a compiled law, which runs through "
                        "the generic, slower path (default: 16; 0 leaves it out of the "
                        "robustness pages); one with a compiled law runs the full study")
    p.add_argument("--preview", type=Path, default=None, metavar="FILE.png",
                   help="also render the first scenario page to FILE.png (a small preview)")
    p.add_argument("--log", type=Path, default=None, metavar="LOG.csv",
                   help="a rig run's log (cartpole rig run --log): the appendix opens with "
                        "the page 'Measured run on the rig', the log beside simulate of the "
                        "--params plant (the identified rig, required) with --log-controller, "
                        "as 'cartpole rig check' draws it")
    p.add_argument("--log-controller", default=None, metavar="NAME",
                   help="the controller the rig ran for --log (a line-up name)")
    p.add_argument("--log-sensor", choices=sorted(PRESET_SENSORS), default="encoders",
                   help="what the rig measured for --log (default: %(default)s)")
    p.add_argument("--no-cache", action="store_true",
                   help="rerun the best-PID search and the paper's optimisations instead of "
                        "reading them from the result cache (kept in $CARTPOLE_CACHE_DIR/"
                        "results, default ~/.cache/cartpole-control/results, keyed by the "
                        "inputs, the code and the package version), and store nothing; "
                        "without it, a page whose numbers came from the cache says so")
    add_workers_option(p)
    add_quiet_option(p)
    p.set_defaults(func=_main)


def _main(args) -> int:
    from reports.pages.comparison import BuildSettings, build_report, timing_table

    if args.out.suffix.lower() != ".pdf":
        raise UsageError(f"--out must end in .pdf; got {args.out}")
    if args.preview is not None and args.preview.suffix.lower() != ".png":
        raise UsageError(f"--preview must end in .png; got {args.preview}")
    check_output_path("--out", args.out)             # before the work, not after it
    check_output_path("--preview", args.preview)
    if args.appendix is not None:
        if args.appendix.suffix.lower() != ".pdf":
            raise UsageError(f"--appendix must end in .pdf; got {args.appendix}")
        if args.appendix.resolve() == args.out.resolve():
            raise UsageError("--appendix must differ from --out")
        check_output_path("--appendix", args.appendix)
    if args.plant is not None:
        return _mechanism_main(args)
    measured = _measured_from_args(args)             # a bad log: before the work
    from reports.cli.compare import load_suite

    params_from_args(args)                           # a bad plant file: before the work
    choice = controllers_from_args(args, quick=args.quick)
    if args.robustness_samples is not None and args.robustness_samples < 0:
        raise UsageError(f"--robustness-samples must be >= 0; got {args.robustness_samples}")
    workers = workers_from_args(args)
    scenarios = load_suite(args.scenarios)
    with executor_from_args(workers) as executor:
        res = build_report(args.out, scenarios=scenarios, quick=args.quick,
                           controllers=choice, progress=not args.quiet,
                           params=args.params,
                           robustness_samples=args.robustness_samples,
                           appendix=args.appendix, measured=measured,
                           settings=BuildSettings(executor=executor, cache=not args.no_cache,
                                                  render_workers=workers,
                                                  preview=args.preview))
    print(timing_table(res))
    print(f"wrote {res.path} ({len(res.pages)} pages; main part {res.main_pages})")
    if args.appendix is not None:
        print(f"wrote {args.appendix}")
    if res.preview is not None:
        print(f"wrote {res.preview}")
    return 0


def _measured_from_args(args):
    """The rig run of ``--log`` beside simulate of the ``--params`` plant
    (:func:`reports.pages.measured.measured_run`), or ``None`` without ``--log``."""
    if args.log is None:
        if args.log_controller is not None:
            raise UsageError("--log-controller names the controller of a --log run; give "
                             "--log LOG.csv")
        return None
    if args.params is None:
        raise UsageError("--log needs --params FILE.toml: the identified plant the logged "
                         "run is simulated on")
    if args.log_controller is None:
        raise UsageError("--log needs --log-controller NAME: the controller the rig ran")
    from reports.cli.rig import measured_from_args

    return measured_from_args(args.log, args.params, args.log_controller, args.log_sensor,
                              log_option="--log")[1]


def _mechanism_main(args) -> int:
    """``cartpole report --plant NAME``: the pages that apply to a mechanism
    (:func:`reports.pages.mechanism.build_mechanism_report`)."""
    from reports.pages.comparison import timing_table
    from reports.pages.mechanism import build_mechanism_report

    for option, value in (("--appendix", args.appendix), ("--preview", args.preview),
                          ("--robustness-samples", args.robustness_samples),
                          ("--log", args.log), ("--log-controller", args.log_controller)):
        if value is not None:
            raise UsageError(f"{option} is a page of the cart-pole report; it does not apply "
                             f"with --plant")
    scenarios = mechanism_scenarios(args)
    choice = controllers_from_args(args, quick=args.quick)
    workers = workers_from_args(args)
    with executor_from_args(workers) as executor:
        res = build_mechanism_report(args.out, args.plant, scenarios=scenarios,
                                     quick=args.quick, controllers=choice,
                                     progress=not args.quiet, executor=executor)
    print(timing_table(res))
    print(f"wrote {res.path} ({len(res.pages)} pages)")
    return 0
