"""Sweeps (diagrams.sweep): the file, its runs, Dask execution, resume, faults, outputs, and
the command, checked against runs made one at a time."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from diagrams.cli.main import main
from diagrams.run.runner import run
from diagrams.sweep.execute import sweep
from diagrams.sweep.overrides import apply_values
from diagrams.sweep.spec import builtin_sweeps, load_sweep, plan_sweep
from diagrams.sweep.summary import run_groups

POSES = """
scenario: visp-4pts
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.3, -0.2, -1.1], max: [0.2, 0.2, -0.8]}
    rotation: !Rpy {deg: !UniformVector {min: [-10, -10, -80], max: [10, 10, 80]}}
  controller.tolerance: 1.0e-4
  max_time: 30.0
grid:
  controller.interaction: [current, desired]
samples: 20
seed: 7
"""


def write(tmp_path: Path, text: str, name: str = "poses.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def one_at_a_time(plan, run_spec) -> dict:
    """The run's metrics from the Drake diagram, from its template and values."""
    scenario = apply_values(plan.templates[run_spec.template].scenario(), run_spec.values)
    return run(scenario).metrics


def test_the_plan_crosses_cases_samples_and_grid_with_common_random_numbers(tmp_path):
    text = POSES.replace("samples: 20", "samples: 3") + """
cases:
  - {controller.gain: 0.5}
  - {controller: {gain: 1.0}}
"""
    plan = plan_sweep(load_sweep(write(tmp_path, text)))
    assert len(plan.runs) == 2 * 2 * 3 and len(plan.templates) == 4
    assert [plan.templates[r.template].scenario().controller.gain for r in plan.runs[::6]] == \
        [0.5, 1.0]
    by_sample = {}
    for r in plan.runs:  # sample j draws the same pose under every case and grid point
        by_sample.setdefault(r.sample, []).append(json.dumps(r.values))
    assert all(len(set(values)) == 1 for values in by_sample.values())
    assert len({values[0] for values in by_sample.values()}) == 3
    row = plan.columns(plan.runs[0])
    assert {"run", "case", "sample", "controller.interaction",
            "camera_pose_initial.translation.0", "camera_pose_initial.rotation.deg.2"} <= set(row)
    low, high = np.array([-0.3, -0.2, -1.1]), np.array([0.2, 0.2, -0.8])
    translations = np.array([r.values["camera_pose_initial.translation"] for r in plan.runs])
    assert np.all((translations >= low) & (translations <= high))


def test_a_random_rotation_is_drawn_uniformly_and_set_as_rpy(tmp_path):
    text = """
scenario: free-camera
base:
  camera_pose_initial: {translation: [0, 0, -1], rotation: !Uniform {}}
samples: 400
"""
    plan = plan_sweep(load_sweep(write(tmp_path, text)))
    z_axes = []
    for r in plan.runs:
        scenario = apply_values(plan.templates[0].scenario(), r.values)
        z_axes.append(scenario.camera_pose_initial.GetDeterministicValue().rotation().matrix()[:, 2])
    # A uniform rotation's z axis is uniform on the sphere: mean ~ 0, E[z_k^2] = 1/3.
    z_axes = np.array(z_axes)
    assert np.all(np.abs(z_axes.mean(axis=0)) < 0.1)
    assert np.allclose((z_axes ** 2).mean(axis=0), 1 / 3, atol=0.06)


def test_each_thread_of_a_worker_sets_its_runs_values_on_a_scenario_of_its_own(tmp_path):
    """A worker of several threads runs several tasks of one template at once: each thread
    loads the template once, and one thread's sampled values never reach another's run."""
    plan = plan_sweep(load_sweep(write(tmp_path, POSES)))
    template, first, second = plan.templates[0], plan.runs[0].values, plan.runs[1].values
    mine = apply_values(template.scenario(), first)
    assert template.scenario() is mine
    theirs = []
    thread = threading.Thread(target=lambda: theirs.append(apply_values(template.scenario(),
                                                                        second)))
    thread.start()
    thread.join()
    assert theirs[0] is not mine
    path = "camera_pose_initial.translation"
    assert mine.camera_pose_initial.translation.tolist() == list(first[path])
    assert theirs[0].camera_pose_initial.translation.tolist() == list(second[path])
    assert first[path] != second[path]


