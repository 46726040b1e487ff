"""`ibvs-sim` commands of the tracking runs: `joint-tracking` (one run of the kind) and the book's
examples `example-6.6` ... `example-6.10`, `example-7.4`, each a front-end of its built-in
sweep (``diagrams.studies``): the built-in scenario over the book's gain pairs and model
scales.

Exit status of an example, as of every study and sweep: 0 when every run ran to its end,
whatever its status (each line says it, and the runs that did not converge are named on
stderr with the threshold: a final error below ``CONVERGED_ERROR``), 1 when a run failed with
an error, 2 on bad input, 130 on Ctrl-C.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import (add_output_options, add_scenario_options,
                                       check_output_paths, run_command, scenario_from_args)
from diagrams.outputs.console import LOGGER
from diagrams.outputs.files import write_json, write_npz
from diagrams.outputs.summary import summary
from diagrams.scenarios.base import scenario_yaml
from diagrams.studies import EXAMPLES, run_example
from diagrams.sweep.spec import load_sweep
from ibvs.validation import FieldError

TRACKING_FLAGS = (("max_time", "max_time"),)


def add_commands(subparsers) -> None:
    tracking = add_command(subparsers, "joint-tracking")
    add_scenario_options(tracking)
    tracking.add_argument("--max-time", type=float, help="override max_time (s)")
    add_output_options(tracking)
    tracking.set_defaults(run=lambda args: run_command(
        args, "joint-tracking", TRACKING_FLAGS, describe=describe))
    for name, example in EXAMPLES.items():
        title = example.title.replace("%", "%%")  # argparse formats help strings with %
        grid = load_sweep(name).grid
        parser = add_command(subparsers, name, description=f"{title} (the built-in sweep "
                             f"{name})")
        add_scenario_options(parser)
        parser.add_argument("--gains", nargs="+", metavar="A,B",
                            help="gain pairs: g0,g1 (lambda,k for passivity); default: the "
                            "book's " + " ".join(f"{a:g},{b:g}" for a, b in grid["gains"]))
        parser.add_argument("--controller", choices=example.controllers,
                            help="override controller")
        parser.add_argument("--model-scale", type=float, nargs="+",
                            help="model mass / true mass used by the controller (default "
                            + " ".join(f"{s:g}" for s in grid.get("model_scale", [1.0])) + ")")
        parser.add_argument("--q0", metavar="Q1,Q2,Q3", help="override q0, the initial joint "
                            "positions")
        parser.add_argument("--duration", type=float, help="override max_time, the simulated "
                            "time in s")
        parser.add_argument("--time-step", type=float, help="override time_step, the plant "
                            "time step in s (0 = continuous)")
        parser.add_argument("--json", type=Path, help="write the metrics here")
        parser.add_argument("--npz", type=Path, help="write the time series here")
        parser.set_defaults(run=lambda args, name=name: run_example_command(name, args))


def describe(scenario) -> str:
    gains = (f"gains from joint_bandwidth {scenario.joint_bandwidth:g} rad/s"
             if scenario.joint_bandwidth > 0 else f"gains {list(scenario.gains)}")
    return f"{scenario.arm} arm, {scenario.controller}, {gains}"


def parse_numbers(name: str, text: str, size: int | None = None) -> tuple[float, ...]:
    """``"a,b,..."`` as floats (``size`` of them when given), or a ValueError naming ``name``."""
    try:
        numbers = tuple(float(part) for part in text.split(","))
    except ValueError:
        numbers = ()
    if not numbers or size is not None and len(numbers) != size:
        count = f"{size} " if size is not None else ""
        raise FieldError(f"{name}", f"must be {count}comma-separated numbers (got {text!r})")
    return numbers


def run_example_command(name: str, args) -> int:
    def customize(scenario, args):
        if args.controller is not None:
            scenario.controller = args.controller
        if args.q0 is not None:
            scenario.q0 = list(parse_numbers("--q0", args.q0))
        if args.duration is not None:
            scenario.max_time = args.duration
        if args.time_step is not None:
            scenario.time_step = args.time_step

    base = scenario_from_args(args, name, (), customize)
    if args.print_scenario:
        print(scenario_yaml(base), end="")
        return 0
    check_output_paths(args)
    gains = [parse_numbers("--gains", text, 2) for text in args.gains] if args.gains else None
    for pair, text in zip(gains or (), args.gains or ()):
        try:
            replace(base, gains=list(pair)).validate()
        except FieldError as error:  # a gain of --gains: say which, in the option's terms
            if error.field.startswith("gains."):
                raise FieldError("--gains", f"{error.field.removeprefix('gains.')} of {text} "
                                 f"{error.problem}") from None
            raise
    runs, series = run_example(name, base, gains, args.model_scale)
    for metrics in runs:
        print(summary(metrics))
    result = {"scenario": name, "runs": runs}
    if args.json is not None:
        print(f"  wrote {write_json(args.json, result)}")
    if args.npz is not None:
        print(f"  wrote {write_npz(args.npz, series)}")
    if runs and runs[-1]["status"] == "interrupted":
        return 130
    slow = [metrics for metrics in runs if not metrics["converged"]]
    if slow:
        LOGGER.info("%s: %d of %d runs ended above the %g final error that counts as "
                    "converged: %s", name, len(slow), len(runs), slow[0]["converged_error"],
                    "; ".join(f"gains {m['gains']} model scale {m['model_scale']:g} "
                              f"({m['status']})" for m in slow))
    return 1 if any(metrics["status"] == "error" for metrics in runs) else 0
