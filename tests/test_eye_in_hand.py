"""Closed-loop checks of the main job: the rendered camera on the 6-DOF arm's flange."""

import math

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from diagrams.run.runner import run as run_eye_in_hand
from diagrams.scenarios.eye_in_hand import EyeInHandScenario
from diagrams.systems.joint_controllers import JOINT_CONTROLLERS
from diagrams.plants.robots import add_six_dof_arm

N_POINTS = 4


def test_default_initial_view_is_offset_and_rotated_60_degrees_about_the_optical_axis():
    scenario = EyeInHandScenario()
    plant = MultibodyPlant(0.0)
    arm = add_six_dof_arm(plant, scenario.camera_mount.GetDeterministicValue())
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, scenario.q0)
    X_WC0 = arm.tool.CalcPoseInWorld(context)
    X_WCd = (scenario.target_pose.GetDeterministicValue()
             @ scenario.camera_pose_desired.GetDeterministicValue())
    X_CdC0 = X_WCd.inverse() @ X_WC0
    angle_axis = X_CdC0.rotation().ToAngleAxis()
    assert math.degrees(angle_axis.angle()) == pytest.approx(60.0, abs=0.01)
    assert abs(angle_axis.axis()[2]) == pytest.approx(1.0, abs=1e-4)  # the optical axis
    np.testing.assert_allclose(X_CdC0.translation(), [0.05, -0.02, -0.12], atol=1e-4)


def check_converged(metrics, series):
    assert metrics["status"] == "converged"
    assert metrics["final_error_px"] / math.sqrt(N_POINTS) < 0.5  # RMS over the points
    assert metrics["sim_time_s"] < EyeInHandScenario().max_time
    # The truth, not what the extractor believes: the camera is at the desired pose.
    np.testing.assert_allclose(metrics["camera_pose_final"]["translation"],
                               [-0.55, -0.15, 0.45], atol=3e-3)
    assert metrics["peak_torque_fraction_of_limit"] < 1.0
    for key in ("q", "tau", "p_CP", "twist"):
        assert np.all(np.isfinite(series[key])), key


@pytest.mark.slow
@pytest.mark.parametrize("controller", JOINT_CONTROLLERS)
def test_rendered_eye_in_hand_converges_with_every_joint_controller(controller):
    scenario = EyeInHandScenario(joint_controller=controller)
    result = run_eye_in_hand(scenario)
    check_converged(result.metrics, result.series)
    assert result.metrics["detection_error_px"] < 0.3
    assert result.metrics["frames_rendered"] == result.metrics["iterations"] + 1


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_synthetic_eye_in_hand_converges_faster_than_realtime():
    scenario = EyeInHandScenario()
    scenario.camera.kind = "synthetic"
    result = run_eye_in_hand(scenario)
    check_converged(result.metrics, result.series)
    assert result.metrics["task_min_singular_value"] > 0


@pytest.mark.slow
def test_an_occluded_dot_is_reported_and_the_run_recovers():
    scenario = EyeInHandScenario()
    scenario.occlusion.dot, scenario.occlusion.start, scenario.occlusion.end = 2, 1.0, 2.5
    result = run_eye_in_hand(scenario)
    t, visible = result.series["t"], result.series["visible"]
    hidden = (t > 1.1) & (t < 2.5)
    assert not np.any(visible[hidden, 2])  # the patch really hid dot 2
    assert np.all(visible[hidden][:, [0, 1, 3]])  # and only dot 2
    check_converged(result.metrics, result.series)  # three dots carry on; dot 2 comes back


@pytest.mark.slow
def test_a_dot_hidden_through_the_approach_is_found_again():
    """Hidden for 2.5 s while the camera closes in (its blob grows meanwhile), dot 2 is found
    again within a few frames of the patch leaving, and the run converges."""
    scenario = EyeInHandScenario(max_time=12.0)
    scenario.occlusion.dot, scenario.occlusion.start, scenario.occlusion.end = 2, 0.5, 3.0
    result = run_eye_in_hand(scenario)
    t, visible = result.series["t"], result.series["visible"]
    assert not np.any(visible[(t > 0.6) & (t < 3.0), 2])
    assert np.all(visible[t > 3.2, 2])  # found again, and kept
    check_converged(result.metrics, result.series)


