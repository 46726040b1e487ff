"""What every `ibvs-sim` run command shares: its options, the scenario they make, running it,
writing its results and printing its summary.

The scenario of a command is its built-in scenario file, then ``--config FILE``, then
``--scenario-text 'YAML'``, then the command's flags, which are sugar over the same fields
(``--gain`` sets ``controller.gain``). ``--print-scenario`` prints the resolved scenario and
exits. Exit status of a run: 0 when it converged, 1 when it ended otherwise (the status is
printed), 2 on bad input.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path

from cameras.config import CAMERA_KINDS
from diagrams.outputs.console import LOGGER, Progress
from diagrams.outputs.files import (METRICS_FILE, SCENARIO_FILE, SERIES_FILE, gather_media,
                                   new_results_dir, save_run, write_json, write_npz)
from diagrams.outputs.folder_lock import FolderLock, held_files
from diagrams.outputs.page_process import PageProcess
from diagrams.outputs.summary import summary
from diagrams.scenarios.loop import RunHook
from diagrams.run.result import RunResult
from diagrams.run.runner import one_line, run_loop
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.families.base import RENDERED_TOLERANCE_PX
from diagrams.scenarios.registry import build, load_scenario
from ibvs.ibvs_law import INTERACTIONS
from ibvs.validation import FieldError

# Flags that set a scenario field: (attribute of args, dotted field).
IBVS_FLAGS = (("period", "controller.period"), ("interaction", "controller.interaction"),
              ("gain", "controller.gain"), ("tolerance_px", "controller.tolerance_px"),
              ("max_time", "max_time"), ("camera", "camera.kind"))


def add_scenario_options(parser) -> None:
    """``--config``, ``--scenario-text`` and ``--print-scenario``: every scenario command's."""
    parser.add_argument("--config", type=Path, metavar="FILE", help="scenario YAML file, over "
                        "the command's built-in scenario (a run folder's scenario.yaml "
                        "reproduces that run)")
    parser.add_argument("--scenario-text", metavar="YAML", help="scenario fields as YAML, "
                        "over --config (e.g. '{controller: {gain: 1.0}}')")
    parser.add_argument("--print-scenario", action="store_true", help="print the fully "
                        "resolved scenario as YAML and exit")


def add_output_options(parser) -> None:
    parser.add_argument("--json", type=Path, help="write the metrics here")
    parser.add_argument("--npz", type=Path, help="write the time series here")
    parser.add_argument("--out", type=Path, help="results folder (default: a new folder under "
                        "results/ when neither --json nor --npz is given)")
    parser.add_argument("--overwrite", action="store_true", help="let --out replace the run "
                        "a folder already holds")
    parser.add_argument("--report", action="store_true", help="write the run's page, "
                        "report.html, into its results folder (the default when the run has "
                        "one)")
    parser.add_argument("--no-report", action="store_true", help="write no page")
    add_plots_option(parser)


def add_plots_option(parser) -> None:
    """Adds ``--plots DIR`` to a run command: write the figures of the run into DIR."""
    parser.add_argument("--plots", type=Path, metavar="DIR",
                        help="write the figures of the run (PNG) into DIR")


def add_video_option(parser) -> None:
    """Adds ``--video FILE`` to a run command."""
    parser.add_argument("--video", type=Path, metavar="FILE", help="write the rendered "
                        "camera's view with the detected (green) and desired (blue) features, "
                        "as .mp4 or .gif")


def add_meshcat_options(parser) -> None:
    """Adds ``--meshcat``, ``--meshcat-wait`` and ``--meshcat-html FILE`` to a run command."""
    parser.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat "
                        "(prints the URL; paced at real time; it closes when the run ends)")
    parser.add_argument("--meshcat-wait", action="store_true", help="with --meshcat: keep "
                        "serving the replay after the run, until Ctrl-C")
    parser.add_argument("--meshcat-html", type=Path, metavar="FILE", help="save a replay of "
                        "the run in Meshcat as a standalone HTML file")


def add_run_options(parser) -> None:
    """The options of the IBVS run commands (eye-in-hand, free-camera, example-7.x)."""
    add_scenario_options(parser)
    parser.add_argument("--period", type=float, help="override controller.period (0 = continuous)")
    parser.add_argument("--interaction", choices=INTERACTIONS, help="override "
                        "controller.interaction")
    parser.add_argument("--gain", type=float, help="override controller.gain")
    parser.add_argument("--tolerance-px", type=float, help="override controller.tolerance_px")
    parser.add_argument("--max-time", type=float, help="override max_time (s)")
    add_output_options(parser)
    add_video_option(parser)
    add_meshcat_options(parser)


def add_camera_option(parser) -> None:
    parser.add_argument("--camera", choices=CAMERA_KINDS, help="override camera.kind; a "
                        f"rendered camera stops on a {RENDERED_TOLERANCE_PX:g} px error unless "
                        "the scenario or --tolerance-px sets another")


