"""`ibvs-sim replay LOG --out DIR`: the LCM log of a run beside an arm as a run folder with
its page."""

from __future__ import annotations

from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import add_study_folder_options, study_folder
from diagrams.outputs.files import METRICS_FILE


def add_commands(subparsers) -> None:
    parser = add_command(subparsers, "replay")
    parser.add_argument("log", type=Path, metavar="LOG", help="an LCM log the controller "
                        "wrote (station.log_file, or --lcm-log of eye-in-hand)")
    add_study_folder_options(parser, "replay", "a run")
    parser.set_defaults(run=run_replay)


def run_replay(args) -> int:
    from diagrams.run.replay import replay
    from diagrams.outputs.report import write_report
    with study_folder(args, "replay", "a run", lambda names: METRICS_FILE in names) as out:
        result = replay(args.log, Path(out))
        page = write_report(out)
    metrics = result.metrics
    print(f"  {metrics['status']}: {metrics['status_messages']} statuses over "
          f"{metrics['sim_time_s']:.2f} s, {metrics['image_messages']} images, "
          f"{metrics['command_messages']} commands")
    print(page)
    return 0
