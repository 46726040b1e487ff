"""Commands on a finished run's folder (`metrics.json`, `trajectory.npz`): `ibvs-sim plot
RUN_DIR [--out DIR]` redraws its figures, `ibvs-sim report RUN_DIR` writes its page
`RUN_DIR/report.html`; a missing or malformed folder is bad input (exit status 2)."""

from __future__ import annotations

from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.outputs.plots import load_run, write_figures
from diagrams.outputs.report import write_report


def add_commands(subparsers) -> None:
    plot = add_command(subparsers, "plot")
    plot.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                      help="a run folder holding metrics.json and trajectory.npz")
    plot.add_argument("--out", type=Path, metavar="DIR",
                      help="where to write the figures (default: RUN_DIR/figures)")
    plot.set_defaults(run=plot_command)
    report = add_command(subparsers, "report")
    report.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                        help="a run folder holding metrics.json and trajectory.npz, or a sweep "
                             "folder holding summary.json and runs.csv")
    report.set_defaults(run=lambda args: print(f"  wrote {write_report(args.run_dir)}") or 0)


def plot_command(args) -> int:
    series, metrics = load_run(args.run_dir)
    out = args.out if args.out is not None else args.run_dir / "figures"
    for path in write_figures(series, metrics, out):
        print(f"  wrote {path}")
    return 0