def flag_overrides(args, flags) -> dict:
    """The dotted fields that the given ``flags`` (attribute, field) set."""
    return {field: getattr(args, attribute) for attribute, field in flags
            if getattr(args, attribute, None) is not None}


def scenario_from_args(args, name: str, flags=IBVS_FLAGS, customize=None):
    """The scenario of a command: built-in ``name``, ``--config``, ``--scenario-text``, the
    ``flags`` and then ``customize(scenario, args)`` for structured ones; validated."""
    scenario = load_scenario(name, args.config, args.scenario_text,
                             flag_overrides(args, flags), validate=customize is None)
    if customize is not None:
        customize(scenario, args)
        scenario.validate()
    return scenario


def hooks_from_args(args) -> list[RunHook]:
    """What the run drives besides its records: the camera video, Meshcat."""
    hooks = []  # each imported only when a run asks for it
    if getattr(args, "video", None) is not None:
        from diagrams.outputs.video import CameraVideo
        hooks.append(CameraVideo(args.video))
    if getattr(args, "meshcat", False) or getattr(args, "meshcat_html", None) is not None:
        from diagrams.outputs.meshcat import MeshcatView
        hooks.append(MeshcatView(args.meshcat, args.meshcat_html))
    return hooks


def run_command(args, name: str, flags=IBVS_FLAGS, customize=None, describe=None) -> int:
    """Runs the scenario of the command, writes what the options ask for and prints a
    summary; the exit status says whether it converged."""
    scenario = scenario_from_args(args, name, flags, customize)
    if args.print_scenario:
        print(scenario_yaml(scenario), end="")
        return 0
    if args.report and args.out is None and (args.json is not None or args.npz is not None):
        raise FieldError("--report", "needs a results folder: give --out, or neither "
                         "--json nor --npz")
    if getattr(args, "meshcat_wait", False) and not args.meshcat:
        raise FieldError("--meshcat-wait", "needs --meshcat (it keeps the live view open)")
    check_output_paths(args)
    has_folder = args.out is not None or (args.json is None and args.npz is None)
    # A process that has matplotlib already (a notebook, the tests) has no import to save,
    # and a fork of a large process costs its copies: it writes the page itself.
    pages = (PageProcess(fork="matplotlib" not in sys.modules)
             if has_folder and not getattr(args, "no_report", False) else None)
    try:
        with run_folder(args):
            hooks = hooks_from_args(args)
            loop = build(scenario, hooks)  # bad input fails here, before any message
            out = args.out
            if out is None and has_folder:
                out = new_results_dir(scenario.name)  # unique: no other command writes it
            LOGGER.info("ibvs-sim: running %s (%s)", scenario.name,
                        (describe or describe_ibvs)(scenario))
            progress = Progress(enabled=not args.quiet)
            try:
                result = run_loop(loop, progress)
            finally:
                progress.close()
            return report_run(args, result, out, hooks, pages)
    finally:
        if pages is not None:
            pages.close()


@contextmanager
def run_folder(args):
    """``--out`` locked for this run (`FolderLock`) while the ``with`` block runs, refused when
    it holds an earlier run unless ``--overwrite``; nothing to lock without ``--out``."""
    if args.out is None:
        yield
        return
    with FolderLock(args.out):
        if (Path(args.out) / METRICS_FILE).exists() and not getattr(args, "overwrite", False):
            raise FieldError("--out", f"{args.out} already holds a run; give --overwrite to "
                             "replace it, or another folder")
        yield


def describe_ibvs(scenario) -> str:
    controller = scenario.controller
    law = (f"{controller.interaction} L" if controller.law == "ibvs"
           else f"{controller.law} on the target's pose")
    timing = (f"sampled every {controller.period:g} s" if controller.period > 0
              else "continuous-time law")
    return f"{scenario.camera.kind} camera, {law}, gain {controller.gain:g}, {timing}"


def report_run(args, result: RunResult, out: Path | None, hooks,
               pages: PageProcess | None) -> int:
    """After a run: writes its metrics and series first, then the optional outputs the options
    ask for (one that fails is reported in one line and listed under the metrics'
    ``output_errors``, never costing the rest): the figures, and the page whenever the run has
    a results folder (unless ``--no-report``), by ``pages``. Then prints its
    summary line and, last, the page's path; the exit status says how the run ended."""
    paths = write_outputs(args, result, out)
    for path in paths:
        print(f"  wrote {path}")
    for path in (getattr(args, "video", None), getattr(args, "meshcat_html", None)):
        if path is not None and Path(path).is_file():
            print(f"  wrote {path}")
    optional = []
    if args.plots is not None:
        def figures():
            from diagrams.outputs.plots import write_figures  # matplotlib: only when drawn
            return write_figures(result.series, result.metrics, args.plots)
        optional.append(("--plots", figures))
    page = None
    if out is not None and not getattr(args, "no_report", False):
        def report():
            nonlocal page
            result.metrics.update(gather_media(out, result.metrics))
            write_json(out / METRICS_FILE, result.metrics)
            page = pages.write(out)
            return [page]
        optional.append(("--report", report))
    failed = False
    for option, write in optional:
        try:
            for path in write():
                print(f"  wrote {path}")
        except Exception as error:  # noqa: BLE001 -- reported, and the run's files stay
            message = f"{option}: {one_line(error)}"
            LOGGER.warning("ibvs-sim: warning: %s", message)
            result.metrics.setdefault("output_errors", []).append(message)
            failed = True
    if failed or "output_errors" in result.metrics:
        for path in paths:
            if path.name == METRICS_FILE or path == args.json:
                write_json(path, result.metrics)
    print(summary(result.metrics))
    if page is not None:
        print(page)  # the last line: the page to open
    if getattr(args, "meshcat_wait", False):
        from diagrams.outputs.meshcat import MeshcatView
        next(hook for hook in hooks if isinstance(hook, MeshcatView)).wait()
    if result.metrics["status"] == "interrupted":  # as a Ctrl-C outside the run says it
        print("ibvs-sim: interrupted", file=sys.stderr)
    return exit_status(result.metrics["status"])


