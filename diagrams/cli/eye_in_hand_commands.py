"""`ibvs-sim eye-in-hand`, the main job (plain `ibvs-sim` runs it)."""

from __future__ import annotations

from diagrams.scenarios.eye_in_hand import (IBVS_FORMS, JOINT_CONTROLLERS, EyeInHandScenario,
                                  run_eye_in_hand)
from diagrams.cli.run_commands import add_camera_option, add_run_options, run_command


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "eye-in-hand", help="the 6-DOF arm with a rendered camera on its flange (the default)")
    add_run_options(parser)
    add_camera_option(parser)
    parser.add_argument("--controller", choices=JOINT_CONTROLLERS,
                        help="override joint_controller (default computed-torque)")
    parser.add_argument("--ibvs-form", choices=IBVS_FORMS,
                        help="twist (the law's camera twist through J_c^+) or direct (ViSP's "
                        "qdot = -lambda pinv(L J_c) e); override ibvs_form")
    parser.add_argument("--occlude", nargs=3, metavar=("DOT", "START", "END"), type=float,
                        help="hide dot DOT from START to END seconds (override occlusion)")
    parser.set_defaults(run=lambda args: run_command(
        args, EyeInHandScenario(), run_eye_in_hand, apply_arm_options))


def apply_arm_options(scenario: EyeInHandScenario, args) -> None:
    """This command's own options, over the scenario file's values."""
    if args.controller is not None:
        scenario.joint_controller = args.controller
    if args.ibvs_form is not None:
        scenario.ibvs_form = args.ibvs_form
    if args.occlude is not None:
        dot, start, end = args.occlude
        if dot != int(dot):
            raise ValueError(f"--occlude DOT must be an integer (got {dot:g})")
        scenario.occlusion.dot, scenario.occlusion.start, scenario.occlusion.end = \
            int(dot), start, end