@pytest.mark.slow  # a cluster of its own, or runs one at a time
def test_the_command_runs_a_sweep_on_two_workers_as_runs_one_at_a_time_would(tmp_path):
    out = tmp_path / "out"
    command = [sys.executable, "-m", "diagrams.cli.main", "sweep", str(write(tmp_path, POSES)),
               "--out", str(out), "--workers", "2"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    table = pd.read_csv(out / "runs.csv")
    assert list(table["run"]) == list(range(40))
    assert {"case", "sample", "controller.interaction", "camera_pose_initial.translation.0",
            "status", "converged", "iterations", "max_depth", "min_singular_value",
            "final_error_norm", "final_error_px", "sim_time_s", "wall_time_s"} <= set(table)
    plan = plan_sweep(load_sweep(out / "sweep.yaml"))  # the folder reproduces the sweep
    singles = [one_at_a_time(plan, r) for r in plan.runs]
    for row, metrics in zip(table.to_dict("records"), singles):
        assert row["status"] == metrics["status"]
        assert (np.isnan(row["iterations"]) if metrics["iterations"] is None
                else row["iterations"] == metrics["iterations"])
        assert row["max_depth"] == pytest.approx(metrics["max_depth"], rel=1e-9)
        assert row["camera_pose_initial.translation.0"] == pytest.approx(
            plan.runs[row["run"]].values["camera_pose_initial.translation"][0], rel=1e-12)
    assert {m["status"] for m in singles} >= {"converged"}
    summary = json.loads((out / "summary.json").read_text())
    for group, interaction in zip(summary["groups"], ["current", "desired"]):
        mine = [m for r, m in zip(plan.runs, singles)
                if plan.grid_points[r.template]["controller.interaction"] == interaction]
        converged = [m["iterations"] for m in mine if m["status"] == "converged"]
        assert group["group"] == f"controller.interaction={interaction}"
        assert group["count"] == len(mine) == 20
        assert group["convergence_rate"] == pytest.approx(len(converged) / len(mine))
        assert group["iterations_median"] == pytest.approx(np.median(converged))
        assert group["iterations_p95"] == pytest.approx(np.percentile(converged, 95))
        assert group["max_depth_max"] == pytest.approx(max(m["max_depth"] for m in mine))
    for figure in ("convergence_rate", "iterations", "basin", "max_depth"):
        assert (out / f"{figure}.png").stat().st_size > 10_000


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_resume_skips_the_runs_already_written(tmp_path, client):
    spec = load_sweep(write(tmp_path, POSES.replace("samples: 20", "samples: 5")))
    out = tmp_path / "out"
    first = sweep(spec, out, client=client, progress=False)
    table = pd.read_csv(out / "runs.csv")
    kept = table[table["run"] % 2 == 0].copy()
    kept["wall_time_s"] = -1.0  # a mark: a run done again would lose it
    kept.to_csv(out / "runs.csv", index=False)
    resumed = sweep(spec, out, resume=True, client=client, progress=False)
    assert list(resumed["run"]) == list(range(10))
    assert (resumed["wall_time_s"][resumed["run"] % 2 == 0] == -1.0).all()
    assert (resumed["wall_time_s"][resumed["run"] % 2 == 1] > 0).all()
    assert list(resumed["status"]) == list(first["status"])
    assert json.loads((out / "summary.json").read_text())["resumed_runs"] == 5


@pytest.mark.slow
def test_a_run_that_raises_is_a_row_with_status_error(tmp_path, client):
    text = """
scenario: visp-4pts
base: {controller: {gain: !Uniform {min: -1.0, max: 1.0}, tolerance: 1.0e-3}}
samples: 12
seed: 3
"""
    spec = load_sweep(write(tmp_path, text))
    table = sweep(spec, tmp_path / "out", client=client, progress=False)
    negative = table["controller.gain"] <= 0
    assert negative.any() and (~negative).any()
    assert (table["status"][negative] == "error").all()
    assert table["error"][negative].str.contains("controller.gain").all()
    assert (table["status"][~negative] != "error").all()


@pytest.mark.slow  # a cluster of its own, or runs one at a time
def test_a_killed_worker_costs_no_run(tmp_path, client):
    text = POSES.replace("samples: 20", "samples: 12") + "engine: diagram\n"
    spec = load_sweep(write(tmp_path, text))
    expected = sweep(spec.__class__(**{**spec.__dict__, "engine": "batch"}), tmp_path / "batch",
                     client=client, progress=False)
    out = tmp_path / "out"
    result = {}
    worker = threading.Thread(target=lambda: result.update(
        table=sweep(spec, out, client=client, progress=False)))
    worker.start()
    deadline = time.time() + 300
    while not (out / "runs.csv").exists() and time.time() < deadline:
        time.sleep(0.05)
    pids = client.run(os.getpid)
    os.kill(next(iter(pids.values())), signal.SIGKILL)
    written_at_kill = len(pd.read_csv(out / "runs.csv"))
    worker.join(timeout=600)
    table = result["table"]
    assert written_at_kill < 24  # the worker died with runs still to do
    assert list(table["run"]) == list(range(24))
    assert list(table["status"]) == list(expected["status"])
    assert np.allclose(table["max_depth"], expected["max_depth"], rtol=1e-9)


@pytest.mark.parametrize("text, field", [
    ("scenario: free-camera\nengine: fast\n", "engine:"),
    ("scenario: free-camera\ngrid: {controller.foo: [1, 2]}\n", "grid.controller.foo:"),
    ("scenario: free-camera\nsamples: 4\n", "samples:"),
    ("scenario: eye-in-hand\nengine: batch\n", "engine:"),
    ("scenario: free-camera\ncases:\n  - {controller.gain: 1.0}\n  - {camera.bogus: 3}\n",
     "cases[1].camera.bogus:"),
    ("scenario: free-camera\nfoo: 1\n", "foo:"),
    ("scenario: no-such-kind\n", "scenario:"),
    ("scenario: free-camera\ngrid: {controller.gain: []}\n", "grid.controller.gain"),
    ("scenario: free-camera\nbase: {controller: {gain: !Uniform {min: 1}}}\nsamples: 2\n",
     "base.controller.gain:"),
])
def test_a_bad_sweep_file_is_one_line_naming_the_field_and_exit_2(tmp_path, capsys, text,
                                                                    field):
    assert main(["sweep", str(write(tmp_path, text, "bad.yaml"))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"ibvs-sim: error: {field}"), err


@pytest.mark.slow
def test_the_builtin_sweeps_plan(tmp_path):
    assert set(builtin_sweeps()) >= {"basin-rotation", "noise-rendered"}
    basin = plan_sweep(load_sweep("basin-rotation"))
    assert len(basin.runs) == 6000 and set(basin.engines) == {"batch"}
    noise = plan_sweep(load_sweep("noise-rendered"))
    assert len(noise.runs) == 27 and set(noise.engines) == {"diagram"}


@pytest.mark.slow
def test_the_command_runs_on_an_existing_cluster(tmp_path, client, capsys):
    out = tmp_path / "out"
    spec_file = write(tmp_path, POSES.replace("samples: 20", "samples: 3"))
    assert main(["sweep", str(spec_file), "--scheduler", client.scheduler.address,
                 "--out", str(out), "--quiet"]) == 0
    assert f"wrote {out / 'runs.csv'}" in capsys.readouterr().out
    assert len(pd.read_csv(out / "runs.csv")) == 6
    assert main(["sweep", str(spec_file), "--resume"]) == 2
    assert "--resume: needs --out" in capsys.readouterr().err


def test_a_base_file_is_read_relative_to_the_sweep_file_and_inlined_when_resolved(tmp_path):
    (tmp_path / "poses").mkdir()
    write(tmp_path / "poses", "controller: {gain: 0.7, tolerance: 1.0e-3}\n", "base.yaml")
    spec = load_sweep(write(tmp_path / "poses", "scenario: visp-4pts\nbase_file: base.yaml\n"))
    plan = plan_sweep(spec)
    assert plan.templates[0].scenario().controller.gain == 0.7
    resolved = load_sweep(write(tmp_path, spec.resolved_text(), "resolved.yaml"))
    assert resolved.base == {"controller": {"gain": 0.7, "tolerance": 1.0e-3}}
    assert plan_sweep(resolved).templates == plan.templates


@pytest.mark.slow
def test_the_summary_has_a_group_per_case_and_grid_value(tmp_path):
    spec = load_sweep(write(tmp_path, """
scenario: visp-4pts
cases:
  - {controller.gain: 0.5}
  - {controller: {gain: 1.0, interaction: mean}}
grid: {controller.period: [0.04, 0.02]}
samples: 3
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.1, -0.1, -1], max: [0.1, 0.1, -0.9]}
"""))
    plan = plan_sweep(spec)
    table = pd.DataFrame([{**plan.columns(r), "converged": r.run % 2 == 0} for r in plan.runs])
    groups = run_groups(plan, table)
    assert [label for label, _ in groups] == [
        "controller.gain=0.5, controller.period=0.04",
        "controller.gain=0.5, controller.period=0.02",
        "controller.gain=1.0, controller.interaction=mean, controller.period=0.04",
        "controller.gain=1.0, controller.interaction=mean, controller.period=0.02"]
    for c, (label, rows) in enumerate(groups):
        assert len(rows) == 3 and set(rows["case"]) == {c // 2}
        assert set(rows["controller.period"]) == {[0.04, 0.02][c % 2]}


@pytest.mark.slow
def test_a_first_sweep_on_a_cold_cache_converges_every_run(tmp_path, workers=2):
    """The console command with numba's cache empty (as after `pip install` without make's
    precompile, or another NUMBA_CACHE_DIR): the batch kernel is compiled in each of two
    workers at once, each writing the cache. Every run must converge."""
    sweep_file = write(tmp_path, POSES.replace("samples: 20", "samples: 3").replace(
        "[-10, -10, -80], max: [10, 10, 80]", "[-5, -5, -40], max: [5, 5, 40]"))
    command = Path(sys.executable).with_name("ibvs-sim")
    environment = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    finished = subprocess.run([str(command), "sweep", str(sweep_file), "--out",
                               str(tmp_path / "out"), "--workers", str(workers), "-q"],
                              env=environment, capture_output=True, text=True, timeout=600)
    assert finished.returncode == 0, finished.stderr
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert len(table) == 6 and table["status"].eq("converged").all(), table[["status", "error"]]
    assert finished.stderr == ""  # quiet: no Dask chatter, no warning
