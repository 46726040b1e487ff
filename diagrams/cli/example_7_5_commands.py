"""`ibvs-sim example-7.5`: the spherical arm servoing (u, v, Z) of a rendered dot."""

from __future__ import annotations

from diagrams.cli.main import add_command
from cameras.config import CAMERA_KINDS
from diagrams.cli.run_commands import add_output_options, add_scenario_options, run_command
from diagrams.cli.tracking_commands import parse_numbers
from ibvs.validation import FieldError

FLAGS = (("case", "case"), ("camera", "camera.kind"), ("depth_desired", "depth_desired"),
         ("max_time", "max_time"))


def add_commands(subparsers) -> None:
    title = "Example 7.5: visual task-space computed torque of the spherical arm (u, v, Z)"
    parser = add_command(subparsers, "example-7.5", description=title)
    add_scenario_options(parser)
    parser.add_argument("--case", type=int, choices=(1, 2), help="initial condition: 1 = "
                        "(pi/4, pi/2, 1), 2 = (pi/2, pi/4, 1) (default 2)")
    parser.add_argument("--camera", choices=CAMERA_KINDS, help="rendered (RgbdSensor + "
                        "extractor, the default) or synthetic (exact projection)")
    parser.add_argument("--gains", metavar="G0,G1", help="task-space gains (default 9,6)")
    parser.add_argument("--depth-desired", type=float, help="Z_d in m (default 2)")
    parser.add_argument("--max-time", type=float, help="simulated time limit in s (default 8)")
    add_output_options(parser)
    parser.set_defaults(run=lambda args: run_command(
        args, "example-7.5", FLAGS, customize=set_gains, describe=describe))


def set_gains(scenario, args) -> None:
    if args.gains is not None:
        gains = list(parse_numbers("--gains", args.gains, 2))
        for name, value in zip(("g0", "g1"), gains):
            if not value > 0:
                raise FieldError("--gains", f"{name} of {args.gains} must be > 0 (got {value})")
        scenario.gains = gains


def describe(scenario) -> str:
    return f"case {scenario.case}, {scenario.camera.kind} camera"
