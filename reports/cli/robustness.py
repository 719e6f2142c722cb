"""``cartpole robustness``: Monte Carlo over sampled plants, optionally regions of attraction."""
from __future__ import annotations

from pathlib import Path

from analysis.experiments.lineup import STUDY_NAMES, standard_names

from reports.cli import (UsageError, add_plant_options, add_quiet_option, add_workers_option,
                         executor_from_args, lineup_names, plant_from_args,
                         workers_from_args)

#: Samples when --samples is not given (the MPC's rollouts run through the generic harness,
#: the costliest of the line-up, its solver compiled; the others' run in the fused kernel;
#: docs/results.md has the measured wall time of 100): the smaller number when a costly
#: controller (a factory's ``run_cost`` above 1) is chosen.
DEFAULT_SAMPLES = 200
MPC_SAMPLES = 100
#: Most points per axis of --roa-grid (its square is the number of rollouts).
MAX_ROA_GRID = 1000
#: The worst samples printed per controller.
WORST = 3


def add_parser(sub) -> None:
    """Register ``cartpole robustness``."""
    p = sub.add_parser(
        "robustness", help="Monte Carlo success rates over sampled plants; regions of "
                           "attraction",
        description="Sample plants around the nominal one (M, m, l, mu, b each scaled by a "
                    "factor drawn uniformly from 1 +/- SPREAD), design every controller on "
                    "the nominal plant, run each sample 15 s from theta = pi/4 and print, per "
                    "controller, the success rate with its Wilson 95 % interval, the median "
                    "RMSE and the median max |x|, the failures by cause, the worst samples and "
                    "the wall time with the time per sample. Success: no divergence, "
                    "|theta| < 0.01 rad over the last second and the cart within the track "
                    "throughout. With "
                    "--out, figures (success rates, metric box plots, and with --roa the "
                    "regions of attraction) are written as PNG files.")
    p.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                   help="controllers to study, by their line-up names ("
                        f"{', '.join(standard_names())}; "
                        f"any case; default: {', '.join(STUDY_NAMES)}). Each is designed on "
                        "the nominal plant; one with a compiled law runs in the fused kernel, "
                        "the others (the MPCs) through the generic harness in worker processes "
                        "(or on the --workers cluster), its solver's functions compiled to C "
                        "(see --no-codegen); the wall time of 100 samples of the MPC, "
                        "measured, is in docs/results.md")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help=f"sampled plants, at most 10^6 (default: {DEFAULT_SAMPLES}, or "
                        f"{MPC_SAMPLES} when mpc is among the controllers); sample i is the "
                        "same plant whatever N")
    p.add_argument("--no-codegen", action="store_true",
                   help="run the MPC's CasADi functions in CasADi's interpreter instead of "
                        "compiling them to C (the same rows, slower: python "
                        "benchmarks/bench_robustness.py --only-mpc --mpc-interpreted "
                        "measures by how much; the C code is "
                        "compiled once, about a minute, into a cache that later runs load)")
    p.add_argument("--spread", type=float, default=0.2, metavar="S",
                   help="relative spread of the parameters, 0.2 = +/-20 %% (default: "
                        "%(default)s)")
    p.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                   help="uniform on 1 +/- S, or normal with std S truncated to physical values "
                        "(default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed; sample i is drawn from (S, i) alone (default: %(default)s)")
    p.add_argument("--track", type=float, default=None, metavar="M",
                   help="track half-length in m of the success test (default: 5)")
    p.add_argument("--roa", action="store_true",
                   help="also map each controller's region of attraction over theta0 in "
                        "[-1.2, 1.2] rad and theta_dot0 in [-3, 3] rad/s (controllers "
                        "without a compiled law run each cell through the generic harness, "
                        "one rollout of theirs per cell: the MPCs' cost most)")
    p.add_argument("--roa-grid", type=int, default=41, metavar="K",
                   help="points per axis of the region-of-attraction grid, 2 to "
                        f"{MAX_ROA_GRID} (default: %(default)s)")
    add_workers_option(p, dask=True)
    add_plant_options(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write the figures as PNG into DIR")
    add_quiet_option(p)
    p.set_defaults(func=_main)


def _main(args) -> int:
    import numpy as np

    from analysis.experiments.lineup import standard_controllers
    from analysis.robustness.sampled import MAX_SAMPLES, SamplingSettings, monte_carlo
    from analysis.robustness.attraction import AttractionSettings, region_of_attraction
    from analysis.robustness.study import with_codegen
    from analysis.common.tables import format_table
    from analysis.evaluation.verdict import describe
    from reports.figures.plots import save_figure
    from reports.figures.robustness import (
        MONTE_CARLO_HEADER,
        metric_boxplot_figure,
        monte_carlo_rows,
        roa_figure,
        success_rate_figure,
    )

    picked = lineup_names("--controllers", args.controllers or STUDY_NAMES)
    controllers = {}
    for name, fac in standard_controllers(None, names=picked).items():
        controllers[name] = _with_codegen(name, fac, not args.no_codegen, with_codegen)
    samples = args.samples
    if samples is None:
        costly = any(getattr(f, "run_cost", 1.0) > 1.0 for f in controllers.values())
        samples = MPC_SAMPLES if costly else DEFAULT_SAMPLES
    if not 1 <= samples <= MAX_SAMPLES:
        raise UsageError(f"--samples must be in 1..{MAX_SAMPLES}, got {samples}")
    if args.roa and not 2 <= args.roa_grid <= MAX_ROA_GRID:
        raise UsageError(f"--roa-grid must be in 2..{MAX_ROA_GRID}, got {args.roa_grid}")
    workers = workers_from_args(args, dask=True)
    plant = plant_from_args(args)
    chosen = list(controllers)
    with executor_from_args(workers) as executor:
        mc = monte_carlo(controllers, plant, samples,
                         sampling=SamplingSettings(spread=args.spread, seed=args.seed,
                                                   distribution=args.distribution),
                         track=args.track, executor=executor, progress=not args.quiet)
        print(f"plant {plant.params.name}: {samples} samples, {args.distribution} spread "
              f"{args.spread:g}, seed {args.seed}; success = "
              f"{describe(track=mc.settings.track)}\n")
        print(format_table(monte_carlo_rows(mc), MONTE_CARLO_HEADER, left={0}))
        print("\nfailures by cause (a sample may have several):")
        for name, r in mc.results.items():
            causes = ", ".join(f"{k} {v}" for k, v in
                               r.failure_reasons(mc.settings.track).items())
            print(f"  {name:20s} {causes}")
        print("\nworst samples (failed first, then by max |theta| over the last second; "
              "rerun one with analysis.robustness.sampled.rerun_sample):")
        for name, r in mc.results.items():
            for j, i in enumerate(r.worst(WORST)):
                print(f"  {name if j == 0 else '':20s} {_sample_line(mc, r, i)}")
        print("\nwall time (design on the nominal plant included):")
        for name, r in mc.results.items():
            print(f"  {name:20s} {_timing_line(r)}")
        if mc.message:
            print(f"\nincomplete: {mc.message}")
        roas = {}
        if args.roa:
            th = np.linspace(-1.2, 1.2, args.roa_grid)
            thd = np.linspace(-3.0, 3.0, args.roa_grid)
            for name in chosen:
                roas[name] = region_of_attraction(
                    controllers[name], plant, th, thd, executor=executor,
                    progress=not args.quiet, name=name,
                    settings=AttractionSettings(track=mc.settings.track))
            print("\nregion of attraction (theta0 x theta_dot0 grid "
                  f"{args.roa_grid} x {args.roa_grid}):")
            for name, r in roas.items():
                print(f"  {name:20s} area {r.area:.4g} rad^2/s ({100 * r.fraction:.1f} % of "
                      "the cells)" + (f"; {r.message}" if r.message else ""))
    if args.out is not None:
        written = [save_figure(success_rate_figure(mc), args.out / "success_rate.png"),
                   save_figure(metric_boxplot_figure(mc), args.out / "metrics_boxplot.png")]
        if roas:
            written.append(save_figure(roa_figure(roas), args.out / "roa.png"))
        print(f"\nwrote {len(written)} figures to {args.out}")
    return 0 if mc.complete else 1


def _with_codegen(name, factory, codegen, with_codegen):
    """``factory`` with its MPC solver's functions compiled to C where asked and a C compiler
    exists (:func:`analysis.robustness.study.with_codegen`: the same rows as the interpreted
    solver; tests/test_robustness_mpc.py checks them against ``simulate``), or interpreted
    with ``--no-codegen``; a factory that builds no MPC is returned as it is."""
    from dataclasses import replace

    from controllers.factories import lineup_mpc
    from controllers.mpc.controller import MPCSettings

    if getattr(factory, "design", None) is not lineup_mpc:
        return factory
    settings = factory.options.get("settings") or MPCSettings()
    if not codegen:
        return factory.with_options(settings=replace(settings, codegen=False))
    out = with_codegen(factory)
    if not out.options["settings"].codegen:
        print(f"note: no C compiler found: the {name}'s solver runs in CasADi's interpreter "
              "(the same rows, slower)")
    return out


def _sample_line(mc, r, i) -> str:
    """``#i ok|failed: max |theta| over the last second, max |x|; the plant's factors`` of
    one sample."""
    tail, x = r.metrics["tail_max_abs_theta"][i], r.metrics["max_abs_x"][i]
    verdict = "ok" if r.success[i] else "failed"
    f = mc.samples[i].factors
    plant = ", ".join(f"{k} {100 * (f[k] - 1):+.0f} %" for k in ("M", "m", "l", "mu", "b"))
    return f"#{i} {verdict}: tail |theta| {tail:.3g} rad, max |x| {x:.3g} m ({plant})"


def _timing_line(r) -> str:
    """Wall time, per-sample time and rate, the path and the workers of one controller."""
    where = ("fused kernel in this process" if r.fused else
             f"generic harness on {r.workers} worker{'s' if r.workers != 1 else ''}")
    rate = 1.0 / r.seconds_per_sample if r.seconds_per_sample > 0 else float("inf")
    return (f"{r.n} samples in {r.wall_time:.2f} s ({1e3 * r.seconds_per_sample:.1f} ms per "
            f"sample, {rate:.3g} samples/s; {where})")
