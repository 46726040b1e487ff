"""`ibvs-sim` subcommands of the free-flying camera: `free-camera`, `example-7.1`, `example-7.2`,
`table-7-1`.

Exit status: 0 when the run converged (for `table-7-1`: when every row ran), 1 when it ended
otherwise (the status is printed), 2 on bad input.
"""

from __future__ import annotations

import math
from pathlib import Path

from diagrams.scenarios.free_camera import run_free_camera
from diagrams.scenarios.free_camera_config import (
    TABLE_7_1_ANGLES, FreeCameraScenario, example_7_1, example_7_2, example_7_2_rendered)
from diagrams.outputs.files import write_json
from diagrams.cli.run_commands import add_camera_option, add_run_options, run_command
from ibvs.ibvs_law import INTERACTIONS


def add_commands(subparsers) -> None:
    free = subparsers.add_parser("free-camera", help="free-flying camera servoing on 4 points")
    add_run_options(free)
    add_camera_option(free)
    free.set_defaults(run=lambda args: run_command(args, FreeCameraScenario(), run_free_camera))

    ex71 = subparsers.add_parser("example-7.1", help="Example 7.1: rotation about the optical axis")
    add_run_options(ex71)
    ex71.add_argument("--angle-deg", type=float, default=45.0,
                      help="rotation about the optical axis (Example 7.3: 90, 135, 157.5, 178.2)")
    ex71.set_defaults(run=lambda args: run_command(
        args, example_7_1(math.radians(args.angle_deg)), run_free_camera))

    ex72 = subparsers.add_parser("example-7.2", help="Example 7.2: tilted and offset by D")
    add_run_options(ex72)
    add_camera_option(ex72)
    ex72.add_argument("--distance", type=float, default=8.0, help="the offset D (default 8; "
                      "with --camera rendered the whole geometry is scaled by 1/20 for a real "
                      "camera: 8 becomes 0.4 m)")
    ex72.set_defaults(run=lambda args: run_command(args, (
        example_7_2_rendered if args.camera == "rendered" else example_7_2)(args.distance),
        run_free_camera))

    table = subparsers.add_parser("table-7-1", help="Table 7.1: range and singular value vs angle")
    table.add_argument("--period", type=float, default=0.0,
                       help="sample period of the law in seconds (0 = continuous, the default)")
    table.add_argument("--interaction", choices=INTERACTIONS, default="current")
    table.add_argument("--max-time", type=float, default=100.0)
    table.add_argument("--json", type=Path, help="write the table as JSON here")
    table.set_defaults(run=run_table)


def table_7_1(period: float, interaction: str = "current", max_time: float = 100.0
              ) -> list[dict]:
    """Rows of Table 7.1: the runs of Examples 7.1 and 7.3 at each rotation angle."""
    rows = []
    for angle in TABLE_7_1_ANGLES:
        scenario = example_7_1(angle)
        scenario.controller.period = period
        scenario.controller.interaction = interaction
        scenario.max_time = max_time
        metrics = run_free_camera(scenario).metrics
        rows.append({"angle_rad": angle, "angle_over_pi": angle / math.pi,
                     "max_range": metrics["max_depth"],
                     "min_singular_value": metrics["min_singular_value"],
                     "status": metrics["status"], "sim_time_s": metrics["sim_time_s"]})
    return rows


def run_table(args) -> int:
    rows = table_7_1(args.period, args.interaction, args.max_time)
    law = "continuous" if args.period == 0 else f"sampled, period {args.period:g} s"
    print(f"Table 7.1 ({law}, {args.interaction} L, gain 1)")
    print(f"{'angle':>10}  {'max range':>10}  {'min sing. value':>15}  status")
    for row in rows:
        print(f"{row['angle_over_pi']:>8.4g}pi  {row['max_range']:>10.4g}  "
              f"{row['min_singular_value']:>15.3e}  {row['status']}")
    if args.json is not None:
        print(f"  wrote {write_json(args.json, {'law': law, 'rows': rows})}")
    return 0
