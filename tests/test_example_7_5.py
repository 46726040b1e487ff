"""Example 7.5: the visual task-space computed torque on the spherical arm, with the rendered
camera in frame 3, its task Jacobian L J, and its command line."""

import json
import math

import numpy as np
import pytest

from diagrams.outputs.summary import summary
from diagrams.cli.main import main
from diagrams.plants.robots import SPHERICAL_ARM_D_PQ
from diagrams.run.runner import run
from diagrams.scenarios.example_7_5 import (Example75Scenario, build_example_7_5,
                                            exact_task_coordinates)
from diagrams.scenarios.joint_tracking import analytic_error
from diagrams.systems.joint_control import PdGains
from diagrams.systems.visual_task_control import (VisualTaskSpaceController,
                                                  camera_jacobian_rate_product,
                                                  task_interaction_matrix)
from diagrams.systems.twist_to_joints import camera_jacobian

GOAL = np.array([math.pi / 2, math.pi / 2, 2.0])  # u = v = 0, Z = Z_d = 2 m for the default t


@pytest.fixture(scope="module", params=[1, 2], ids=["case1", "case2"])
def rendered_run(request):
    scenario = Example75Scenario(case=request.param)
    return scenario, run(scenario)


@pytest.mark.slow
def test_rendered_camera_drives_u_v_to_zero_and_z_to_z_desired(rendered_run):
    scenario, result = rendered_run
    metrics, series = result.metrics, result.series
    assert metrics["camera_kind"] == "rendered" and metrics["frames_rendered"] > 60
    assert metrics["status"] == "converged"
    assert 2.0 < metrics["time_to_converge_s"] < 4.0
    u, v, depth_error = metrics["final_error"]  # as measured
    assert u < 1e-3 and v < 1e-3 and depth_error < 1e-3
    u, v, depth_error = metrics["final_error_true"]  # of the true camera pose
    assert u < 2e-3 and v < 2e-3 and depth_error < 1.5e-3
    # The point started about 57 degrees off the optical axis: |u| or |v| about 1.5.
    assert metrics["peak_error"][:2].max() > 1.4
    np.testing.assert_allclose(metrics["q_final"], GOAL, atol=5e-3)
    # Case 1 turns joint 1 only (theta2 stays at pi/2), case 2 tilts joint 2 only.
    still = 1 if scenario.case == 1 else 0
    assert np.abs(series["q"][:, still] - scenario.q0[still]).max() < 1e-4
    assert np.abs(series["q"][:, 1 - still] - scenario.q0[1 - still]).max() > 0.7
    for key in ("q", "v", "tau", "x_true"):
        assert np.all(np.isfinite(series[key])), key
    seen = series["visible"][:, 0]
    assert np.all(np.isfinite(series["x"][seen])) and np.all(np.isnan(series["x"][~seen]))
    assert seen[1:].all()  # from the first frame on, t stays in view


@pytest.mark.slow
def test_torques_stay_within_the_effort_limits(rendered_run):
    _, result = rendered_run
    metrics = result.metrics
    assert np.all(metrics["peak_torque"] < metrics["effort_limit"])
    assert metrics["peak_torque_fraction_of_limit"] < 0.2
    # Joint 2 holds the horizontal arm against gravity at the end: m3 g d_qr (+ m2's share 0).
    assert metrics["final_torque"][1] == pytest.approx(10.0 * 9.81 * 2.0, rel=5e-3)
    assert metrics["min_singular_value"] > 0.1


@pytest.mark.slow  # a few seconds: out of `make test-fast`
@pytest.mark.parametrize("rate_hz, bound", [(1000.0, 1e-3), (30.0, 2e-2)])
def test_task_error_follows_theorem_7_3_with_the_synthetic_camera(rate_hz, bound):
    """The true task error follows e'' + G1 e' + G0 e = 0 from (e0, 0): closely with a camera
    at every plant step, and within what holding a 30 Hz frame costs (the deviation scales with
    the camera period)."""
    scenario = Example75Scenario(case=2, camera_rate_hz=rate_hz)
    scenario.camera.kind = "synthetic"
    series = run(scenario).series
    t, error = series["t"], series["x_true"] - scenario.x_desired
    reference = analytic_error(*scenario.gains, error[0], np.zeros(3), t).T
    deviation = np.abs(error - reference)[t > 0.04].max(axis=0)
    assert np.all(deviation < bound), deviation
    assert np.abs(error[0]).max() > 1.5


@pytest.mark.parametrize("kind", ["synthetic", "rendered"])
def test_a_target_out_of_view_ends_features_lost_with_the_arm_held(kind):
    scenario = Example75Scenario(target_position=[0.1, -4.0, 0.1])  # behind the camera
    scenario.camera.kind = kind
    result = run(scenario)
    assert result.status == "features_lost"
    assert result.metrics["sim_time_s"] == pytest.approx(scenario.lost_grace_time, abs=0.02)
    assert not result.series["visible"].any() and result.metrics["peak_error"] is None
    assert "min singular value n/a" in summary(result.metrics)  # printable, no traceback
    # Braking from rest with gravity compensated: the arm does not move.
    np.testing.assert_allclose(result.metrics["q_final"], scenario.q0, atol=1e-9)


