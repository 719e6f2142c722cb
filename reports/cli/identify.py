"""``cartpole identify``: fit the plant's parameters to logged runs, write a plant file, and
check the model on held-out runs."""
from __future__ import annotations

import math
from pathlib import Path

from reports.cli import UsageError, check_figure_path, check_output_path


def add_parser(sub) -> None:
    """Register ``cartpole identify``."""
    from analysis.identification.fit import FITTABLE
    from analysis.identification.logfile import LOG_COLUMNS, OPTIONAL_COLUMNS

    p = sub.add_parser(
        "identify", help="fit the plant's parameters to logged runs; write a plant file",
        description="Grey-box identification on the plant's own model: each log is cut into "
                    "short segments, each simulated from its own fitted initial state with "
                    "the logged force, and the parameters (shared by every log given) are "
                    "fitted to the measured cart position and rod angle (no velocities "
                    "needed). Prints the estimates with standard errors and 95 % intervals, "
                    "writes the identified plant as TOML (--out, for --params of the other "
                    "commands) and optionally a figure of the measured against the fitted "
                    "trajectories. --validate checks the identified model on held-out logs: "
                    "the parameters fixed, only each segment's initial state fitted; it "
                    "prints the residual, its ratio to the log's noise and the normalised fit "
                    "in percent per channel. A log is a "
                    f"CSV with the header {','.join(LOG_COLUMNS)} in SI units (s, m, rad "
                    "with 0 upright, N applied from that row until the next), or with a "
                    "column voltage (V, a DC motor: F = k_v V - k_e x_dot) or command "
                    "(normalised, saturated to [-1, 1]: F = k_v sat(c) - k_e x_dot) in place "
                    "of u, the actuator recorded in the plant file (fit k_v, k_e with --fit, "
                    "or give them in --known); optional "
                    f"columns {', '.join(OPTIONAL_COLUMNS)} only seed the velocities; other "
                    "columns are ignored. A parameter the log cannot identify, or residuals "
                    "far above the log's noise, are printed as warnings; the exit code is 1 "
                    "when the fit does not converge.")
    p.add_argument("log", type=Path, nargs="+", metavar="LOG.csv",
                   help="the logged runs (CSV, see above); several are fitted together")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.toml",
                   help="write the identified plant here (TOML, read by --params)")
    p.add_argument("--fit", nargs="+", default=["M", "m", "l", "mu", "b"], choices=FITTABLE,
                   metavar="PARAM",
                   help=f"parameters to fit, from {' '.join(FITTABLE)} (default: M m l mu b)")
    p.add_argument("--known", type=Path, default=None, metavar="FILE.toml",
                   help="a plant file with the values of what is not fitted (g, J, friction "
                        "model, force limit) and the starting values of what is (default: "
                        "the paper's plant)")
    from plant.params import FRICTION_MODELS

    p.add_argument("--friction", choices=(*FRICTION_MODELS, "best"), default=None,
                   help="friction model to fit (default: that of --known, else the paper's "
                        "dead zone); best fits each model (and the asymmetric variants), "
                        "prints their residuals and keeps the one the information "
                        "criterion (BIC) names")
    p.add_argument("--segment", type=float, default=0.5, metavar="S",
                   help="length of the shooting segments in s (default: %(default)s)")
    p.add_argument("--theta-offset", default="0", metavar="RAD",
                   help="the logged angle at which the rod stands upright, in rad or as pi, "
                        "2pi, -pi (default: 0); pi for a log whose rod hangs at 0, 2pi for "
                        "one that hangs at pi and balances at 2 pi")
    p.add_argument("--theta-sign", type=int, choices=(1, -1), default=1,
                   help="-1 for a log whose angle grows the other way (default: 1)")
    p.add_argument("--name", default=None,
                   help="name of the identified plant (default: the stem of --out)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="write the measured and fitted trajectories to FILE (.png/.pdf/.svg)")
    p.add_argument("--validate", type=Path, nargs="+", default=None, metavar="HELD.csv",
                   help="held-out logs to check the identified model on (not fitted)")
    p.add_argument("--validate-plot", type=Path, default=None, metavar="FILE",
                   help="write the held-out logs against the model's prediction to FILE "
                        "(.png/.pdf/.svg; needs --validate)")
    p.set_defaults(func=_main)


def _angle(text: str) -> float:
    """``--theta-offset``: a number of radians, or a multiple of pi written ``pi``, ``2pi``,
    ``-pi``, ``0.5pi``."""
    s = text.strip().replace(" ", "").replace("*", "")
    try:
        if s.endswith("pi"):
            k = s[:-2]
            return (float(k) if k not in ("", "+", "-") else float(k + "1")) * math.pi
        return float(s)
    except ValueError:
        raise UsageError(f"--theta-offset must be a number of radians or a multiple of pi "
                         f"(pi, 2pi, -pi); got {text!r}") from None


def _read(paths, option):
    from analysis.identification.logfile import read_log

    logs = []
    for path in paths:
        if not path.is_file():
            raise UsageError(f"{option} {path}: no such file")
        logs.append(read_log(path))
    return logs


def _actuator(logs, option) -> str:
    """The actuator every log names by its column (u, voltage or command), one for all."""
    from analysis.identification.logfile import actuator_of

    kinds = {actuator_of(log) for log in logs}
    if len(kinds) > 1:
        raise UsageError(f"{option}: the logs mix actuator columns ({', '.join(sorted(kinds))}); "
                         "fit logs of one actuator together")
    return kinds.pop()


def _columns(logs) -> dict:
    """The log arguments of ``identify`` and ``validate``: one run as arrays, several as
    lists; the actuator's column (u, voltage or command) as ``u``."""
    from analysis.identification.logfile import ACTUATOR_COLUMNS

    def drive(log):
        return next(log[c] for c in ACTUATOR_COLUMNS if c in log)

    cols = {c: [drive(log) if c == "u" else log.get(c) for log in logs]
            for c in ("t", "x", "theta", "u", "x_dot", "theta_dot")}
    if len(logs) == 1:
        return {c: v[0] for c, v in cols.items()}
    for c in ("x_dot", "theta_dot"):
        if all(v is None for v in cols[c]):
            cols[c] = None
    return cols


def _main(args) -> int:
    import warnings

    from analysis.common.tables import format_table
    from analysis.identification.fit import (IdentifiabilityWarning, IdentificationSettings,
                                             ModelFitWarning)
    from analysis.identification.grey_box import identify, validate
    from analysis.identification.logfile import LogConventionWarning
    from plant import PlantParams

    if args.out.suffix.lower() != ".toml":
        raise UsageError(f"--out must end in .toml; got {args.out}")
    check_output_path("--out", args.out)
    check_figure_path("--plot", args.plot)
    check_figure_path("--validate-plot", args.validate_plot)
    if args.validate_plot is not None and args.validate is None:
        raise UsageError("--validate-plot needs --validate HELD.csv")
    if len(set(args.fit)) != len(args.fit):
        raise UsageError(f"--fit names a parameter twice: {' '.join(args.fit)}")
    logs = _read(args.log, "LOG.csv")
    held = _read(args.validate, "--validate") if args.validate is not None else None
    actuator = _actuator(logs + (held or []), "LOG.csv")
    best = args.friction == "best"
    settings = IdentificationSettings(fit=tuple(args.fit),
                                      friction=None if best else args.friction,
                                      segment=args.segment,
                                      theta_offset=_angle(args.theta_offset),
                                      theta_sign=args.theta_sign, actuator=actuator)
    known = PlantParams.from_toml(args.known) if args.known is not None else None
    name = args.name if args.name is not None else args.out.stem
    kinds = (IdentifiabilityWarning, ModelFitWarning, LogConventionWarning)
    with warnings.catch_warnings(record=True) as caught:
        for kind in kinds:
            warnings.simplefilter("always", kind)
        if best:
            from analysis.identification.friction import compare_friction

            compared = compare_friction(**_columns(logs), known=known, settings=settings,
                                        name=name)
            ident = compared.fits[compared.best]
        else:
            ident = identify(**_columns(logs), known=known, settings=settings, name=name)
    rows = [(n, f"{e:.6g}", f"{s:.3g}", f"[{lo:.6g}, {hi:.6g}]")
            for n, e, s, lo, hi in ident.table()]
    n = len(ident.t)
    what = (f"{args.log[0]}" if len(logs) == 1
            else f"{len(logs)} runs ({', '.join(map(str, args.log))})")
    print(f"{what}: {n} samples, {len(ident.segment_starts) - 1} segments; friction "
          f"'{ident.params.friction}'")
    print(format_table(rows, ("parameter", "estimate", "std error", "95 % interval"),
                       left={0}))
    print(f"residual RMS: x {ident.residual_rms['x']:.3g} m, theta "
          f"{ident.residual_rms['theta']:.3g} rad (the log's noise: "
          f"{ident.noise_rms['x']:.3g} m, {ident.noise_rms['theta']:.3g} rad); {ident.message}")
    if best:
        rows = [(m, f"{sc:.4g}", f"{rx:.3g}", f"{rt:.3g}", "best" if b else "")
                for m, sc, rx, rt, b in compared.table()]
        print("friction models compared (score: mean (residual / noise)^2, 1 = at the noise):")
        print(format_table(rows, ("friction", "score", "residual x m", "residual theta rad",
                                  ""), left={0, 4}))
    for w in caught:
        if issubclass(w.category, kinds):
            print(f"warning: {w.message}")
    print(f"wrote {ident.params.to_toml(args.out)}")
    if args.plot is not None:
        from reports.figures.identification import identification_figure
        from reports.figures.plots import save_figure

        save_figure(identification_figure(ident), args.plot)
        print(f"wrote {args.plot}")
    ok = ident.success
    if held is not None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LogConventionWarning)
            val = validate(ident.params, **_columns(held), settings=settings)
        ratio = val.noise_ratio
        rows = [(ch, unit, f"{val.residual_rms[ch]:.3g}", f"{val.noise_rms[ch]:.3g}",
                 f"{ratio[ch]:.3g}", f"{val.fit_percent[ch]:.2f}")
                for ch, unit in (("x", "m"), ("theta", "rad"))]
        print(f"validation on {', '.join(map(str, args.validate))} (parameters fixed, each "
              f"segment's initial state fitted, {len(val.segment_starts) - 1} segments):")
        print(format_table(rows, ("channel", "unit", "residual RMS", "noise RMS",
                                  "residual/noise", "fit %"), left={0, 1}))
        for w in caught:
            if issubclass(w.category, LogConventionWarning):
                print(f"warning: {w.message}")
        if args.validate_plot is not None:
            from reports.figures.identification import validation_figure
            from reports.figures.plots import save_figure

            save_figure(validation_figure(val), args.validate_plot)
            print(f"wrote {args.validate_plot}")
        ok = ok and val.success
    return 0 if ok else 1
