"""The IBVS law's settings: L_hat estimates, pseudo-inverses, gains, saturation, statuses."""

import math

import numpy as np
import pytest

from ibvs.ibvs_law import IbvsLaw, IbvsSettings, saturate
from ibvs.interaction import interaction_matrix

S_DESIRED = np.array([-0.1, -0.1, 0.1, -0.1, 0.1, 0.1, -0.1, 0.1])
Z_DESIRED = np.full(4, 1.0)
S_NOW = S_DESIRED * 1.2 + 0.01
Z_NOW = np.array([1.3, 1.2, 1.25, 1.4])


def law(**settings):
    return IbvsLaw(IbvsSettings(**settings), S_DESIRED, Z_DESIRED)


@pytest.mark.parametrize("interaction, L_expected", [
    ("current", interaction_matrix(S_NOW, Z_NOW)),
    ("desired", interaction_matrix(S_DESIRED, Z_DESIRED)),
    ("mean", 0.5 * (interaction_matrix(S_NOW, Z_NOW) + interaction_matrix(S_DESIRED, Z_DESIRED))),
    ("constant_depth", interaction_matrix(S_NOW, np.full(4, 2.0))),
])
def test_twist_is_minus_gain_pinv_L_hat_times_error(interaction, L_expected):
    step = law(gain=0.7, interaction=interaction, constant_depth=2.0).step(S_NOW, Z_NOW)
    expected = -0.7 * np.linalg.pinv(L_expected) @ (S_NOW - S_DESIRED)
    np.testing.assert_allclose(step.twist, expected, atol=1e-12)
    assert step.status == "ok" and step.rank == 6
    assert step.min_singular_value == pytest.approx(np.linalg.svd(L_expected)[1][-1])


def test_damped_least_squares():
    step = law(pseudo_inverse="damped", damping=0.5).step(S_NOW, Z_NOW)
    L = interaction_matrix(S_NOW, Z_NOW)
    expected = -0.5 * np.linalg.solve(L.T @ L + 0.25 * np.eye(6), L.T @ (S_NOW - S_DESIRED))
    np.testing.assert_allclose(step.twist, expected, atol=1e-12)


def test_rank_deficient_task_is_reported_and_finite():
    # A rotation of pi about the optical axis: s = -s*, and the mean L loses v_z and w_z.
    step = law(interaction="mean").step(-S_DESIRED, Z_DESIRED)
    assert step.status == "rank_deficient" and step.rank == 4
    assert np.all(np.isfinite(step.twist))
    np.testing.assert_allclose(step.twist, 0.0, atol=1e-12)  # e is orthogonal to range(L_hat)


def test_adaptive_gain_follows_visp_formula():
    adaptive = law(gain=0.2, gain_at_zero=2.0, gain_slope_at_zero=30.0)
    assert adaptive.gain(0.0) == pytest.approx(2.0)
    assert adaptive.gain(1e3) == pytest.approx(0.2)
    slope = (adaptive.gain(1e-7) - adaptive.gain(0.0)) / 1e-7
    assert slope == pytest.approx(-30.0, rel=1e-4)
    step = adaptive.step(S_NOW, Z_NOW)
    direction = np.linalg.pinv(interaction_matrix(S_NOW, Z_NOW)) @ (S_NOW - S_DESIRED)
    x = np.abs(direction).max()
    expected_gain = 1.8 * math.exp(-30.0 / 1.8 * x) + 0.2
    np.testing.assert_allclose(step.twist, -expected_gain * direction, atol=1e-12)


def test_saturation_keeps_the_direction():
    twist = np.array([3.0, 4.0, 0.0, 0.0, 0.0, 1.0])
    limited = saturate(twist, 1.0, 2.0)
    assert np.linalg.norm(limited[:3]) == pytest.approx(1.0)
    np.testing.assert_allclose(limited / np.linalg.norm(limited), twist / np.linalg.norm(twist))
    step = law(max_linear_speed=0.01, max_angular_speed=0.02).step(S_NOW, Z_NOW)
    assert np.linalg.norm(step.twist[:3]) <= 0.01 + 1e-12
    assert np.linalg.norm(step.twist[3:]) <= 0.02 + 1e-12


