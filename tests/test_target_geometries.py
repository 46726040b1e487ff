"""Targets in geometries that are not the built-ins': off the plane z = 0 of their frame, tilted,
3-D; every validation tried on every IBVS scenario and both cameras."""

import numpy as np
import pytest

from cameras.targets import board_frame
from diagrams import load_scenario, run_scenario
from diagrams.scenarios.registry import KINDS, builtin_kind, builtin_scenarios
from diagrams.scenarios.ibvs import IbvsScenario

# Refusals that a built-in may meet on the other camera, and why they are right.
EXPECTED_REFUSALS = (
    "controller.period: must be > 0 with camera.kind rendered",  # a continuous-time law
)

IBVS_BUILTINS = [name for name in builtin_scenarios()
                 if issubclass(KINDS[builtin_kind(name)].schema, IbvsScenario)]


@pytest.mark.parametrize("camera", ["synthetic", "rendered"])
@pytest.mark.parametrize("name", IBVS_BUILTINS)
def test_every_builtin_validates_on_both_cameras(name, camera):
    try:
        load_scenario(name, {"camera.kind": camera})
    except ValueError as error:
        assert any(reason in str(error) for reason in EXPECTED_REFUSALS), str(error)


# Corke's classic example in the toolbox's own world frame: the target plane at z = 3.
OFF_ORIGIN = """
target_points: [[-0.25, -0.25, 3], [-0.25, 0.25, 3], [0.25, 0.25, 3], [0.25, -0.25, 3]]
camera_pose_desired: {translation: [0, 0, 2]}
camera_pose_initial: {translation: [1, 1, -3], rotation: !Rpy {deg: [0, 0, 34.37746770784939]}}
desired_features_px: [[300, 300], [300, 700], [700, 700], [700, 300]]
camera: {width: 1000, height: 1000, fx: 800, fy: 800, cx: 500, cy: 500, clipping_far: 20,
         depth_max: 10}
target_board: {dot_radius: 0.03}
controller: {gain: 2.0, period: 0.04, tolerance_px: 0.5}
max_time: 20
"""
# A 3-D target (no plane holds its points), seen from 0.8 m.
THREE_D = """
target_points: [[-0.1, -0.1, 0], [0.1, -0.1, 0.05], [0.1, 0.1, -0.03], [-0.1, 0.1, 0.02],
                [0, 0, 0.08]]
camera_pose_desired: {translation: [0.02, -0.01, -0.8]}
camera_pose_initial: {translation: [0.1, -0.05, -1.1], rotation: !Rpy {deg: [4, -6, 40]}}
controller: {gain: 0.5, period: 0.04, tolerance: 1.0e-6}
max_time: 60
"""


def test_board_frame_holds_the_points_and_faces_the_camera():
    points = np.array([[-0.25, -0.25, 3], [-0.25, 0.25, 3], [0.25, 0.25, 3], [0.25, -0.25, 3]])
    X_TB = board_frame(points, [0.0, 0.0, 2.0])
    np.testing.assert_allclose(X_TB.translation(), [0, 0, 3], atol=1e-15)
    np.testing.assert_allclose(X_TB.rotation().matrix(), np.eye(3), atol=1e-15)
    behind = board_frame(points, [0.0, 0.0, 4.0])  # seen from +z: the board turned over
    np.testing.assert_allclose(behind.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-15)
    tilted = points @ np.array([[1, 0, 0], [0, 0.8, 0.6], [0, -0.6, 0.8]]).T
    X_TB = board_frame(tilted, [0.0, 0.0, -1.0])
    p_BP = (X_TB.inverse().multiply(tilted.T)).T
    np.testing.assert_allclose(p_BP[:, 2], 0.0, atol=1e-12)
    assert X_TB.rotation().matrix()[:, 2] @ ([0.0, 0.0, -1.0] - tilted.mean(axis=0)) < 0


@pytest.mark.slow
def test_rendered_camera_servos_on_a_board_off_the_origin_plane():
    result = run_scenario(load_scenario("free-camera", {"camera.kind": "rendered"}, OFF_ORIGIN))
    assert result.metrics["status"] == "converged"
    assert result.metrics["final_error_px"] < 0.5
    assert result.metrics["detection_error_px"] < 0.2  # the dots are drawn where they are


def test_rendered_camera_refuses_a_3d_target_naming_both_fields():
    with pytest.raises(ValueError, match=r"^target_points: camera\.kind rendered .* camera\.kind "
                                         r"synthetic"):
        load_scenario("free-camera", {"camera.kind": "rendered"}, THREE_D)


@pytest.mark.parametrize("law", ["ibvs", "pbvs", "2.5d"])
def test_synthetic_camera_servos_on_a_3d_target(law):
    metrics = run_scenario(load_scenario("free-camera", {"controller.law": law}, THREE_D)).metrics
    assert metrics["status"] == "converged"


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["observer", "least_squares"])
@pytest.mark.parametrize("text", [OFF_ORIGIN, THREE_D], ids=["off-origin", "3-d"])
def test_depth_estimation_off_the_origin_and_in_3d(text, estimator):
    result = run_scenario(load_scenario("free-camera", {
        "extractor.depth_source": "estimated", "extractor.depth_estimator": estimator,
        "extractor.constant_depth": 1.0}, text))
    assert result.metrics["status"] == "converged"
    assert result.metrics["depth_error_final"] < 0.01
