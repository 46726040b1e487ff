"""What every `ibvs-sim` run command shares: its options, the scenario they make, running it,
writing its results and printing its summary.

Exit status of a run: 0 when it converged, 1 when it ended otherwise (the status is printed),
2 on bad input.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from diagrams.run.ibvs_run import RunHook, RunResult
from diagrams.scenarios.ibvs import (CAMERA_KINDS, RENDERED_TOLERANCE_PX, IbvsScenario,
                                    load_scenario)
from diagrams.outputs.meshcat import MeshcatView, add_meshcat_options
from diagrams.outputs.files import new_results_dir, write_json, write_npz
from diagrams.outputs.plots import add_plots_option, write_figures
from diagrams.outputs.video import CameraVideo, add_video_option
from ibvs.ibvs_law import INTERACTIONS

def add_run_options(parser) -> None:
    parser.add_argument("--config", type=Path, help="scenario YAML file (fields override the "
                        "scenario's defaults)")
    parser.add_argument("--period", type=float, help="override controller.period (0 = continuous)")
    parser.add_argument("--interaction", choices=INTERACTIONS, help="override "
                        "controller.interaction")
    parser.add_argument("--gain", type=float, help="override controller.gain")
    parser.add_argument("--tolerance-px", type=float, help="override controller.tolerance_px")
    parser.add_argument("--max-time", type=float, help="override max_time (s)")
    parser.add_argument("--json", type=Path, help="write the metrics here")
    parser.add_argument("--npz", type=Path, help="write the time series here")
    parser.add_argument("--out", type=Path, help="results folder (default: a new folder under "
                        "results/ when neither --json nor --npz is given)")
    add_plots_option(parser)
    add_video_option(parser)
    add_meshcat_options(parser)


def add_camera_option(parser) -> None:
    parser.add_argument("--camera", choices=CAMERA_KINDS, help="override camera.kind; a "
                        f"rendered camera stops on a {RENDERED_TOLERANCE_PX:g} px error unless "
                        "the scenario or --tolerance-px sets another")


def scenario_from_args(args, defaults: IbvsScenario, customize=None) -> IbvsScenario:
    """The scenario: ``defaults``, then the ``--config`` file, then the command-line options
    (the shared ones, then ``customize(scenario, args)`` for a command's own)."""
    scenario = load_scenario(args.config, defaults)
    for attribute, target, name in (("period", scenario.controller, "period"),
                                    ("interaction", scenario.controller, "interaction"),
                                    ("gain", scenario.controller, "gain"),
                                    ("tolerance_px", scenario.controller, "tolerance_px"),
                                    ("max_time", scenario, "max_time"),
                                    ("camera", scenario.camera, "kind")):
        value = getattr(args, attribute, None)
        if value is not None:
            setattr(target, name, value)
    if customize is not None:
        customize(scenario, args)
    scenario.validate()
    return scenario


def hooks_from_args(args) -> list[RunHook]:
    """What the run drives besides its records: the camera video, Meshcat."""
    hooks = []
    if args.video is not None:
        hooks.append(CameraVideo(args.video))
    if args.meshcat or args.meshcat_html is not None:
        hooks.append(MeshcatView(args.meshcat, args.meshcat_html))
    return hooks


def run_command(args, defaults: IbvsScenario, runner, customize=None) -> int:
    """Runs the scenario (``runner(scenario, progress, hooks)``), writes what the options ask
    for and prints a summary; the exit status says whether it converged."""
    scenario = scenario_from_args(args, defaults, customize)
    hooks = hooks_from_args(args)
    print(f"ibvs-sim: running {scenario.name} ({scenario.camera.kind} camera, "
          f"{scenario.controller.interaction} L, period {scenario.controller.period:g} s)")
    result = runner(scenario, print_progress, hooks)
    return report_run(args, scenario.name, result, summary)


def report_run(args, name: str, result: RunResult, summarize) -> int:
    """After a run with a progress line: writes what the options ask for, then prints
    ``summarize(metrics)``; the exit status says whether the run converged."""
    print(file=sys.stderr)  # ends the progress line
    for path in save_run(args, name, result):
        print(f"  wrote {path}")
    for path in (getattr(args, "video", None), getattr(args, "meshcat_html", None)):
        if path is not None:
            print(f"  wrote {path}")
    if args.plots is not None:
        for path in write_figures(result.series, result.metrics, args.plots):
            print(f"  wrote {path}")
    print(summarize(result.metrics))
    return 0 if result.metrics["converged"] else 1


def save_run(args, name: str, result: RunResult) -> list[Path]:
    """Writes metrics and time series where the options say; by default into a new results
    folder as `metrics.json` and `trajectory.npz`."""
    out = args.out
    if out is None and args.json is None and args.npz is None:
        out = new_results_dir(name)
    paths = []
    if out is not None:
        paths += [write_json(Path(out) / "metrics.json", result.metrics),
                  write_npz(Path(out) / "trajectory.npz", result.series)]
    if args.json is not None:
        paths.append(write_json(args.json, result.metrics))
    if args.npz is not None:
        paths.append(write_npz(args.npz, result.series))
    return paths


def number(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or n/a for a value a run could not measure (None,
    or the infinite start of a running extreme that never got a sample)."""
    return "n/a" if value is None or not np.isfinite(value) else format(value, spec)


def summary(metrics: dict) -> str:
    iterations = metrics["iterations"]
    return (f"  status {metrics['status']} after {metrics['sim_time_s']:.2f} s simulated"
            + (f" (converged at sample {iterations})" if iterations is not None else "")
            + f", wall {metrics['wall_time_s']:.2f} s; final error "
            f"{number(metrics['final_error_px'], '.3g')} px; max depth "
            f"{number(metrics['max_depth'], '.4g')}; min singular value "
            f"{number(metrics['min_singular_value'], '.3g')}"
            + (f"; {metrics['error']}" if "error" in metrics else ""))


def print_progress(t: float, max_time: float) -> None:
    """One line to stderr, rewritten in place, about once per simulated second."""
    print(f"\r  t = {t:6.2f} s of at most {max_time:g} s", end="", file=sys.stderr, flush=True)
