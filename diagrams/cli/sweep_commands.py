"""`ibvs-sim sweep SWEEP [--out DIR] [--workers N] [--scheduler ADDRESS [--other-versions]]
[--limit N] [--resume | --overwrite]`:
many runs of a scenario on Dask (diagrams.sweep). SWEEP is a sweep file or a built-in sweep's
name; a bad sweep file is bad input (exit status 2). The exit status is 0 when every run ran
(whatever its own status), 1 when one raised (status `error`: the page lists them), 130 when
Ctrl-C stopped the sweep (the runs finished are kept; `--resume` goes on)."""

from __future__ import annotations

import argparse
from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.outputs.console import LOGGER
from diagrams.sweep.spec import builtin_sweeps, load_sweep
from ibvs.validation import FieldError


def positive_int(text: str) -> int:
    value = int(text) if text.strip().lstrip("+").isdigit() else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (got {text!r})")
    return value


def add_commands(subparsers) -> None:
    command = add_command(
        subparsers, "sweep", description="Runs a sweep file (or a built-in sweep: "
                    f"{', '.join(builtin_sweeps())}) on a Dask LocalCluster or cluster.")
    command.add_argument("sweep_file", metavar="SWEEP",
                         help="a sweep YAML file, or the name of a built-in sweep")
    command.add_argument("--out", type=Path, metavar="DIR",
                         help="the output folder, new or empty (default: "
                              "results/sweep-<name>-<time>)")
    add_run_options(command)
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="an existing Dask scheduler (tcp://host:8786) instead")
    command.add_argument("--other-versions", action="store_true",
                         help="go on when the scheduler's workers run other versions of the "
                              "project, drake, numpy, numba, OpenCV or scipy (refused "
                              "otherwise)")
    command.set_defaults(run=sweep_command)


def add_run_options(command) -> None:
    """``--workers``, ``--limit``, and ``--resume`` or ``--overwrite``: how a sweep runs (the
    sweep command's and a study's that runs one)."""
    command.add_argument("--workers", type=positive_int, metavar="N",
                         help="worker processes of the local cluster (default: the cores)")
    command.add_argument("--limit", type=positive_int, metavar="N",
                         help="run at most N of the runs not done yet, in order: a trial, or "
                              "a sweep in parts (--resume goes on; default: all)")
    again = command.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="go on with the sweep in DIR: skip the runs it has (needs --out)")
    again.add_argument("--overwrite", action="store_true",
                       help="replace the sweep DIR holds (its files only)")


def sweep_command(args) -> int:
    if args.resume and args.out is None:
        raise FieldError("--resume", "needs --out DIR, the folder of the sweep to resume")
    if args.scheduler and args.workers:
        raise FieldError("--workers", "is for the local cluster; an existing cluster "
                         "(--scheduler) has its own workers")
    from diagrams.sweep.execute import default_out_dir, sweep  # pandas, only for a sweep
    spec = load_sweep(args.sweep_file)
    out = args.out if args.out is not None else default_out_dir(spec)
    try:
        table = sweep(spec, out, args.workers, args.scheduler, args.resume,
                      progress=not args.quiet, overwrite=args.overwrite, limit=args.limit,
                      other_versions=args.other_versions)
    except KeyboardInterrupt:
        LOGGER.warning("ibvs-sim: interrupted; the runs finished are in %s (--resume --out %s "
                       "goes on)", out, out)
        return 130
    errors = int((table["status"] == "error").sum()) if len(table) else 0
    converged = int(table["converged"].sum()) if len(table) else 0
    LOGGER.info("%s: %d runs, %d converged, %d errors", spec.name, len(table), converged, errors)
    for path in sorted(out.iterdir()):
        if not path.name.startswith("."):
            print(f"  wrote {path}")
    return 1 if errors else 0