def exit_status(status: str) -> int:
    """0 converged (or a moving target tracked), 130 interrupted (as a shell reports
    Ctrl-C), 1 any other ending."""
    return {"converged": 0, "tracked": 0, "interrupted": 130}.get(status, 1)


def write_outputs(args, result: RunResult, out: Path | None) -> list[Path]:
    """Writes the run where the options say: the results folder ``out`` (when there is one)
    holding `scenario.yaml`, `metrics.json` and `trajectory.npz`, and ``--json``, ``--npz``.
    Returns the paths written."""
    paths = [] if out is None else save_run(out, result)
    if args.json is not None:
        paths.append(write_json(args.json, result.metrics))
    if args.npz is not None:
        paths.append(write_npz(args.npz, result.series))
    return paths


def check_output_paths(args) -> None:
    """Before a run: every output can be written, none is an input, no two are the same file,
    ValueError naming the option."""
    files = {option: getattr(args, attribute, None) for option, attribute in (
        ("--json", "json"), ("--npz", "npz"), ("--video", "video"),
        ("--meshcat-html", "meshcat_html"))}
    folders = {option: getattr(args, attribute, None) for option, attribute in (
        ("--out", "out"), ("--plots", "plots"))}
    for option, path in {**files, **folders}.items():
        if path is not None:
            check_writable(option, Path(path), folder=option in folders)
    written = {option: Path(path) for option, path in files.items() if path is not None}
    out = getattr(args, "out", None)
    if out is not None:
        written.update({f"--out {name}": Path(out) / name
                        for name in (METRICS_FILE, SERIES_FILE, SCENARIO_FILE)})
    inputs = [Path(path) for path in (getattr(args, "config", None),) if path is not None]
    seen = {}
    for option, path in written.items():
        resolved = path.resolve()
        if any(resolved == source.resolve() for source in inputs):
            raise FieldError(f"{option}", f"would overwrite the input {path}")
        if resolved in seen:
            raise FieldError(f"{option}", f"the same file as {seen[resolved]} (got {path})")
        seen[resolved] = option


def add_study_folder_options(parser, command: str, what: str) -> None:
    """``--out`` and ``--overwrite`` of a command that writes ``what`` into a folder."""
    parser.add_argument("--out", type=Path, help=f"folder for {what}, new or empty (default: "
                        f"a new results/{command}-<time>)")
    parser.add_argument("--overwrite", action="store_true",
                        help=f"let --out replace the {what} a folder already holds")


@contextmanager
def study_folder(args, command: str, what: str, holds):
    """The folder ``--out`` names, locked (`FolderLock`) while the ``with`` block runs (checked
    writable; refused when ``holds(names)``, given the names of the files it holds, says it
    holds ``what`` already, unless ``--overwrite``), or a new ``results/<command>-<time>``."""
    if args.out is not None:
        check_writable("--out", args.out, folder=True)
    out = args.out if args.out is not None else new_results_dir(command)
    with FolderLock(out):
        if holds(held_files(out)) and not args.overwrite:
            raise FieldError("--out", f"{out} already holds {what}; give --overwrite to "
                             "replace it, or another folder")
        yield out


def check_writable(option: str, path: Path, folder: bool) -> None:
    if str(path) in ("", "."):
        raise FieldError(f"{option}", f"must name a {'folder' if folder else 'file'} (got {str(path)!r})")
    if path.exists() and path.is_dir() != folder:
        kind = "a file" if folder else "a folder"
        raise FieldError(f"{option}", f"{path} is {kind}; a {'folder' if folder else 'file'} "
                         "is needed")
    if not folder and path.exists() and not path.is_file():
        raise FieldError(f"{option}", f"{path} is not a regular file (a device or a pipe)")
    ancestor = path if folder and path.exists() else path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise FieldError(f"{option}", f"{ancestor} is a file, so {path} cannot be made")
    if not os.access(ancestor, os.W_OK):
        raise FieldError(f"{option}", f"{ancestor} is not writable (got {path})")
