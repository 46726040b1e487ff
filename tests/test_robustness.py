"""Nothing is lost: Ctrl-C ends a run `interrupted` with its files, runs started together get
their own folders (or, on one folder, one of them is refused), files are written whole, and an optional output that fails costs nothing
else."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from diagrams.cli.main import main
from diagrams.outputs.files import write_npz
from diagrams.outputs.folder_lock import LOCK_FILE


def ibvs_sim(*args, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "diagrams.cli.main", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_sigint_ends_the_run_interrupted_with_its_files(tmp_path):
    run = ibvs_sim("eye-in-hand", "--camera", "synthetic", "--max-time", "60", "--out", "run",
                   cwd=tmp_path)
    for line in run.stderr:  # the progress lines: one per simulated second
        if line.strip().startswith("t =   1.00"):
            break
    run.send_signal(signal.SIGINT)
    out, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert "Traceback" not in err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 1.0 <= metrics["sim_time_s"] < 30.0
    series = np.load(tmp_path / "run" / "trajectory.npz")
    assert len(series["t"]) > 20 and "status interrupted" in out


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_runs_started_together_get_their_own_folders(tmp_path):
    runs = [ibvs_sim("free-camera", "--max-time", "0.5", "--quiet", cwd=tmp_path)
            for _ in range(2)]
    for run in runs:
        run.communicate(timeout=120)
        assert run.returncode == 1  # max_time
    folders = sorted(path for path in (tmp_path / "results").iterdir() if not path.is_symlink())
    assert len(folders) == 2  # and results/latest, naming one of them
    for folder in folders:
        assert json.loads((folder / "metrics.json").read_text())["status"] == "max_time"
        assert np.load(folder / "trajectory.npz")["t"][-1] == 0.44


def test_a_series_file_is_written_whole_at_the_name_given(tmp_path):
    path = write_npz(tmp_path / "traj.dat", {"t": np.arange(3.0)})
    assert path.name == "traj.dat" and sorted(p.name for p in tmp_path.iterdir()) == ["traj.dat"]
    np.testing.assert_array_equal(np.load(path)["t"], [0.0, 1.0, 2.0])


@pytest.mark.slow
def test_a_failing_optional_output_is_listed_and_costs_nothing(tmp_path, capsys):
    # A folder where a figure goes: the check before the run cannot see it, writing fails.
    (tmp_path / "plots" / "image_trajectories.png").mkdir(parents=True)
    status = main(["free-camera", "--out", str(tmp_path / "run"),
                   "--plots", str(tmp_path / "plots")])
    assert status == 0  # the run converged; its figures could not be written
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "converged"
    (error,) = metrics["output_errors"]
    assert error.startswith("--plots: ")
    err = capsys.readouterr().err
    assert err.count("ibvs-sim: warning: --plots:") == 1


def test_output_paths_are_checked_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "config.yaml").write_text("max_time: 0.1\n")
    cases = {
        ("--json", "afile/m.json"): "--json: afile is a file",
        ("--json", "."): "--json: must name a file",
        ("--json", str(tmp_path)): "is a folder; a file is needed",
        ("--json", "/dev/null"): "is not a regular file",
        ("--out", "afile"): "--out: afile is a file",
        ("--plots", "afile"): "--plots: afile is a file",
        ("--json", "r.npz", "--npz", "r.npz"): "--npz: the same file as --json",
        ("--config", "config.yaml", "--json", "config.yaml"): "would overwrite the input",
    }
    for options, message in cases.items():
        assert main(["free-camera", "--max-time", "0.1", *options]) == 2, options
        err = capsys.readouterr().err
        assert err.startswith(f"ibvs-sim: error: ") and message in err and err.count("\n") == 1
    assert sorted(path.name for path in tmp_path.iterdir()) == ["afile", "config.yaml"]


@pytest.mark.slow
def test_a_folder_that_holds_a_run_is_kept_unless_overwrite(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert main(["free-camera", "--max-time", "0.1", "--quiet", "--out", out]) == 1
    first = (tmp_path / "run" / "metrics.json").read_text()
    assert main(["free-camera", "--max-time", "0.2", "--quiet", "--out", out]) == 2
    assert "already holds a run; give --overwrite" in capsys.readouterr().err
    assert (tmp_path / "run" / "metrics.json").read_text() == first
    assert main(["free-camera", "--max-time", "0.2", "--quiet", "--out", out,
                 "--overwrite"]) == 1
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["sim_time_s"] == 0.2


@pytest.mark.parametrize("command", [
    ["free-camera", "--max-time", "0.1"], ["calibrate-camera", "--views", "4"],
    ["calibrate-hand-eye", "--poses", "4"], ["compare-laws", "--case", "rotation-90"]])
def test_a_folder_another_command_is_writing_is_refused_naming_it(tmp_path, capsys, command):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).write_text(f"{socket.gethostname()} {os.getpid()}\n")  # alive
    assert main([*command, "--quiet", "--out", str(out)] if command[0] == "free-camera" else
                [*command, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"ibvs-sim: error: --out: {out} is being written by another command "
                   f"(process {os.getpid()}); wait for it, or give another folder\n")
    assert sorted(path.name for path in out.iterdir()) == [LOCK_FILE]  # nothing written


def test_two_runs_started_together_on_one_folder_lose_nothing(tmp_path):
    """Both processes start before either has written: one writes the folder, the other is
    refused (the folder is being written, or it holds a run by then), and the lock is gone."""
    out = tmp_path / "same"
    runs = [ibvs_sim("eye-in-hand", "--camera", "synthetic", "--max-time", "0.2", "--no-report",
                     "--quiet", "--out", str(out), cwd=tmp_path) for _ in range(2)]
    ends = sorted((run.wait(timeout=120), run.stderr.read()) for run in runs)
    assert [status for status, _ in ends] == [1, 2], ends
    assert re.fullmatch(r"ibvs-sim: error: --out: \S+ (is being written by another command "
                        r"\(process \d+\); wait for it, or give|already holds a run; give "
                        r"--overwrite to replace it, or) another folder\n", ends[1][1]), ends
    assert sorted(path.name for path in out.iterdir()) == [
        "metrics.json", "scenario.yaml", "trajectory.npz"]


def test_config_files_that_are_not_yaml_text_are_named(tmp_path, capsys):
    (tmp_path / "binary.yaml").write_bytes(b"\x00\x01\x02")
    (tmp_path / "latin1.yaml").write_bytes("name: caf\xe9\n".encode("latin-1"))
    (tmp_path / "folder.yaml").mkdir()
    cases = {"missing.yaml": "no such file", "folder.yaml": "not a file",
             "binary.yaml": "a binary file", "latin1.yaml": "not UTF-8"}
    for name, message in cases.items():
        assert main(["free-camera", "--config", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("ibvs-sim: error: --config: ") and message in err, err
        assert str(tmp_path / name) in err and err.count("\n") == 1


@pytest.mark.slow
def test_a_stdout_that_cannot_be_written_is_one_line(tmp_path):
    with open("/dev/full", "w") as full:
        run = subprocess.run([sys.executable, "-m", "diagrams.cli.main", "free-camera",
                              "--max-time", "0.2", "--quiet", "--out", str(tmp_path / "run")],
                             stdout=full, stderr=subprocess.PIPE, text=True)
    assert run.returncode == 2
    assert run.stderr == "ibvs-sim: error: stdout: No space left on device\n"
    assert (tmp_path / "run" / "metrics.json").is_file()  # the run's files are there


def test_review_cases_exit_2_naming_the_field(tmp_path, capsys):
    cases = {("free-camera", "--scenario-text", "{simulator: {start_time: 5}}"):
             "simulator.start_time: must be 0",
             ("free-camera", "--scenario-text", "{name: a/b}"): "name: must be a plain name",
             ("free-camera", "--scenario-text", "{camera: {noise_seed: 1.0e30}}"):
             "camera.noise_seed: must be an integer",
             ("free-camera", "--scenario-text", "{target_points: [[0, 0, 0], [1, 0]]}"):
             "target_points: must have rows of one length"}
    for argv, message in cases.items():
        assert main([*argv, "--json", str(tmp_path / "m.json")]) == 2
        err = capsys.readouterr().err
        assert err == f"ibvs-sim: error: {err.split('error: ')[1]}" and message in err, err
    assert not (tmp_path / "m.json").exists()


def test_table_7_1_flags_leave_the_scenario_alone_unless_given(capsys):
    assert main(["table-7-1", "--scenario-text", "{controller: {period: 0.04}, max_time: 5}",
                 "--print-scenario"]) == 0
    text = capsys.readouterr().out
    assert "period: 0.04" in text and "max_time: 5.0" in text


def test_a_hidden_point_at_zero_depth_does_not_stop_the_law():
    from ibvs.ibvs_law import IbvsLaw, IbvsSettings
    s_desired = np.array([-0.1, -0.1, 0.1, -0.1, 0.1, 0.1, -0.1, 0.1])
    law = IbvsLaw(IbvsSettings(), s_desired, np.ones(4))
    step = law.step(s_desired + 0.01, np.array([1.0, 1.0, 1.0, 0.0]),
                    np.array([True, True, True, False]))
    assert step.status == "ok" and np.all(np.isfinite(step.twist))


@pytest.mark.slow
def test_results_latest_names_the_newest_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    folders = []
    for _ in range(2):
        assert main(["free-camera", "--max-time", "0.1", "--quiet", "--no-report"]) == 1
        folders = sorted(path for path in (tmp_path / "results").iterdir()
                         if path.name != "latest")
        latest = tmp_path / "results" / "latest"
        assert latest.is_symlink() and latest.resolve() == folders[-1].resolve()
    assert len(folders) == 2
    assert main(["free-camera", "--config", "results/latest/scenario.yaml", "--max-time", "0.1",
                 "--quiet", "--out", "again"]) == 1
