"""``cartpole identify``: fit the plant's parameters to a logged run and write a plant file."""
from __future__ import annotations

from pathlib import Path

from reports.cli import UsageError, check_figure_path, check_output_path


def add_parser(sub) -> None:
    """Register ``cartpole identify``."""
    from analysis.identification.fit import FITTABLE
    from analysis.identification.logfile import LOG_COLUMNS, OPTIONAL_COLUMNS

    p = sub.add_parser(
        "identify", help="fit the plant's parameters to a logged run; write a plant file",
        description="Grey-box identification on the plant's own model: the log is cut into "
                    "short segments, each simulated from its own fitted initial state with "
                    "the logged force, and the parameters are fitted to the measured cart "
                    "position and rod angle (no velocities needed). Prints the estimates "
                    "with standard errors and 95 % intervals, writes the identified plant "
                    "as TOML (--out, for --params of the other commands) and optionally a "
                    "figure of the measured against the fitted trajectories. The log is a "
                    f"CSV with the header {','.join(LOG_COLUMNS)} in SI units (s, m, rad "
                    "with 0 upright, N applied from that row until the next); optional "
                    f"columns {', '.join(OPTIONAL_COLUMNS)} only seed the velocities; other "
                    "columns are ignored. A parameter the log cannot identify, or residuals "
                    "far above the log's noise, are printed as warnings; the exit code is 1 "
                    "when the fit does not converge.")
    p.add_argument("log", type=Path, metavar="LOG.csv", help="the logged run (CSV, see above)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.toml",
                   help="write the identified plant here (TOML, read by --params)")
    p.add_argument("--fit", nargs="+", default=["M", "m", "l", "mu", "b"], choices=FITTABLE,
                   metavar="PARAM",
                   help=f"parameters to fit, from {' '.join(FITTABLE)} (default: M m l mu b)")
    p.add_argument("--known", type=Path, default=None, metavar="FILE.toml",
                   help="a plant file with the values of what is not fitted (g, J, friction "
                        "model, force limit) and the starting values of what is (default: "
                        "the paper's plant)")
    p.add_argument("--friction", choices=("paper", "coulomb", "none"), default=None,
                   help="friction model to fit (default: that of --known, else the paper's "
                        "dead zone)")
    p.add_argument("--segment", type=float, default=0.5, metavar="S",
                   help="length of the shooting segments in s (default: %(default)s)")
    p.add_argument("--name", default=None,
                   help="name of the identified plant (default: the stem of --out)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="write the measured and fitted trajectories to FILE (.png/.pdf/.svg)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    import warnings

    from analysis.identification.fit import IdentifiabilityWarning, ModelFitWarning, identify
    from analysis.identification.logfile import read_log
    from analysis.common.tables import format_table
    from plant import PlantParams

    if args.out.suffix.lower() != ".toml":
        raise UsageError(f"--out must end in .toml; got {args.out}")
    check_output_path("--out", args.out)
    check_figure_path("--plot", args.plot)
    if len(set(args.fit)) != len(args.fit):
        raise UsageError(f"--fit names a parameter twice: {' '.join(args.fit)}")
    if not args.log.is_file():
        raise UsageError(f"LOG.csv {args.log}: no such file")
    known = PlantParams.from_toml(args.known) if args.known is not None else None
    log = read_log(args.log)
    name = args.name if args.name is not None else args.out.stem
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        warnings.simplefilter("always", ModelFitWarning)
        ident = identify(log["t"], log["x"], log["theta"], log["u"], fit=args.fit,
                         known=known, friction=args.friction, segment=args.segment,
                         x_dot=log.get("x_dot"), theta_dot=log.get("theta_dot"), name=name)
    rows = [(n, f"{e:.6g}", f"{s:.3g}", f"[{lo:.6g}, {hi:.6g}]")
            for n, e, s, lo, hi in ident.table()]
    n = len(ident.t)
    print(f"{args.log}: {n} samples over {ident.t[-1] - ident.t[0]:.6g} s, "
          f"{len(ident.segment_starts) - 1} segments; friction '{ident.params.friction}'")
    print(format_table(rows, ("parameter", "estimate", "std error", "95 % interval"),
                       left={0}))
    print(f"residual RMS: x {ident.residual_rms['x']:.3g} m, theta "
          f"{ident.residual_rms['theta']:.3g} rad (the log's noise: "
          f"{ident.noise_rms['x']:.3g} m, {ident.noise_rms['theta']:.3g} rad); {ident.message}")
    for w in caught:
        if issubclass(w.category, (IdentifiabilityWarning, ModelFitWarning)):
            print(f"warning: {w.message}")
    print(f"wrote {ident.params.to_toml(args.out)}")
    if args.plot is not None:
        from reports.figures.plots import save_figure
        from reports.figures.identification import identification_figure

        save_figure(identification_figure(ident), args.plot)
        print(f"wrote {args.plot}")
    return 0 if ident.success else 1
