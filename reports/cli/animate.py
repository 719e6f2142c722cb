"""``cartpole animate``: standard controllers on one scenario, as a GIF (or MP4) side by side."""
from __future__ import annotations

import math

import time
from dataclasses import replace
from pathlib import Path

from analysis.experiments.lineup import standard_names

from reports.cli import UsageError, add_scenario_option, check_output_path, lineup_names


def add_parser(sub) -> None:
    """Register ``cartpole animate``."""
    p = sub.add_parser(
        "animate", help="animate controllers on one scenario (GIF, or MP4 with ffmpeg)",
        description="Run standard controllers on one scenario of the suite and write an "
                    "animation: one panel per controller side by side on one time base, each "
                    "with the cart, the rod, the track limits, the force as an arrow and a "
                    "time stamp. A GIF needs nothing else (Pillow); .mp4 needs ffmpeg on the "
                    "PATH. The file is written atomically.")
    p.add_argument("--scenario", required=True, metavar="NAME",
                   help="the scenario's name in the suite (e.g. swing-up, paper, '3 m track')")
    add_scenario_option(p)
    p.add_argument("--controllers", nargs="+", required=True, metavar="NAME",
                   help="standard controllers by their line-up names, one panel each ("
                        + ", ".join(standard_names()) + "; any case)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the animation (.gif, or .mp4 with ffmpeg)")
    p.add_argument("--fps", type=float, default=20.0, metavar="N",
                   help="frames per second of playback, 0.1 to 100; GIF frame times are "
                        "whole centiseconds, so 10, 20, 25 or 50 keep time (default: "
                        "%(default)s)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated seconds per second of playback; 0.5 is slow motion "
                        "(default: %(default)s)")
    p.add_argument("--t-final", type=float, default=None, metavar="S",
                   help="cut the scenario to S seconds (default: its own duration)")
    p.add_argument("--width", type=int, default=320, metavar="PX",
                   help="width of one panel in pixels, 64 to 2048 (default: %(default)s)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from analysis.experiments.lineup import standard_controllers
    from plant import PAPER, CartPole
    from reports.animation import FORMATS, MAX_FPS, MAX_FRAMES, MIN_FPS, animate

    from reports.cli.compare import load_suite

    out = args.out
    if out.suffix.lower() not in FORMATS:
        raise UsageError(f"--out must end in {' or '.join(FORMATS)}; got {out}")
    if out.suffix.lower() == ".mp4":
        import shutil

        if shutil.which("ffmpeg") is None:
            raise UsageError("--out: writing .mp4 needs ffmpeg on the PATH; use a .gif")
    check_output_path("--out", out)
    if not MIN_FPS <= args.fps <= MAX_FPS:
        raise UsageError(f"--fps must be in [{MIN_FPS:g}, {MAX_FPS:g}]; got {args.fps:g}")
    if not 0 < args.speed <= 1e6:
        raise UsageError(f"--speed must be > 0; got {args.speed:g}")
    if not 64 <= args.width <= 2048:
        raise UsageError(f"--width must be in 64..2048; got {args.width}")
    names = lineup_names("--controllers", args.controllers)
    suite = {s.name: s for s in load_suite(args.scenarios)}
    if args.scenario not in suite:
        raise UsageError(f"--scenario: no scenario named {args.scenario!r}; have "
                         f"{', '.join(repr(n) for n in suite)}")
    scenario = suite[args.scenario]
    if args.t_final is not None:
        if not args.t_final > 0:
            raise UsageError(f"--t-final must be > 0; got {args.t_final:g}")
        frames = args.t_final * args.fps / args.speed
        if not frames <= MAX_FRAMES:
            raise UsageError(f"--t-final {args.t_final:g} s is {frames:.4g} frames at --fps "
                             f"{args.fps:g} and --speed {args.speed:g}, more than "
                             f"{MAX_FRAMES}; shorten it or raise --speed")
        scenario = replace(scenario, t_final=args.t_final)
    factories = standard_controllers(CartPole(PAPER), names=names)
    runs = {}
    cdt = scenario.controller_dt
    for name, factory in factories.items():
        try:
            design = scenario.controller_plant()
            ctrl = factory(design) if cdt is None else factory(design, dt=cdt)
            traj = scenario.simulate(ctrl)
        except (ValueError, TypeError, ArithmeticError, RuntimeError) as exc:
            print(f"{name}: not animated ({type(exc).__name__}: {exc})")
            continue
        runs[name] = traj
        print(f"{name}: {traj.message}")
    if not runs:
        raise UsageError("no controller could be run on this scenario")
    start = time.perf_counter()
    res = animate(runs, out, fps=args.fps, speed=args.speed, plant=scenario.plant(),
                  track=scenario.track if math.isfinite(scenario.track) else None,
                  panel_size=(args.width, None))
    print(f"wrote {res.path} ({res.frames} frames of {res.width}x{res.height}, "
          f"{res.bytes / 1024:.0f} kB, {time.perf_counter() - start:.1f} s)")
    return 0
