"""`ibvs-sim eye-in-hand`, the main job (plain `ibvs-sim` runs it)."""

from __future__ import annotations

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import (IBVS_FLAGS, add_camera_option, add_run_options,
                                       run_command, scenario_from_args)
from diagrams.scenarios.eye_in_hand import EYE_IN_HAND_CONTROLLERS
from diagrams.scenarios.station_config import STATION_KINDS
from diagrams.systems.lcm_arm import PROTOCOLS
from ibvs.arm_control import FORMS
from ibvs.validation import FieldError, require_finite

ARM_FLAGS = IBVS_FLAGS + (("controller", "joint_controller"), ("station", "station.kind"),
                          ("lcm_url", "station.lcm_url"), ("protocol", "station.protocol"),
                          ("lcm_log", "station.log_file"))


def add_commands(subparsers) -> None:
    parser = add_command(subparsers, "eye-in-hand")
    add_run_options(parser)
    add_camera_option(parser)
    parser.add_argument("--controller", choices=EYE_IN_HAND_CONTROLLERS,
                        help="override joint_controller (default computed-torque)")
    parser.add_argument("--ibvs-form", choices=FORMS,
                        help="twist (the law's camera twist through J_c^+) or direct (ViSP's "
                        "qdot = -lambda pinv(L J_c) e); override arm_control.form")
    parser.add_argument("--station", choices=STATION_KINDS, help="simulated (the world in "
                        "this process) or lcm (the controller alone, talking to a station or "
                        "a real arm over Drake's LCM: docs/hardware.md); override station.kind")
    parser.add_argument("--lcm-url", metavar="URL", help="the LCM bus of --station lcm "
                        "(memq:// runs the simulated station in this process); override "
                        "station.lcm_url")
    parser.add_argument("--protocol", choices=PROTOCOLS, help="the arm's LCM messages "
                        "(iiwa or panda); override station.protocol")
    parser.add_argument("--lcm-log", metavar="FILE", help="with --station lcm: write every "
                        "message to this LCM log (ibvs-sim replay reads it); override "
                        "station.log_file")
    parser.add_argument("--occlude", nargs=3, metavar=("DOT", "START", "END"), type=float,
                        help="hide dot DOT from START to END seconds (override occlusion)")
    parser.add_argument("--print-posture", action="store_true", help="print the initial "
                        "posture (found for camera_pose_initial, or the one given) as robot.q0 "
                        "YAML with each joint's distance to its limits, and exit")
    parser.set_defaults(run=lambda args: posture_command(args) if args.print_posture
                        else run_command(args, "eye-in-hand", ARM_FLAGS,
                                         customize=set_arm_options))


def posture_command(args) -> int:
    """--print-posture: the scenario's initial posture as YAML."""
    from diagrams.scenarios.eye_in_hand import posture_yaml
    scenario = scenario_from_args(args, "eye-in-hand", ARM_FLAGS, set_arm_options)
    print(posture_yaml(scenario.resolve()), end="")
    return 0


def set_arm_options(scenario, args) -> None:
    """The --ibvs-form and --occlude options, over the scenario file's values (either of its
    names for the form)."""
    if args.ibvs_form is not None:
        scenario.arm_control.form, scenario.ibvs_form = args.ibvs_form, None
    if args.occlude is not None:
        dot, start, end = (require_finite("--occlude", value) for value in args.occlude)
        if dot != int(dot):
            raise FieldError("--occlude", f"DOT must be an integer (got {dot:g})")
        scenario.occlusion.dot, scenario.occlusion.start, scenario.occlusion.end = \
            int(dot), start, end
