"""``cartpole margins``: the stability-margin table and figures for chosen controllers."""
from __future__ import annotations

import re
from pathlib import Path

from controllers.pid import PAPER_GAIN_SETS

from reports.cli import add_plant_options, check_output_path, plant_from_args


def add_parser(sub) -> None:
    """Register ``cartpole margins``."""
    p = sub.add_parser(
        "margins", help="stability margins of PID/LQR/LQG loops on the linearised plant",
        description="Linearise the plant about upright (dry friction left out, viscous "
                    "friction kept), break the loop at the plant input and print gain margins "
                    "(lower and upper), phase and delay margins, Ms, Mt, disk margins, the "
                    "Nyquist count against the open- and closed-loop poles, and a verdict. "
                    "Without --pid or --lqr the paper's five PID gain sets and the default "
                    "LQR are analysed. With --out, figures are written as PNG files.")
    p.add_argument("--pid", nargs=3, type=float, action="append", metavar=("KP", "KI", "KD"),
                   help="a PID on the rod angle in the paper's convention (error = theta, so "
                        "stabilising gains are negative); repeat the option to compare several")
    p.add_argument("--filter", type=float, default=None, metavar="N",
                   help="derivative filter coefficient N in rad/s for every --pid, "
                        "D(s) = Kd N s / (s + N) (default: ideal derivative, as the paper)")
    p.add_argument("--lqr", action="store_true",
                   help="also analyse the LQR with its default weights (Bryson's rule on the "
                        "plant's scales)")
    p.add_argument("--lqr-dt", type=float, default=None, metavar="S",
                   help="design the LQR in discrete time with this sample time in s and "
                        "analyse the discrete loop (default: continuous; implies --lqr)")
    p.add_argument("--integral", action="store_true",
                   help="give the LQR integral action on the cart position (implies --lqr)")
    p.add_argument("--lqg", action="store_true",
                   help="also analyse the LQG from the encoders (x and theta): the discrete "
                        "LQR and a Kalman filter at the sample time of --lqr-dt (default "
                        "0.01 s), the loop broken at the plant input, beside the continuous "
                        "and the discrete LQR so that the margins LQG gives up show")
    add_plant_options(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write the figures (Bode, Nyquist, root locus per controller; "
                        "pole-zero map, |S| and |T|, PID stability region) as PNG into DIR")
    p.set_defaults(func=_main)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_")[:80]


def _main(args) -> int:
    from analysis.linear.stability import margins, margins_table
    from controllers import LQR, PID
    from reports.figures.plots import save_figure
    from reports.figures.margins import (
        bode_figure,
        nyquist_figure,
        pole_zero_figure,
        root_locus_figure,
        sensitivity_figure,
        stability_region_figure,
    )

    check_output_path("--out", args.out, directory=True)
    plant = plant_from_args(args)
    controllers = []
    with_lqr = args.lqr or args.lqr_dt is not None or args.integral
    gain_sets = [tuple(g) for g in args.pid] if args.pid else []
    if not gain_sets and not with_lqr and not args.lqg:
        gain_sets = list(PAPER_GAIN_SETS.values())
        with_lqr = True
    gain_sets = [tuple(float(v) for v in g) for g in gain_sets]
    for g in gain_sets:
        controllers.append((f"pid_{g[0]:g}_{g[1]:g}_{g[2]:g}",
                            PID(*g, derivative_filter=args.filter)))
    if with_lqr:
        lqr = LQR(plant, dt=args.lqr_dt, integral_action=args.integral)
        controllers.append(("lqr" + ("" if args.lqr_dt is None else f"_dt{args.lqr_dt:g}")
                            + ("_integral" if args.integral else ""), lqr))
    if args.lqg:
        from controllers import LQG

        dt = 0.01 if args.lqr_dt is None else args.lqr_dt
        if not with_lqr:
            controllers.append(("lqr", LQR(plant)))
        if not with_lqr or args.lqr_dt is None or args.integral:
            controllers.append((f"lqr_dt{dt:g}", LQR(plant, dt=dt)))
        controllers.append((f"lqg_dt{dt:g}", LQG(plant, dt=dt)))
    results = [(name, ctrl, margins(plant, ctrl)) for name, ctrl in controllers]
    print(f"plant {plant.params.name}: linearised about upright, friction "
          f"'{plant.params.friction}' left out of the linear model (viscous b = "
          f"{plant.params.b:g} kept)\n")
    for _, _, mr in results:
        print(mr)
        print()
    print(margins_table([mr for _, _, mr in results]))
    if args.out is not None:
        out = args.out
        written = []
        for name, ctrl, mr in results:
            stem = _slug(name)
            written.append(save_figure(bode_figure(mr), out / f"{stem}_bode.png"))
            written.append(save_figure(nyquist_figure(mr), out / f"{stem}_nyquist.png"))
            written.append(save_figure(root_locus_figure(plant, ctrl),
                                       out / f"{stem}_rlocus.png"))
        mrs = [mr for _, _, mr in results]
        written.append(save_figure(pole_zero_figure(mrs), out / "pole_zero.png"))
        written.append(save_figure(sensitivity_figure(mrs), out / "sensitivity.png"))
        if gain_sets:                   # the PIDs built above from these gains
            ki_values = sorted({g[1] for g in gain_sets}, reverse=True)
            sets = {f"#{i + 1}": g for i, g in enumerate(gain_sets)}
            written.append(save_figure(
                stability_region_figure(plant, ki_values, gain_sets=sets,
                                        derivative_filter=args.filter),
                out / "stability_region.png"))
        print(f"\nwrote {len(written)} figures to {out}")
    return 0
