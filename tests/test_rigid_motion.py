"""The exact motion of a held body twist, and the one place twist conventions are converted."""

import numpy as np
import pytest

from ibvs.rigid_motion import camera_pose_error, exp_body_twist, skew, textbook_rows_from_drake


def matrix_exponential(A: np.ndarray, terms: int = 60) -> np.ndarray:
    result, term = np.eye(len(A)), np.eye(len(A))
    for k in range(1, terms):
        term = term @ A / k
        result = result + term
    return result


@pytest.mark.parametrize("twist, dt", [
    ([0.3, -0.2, 0.5, 1.2, -0.7, 2.0], 0.7),  # |w dt| = 1.7 rad: every Rodrigues term counts
    ([0.1, 0.4, -0.3, 0.0, 3.0, 0.0], 1.0),  # 3 rad
    ([0.3, -0.2, 0.5, 1e-7, 0.0, 0.0], 0.7),  # the small-angle series
])
def test_exp_body_twist_is_the_matrix_exponential(twist, dt):
    twist = np.array(twist)
    A = np.zeros((4, 4))
    A[:3, :3] = skew(twist[3:] * dt)
    A[:3, 3] = twist[:3] * dt
    expected = matrix_exponential(A)
    R, p = exp_body_twist(twist, dt)
    np.testing.assert_allclose(R, expected[:3, :3], atol=1e-13)
    np.testing.assert_allclose(p, expected[:3, 3], atol=1e-13)


def test_rows_from_drake_order():
    J = np.arange(12.0).reshape(6, 2)  # Drake: rows [w; v]
    np.testing.assert_array_equal(textbook_rows_from_drake(J), np.vstack([J[3:], J[:3]]))


def test_camera_pose_error_is_the_displacement_between_the_two_camera_frames():
    """For a rigid target the fit is exact: the distance between the two camera centres and
    the angle between their frames, as Drake's RigidTransform says."""
    from pydrake.math import RigidTransform, RollPitchYaw

    p_CP_desired = np.array([[0.1, 0.1, 1.0], [-0.1, 0.1, 1.0], [-0.1, -0.1, 1.2],
                             [0.1, -0.1, 0.9]])
    X_CD = RigidTransform(RollPitchYaw(0.1, 0.2, -0.3), [0.05, -0.02, 0.3])
    p_CP = p_CP_desired @ X_CD.rotation().matrix().T + X_CD.translation()
    position, rotation = camera_pose_error(p_CP_desired, p_CP)
    assert position == pytest.approx(np.linalg.norm(X_CD.translation()), rel=1e-12)
    assert rotation == pytest.approx(np.degrees(X_CD.rotation().ToAngleAxis().angle()),
                                     rel=1e-12)
    assert camera_pose_error(p_CP_desired, p_CP_desired) == pytest.approx((0.0, 0.0), abs=1e-7)
    planar = p_CP_desired.copy()
    planar[:, 2] = 1.0  # four coplanar points (a board) determine the motion as well
    moved = planar @ X_CD.rotation().matrix().T + X_CD.translation()
    assert camera_pose_error(planar, moved)[0] == pytest.approx(position, rel=1e-12)
