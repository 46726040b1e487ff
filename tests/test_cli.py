"""The `ibvs-sim` command line: outputs of a run, and bad input as one line with exit status 2."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from diagrams.cli.main import main
from diagrams.scenarios.free_camera import build_free_camera
from diagrams.scenarios.registry import load_scenario

REQUIRED_METRICS = ("status", "converged", "iterations", "sim_time_s", "wall_time_s",
                    "build_time_s", "final_error_norm", "final_error_px", "max_depth",
                    "min_singular_value", "camera_pose_final")


def test_free_camera_writes_metrics_and_series(tmp_path, capsys):
    status = main(["free-camera", "--json", str(tmp_path / "m.json"),
                   "--npz", str(tmp_path / "t.npz")])
    assert status == 0
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert set(REQUIRED_METRICS) <= set(metrics) and metrics["status"] == "converged"
    series = np.load(tmp_path / "t.npz")
    assert series["p_CP"].shape == (metrics["iterations"] + 1, 4, 3)
    assert series["features_px"].shape == (metrics["iterations"] + 1, 4, 2)
    assert "status converged" in capsys.readouterr().out


@pytest.mark.slow
def test_table_7_1_sampled_writes_json(tmp_path):
    assert main(["table-7-1", "--period", "0.1", "--max-time", "30",
                 "--json", str(tmp_path / "table.json")]) == 0
    table = json.loads((tmp_path / "table.json").read_text())
    assert len(table["rows"]) == 5 and table["law"].startswith("sampled")


@pytest.mark.slow
def test_a_run_that_does_not_converge_still_writes_metrics(tmp_path):
    status = main(["example-7.1", "--angle-deg", "180", "--period", "0.04", "--interaction",
                   "mean", "--out", str(tmp_path)])
    assert status == 1
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "stalled"
    assert (tmp_path / "trajectory.npz").exists()


BAD_CONFIGS = {
    "camera: {fx: 0}": "camera.fx: must be > 0",
    "camera: {cx: 1000}": "camera.cx: must lie inside the image",
    "camera_pose_desired: {translation: [0, 0, 1]}": "behind the camera",
    "controller: {interaction: median}": "controller.interaction: must be one of",
    "target_points: [[0, 0, 0], [0.1, 0, 0]]": "at least 3 distinct points",
    "controller: {gain: [1": "not valid YAML",
    "no_such_field: 1": "no_such_field: unknown field; allowed: kind, name",
    "controller: {gain: fast}": "controller.gain: must be a number (got fast)",
    "camera: 5": "camera: must be a mapping of kind, width",
    "camera_pose_initial: {rotation: !AngleAxis {angle_deg: 5, axis: [0, 0, 0]}}":
        "camera_pose_initial.rotation.axis: must not be zero",
    "camera_pose_initial: {translation: [.nan, 0, -1]}":
        "camera_pose_initial.translation[0]: must be a finite number",
    "controller: {gain: 1}\ncontroller: {gain: 2}": "controller: is given twice",
    "target_points: [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]": "must not lie on one line",
    "camera_pose_desired: {translation: [0.5, 0, -0.75]}": "falls outside the 640 x 480 image",
    "controller: {tolerance: 1.0e300}": "controller.tolerance: must be < 1",
    "controller: {gain: 1.0e300}": "controller.gain: must be at most 10000",
    "camera: {kind: rendered, skew: 3}": "camera.skew: must be 0 with kind rendered",
    "camera: {kind: rendered, noise_seed: -1}": "camera.noise_seed: must be an integer >= 0",
    "desired_features_px: [[900, 0], [0, 0], [10, 10], [0, 10]]":
        "desired_features_px: must lie inside the 640 x 480 image",
    "desired_features_px: [[1, 2]]": "desired_features_px: must hold one finite",
    "desired_features_px: [[300, 200], [300, 200], [400, 300], [400, 300]]":
        "desired_features_px: the desired image's interaction matrix",
    "camera: {kind: rendered, depth_max: 0.5}": "camera.depth_max: extractor.depth_source",
    "camera: {kind: rendered}\ntarget_points: [[0, 0, 0], [0.1, 0, 0.02], [0, 0.1, 0], "
    "[0.1, 0.1, 0]]": "target_points: camera.kind rendered draws the dots on one planar board",
}


@pytest.mark.parametrize("text, message", BAD_CONFIGS.items())
def test_bad_config_is_one_line_and_status_2(tmp_path, capsys, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n")
    assert main(["free-camera", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    cli_message = re.sub(r"^([^\s:]+) must", r"\1: must", message)  # the field first, then what
    assert cli_message in err and err.count("\n") == 1 and "Traceback" not in err
    with pytest.raises(ValueError, match=re.escape(message.split(" must")[0])):
        build_free_camera(load_scenario("free-camera", path, validate=False))


@pytest.mark.parametrize("argv", [["no-such-scenario"], ["free-camera", "--bogus"],
                                  ["free-camera", "--interaction", "median"]])
@pytest.mark.slow
def test_bad_arguments_are_one_line_and_status_2(argv):
    result = subprocess.run([sys.executable, "-m", "diagrams.cli.main", *argv],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.startswith("ibvs-sim: error:") and result.stderr.count("\n") == 1


@pytest.mark.slow
def test_plain_ibvs_sim_runs_the_eye_in_hand_main_job(tmp_path, capsys):
    assert main(["--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["scenario"] == "eye-in-hand" and metrics["camera_kind"] == "rendered"
    assert metrics["status"] == "converged"
    assert np.load(tmp_path / "trajectory.npz")["q"].shape[1] == 6
    captured = capsys.readouterr()
    assert "status converged" in captured.out and "t = " in captured.err  # progress


def test_eye_in_hand_options_override_the_config_file(tmp_path, capsys):
    path = tmp_path / "arm.yaml"
    path.write_text("joint_controller: passivity\nmax_time: 0.2\ncamera: {kind: synthetic}\n")
    assert main(["eye-in-hand", "--config", str(path), "--controller", "pd-gravity",
                 "--json", str(tmp_path / "m.json")]) == 1
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["joint_controller"] == "pd-gravity" and metrics["status"] == "max_time"
    assert main(["eye-in-hand", "--occlude", "9", "1", "2"]) == 2
    assert "occlusion.dot: must be < 4" in capsys.readouterr().err


def test_help_lists_every_scenario(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for command in ("eye-in-hand", "free-camera", "example-7.1", "example-7.2", "table-7-1",
                    "example-6.6", "example-6.9", "example-7.4", "example-7.5", "plot"):
        assert command in out


def test_progress_off_a_terminal_is_plain_lines_and_quiet_silences_it(tmp_path, capsys):
    assert main(["free-camera", "--max-time", "3", "--json", str(tmp_path / "m.json")]) == 1
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert lines[0].startswith("ibvs-sim: running free-camera")
    assert [line.split("of")[0].strip() for line in lines[1:]] == [
        "t =   1.00 s", "t =   2.00 s", "t =   3.00 s"]
    assert main(["free-camera", "--max-time", "3", "--quiet",
                 "--json", str(tmp_path / "m.json")]) == 1
    captured = capsys.readouterr()
    assert captured.err == "" and "status max_time" in captured.out


def test_progress_on_a_terminal_is_a_bar():
    import io

    from diagrams.outputs.console import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    progress = Progress(stream=stream)
    for t in (1.0, 2.0, 4.0):
        progress(t, 4.0)
    progress.close()
    assert "100%|" in stream.getvalue() and "4.00/4 s" in stream.getvalue()


def test_verbosity_sets_our_logger_and_drakes_alike():
    import logging

    from diagrams.outputs.console import configure_logging

    for options, level in (({}, logging.INFO), ({"verbose": True}, logging.DEBUG),
                           ({"quiet": True}, logging.WARNING)):
        configure_logging(**options)
        assert logging.getLogger("ibvs").level == logging.getLogger("drake").level == level
        assert len(logging.getLogger().handlers) == 1
    configure_logging()


@pytest.mark.parametrize("argv, message", [
    (["example-7.5", "--camera", "synthetic", "--gains", "-1,4"],
     "--gains: g0 of -1,4 must be > 0"),
    (["free-camera", "--gain", "-1e3"], "controller.gain: must be > 0 (got -1000.0)"),
    (["free-camera", "--max-time", "-.5"], "max_time: must be > 0 (got -0.5)"),
])
def test_a_value_that_starts_with_a_minus_is_a_value(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.slow
def test_plot_names_a_damaged_member_of_the_series(tmp_path, capsys):
    import io
    import zipfile

    assert main(["free-camera", "--max-time", "0.2", "--out", str(tmp_path / "run"), "-q"]) == 1
    path = tmp_path / "run" / "trajectory.npz"
    members = dict(np.load(path))
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in members.items():
            data = io.BytesIO()
            np.save(data, value)
            archive.writestr(f"{name}.npy", b"not an array" if name == "features"
                             else data.getvalue())
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "trajectory.npz: member features is not an array" in err and err.count("\n") == 1


def test_a_ctrl_c_that_a_library_swallows_still_ends_the_command_130(tmp_path, capsys,
                                                                    monkeypatch):
    # As numba's optional import of scipy does with a Ctrl-C that lands in it (CI, once):
    # the KeyboardInterrupt caught and dropped, the command goes on to its end.
    from diagrams.scenarios.free_camera import FreeCameraScenario
    resolve = FreeCameraScenario.resolve

    def swallowing(self):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        return resolve(self)
    monkeypatch.setattr(FreeCameraScenario, "resolve", swallowing)
    assert main(["free-camera", "--camera", "synthetic", "--max-time", "0.2", "--no-report",
                 "--out", str(tmp_path / "out"), "-q"]) == 130
    assert capsys.readouterr().err == "ibvs-sim: interrupted\n"


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.2, 0.5, 0.8, 1.1, 1.5])
def test_a_ctrl_c_while_the_command_starts_is_one_line(delay, tmp_path):
    # Early on, the Ctrl-C lands in an import: pydrake turns it into an ImportError.
    process = subprocess.Popen(
        [str(Path(sys.executable).with_name("ibvs-sim")), "free-camera", "--out",
         str(tmp_path / "out"), "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=os.setsid)
    time.sleep(delay)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "ibvs-sim: interrupted"


DROPPED_CTRL_C = """
import sys, time
from diagrams.cli import main as cli
sys.unraisablehook = cli.interrupts_kept(sys.unraisablehook)
class Callback:  # a Ctrl-C that lands where Python must drop it (a C callback; here, __del__)
    def __del__(self):
        raise KeyboardInterrupt
