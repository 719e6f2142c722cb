"""``cartpole rig``: serve a simulated rig (``rig serve``), run a controller on a rig in
real time (``rig run``), and check a logged run against the model (``rig check``)."""
from __future__ import annotations

import math
from pathlib import Path

from reports.cli import UsageError, add_plant_options, check_output_path, plant_from_args


def _sensor(name):
    from plant.sensors import PRESET_SENSORS

    return PRESET_SENSORS[name]


def add_parser(sub) -> None:
    """Register ``cartpole rig serve``, ``cartpole rig run`` and ``cartpole rig check``."""
    from plant.sensors import PRESET_SENSORS
    from reports.cli import OneLineParser

    p = sub.add_parser(
        "rig", help="serve a simulated rig, run a controller on a rig, check a logged run",
        description="Real-time runs on a rig over the rig protocol (binary records over UDP "
                    "or a serial line, see docs/rig.md): 'serve' runs a plant in real time "
                    "as a simulated rig, 'run' paces a controller of the line-up on a rig "
                    "(simulated or real) and logs every sample for cartpole identify, "
                    "'check' draws such a log beside simulate of the identified plant with "
                    "the same controller.")
    rig = p.add_subparsers(dest="rig_command", metavar="ACTION", parser_class=OneLineParser,
                           help="serve (a simulated rig), run (a controller on a rig) or check (a "
                                "logged run against the model)")
    rig.required = True

    s = rig.add_parser(
        "serve", help="serve a plant as a simulated rig over UDP, in real time",
        description="Run the plant (--params, --preset) in real time and answer the rig "
                    "protocol on a UDP port: each request with the sensor's measurement "
                    "(its quantisation and noise), each command applied from the next 1 ms "
                    "plant step. Serves until Ctrl-C or --duration.")
    add_plant_options(s)
    s.add_argument("--sensor", choices=sorted(PRESET_SENSORS), default="encoders",
                   help="what the rig measures (default: %(default)s, x and theta quantised "
                        "as a Quanser IP02's)")
    s.add_argument("--host", default="127.0.0.1",
                   help="the address to listen on (default: %(default)s)")
    s.add_argument("--port", type=int, default=9000,
                   help="the UDP port, 0 for any free one (default: %(default)s)")
    s.add_argument("--theta0", type=float, default=0.05, metavar="RAD",
                   help="the rod's angle when the rig starts, at rest (default: %(default)s)")
    s.add_argument("--seed", type=int, default=0, help="seed of the sensor's noise")
    s.add_argument("--duration", type=float, default=None, metavar="S",
                   help="serve this long, then stop (default: until Ctrl-C)")
    s.add_argument("--realtime", action="store_true",
                   help="serve at a real-time priority (Linux SCHED_FIFO; needs root or "
                        "CAP_SYS_NICE, else serves at normal priority and says so)")
    s.set_defaults(func=_serve)

    r = rig.add_parser(
        "run", help="run a controller on a rig in real time and log it",
        description="Design the controller on the plant (--params, --preset) at --dt, put "
                    "the line-up's estimator in front when the sensor does not measure what "
                    "it reads, and run it on the rig behind --link for --duration seconds, "
                    "paced on a monotonic clock. The controller computes a force; when the "
                    "plant file's actuator is a voltage or a normalised command, the force is "
                    "sent in those units (back-EMF from the measured cart velocity). "
                    "Safety: commands clipped to --force-limit; "
                    "zero force and stop when |x| passes --track-limit, when no measurement "
                    "comes for --watchdog samples, when a command misses its deadline, or on "
                    "Ctrl-C/SIGTERM. The log (--log) is written however the run ends. Exit "
                    "code 0 when the run lasted its duration, 1 on a safety stop, 130/143 "
                    "on Ctrl-C/SIGTERM.")
    r.add_argument("--controller", required=True, metavar="NAME",
                   help="a controller of the line-up (LQG, LQR, PID, ...), an installed "
                        "plugin, or NAME=module:callable")
    r.add_argument("--link", required=True, metavar="URL",
                   help="udp://HOST:PORT or serial://DEVICE?baud=N")
    r.add_argument("--duration", type=float, required=True, metavar="S",
                   help="how long to run, in s")
    r.add_argument("--log", type=Path, required=True, metavar="FILE.csv",
                   help="write the log here (t,x,theta,u,lateness,solve_time)")
    add_plant_options(r)
    r.add_argument("--sensor", choices=sorted(PRESET_SENSORS), default="encoders",
                   help="what the rig measures, for the estimator (default: %(default)s)")
    r.add_argument("--dt", type=float, default=0.01, metavar="S",
                   help="the controller's sample period (default: %(default)s, 100 Hz)")
    r.add_argument("--force-limit", type=float, default=None, metavar="N",
                   help="clip every command to +-N (default: the plant's force limit)")
    r.add_argument("--track-limit", type=float, default=0.4, metavar="M",
                   help="stop when the measured |x| exceeds M metres (default: %(default)s, "
                        "half the travel of a Quanser IP02's track: give your rig's)")
    r.add_argument("--watchdog", type=int, default=2, metavar="SAMPLES",
                   help="stop after this many samples without a measurement (default: "
                        "%(default)s)")
    r.add_argument("--deadline", type=float, default=None, metavar="S",
                   help="a command later than this after its tick stops the run (default: "
                        "the sample period)")
    r.add_argument("--realtime", action="store_true",
                   help="run the loop at a real-time priority (Linux SCHED_FIFO; needs root "
                        "or CAP_SYS_NICE, else runs at normal priority and says so): on a "
                        "loaded machine, what keeps the deadline")
    r.set_defaults(func=_run)

    c = rig.add_parser(
        "check", help="a rig run's log beside simulate of the identified plant (a PDF page)",
        description="Simulate the identified plant (--params) with the controller the rig "
                    "ran, built as 'rig run' builds it, from the log's first state, and "
                    "write the page 'Measured run on the rig': the log's x, theta and u "
                    "against the simulation's, their RMS differences and the log's median "
                    "lateness and solve time (reports.pages.measured).")
    c.add_argument("log", type=Path, metavar="LOG.csv",
                   help="the log 'cartpole rig run --log' wrote (t, x, theta, u; lateness "
                        "and solve_time when present)")
    c.add_argument("--params", type=Path, required=True, metavar="FILE.toml",
                   help="the identified plant (cartpole identify --out)")
    c.add_argument("--controller", required=True, metavar="NAME",
                   help="the controller the rig ran (a line-up name, as for 'rig run')")
    c.add_argument("--sensor", choices=sorted(PRESET_SENSORS), default="encoders",
                   help="what the rig measured (default: encoders)")
    c.add_argument("--out", type=Path, default=Path("measured.pdf"), metavar="FILE.pdf",
                   help="the PDF to write (default: measured.pdf)")
    c.set_defaults(func=_check)


