"""`ibvs-sim calibrate-camera`: the scenario's rendered camera calibrated from views of a
chessboard (diagrams.studies.calibration). Prints the RMS reprojection error and each parameter's
estimate against the truth, and writes camera.yaml (OpenCV), camera_info.yaml (ROS),
calibration.json and the figures into `--out`. `ibvs-sim calibrate-hand-eye`: the camera's
mount on the arm's flange (eye-to-hand: its pose in the world) calibrated from postures with a
chessboard in view (diagrams.studies.hand_eye); prints each method's error, writes hand_eye.yaml and
calibration.json. `ibvs-sim calibration-to-servo`: the built-in sweep of that name (views x
image noise x law, diagrams.studies.calibration_to_servo) on Dask, its table and figure beside the
sweep's files in `--out`.
Exit status 0, or 2 on bad input (too few views or postures: `--views`, `--poses`); the study
exits as `ibvs-sim sweep` does (1 when a run raised, 130 on Ctrl-C).
"""

from __future__ import annotations

from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.studies import hand_eye
from cameras.calibration import BOARDS
from diagrams.studies.calibration import FILES, calibrate_camera
from diagrams.cli.run_commands import (add_scenario_options, add_study_folder_options,
                                       scenario_from_args, study_folder)
from diagrams.cli.sweep_commands import add_run_options, positive_int
from diagrams.outputs.console import LOGGER, progress_bar
from ibvs.ibvs_law import LAWS
from ibvs.validation import FieldError

BOARD_HELP = ("the calibration board: chessboard (9 x 6 inner corners, 25 mm squares) or "
              "charuco (7 x 5 squares of 40 mm, 30 mm ArUco markers of DICT_4X4_50; "
              "default chessboard)")


def add_commands(subparsers) -> None:
    command = add_command(subparsers, "calibrate-camera")
    add_scenario_options(command)
    command.add_argument("--views", type=int, default=20,
                         help="board poses to render (default 20)")
    command.add_argument("--board", choices=list(BOARDS), default="chessboard",
                         help=BOARD_HELP)
    command.add_argument("--seed", type=int, default=0, help="seed of the board poses")
    add_study_folder_options(command, "calibrate-camera", "the calibration")
    command.set_defaults(run=run_calibration)
    command = add_command(subparsers, "calibrate-hand-eye")
    add_scenario_options(command)
    command.add_argument("--poses", type=int, default=15,
                         help="arm postures to calibrate from (default 15)")
    command.add_argument("--method", choices=list(hand_eye.METHODS), default="tsai",
                         help="the method whose estimate hand_eye.yaml holds (all are "
                         "reported; default tsai)")
    command.add_argument("--board", choices=list(BOARDS), default="chessboard",
                         help=BOARD_HELP)
    command.add_argument("--joint-noise-deg", type=float, default=0.0,
                         help="standard deviation of the joint encoders' noise (deg)")
    command.add_argument("--seed", type=int, default=0, help="seed of the postures")
    add_study_folder_options(command, "calibrate-hand-eye", "the calibration")
    command.set_defaults(run=run_hand_eye)
    command = add_command(subparsers, "calibration-to-servo")
    command.add_argument("--out", type=Path, metavar="DIR", help="the sweep's folder, new or "
                         "empty (default: results/sweep-calibration-to-servo-<time>)")
    command.add_argument("--views", type=positive_int, action="append", metavar="N",
                         help="a number of calibration views (repeatable; default 4, 8, 16)")
    command.add_argument("--noise", type=float, action="append", metavar="LEVELS",
                         help="an image noise of the calibration views, in grey levels "
                         "(repeatable; default 0, 24, 64)")
    command.add_argument("--law", action="append", choices=list(LAWS),
                         help="a law to servo with (repeatable; default all)")
    add_run_options(command)
    command.set_defaults(run=run_calibration_to_servo)


def run_calibration(args) -> int:
    scenario = scenario_from_args(args, "eye-in-hand", ())
    with study_folder(args, "calibrate-camera", "a calibration",
                      lambda names: any(name in names for name in FILES)) as out:
        with progress_bar(args.views, "view", "rendered", not args.quiet) as count:
            report = calibrate_camera(scenario.camera, args.views, out, args.seed,
                                      BOARDS[args.board], count.update)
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
    with study_folder(args, "calibrate-hand-eye", "a calibration",
                      lambda names: any(name in names for name in hand_eye.FILES)) as out:
        with progress_bar(args.poses, "posture", "rendered", not args.quiet) as count:
            report = hand_eye.calibrate_hand_eye(scenario, args.poses, out, args.seed,
                                                 args.method, args.joint_noise_deg,
                                                 BOARDS[args.board], count.update)
    print(f"{len(report['poses_used'])} of {report['poses']} postures used; "
          f"{report['estimated']} against the truth:")
    for name, entry in report["methods"].items():
        mark = "  (hand_eye.yaml)" if name == report["method"] else ""
        print(f"  {name:<11}{entry['translation_error_mm']:8.3f} mm "
              f"{entry['rotation_error_deg']:8.4f} deg{mark}")
    for name in hand_eye.FILES:
        print(f"  wrote {out / name}")
    return 0


def run_calibration_to_servo(args) -> int:
    if args.resume and args.out is None:
        raise FieldError("--resume", "needs --out DIR, the folder of the study to resume")
    from diagrams.studies import calibration_to_servo as study  # pandas and Dask, only for a sweep
    from diagrams.sweep.execute import default_out_dir, sweep
    from diagrams.sweep.spec import load_sweep, plan_sweep
    spec = load_sweep(study.STUDY)
    for name, values in ((study.VIEWS, args.views), (study.NOISE, args.noise),
                         (study.LAW, args.law)):
        if values:
            spec.grid[name] = list(dict.fromkeys(values))
    out = args.out if args.out is not None else default_out_dir(spec)
    try:
        table = sweep(spec, out, args.workers, resume=args.resume, progress=not args.quiet,
                      overwrite=args.overwrite, limit=args.limit)
    except KeyboardInterrupt:
        LOGGER.warning("ibvs-sim: interrupted; the runs finished are in %s (--resume --out %s "
                       "goes on)", out, out)
        return 130
    rows, paths = study.write_study(plan_sweep(spec), table, out)
    print(study.markdown(rows), end="")
    for path in paths:
        print(f"  wrote {path}")
    return 1 if (table["status"] == "error").any() else 0