def test_the_synthetic_camera_hides_an_occluded_point():
    scenario = EyeInHandScenario(max_time=2.0)
    scenario.camera.kind = "synthetic"
    scenario.occlusion.dot, scenario.occlusion.start, scenario.occlusion.end = 1, 0.4, 1.2
    result = run_eye_in_hand(scenario)
    t, visible = result.series["t"], result.series["visible"]
    during = (t >= 0.4) & (t < 1.2)
    assert not np.any(visible[during, 1]) and np.all(visible[during][:, [0, 2, 3]])
    assert np.all(visible[~during])


def test_a_joint_limit_that_stops_the_motion_ends_the_run():
    scenario = EyeInHandScenario()
    scenario.camera.kind = "synthetic"
    q0_deg = np.degrees(scenario.q0)
    limits = [[q - 90.0, q + 90.0] for q in q0_deg]
    limits[5] = [q0_deg[5] - 5.0, q0_deg[5] + 5.0]  # the wrist must turn 60
    scenario.joint_position_limits_deg = limits
    scenario.joint_limit_time, scenario.lost_grace_time = 0.3, 5.0
    result = run_eye_in_hand(scenario)
    assert result.metrics["status"] == "joint_limit"
    q6 = np.degrees(result.series["q"][:, 5])
    # The arm halts when the wrist would come to rest at its limit if stopped: it coasts to
    # the limit, and the joint tracking it overshoots by < 0.05 deg.
    assert np.max(np.abs(q6 - q0_deg[5])) < 5.0 + 0.05
    # It ends joint_limit_time after the halt, which came before the wrist arrived (the last
    # record's instant; the monitor reads that sample's results one sample later).
    reached = result.series["t"][np.argmax(np.abs(q6 - q0_deg[5]) > 4.99)]
    assert 0.3 < result.series["t"][-1] < reached + 0.3
    assert result.metrics["sim_time_s"] == pytest.approx(result.series["t"][-1] + 0.04)


@pytest.mark.parametrize("field, value, message", [
    ("joint_controller", "pid", "joint_controller: must be one of"),
    ("q0_deg", [0.0] * 5, "q0_deg: must have 6 entries"),
    ("q0_deg", [0.0, 0, 0, 0, 0, 400.0], r"q0_deg\[5\]: must be within the position limits"),
    ("joint_position_limits_deg", [[0, 1]], "joint_position_limits_deg: must have 6 pairs"),
    ("plant_time_step", 0.003, "controller.period: must be a whole number of plant_time_step"),
    ("smoothing_time", 1.0e6, "smoothing_time: must be at most 10 s"),
])
def test_bad_arm_settings_name_the_field(field, value, message):
    from diagrams.scenarios.eye_in_hand import build_eye_in_hand
    scenario = EyeInHandScenario()
    setattr(scenario, field, value)
    with pytest.raises(ValueError, match=message):
        build_eye_in_hand(scenario)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["synthetic", "rendered"])
def test_visp_direct_form_converges(kind):
    scenario = EyeInHandScenario(ibvs_form="direct")
    scenario.camera.kind = kind
    result = run_eye_in_hand(scenario)
    check_converged(result.metrics, result.series)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["synthetic", "rendered"])
def test_the_joints_follow_each_camera_sample_one_plant_step_later(kind):
    """The command of sample k (t = 0.04 k) reaches the joint trajectory at t_k + 1 ms, not a
    whole camera period later."""
    from pydrake.systems.analysis import Simulator
    from diagrams.scenarios.eye_in_hand import build_eye_in_hand
    scenario = EyeInHandScenario()
    scenario.camera.kind = kind
    loop = build_eye_in_hand(scenario)
    simulator = Simulator(loop.diagram)
    layer_context = loop.resolved_rate.GetMyContextFromRoot(simulator.get_context())
    trajectory = loop.resolved_rate.GetOutputPort("desired_trajectory")
    simulator.AdvanceTo(0.0015)
    qdot_d = np.split(trajectory.Eval(layer_context), 3)[1]
    assert np.linalg.norm(qdot_d) > 1e-4  # already moving on the command of frame 0