@pytest.fixture(scope="module")
def task(spherical):
    """The controller and the exact task coordinates x(q) = (u, v, Z) of the target point."""
    plant, arm = spherical
    context = plant.CreateDefaultContext()
    p_Wt = Example75Scenario().target_position
    controller = VisualTaskSpaceController(plant, arm.tool, [0.0, 0.0, 2.0], PdGains(1, 1))

    def x_of(q):
        plant.SetPositions(context, q)
        return exact_task_coordinates(plant, context, arm.tool, p_Wt)

    return controller, x_of


def test_task_jacobian_matches_finite_differences_of_u_v_z(task):
    controller, x_of = task
    h = 1e-6
    for q in ([1.3, 1.2, 1.1], [math.pi / 2, math.pi / 4, 1.0], [0.9, 1.7, 0.6]):
        q = np.array(q)
        Jt = controller.task_jacobian(q, x_of(q))
        numeric = np.column_stack([(x_of(q + h * e) - x_of(q - h * e)) / (2 * h)
                                   for e in np.eye(3)])
        np.testing.assert_allclose(Jt, numeric, atol=1e-7)


def test_task_jacobian_rate_matches_finite_differences(spherical, task):
    """Ldot J qdot + L Jdot qdot = d/dt (Jt(q(t))) qdot along q(t) = q + t qdot."""
    controller, x_of = task
    plant, arm = spherical
    context = plant.CreateDefaultContext()

    q, qdot, h = np.array([1.3, 1.2, 1.1]), np.array([0.3, -0.5, 0.7]), 1e-6
    numeric = (controller.task_jacobian(q + h * qdot, x_of(q + h * qdot))
               - controller.task_jacobian(q - h * qdot, x_of(q - h * qdot))) @ qdot / (2 * h)
    Jt, Jt_dot_v = controller.task_jacobian_and_rate(q, qdot, x_of(q))
    np.testing.assert_allclose(Jt_dot_v, numeric, rtol=1e-6, atol=1e-7)
    # The camera Jacobian's own rate term, against differences of J(q(t)) qdot.
    def J_of(q):
        plant.SetPositions(context, q)
        return camera_jacobian(plant, context, arm.tool)

    plant.SetPositions(context, q)
    plant.SetVelocities(context, qdot)
    np.testing.assert_allclose(camera_jacobian_rate_product(plant, context, arm.tool),
                               (J_of(q + h * qdot) - J_of(q - h * qdot)) @ qdot / (2 * h),
                               atol=1e-7)
    assert task_interaction_matrix([0.0, 0.0, 2.0])[2].tolist() == [0, 0, -1, 0, 0, 0]


def test_camera_jacobian_is_the_books_with_d_pq_in_its_first_entry(spherical):
    """Example 7.5's J, with the (1, 1) entry d_pq cos(theta2) (the OCR prints d_qr)."""
    plant, arm = spherical
    context = plant.CreateDefaultContext()
    t1, t2, d = 0.7, 1.1, 1.3
    plant.SetPositions(context, [t1, t2, d])
    s, c, d_pq = math.sin(t2), math.cos(t2), SPHERICAL_ARM_D_PQ
    book = np.array([[d_pq * c, d, 0], [-d * s, 0, 0], [d_pq * s, 0, 1],
                     [s, 0, 0], [0, 1, 0], [-c, 0, 0]])
    np.testing.assert_allclose(camera_jacobian(plant, context, arm.tool), book, atol=1e-12)


@pytest.mark.parametrize("field, value, message", [
    ("case", 3, "case: must be 1 or 2"),
    ("gains", [1.0, -1.0], "gains.g1"),
    ("gains", [1.0], "gains: must be a pair"),
    ("depth_desired", 0.0, "depth_desired"),
    ("target_position", [0.1, 4.0], "target_position"),
])
def test_bad_scenario_raises_a_value_error_naming_the_field(field, value, message):
    scenario = Example75Scenario()
    scenario.camera.kind = "synthetic"
    setattr(scenario, field, value)
    with pytest.raises(ValueError, match=message):
        build_example_7_5(scenario)


@pytest.mark.parametrize("argv, message", [
    (["--case", "3"], "argument --case: invalid choice: 3 (choose from 1, 2)"),
    (["--gains", "1,-2"], "--gains: g1 of 1,-2 must be > 0"),
    (["--gains", "1"], "--gains: must be 2"),
    (["--camera", "fisheye"], "--camera: invalid choice"),
])
def test_bad_arguments_are_one_line_and_status_2(argv, message, capsys):
    assert main(["example-7.5", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


@pytest.mark.slow
def test_command_writes_metrics_series_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["example-7.5", "--case", "1", "--camera", "synthetic", "--gains", "16,8",
                 "--out", str(out), "--plots", str(tmp_path / "figures")]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "converged" and metrics["gains"] == {"g0": 16.0, "g1": 8.0}
    with np.load(out / "trajectory.npz") as series:
        assert series["q"].shape == series["tau"].shape == (len(series["t"]), 3)
        assert series["features_px"].shape == (len(series["t"]), 1, 2)
    assert {p.name for p in (tmp_path / "figures").iterdir()} >= {
        "image_trajectories.png", "joint_positions.png", "joint_torques.png"}
    assert main(["plot", str(out)]) == 0
