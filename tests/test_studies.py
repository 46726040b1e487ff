"""The book's studies and the comparison are built-in sweep files run by the one sweep engine:
each run of a study equals the same scenario run on its own, built the way the commands built
them before they were sweeps."""

import math
from dataclasses import replace

import pandas as pd
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RollPitchYaw

from diagrams.studies.compare_laws import compare_laws
from diagrams.run.runner import run
from diagrams.scenarios.free_camera import X_T_CF, example_7_1_pose
from diagrams.scenarios.registry import load_scenario
from diagrams.studies import run_example, run_study, table_7_1
from diagrams.sweep.execute import sweep
from diagrams.sweep.spec import load_sweep

SAMPLED = {"controller.period": 0.1, "max_time": 30.0}


def test_table_7_1_equals_its_runs_made_one_at_a_time():
    rows = table_7_1(load_scenario("example-7.1", overrides=SAMPLED))
    for angle, row in zip((45.0, 90.0, 135.0, 157.5, 178.2), rows):
        scenario = load_scenario("example-7.1", overrides=SAMPLED)
        scenario.camera_pose_initial = example_7_1_pose(angle)
        metrics = run(scenario).metrics
        assert row["angle_over_pi"] == pytest.approx(angle / 180.0, rel=1e-12)
        assert row["status"] == metrics["status"]
        # The file's !Rpy rotation and MakeZRotation differ in the last bit, which the
        # diverging run at 0.99 pi grows to 3e-11.
        assert row["max_range"] == pytest.approx(metrics["max_depth"], rel=1e-9)
        assert row["min_singular_value"] == pytest.approx(metrics["min_singular_value"],
                                                          rel=1e-9)


def test_an_example_equals_its_runs_made_one_at_a_time():
    base = load_scenario("example-6.9", overrides={"max_time": 0.5})
    runs, series = run_example("example-6.9", base)
    assert [(m["model_scale"], m["gains"]) for m in runs] == [(0.8, [40.0, 4.0]),
                                                              (1.2, [40.0, 4.0])]
    for i, metrics in enumerate(runs):
        alone = run(replace(base, gains=[40.0, 4.0], model_scale=metrics["model_scale"]))
        assert metrics["final_error_norm"] == pytest.approx(alone.metrics["final_error_norm"],
                                                            rel=1e-12)
        assert series[f"run{i}_q"].shape == alone.series["q"].shape


@pytest.mark.slow
def test_the_comparison_equals_its_runs_made_one_at_a_time():
    results = compare_laws(["rotation-90"], ["ibvs", "pbvs"])
    settings = {"controller.period": 0.01, "controller.gain": 1.0, "controller.tolerance": 1e-4,
                "max_time": 30.0, "camera.width": 1600, "camera.height": 1600,
                "camera.cx": 799.5, "camera.cy": 799.5, "camera.bounded_image": False}
    for law in ("ibvs", "pbvs"):
        scenario = load_scenario("example-7.1", overrides={**settings, "controller.law": law})
        scenario.camera_pose_initial = Transform(
            X_T_CF @ RigidTransform(RollPitchYaw(0.0, 0.0, math.radians(90.0)), [0, 0, 0]))
        alone = run(scenario).metrics
        study = results["rotation-90", law].metrics
        assert (study["status"], study["iterations"]) == (alone["status"], alone["iterations"])
        assert study["max_depth"] == pytest.approx(alone["max_depth"], rel=1e-12)


@pytest.mark.slow
def test_a_study_file_runs_as_a_sweep_too(tmp_path, client):
    """`ibvs-sim sweep table-7-1`: the same runs on the workers, a table row each."""
    spec = load_sweep("table-7-1")
    spec.base = {"controller": {"period": 0.1}, "max_time": 30.0}
    table = sweep(spec, tmp_path / "out", client=client, progress=False)
    rows = table_7_1(load_scenario("example-7.1", overrides=SAMPLED))
    assert list(table["status"]) == [row["status"] for row in rows]
    assert table["max_depth"].tolist() == pytest.approx([row["max_range"] for row in rows],
                                                         rel=1e-12)  # the same file
    assert pd.read_csv(tmp_path / "out" / "runs.csv")["case"].tolist() == [0, 1, 2, 3, 4]


STUDY_FILE = """# A study of one's own: two starting turns crossed with two gains
scenario: example-7.1
base:
  controller.period: 0.1
  max_time: 40.0
cases:
  - {name: turned-30, camera_pose_initial.rotation: !Rpy {deg: [0, 0, 30.0]}}
  - {name: turned-120, camera_pose_initial.rotation: !Rpy {deg: [0, 0, 120.0]}}
grid:
  controller.gain: [0.5, 1.0]
engine: diagram
"""


@pytest.mark.slow
def test_a_new_study_is_a_sweep_file_run_in_process_or_on_workers_with_the_same_rows(
        tmp_path, client):
    """A study of one's own is a sweep file: `run_study` runs it here, keeping each run
    whole, and the sweep runs the same plan on the workers; each run's row is the same."""
    path = tmp_path / "my-study.yaml"
    path.write_text(STUDY_FILE)
    runs = run_study(load_sweep(path))
    table = sweep(load_sweep(path), tmp_path / "out", client=client, progress=False)
    assert [(run.case, run.grid["controller.gain"]) for run in runs] == [
        ("turned-30", 0.5), ("turned-30", 1.0), ("turned-120", 0.5), ("turned-120", 1.0)]
    assert all(run.result.series["t"].size > 10 for run in runs)  # each run whole
    assert all(run.row["status"] == "converged" for run in runs), [run.row for run in runs]
    for run, (_, row) in zip(runs, table.iterrows()):
        assert (run.row["run"], run.row["case"], run.row["controller.gain"]) == (
            row["run"], row["case"], row["controller.gain"])
        assert (run.row["status"], run.row["iterations"]) == (row["status"], row["iterations"])
        assert run.row["final_error_px"] == pytest.approx(row["final_error_px"], rel=1e-12)
    iterations = {(run.case, run.grid["controller.gain"]): run.row["iterations"] for run in runs}
    assert iterations["turned-30", 1.0] < iterations["turned-30", 0.5]  # a faster law
