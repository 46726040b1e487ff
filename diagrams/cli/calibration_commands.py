"""`ibvs-sim calibrate-camera`: the scenario's rendered camera calibrated from views of a
chessboard (diagrams.calibration). Prints the RMS reprojection error and each parameter's
estimate against the truth, and writes camera.yaml (OpenCV), camera_info.yaml (ROS),
calibration.json and the figures into `--out`. `ibvs-sim calibrate-hand-eye`: the camera's
mount on the arm's flange (eye-to-hand: its pose in the world) calibrated from postures with a
chessboard in view (diagrams.hand_eye); prints each method's error, writes hand_eye.yaml and
calibration.json.
Exit status 0, or 2 on bad input (too few views or postures: `--views`, `--poses`).
"""

from __future__ import annotations

from diagrams import hand_eye
from diagrams.calibration import FILES, calibrate_camera
from diagrams.cli.run_commands import (add_scenario_options, add_study_folder_options,
                                       scenario_from_args, study_folder)

BOARDS = ("chessboard",)


def add_commands(subparsers) -> None:
    command = subparsers.add_parser(
        "calibrate-camera", help="calibrate the scenario's camera from rendered views of a "
        "chessboard (OpenCV), writing OpenCV and ROS calibration files")
    add_scenario_options(command)
    command.add_argument("--views", type=int, default=20,
                         help="board poses to render (default 20)")
    command.add_argument("--board", choices=BOARDS, default="chessboard",
                         help="the calibration board (9 x 6 inner corners, 25 mm squares)")
    command.add_argument("--seed", type=int, default=0, help="seed of the board poses")
    add_study_folder_options(command, "calibrate-camera", "the calibration")
    command.set_defaults(run=run_calibration)
    command = subparsers.add_parser(
        "calibrate-hand-eye", help="calibrate the camera's mount on the flange (eye-to-hand: "
        "its pose in the world) from arm postures (OpenCV's calibrateHandEye)")
    add_scenario_options(command)
    command.add_argument("--poses", type=int, default=15,
                         help="arm postures to calibrate from (default 15)")
    command.add_argument("--method", choices=list(hand_eye.METHODS), default="tsai",
                         help="the method whose estimate hand_eye.yaml holds (all are "
                         "reported; default tsai)")
    command.add_argument("--joint-noise-deg", type=float, default=0.0,
                         help="standard deviation of the joint encoders' noise (deg)")
    command.add_argument("--seed", type=int, default=0, help="seed of the postures")
    add_study_folder_options(command, "calibrate-hand-eye", "the calibration")
    command.set_defaults(run=run_hand_eye)


def run_calibration(args) -> int:
    scenario = scenario_from_args(args, "eye-in-hand", ())
    out = study_folder(args, "calibrate-camera", "a calibration",
                       lambda folder: any((folder / name).exists() for name in FILES))
    report = calibrate_camera(scenario.camera, args.views, out, args.seed)
    print(f"{len(report['views_used'])} of {report['views']} views used; RMS reprojection "
          f"error {report['rms_reprojection_error_px']:.3f} px")
    units = {"error_percent": " %", "error_px": " px", "error": ""}
    for name, entry in report["estimate_vs_truth"].items():
        key = next(key for key in units if key in entry)
        print(f"  {name:<3} {entry['estimate']:>12.6g}  true {entry['true']:<10.6g} error "
              f"{entry[key]:+.3g}{units[key]}")
    for name in FILES:
        print(f"  wrote {out / name}")
    return 0


def run_hand_eye(args) -> int:
    scenario = scenario_from_args(args, "eye-in-hand", ())
    out = study_folder(args, "calibrate-hand-eye", "a calibration",
                       lambda folder: any((folder / name).exists() for name in hand_eye.FILES))
    report = hand_eye.calibrate_hand_eye(scenario, args.poses, out, args.seed, args.method,
                                         args.joint_noise_deg)
    print(f"{len(report['poses_used'])} of {report['poses']} postures used; "
          f"{report['estimated']} against the truth:")
    for name, entry in report["methods"].items():
        mark = "  (hand_eye.yaml)" if name == report["method"] else ""
        print(f"  {name:<11}{entry['translation_error_mm']:8.3f} mm "
              f"{entry['rotation_error_deg']:8.4f} deg{mark}")
    for name in hand_eye.FILES:
        print(f"  wrote {out / name}")
    return 0
