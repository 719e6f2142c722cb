"""``cartpole reproduce``: the paper's figures 2-7, live re-tuning, metrics table and PDF."""
from __future__ import annotations

from analysis.common.tables import format_table


def add_parser(sub) -> None:
    """Register ``cartpole reproduce``."""
    from reports.cli import add_quiet_option

    p = sub.add_parser(
        "reproduce", help="regenerate the paper's figures and metrics table",
        description="Run the paper's gain sets (figures 2-7) on the paper's plant with its "
                    "update scheme, print the metrics table, and write one PNG per figure "
                    "(rod angle, cart position, force) plus reproduction.pdf.")
    p.add_argument("--out", default="reports", metavar="DIR",
                   help="folder for the figures and the PDF (default: %(default)s)")
    p.add_argument("--t-final", type=float, default=15.0, metavar="S",
                   help="simulated time per run in seconds (default: %(default)s, the paper's)")
    p.add_argument("--no-pdf", action="store_true", help="write the PNG figures only")
    p.add_argument("--skip-tuning", action="store_true",
                   help="do not rerun the paper's optimisations (figures 5 and 7 then use the "
                        "paper's published gains only)")
    add_quiet_option(p)
    p.set_defaults(func=_main)


def _main(args) -> int:
    from reports.pages.reproduction import reproduce

    from reports.cli import check_output_path, steps_note

    check_output_path("--out", args.out, directory=True)
    note = steps_note(args.t_final, 1e-3)
    if note:
        print(note)
    res = reproduce(args.out, t_final=args.t_final, pdf=not args.no_pdf,
                    tuning=not args.skip_tuning, progress=not args.quiet)
    for title, header, body in res["tables"]:
        print(title)
        print(format_table(body, header))
        print()
    print("wrote:", ", ".join(str(f) for f in res["files"]))
    return 0