def _serve(args) -> int:
    from analysis.rig.simulated import SimulatedRig

    if not 0 <= args.port < 65536:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be > 0, got {args.duration}")
    plant = plant_from_args(args)
    rig = SimulatedRig(plant, _sensor(args.sensor), s0=(0.0, 0.0, args.theta0, 0.0),
                       address=(args.host, args.port), seed=args.seed,
                       realtime=args.realtime)
    print(f"serving {plant.params.name} on {rig.url}, sensor {args.sensor}; Ctrl-C stops",
          flush=True)
    try:
        rig.serve(args.duration)
    finally:
        rig.stop()
    print(f"served {rig.requests} requests and {rig.commands} commands; dropped "
          f"{rig.malformed} malformed records")
    return 0


def _run(args) -> int:
    import signal

    from analysis.rig.links import ActuatorLink, open_link
    from analysis.rig.runner import Safety, rig_controller, run_on_rig
    from reports.cli import EXIT_CODES

    if args.log.suffix.lower() != ".csv":
        raise UsageError(f"--log must end in .csv; got {args.log}")
    check_output_path("--log", args.log)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be > 0, got {args.duration}")
    plant = plant_from_args(args)
    force = plant.params.force_limit if args.force_limit is None else args.force_limit
    safety = Safety(force_limit=force, track_limit=args.track_limit, watchdog=args.watchdog,
                    deadline=args.deadline)
    try:
        link = open_link(args.link)
    except ImportError as exc:             # a serial link without pyserial
        raise UsageError(str(exc)) from None
    if plant.params.actuator != "force":   # the plant file says the rig takes V or a command
        link = ActuatorLink(link, plant.params)
    try:
        ctrl = rig_controller(args.controller, plant, _sensor(args.sensor), args.dt)
        run = run_on_rig(ctrl, link, args.duration, safety=safety, log=args.log,
                         realtime=args.realtime)
    finally:
        link.close()
    import numpy as np

    late = run.lateness
    med, p99 = (np.median(late), np.percentile(late, 99)) if late.size else (math.nan,) * 2
    print(f"{args.controller} on {args.link}: {run.message} ({run.ended}); {len(run.t)} "
          f"samples logged of {run.samples}, {run.missed} without a measurement, "
          f"{run.overruns} ticks skipped, {run.clipped} clipped"
          + ("" if run.realtime or not args.realtime else "; real-time priority refused"))
    print(f"lateness: median {1e3 * med:.3g} ms, 99th percentile {1e3 * p99:.3g} ms; dropped "
          + ", ".join(f"{k} {v}" for k, v in run.dropped.items()))
    print(f"wrote {run.log_path}")
    if run.ended == "signal":
        import sys

        signum = signal.SIGINT if "SIGINT" in run.message else signal.SIGTERM
        print(f"cartpole rig run: {'interrupted' if signum == signal.SIGINT else 'terminated'}"
              "; zero force sent, the log written", file=sys.stderr)
        return EXIT_CODES[signum]
    return 0 if run.completed else 1


