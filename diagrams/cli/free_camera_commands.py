"""`ibvs-sim` subcommands of the free-flying camera: `free-camera`, `example-7.1`, `example-7.2`,
`table-7-1`.

Exit status: 0 when the run converged (for `table-7-1`: when every row ran), 1 when it ended
otherwise (the status is printed), 2 on bad input.
"""

from __future__ import annotations

from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import (add_camera_option, add_run_options,
                                       add_scenario_options, check_output_paths,
                                       run_command, scenario_from_args)
from diagrams.outputs.files import write_json
from diagrams.outputs.summary import number
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.free_camera import example_7_1_pose, example_7_2_pose
from diagrams.studies import table_7_1
from ibvs.ibvs_law import INTERACTIONS
from ibvs.validation import require_finite

RENDERED_SCALE = 0.05  # example-7.2 --camera rendered: the book's geometry scaled by 1/20


def add_commands(subparsers) -> None:
    free = add_command(subparsers, "free-camera")
    add_run_options(free)
    add_camera_option(free)
    free.set_defaults(run=lambda args: run_command(args, "free-camera"))

    ex71 = add_command(subparsers, "example-7.1")
    add_run_options(ex71)
    ex71.add_argument("--angle-deg", type=float, help="rotation about the optical axis "
                      "(default 45; Example 7.3: 90, 135, 157.5, 178.2); sets "
                      "camera_pose_initial")
    ex71.set_defaults(run=lambda args: run_command(args, "example-7.1",
                                                   customize=set_rotation))

    ex72 = add_command(subparsers, "example-7.2")
    add_run_options(ex72)
    add_camera_option(ex72)
    ex72.add_argument("--distance", type=float, help="the offset D (default 8; with --camera "
                      "rendered the whole geometry is scaled by 1/20 for a real camera: 8 "
                      "becomes 0.4 m); sets camera_pose_initial")
    ex72.set_defaults(run=lambda args: run_command(
        args, "example-7.2-rendered" if args.camera == "rendered" else "example-7.2",
        customize=set_distance))

    table = add_command(subparsers, "table-7-1")
    add_scenario_options(table)
    table.add_argument("--period", type=float,
                       help="sample period of the law in seconds (0 = continuous, the default)")
    table.add_argument("--interaction", choices=INTERACTIONS, help="the L_hat (default current)")
    table.add_argument("--max-time", type=float, help="simulated time limit (default 100 s)")
    table.add_argument("--json", type=Path, help="write the table as JSON here")
    table.set_defaults(run=run_table)


def set_rotation(scenario, args) -> None:
    if args.angle_deg is not None:
        require_finite("--angle-deg", args.angle_deg)
        scenario.camera_pose_initial = example_7_1_pose(args.angle_deg)
        scenario.name = f"example-7.1-rot{args.angle_deg:g}deg"


def set_distance(scenario, args) -> None:
    if args.distance is not None:
        require_finite("--distance", args.distance)
        scale = RENDERED_SCALE if args.camera == "rendered" else 1.0
        scenario.camera_pose_initial = example_7_2_pose(args.distance, scale)


def run_table(args) -> int:
    flags = (("period", "controller.period"), ("interaction", "controller.interaction"),
             ("max_time", "max_time"))
    base = scenario_from_args(args, "example-7.1", flags)
    if args.print_scenario:
        print(scenario_yaml(base), end="")
        return 0
    check_output_paths(args)
    rows = table_7_1(base)
    period = base.controller.period
    law = "continuous" if period == 0 else f"sampled, period {period:g} s"
    print(f"Table 7.1 ({law}, {base.controller.interaction} L, gain {base.controller.gain:g})")
    print(f"{'angle':>10}  {'max range':>10}  {'min sing. value':>15}  status")
    for row in rows:
        print(f"{row['angle_over_pi']:>8.4g}pi  {number(row['max_range'], '>10.4g')}  "
              f"{number(row['min_singular_value'], '>15.3e')}  {row['status']}")
    if args.json is not None:
        print(f"  wrote {write_json(args.json, {'law': law, 'rows': rows})}")
    return 130 if rows and rows[-1]["status"] == "interrupted" else 0
