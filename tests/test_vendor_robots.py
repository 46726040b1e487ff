"""Vendor robots offline: the Panda built-in (example-robot-data's URDF, its meshes converted)
servos on both cameras, and its camera pose over a run is Franka's published kinematics."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from diagrams.notebook import load_scenario, run_scenario

# Franka Emika's published (Craig, modified) DH parameters of the Panda, joint by joint
# (a [m], d [m], alpha [rad]), then the flange: 0.107 m along the last axis.
# Source: Franka Control Interface documentation, "Robot and interface specifications".
FRANKA_DH = ((0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
             (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
             (0.088, 0.0, math.pi / 2))
FLANGE_D = 0.107


def franka_flange(q) -> RigidTransform:
    """X_BF by the published table: Rot_x(alpha) Trans_x(a) Rot_z(q_i) Trans_z(d) per joint."""
    X = RigidTransform()
    for (a, d, alpha), angle in zip(FRANKA_DH, q):
        X = X @ RigidTransform(RotationMatrix.MakeXRotation(alpha), [a, 0, 0]) @ RigidTransform(
            RotationMatrix.MakeZRotation(angle), [0, 0, d])
    return X @ RigidTransform([0, 0, FLANGE_D])


@pytest.fixture(scope="module")
def panda_runs():
    return {camera: run_scenario("panda-eye-in-hand", {"camera.kind": camera})
            for camera in ("synthetic", "rendered")}


@pytest.mark.slow
@pytest.mark.parametrize("camera", ["synthetic", "rendered"])
def test_the_panda_builtin_converges(panda_runs, camera):
    result = panda_runs[camera]
    assert result.metrics["status"] == "converged"
    assert result.metrics["final_error_px"] < 0.5
    q = result.series["q"]
    assert q.shape[1] == 9  # seven arm joints and two fingers
    np.testing.assert_allclose(q[:, 7:], 0.02, atol=1e-9)  # the fingers held


@pytest.mark.slow
def test_the_panda_camera_pose_is_frankas_published_kinematics(panda_runs):
    result = panda_runs["synthetic"]
    scenario = load_scenario("panda-eye-in-hand")
    X_WB = scenario.robot.base_pose.GetDeterministicValue()
    X_FC = scenario.camera_mount.GetDeterministicValue()
    series = result.series
    for k in range(0, len(series["t"]), 5):
        X_WC = X_WB @ franka_flange(series["q"][k, :7]) @ X_FC
        np.testing.assert_allclose(series["camera_position"][k], X_WC.translation(), atol=1e-9)
        np.testing.assert_allclose(series["camera_rotation"][k], X_WC.rotation().matrix(),
                                   atol=1e-9)
