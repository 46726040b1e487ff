"""Interaction matrices against finite differences of the projection under a small rigid motion
of the camera (the motion exp(dt [v; w]) of a body twist held in the camera frame)."""

import numpy as np
import pytest

from ibvs.camera import PinholeCamera
from ibvs.interaction import (depth_jacobians, focal_interaction_matrices, interaction_matrix,
                              pixel_interaction_matrices, point_interaction_matrices, stack)
from ibvs.rigid_motion import exp_body_twist

RNG = np.random.default_rng(7)


def points_after_motion(p_CP, twist, dt):
    """Camera-frame coordinates of fixed points after the camera moved by exp(dt twist)."""
    R, p = exp_body_twist(twist, dt)
    return (p_CP - p) @ R


def central_difference(function, p_CP, twist, h=1e-6):
    return (function(points_after_motion(p_CP, twist, h))
            - function(points_after_motion(p_CP, twist, -h))) / (2 * h)


def random_points(n=6):
    return np.column_stack([RNG.uniform(-1, 1, (n, 2)), RNG.uniform(0.5, 3.0, n)])


@pytest.mark.parametrize("trial", range(5))
def test_normalized_interaction_matrix_matches_finite_differences(trial):
    p_CP = random_points()
    twist = RNG.normal(size=6)
    s = (p_CP[:, :2] / p_CP[:, 2:]).reshape(-1)
    s_dot = central_difference(lambda p: (p[:, :2] / p[:, 2:]).reshape(-1), p_CP, twist)
    np.testing.assert_allclose(interaction_matrix(s, p_CP[:, 2]) @ twist, s_dot, atol=1e-7)


def test_textbook_entries_of_eq_7_9():
    L = point_interaction_matrices([[0.5, -0.25]], [2.0])[0]
    x, y, Z = 0.5, -0.25, 2.0
    expected = [[-1 / Z, 0, x / Z, x * y, -(1 + x * x), y],
                [0, -1 / Z, y / Z, 1 + y * y, -x * y, -x]]
    np.testing.assert_allclose(L, expected)


@pytest.mark.parametrize("trial", range(3))
def test_focal_length_interaction_matrix_problem_7_10(trial):
    f = 2.5
    p_CP = random_points()
    twist = RNG.normal(size=6)
    uv = f * p_CP[:, :2] / p_CP[:, 2:]
    L = focal_interaction_matrices(uv, p_CP[:, 2], f)
    uv_dot = central_difference(lambda p: (f * p[:, :2] / p[:, 2:]).reshape(-1), p_CP, twist)
    np.testing.assert_allclose(stack(L) @ twist, uv_dot, atol=1e-6)
    u, v, Z = uv[0, 0], uv[0, 1], p_CP[0, 2]
    np.testing.assert_allclose(L[0, 0], [-f / Z, 0, u / Z, u * v / f, -(f * f + u * u) / f, v])


def test_pixel_interaction_matrix_with_skew():
    camera = PinholeCamera(640, 480, 700.0, 650.0, 310.0, 250.0, skew=5.0)
    p_CP = random_points()
    twist = RNG.normal(size=6)
    L = pixel_interaction_matrices(camera.project(p_CP), p_CP[:, 2], camera)
    uv_dot = central_difference(lambda p: camera.project(p).reshape(-1), p_CP, twist)
    np.testing.assert_allclose(stack(L) @ twist, uv_dot, rtol=1e-6, atol=1e-4)


def test_depth_jacobian_eq_7_11_matches_finite_differences():
    p_CP = random_points()
    twist = RNG.normal(size=6)
    X_dot = central_difference(lambda p: p.reshape(-1), p_CP, twist)
    np.testing.assert_allclose(stack(depth_jacobians(p_CP)) @ twist, X_dot, atol=1e-7)
    assert stack(depth_jacobians(p_CP)).shape == (3 * len(p_CP), 6)
