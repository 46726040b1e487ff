"""A sweep's figures show what varied: seeds are repetitions (aggregated, not groups), the
basin plots the two quantities that explain the outcome (or the file's `basin`), in words and
units, its colour scale spans the data, and a grid that is the basin's axes is one panel."""

import numpy as np
import pandas as pd
import pytest

from diagrams.outputs.keys import field_label
from diagrams.sweep.spec import load_sweep, plan_sweep
from diagrams.sweep.summary import basin_axes, draw_sweep_figures, run_groups
from ibvs.validation import FieldError

NOISE_LIKE = """
scenario: example-7.1
base:
  controller: {interaction: constant_depth}
grid:
  controller.gain: [0.5, 2.0]
  controller.constant_depth: [2.0, 8.0]
  camera.noise_seed: [0, 1, 2]
"""

SAMPLED = """
scenario: example-7.1
base:
  controller: {period: 0.04}
  camera_pose_initial:
    rotation: !Rpy {deg: !UniformVector {min: [0, 0, 0], max: [60, 0, 179]}}
grid:
  controller.interaction: [current, mean]
samples: 60
engine: batch
"""


def plan_of(tmp_path, text: str):
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return plan_sweep(load_sweep(path))


def table_of(plan, outcome) -> pd.DataFrame:
    """The plan's identifying columns, with the status and iterations ``outcome(row)`` gives
    (iterations None: did not converge)."""
    rows = []
    for run in plan.runs:
        row = plan.columns(run)
        iterations = outcome(row)
        rows.append({**row, "status": "converged" if iterations is not None else "max_time",
                     "converged": iterations is not None,
                     "iterations": np.nan if iterations is None else iterations,
                     "max_depth": 8.0})
    return pd.DataFrame(rows)


def test_seeds_are_repetitions_not_groups(tmp_path):
    plan = plan_of(tmp_path, NOISE_LIKE)
    table = table_of(plan, lambda row: 100)
    groups = run_groups(plan, table)
    assert [len(rows) for _, rows in groups] == [3, 3, 3, 3]
    assert all("seed" not in label for label, _ in groups)


def test_a_basin_of_the_grid_is_one_panel_of_aggregated_repetitions(tmp_path):
    plan = plan_of(tmp_path, NOISE_LIKE)
    # gain 0.5 at depth 2 converges in one seed of three
    table = table_of(plan, lambda row: None if row["controller.gain"] == 0.5 and (
        row["controller.constant_depth"] == 2.0) and row["camera.noise_seed"] > 0
        else 50 + 10 * row["controller.constant_depth"])
    assert basin_axes(plan, table)[1] is None
    figures, skipped = draw_sweep_figures(plan, table, run_groups(plan, table), [1.0] * 4)
    assert "basin" in figures and "basin" not in skipped
    panels = [ax for ax in figures["basin"].axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 1
    texts = [text.get_text() for text in panels[0].texts]
    assert texts == ["1/3"]
    labels = {panels[0].get_xlabel(), panels[0].get_ylabel()}
    assert labels == {"gain lambda (1/s)", "constant depth Z_c in L_hat (m)"}


def test_the_basin_plots_what_explains_the_outcome_in_words_with_a_scale_over_the_data(
        tmp_path):
    plan = plan_of(tmp_path, SAMPLED)
    yaw, roll = "camera_pose_initial.rotation.deg.2", "camera_pose_initial.rotation.deg.0"
    # converged below 90 deg of yaw, in more iterations with more roll
    table = table_of(plan, lambda row: None if row[yaw] > 90 else 200 + 10 * row[roll])
    axes, why = basin_axes(plan, table)
    assert why is None and axes[0] == yaw and axes[1] == roll  # pitch (.1) does not vary
    figures, _ = draw_sweep_figures(plan, table, run_groups(plan, table), [0.5, 0.5])
    panels = [ax for ax in figures["basin"].axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 2  # one per interaction
    assert panels[0].get_xlabel() == "initial camera yaw, about z (deg)"
    assert panels[0].get_ylabel() == "initial camera roll, about x (deg)"
    scale = panels[0].collections[0].norm
    converged = table[table["converged"]]["iterations"]
    assert (scale.vmin, scale.vmax) == pytest.approx((converged.min(), converged.max()))
    rates = figures["convergence_rate"].axes[0]
    assert [label.get_text() for label in rates.get_yticklabels()] == [
        "controller.interaction=current", "controller.interaction=mean"]


def test_the_file_names_the_basin(tmp_path):
    yaw, roll = "camera_pose_initial.rotation.deg.2", "camera_pose_initial.rotation.deg.0"
    plan = plan_of(tmp_path, SAMPLED + f"basin: [{roll}, {yaw}]\n")
    table = table_of(plan, lambda row: None if row[yaw] > 90 else 200)
    assert basin_axes(plan, table) == ([roll, yaw], None)
    with pytest.raises(FieldError, match="basin: camera.bogus is not a column of the sweep's "
                                         "runs.csv"):
        plan_of(tmp_path, SAMPLED + "basin: [camera.bogus, controller.gain]\n")
    for bad in ("[only_one]", "[a, a]"):
        with pytest.raises(FieldError, match="basin: must be two different runs.csv columns"):
            plan_of(tmp_path, SAMPLED + f"basin: {bad}\n")
    with pytest.raises(FieldError, match=r"basin\[0\]: must be a string"):
        plan_of(tmp_path, SAMPLED + "basin: [1, 2]\n")


def test_field_labels_say_the_quantity_and_its_unit():
    assert field_label("camera_pose_initial.translation.2") == "initial camera z (m)"
    assert field_label("camera.noise_stddev") == "image noise sigma (gray levels)"
    assert field_label("controller.interaction") == "controller.interaction"  # not a quantity