def measured_from_args(log, params_file, controller, sensor, *, log_option: str = "LOG"):
    """``(params, run)``: the plant file ``params_file`` read and the rig run of the log file
    ``log`` beside simulate of that plant with the line-up's ``controller``
    (:func:`reports.pages.measured.measured_run`), for ``rig check`` and ``report --log``;
    a bad input is a one-line :class:`UsageError` (``log_option``: what the command calls
    the log).

    Parameters
    ----------
    log, params_file : Path
    controller : str
    sensor : str
        A name of :data:`plant.sensors.PRESET_SENSORS`.
    log_option : str
    """
    from plant import PlantParams
    from reports.pages.measured import measured_run

    if not log.is_file():
        raise UsageError(f"{log_option}: no such file {log}")
    try:
        params = PlantParams.from_toml(params_file)
    except (OSError, ValueError, TypeError) as exc:
        raise UsageError(f"--params: {exc}") from None
    try:
        return params, measured_run(log, params, controller, sensor=_sensor(sensor))
    except (ValueError, TypeError) as exc:
        raise UsageError(f"{log_option}: {str(exc).splitlines()[0]}") from None


def _check(args) -> int:
    from reports.document.writer import write_pdf
    from reports.pages.measured import measured_run_page

    if args.out.suffix.lower() != ".pdf":
        raise UsageError(f"--out must end in .pdf; got {args.out}")
    check_output_path("--out", args.out)
    params, run = measured_from_args(args.log, args.params, args.controller, args.sensor)
    d = run.difference_rms
    print(f"{args.controller} on the rig against simulate of {params.name}: RMS difference "
          f"x {1e3 * d['x']:.3g} mm, theta {d['theta']:.3g} rad, u {d['u']:.3g} N")
    write_pdf(args.out, [measured_run_page(run)],
              {"Title": f"measured run on the rig: {args.controller}"}, workers=1)
    print(f"wrote {args.out}")
    return 0
