"""`ibvs-sim` commands of the tracking runs: `joint-tracking` (one run of the kind) and the book's
examples `example-6.6` ... `example-6.10`, `example-7.4`, each a study that runs its built-in
scenario over the book's gain pairs and model scales.

Exit status of an example: 0 when every run converged (final error below
``CONVERGED_ERROR``), 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from diagrams.cli.run_commands import (add_output_options, add_scenario_options,
                                       check_output_paths, number, run_command,
                                       scenario_from_args)
from diagrams.outputs.files import write_json, write_npz
from diagrams.run.runner import run
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.joint_tracking import TASK_CONTROLLERS
from diagrams.systems.joint_controllers import JOINT_CONTROLLERS
from ibvs.validation import FieldError, require_choice

TRACKING_FLAGS = (("max_time", "max_time"),)


@dataclass(frozen=True)
class Example:
    """A book example: its title and the gain pairs (and model scales) it sweeps."""

    title: str
    gains: tuple
    controllers: tuple = JOINT_CONTROLLERS
    model_scales: tuple = (1.0,)


_BOOK_GAINS = ((1.0, 1.0), (5.0, 5.0), (10.0, 10.0), (100.0, 100.0))
EXAMPLES = {
    "example-6.6": Example("Example 6.6: exact computed torque, setpoint q_d = (1, 1, 1)",
                           _BOOK_GAINS),
    "example-6.7": Example("Example 6.7: exact computed torque, sinusoidal tracking",
                           _BOOK_GAINS),
    "example-6.8": Example("Example 6.8: PD with gravity compensation, setpoint q_d = (1, 1, 1)",
                           _BOOK_GAINS),
    "example-6.9": Example("Example 6.9: sliding mode with a 20% mass error, setpoint "
                           "q_d = (1, 1, 1)", ((40.0, 4.0),), model_scales=(0.8, 1.2)),
    "example-6.10": Example("Example 6.10: passivity-based tracking",
                            ((1.0, 10.0), (2.0, 10.0), (4.0, 10.0), (20.0, 100.0))),
    "example-7.4": Example("Example 7.4: task-space computed torque of the tip, "
                           "x_d = 1 + 0.1 sin 2t", _BOOK_GAINS, controllers=TASK_CONTROLLERS),
}


def add_commands(subparsers) -> None:
    tracking = subparsers.add_parser("joint-tracking", help="one chapter-6 tracking run "
                                     "(an arm, a torque controller, a desired trajectory)")
    add_scenario_options(tracking)
    tracking.add_argument("--max-time", type=float, help="override max_time (s)")
    add_output_options(tracking)
    tracking.set_defaults(run=lambda args: run_command(
        args, "joint-tracking", TRACKING_FLAGS, describe=describe, summarize=summary))
    for name, example in EXAMPLES.items():
        title = example.title.replace("%", "%%")  # argparse formats help strings with %
        parser = subparsers.add_parser(name, help=title, description=title)
        add_scenario_options(parser)
        parser.add_argument("--gains", nargs="+", metavar="A,B",
                            help="gain pairs: g0,g1 (lambda,k for passivity); default: the "
                            "book's " + " ".join(f"{a:g},{b:g}" for a, b in example.gains))
        parser.add_argument("--controller", choices=example.controllers,
                            help="override controller")
        parser.add_argument("--model-scale", type=float, nargs="+",
                            help="model mass / true mass used by the controller (default "
                            + " ".join(f"{s:g}" for s in example.model_scales) + ")")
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
    return f"{scenario.arm} arm, {scenario.controller}, gains {list(scenario.gains)}"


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


def study_runs(name: str, base, gains=None, model_scales=None) -> list:
    """The scenarios of example ``name``: ``base`` at each gain pair and model scale (the
    book's unless given)."""
    example = EXAMPLES[name]
    require_choice("controller", base.controller, example.controllers)
    return [replace(base, gains=list(pair), model_scale=scale)
            for scale in model_scales or example.model_scales
            for pair in gains or example.gains]


def run_example(name: str, base, gains=None, model_scales=None) -> tuple[list[dict], dict]:
    """Runs example ``name`` over its gain pairs and model scales. Returns the metrics of each
    run and their time series, keyed ``run<i>_<series>``."""
    runs, series = [], {}
    for scenario in study_runs(name, base, gains, model_scales):
        result = run(scenario)
        series.update({f"run{len(runs)}_{key}": value for key, value in result.series.items()})
        runs.append(result.metrics)
        if result.status == "interrupted":  # Ctrl-C ends the study, not just one run
            break
    return runs, series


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
    for scenario, text in zip(study_runs(name, base, gains, args.model_scale), args.gains or ()):
        try:
            scenario.validate()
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
    return 0 if all(metrics["converged"] for metrics in runs) else 1


def summary(metrics: dict) -> str:
    text = (f"  {metrics['controller']} gains {metrics['gains']} model scale "
            f"{metrics['model_scale']:g}: final error {metrics['final_error_norm']:.3g}, peak "
            f"torque {np.array2string(np.asarray(metrics['peak_torque']), precision=3)}, "
            f"{number(metrics['realtime_factor'], '.1f')}x realtime")
    if "analytic_deviation" in metrics:
        text += f", deviation from the analytic error {metrics['analytic_deviation']:.2g}"
    if "error" in metrics:
        text += f"; {metrics['error']}"
    return text