@pytest.mark.parametrize("Z", [np.array([1.0, -1.0, 1.0, 1.0]), np.array([1.0, np.nan, 1, 1])])
def test_bad_depth_gives_zero_twist_and_status_not_nan(Z):
    step = law().step(S_NOW, Z)
    assert step.status == "invalid_depth"
    np.testing.assert_array_equal(step.twist, 0.0)


def test_visibility_mask_drops_points_and_holds_when_too_few():
    visible = np.array([True, True, True, False])
    step = law().step(S_NOW, Z_NOW, visible)
    rows = np.repeat(visible, 2)
    L = interaction_matrix(S_NOW, Z_NOW)[rows]
    expected = -0.5 * np.linalg.pinv(L) @ (S_NOW - S_DESIRED)[rows]
    np.testing.assert_allclose(step.twist, expected, atol=1e-12)
    held = law().step(S_NOW, Z_NOW, np.array([True, True, False, False]))
    assert held.status == "not_enough_features"
    np.testing.assert_array_equal(held.twist, 0.0)


@pytest.mark.parametrize("settings, message", [
    (dict(gain=0.0), "^gain: must be > 0"),
    (dict(interaction="median"), "^interaction: must be one of current, desired, mean"),
    (dict(pseudo_inverse="qr"), "^pseudo_inverse: must be one of svd, damped"),
    (dict(pseudo_inverse="damped", damping=0.0), "^damping: must be > 0"),
    (dict(gain_at_zero=0.1), "^gain_at_zero: must be >"),
    (dict(max_linear_speed=-1.0), "^max_linear_speed: must be >= 0"),
])
def test_invalid_settings_name_the_field(settings, message):
    with pytest.raises(ValueError, match=message):
        law(**settings)


def test_too_few_points_or_bad_desired_depth():
    with pytest.raises(ValueError, match="^points: the task needs at least 3"):
        IbvsLaw(IbvsSettings(), S_DESIRED[:4], Z_DESIRED[:2])
    with pytest.raises(ValueError, match="^Z_desired: must be finite and > 0"):
        IbvsLaw(IbvsSettings(), S_DESIRED, np.array([1.0, 1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="^s_desired: must be finite"):
        IbvsLaw(IbvsSettings(), np.full(8, np.nan), Z_DESIRED)


def test_direct_form_is_minus_gain_pinv_of_L_times_J():
    J_c = np.random.default_rng(5).normal(size=(6, 7))  # a redundant arm
    step = law(gain=0.4).step(S_NOW, Z_NOW, camera_jacobian=J_c)
    task = interaction_matrix(S_NOW, Z_NOW) @ J_c
    expected = -0.4 * np.linalg.pinv(task) @ (S_NOW - S_DESIRED)
    np.testing.assert_allclose(step.joint_velocity, expected, atol=1e-12)
    np.testing.assert_allclose(step.twist, J_c @ expected, atol=1e-12)
    assert step.rank == 6 and step.status == "ok"
    # With a square invertible J_c it moves the camera exactly as the twist form does.
    J_square = J_c[:, :6]
    direct = law(gain=0.4).step(S_NOW, Z_NOW, camera_jacobian=J_square)
    np.testing.assert_allclose(direct.twist, law(gain=0.4).step(S_NOW, Z_NOW).twist,
                               atol=1e-10)
    limited = law(gain=0.4, max_linear_speed=1e-3).step(S_NOW, Z_NOW, camera_jacobian=J_c)
    assert np.linalg.norm(limited.twist[:3]) == pytest.approx(1e-3)
    np.testing.assert_allclose(J_c @ limited.joint_velocity, limited.twist, atol=1e-12)