Callback()
try:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        pass
except KeyboardInterrupt:
    sys.exit(130)
"""


def test_a_ctrl_c_that_python_drops_still_interrupts_the_command():
    """Caught by the unraisable hook, the Ctrl-C is raised again where Python runs (it once
    re-raised it inside the hook, where Python dropped it a second time: the command ran on
    and ended 0)."""
    process = subprocess.run([sys.executable, "-c", DROPPED_CTRL_C], capture_output=True,
                             text=True, timeout=60)
    assert process.returncode == 130 and "Traceback" not in process.stderr, process.stderr


def test_every_listed_command_has_its_own_options(capsys):
    """`ibvs-sim --help` lists the commands from a table without importing their modules;
    each one listed is added, with its options, by the module that runs it."""
    with pytest.raises(SystemExit):
        main(["--help"])
    listing = capsys.readouterr().out.split("options:")[0]
    names = re.findall(r"^    (\S+)", listing, re.MULTILINE)
    assert len(names) == 22 and names[0] == "eye-in-hand"
    for name in names:
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        out = capsys.readouterr().out
        assert exit_info.value.code == 0 and out.startswith(f"usage: ibvs-sim {name} "), name
        assert "--verbose" in out, name


@pytest.mark.parametrize("argv, unused", [
    (["--help"], ("pydrake", "numba", "matplotlib", "cv2", "diagrams.cli.run_commands")),
    (["--version"], ("pydrake", "numba", "matplotlib", "cv2")),
    (["eye-in-hand", "--print-scenario"], ("matplotlib", "imageio", "dask", "numba",
                                            "llvmlite")),
    (["free-camera", "--max-time", "0.1", "--no-report", "--json", "{tmp}/m.json", "-q"],
     ("matplotlib", "imageio", "dask")),
    pytest.param(["free-camera", "--max-time", "0.1", "--out", "{tmp}/run", "-q"],
                 ("matplotlib", "imageio", "dask"), marks=pytest.mark.skipif(
                     (os.cpu_count() or 1) < 2, reason="one core: the page is drawn in process")),
])
def test_a_command_imports_only_what_it_uses(argv, unused, tmp_path):
    """`ibvs-sim --help` and `--version` read the command table alone; printing a scenario
    (its check included) calls no compiled function, so numba is not imported; a run without
    a page never imports the figures' matplotlib, and one with a page leaves it to the
    process it forked as it started (`diagrams.outputs.page_process`)."""
    script = ("import sys\nfrom diagrams.cli.main import main\ntry:\n"
              f"    main({[word.format(tmp=tmp_path) for word in argv]!r})\n"
              "except SystemExit:\n    pass\n"
              "print(' '.join(sorted(sys.modules)))")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    loaded = set(result.stdout.split("\n")[-2].split())
    assert "diagrams.cli.main" in loaded, result.stderr
    if "--out" in argv:
        assert len(list((tmp_path / "run" / "figures").glob("*.png"))) >= 4
        assert (tmp_path / "run" / "report.html").is_file()
    assert not {name for name in loaded if name.split(".")[0] in unused or name in unused}


def test_a_count_off_a_terminal_is_a_line_every_few_seconds(monkeypatch):
    import io

    from diagrams.outputs import console

    stream = io.StringIO()  # not a terminal: a log file, CI
    with console.progress_bar(264, "run", "sweep", stream=stream) as bar:
        for _ in range(263):
            bar.update()
        bar.refresh()
        bar.update()
    text = stream.getvalue()
    assert "\r" not in text and text.splitlines() == ["  sweep: 264/264 runs (0 s)"]
    monkeypatch.setattr(console, "PLAIN_COUNT_PERIOD_S", 0.0)  # every update is due
    stream = io.StringIO()
    with console.progress_bar(2, "scenario", "planning", stream=stream) as bar:
        bar.update()
        bar.update()
    assert stream.getvalue().splitlines() == [
        "  planning: 1/2 scenarios (0 s)", "  planning: 2/2 scenarios (0 s)"]
    quiet = io.StringIO()
    with console.progress_bar(3, "run", "sweep", enabled=False, stream=quiet) as bar:
        bar.update(3)
    assert quiet.getvalue() == ""
