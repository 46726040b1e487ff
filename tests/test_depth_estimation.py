"""Depth from motion (ibvs.depth_estimation): both methods recover the depth of points seen by a
moving camera, hold it through motions that carry no depth information, and never divide by
zero."""

import numpy as np
import pytest

from ibvs.depth_estimation import DEPTH_STATUSES, DepthEstimation
from ibvs.rigid_motion import advance_pose, exp_body_twist, log_body_twist

P_W = np.array([[0.25, 0.25, 0.5], [-0.25, 0.25, 0.5], [-0.25, -0.25, 0.6], [0.25, -0.25, 0.55]])
PERIOD = 0.04
GAIN = 30.0  # the observer's k, 1/s (ExtractorSettings' default)


def observe(R, p):
    """Features and depths of P_W from the camera at (R_WC, p_WC)."""
    P_C = (P_W - p) @ R
    return (P_C[:, :2] / P_C[:, 2:]).reshape(-1), P_C[:, 2]


def fly(method: str, twists, guess: float = 1.0, noise: float = 0.0, visible=None, seed=0):
    """Runs the estimator along the camera motion of ``twists`` (one per period, each the
    twist over the period before the frame). Returns the relative depth error and status of
    each frame."""
    rng = np.random.default_rng(seed)
    estimation = DepthEstimation(method, len(P_W), PERIOD, guess, 1e-6, GAIN)
    state, R, p = estimation.initial_state(), np.eye(3), np.zeros(3)
    errors, statuses = [], []
    for k, twist in enumerate(twists):
        R, p = advance_pose(R, p, twist, PERIOD)
        s, Z = observe(R, p)
        seen = np.ones(len(P_W)) if visible is None else visible(k)
        state, status = estimation.update(state, s + rng.normal(0, noise, s.shape), seen, twist)
        errors.append(estimation.depths(state) / Z - 1)
        statuses.append(status)
    return np.array(errors), statuses


def random_twists(count: int, seed: int = 1):
    """A smooth random camera motion: each twist component a sinusoid of random amplitude,
    frequency (below 1 Hz) and phase, about 0.1 m/s and 0.3 rad/s."""
    rng = np.random.default_rng(seed)
    amplitude = np.concatenate([np.full(3, 0.1), np.full(3, 0.3)]) * rng.uniform(0.5, 1.5, 6)
    frequency, phase = rng.uniform(0.2, 1.0, 6), rng.uniform(0, 2 * np.pi, 6)
    return [amplitude * np.sin(2 * np.pi * frequency * k * PERIOD + phase) for k in range(count)]


def test_least_squares_is_exact_from_the_second_frame():
    errors, statuses = fly("least_squares", random_twists(30))
    assert statuses[0] == "holding" and np.allclose(errors[0] + 1, 1.0 / observe(
        *advance_pose(np.eye(3), np.zeros(3), random_twists(1)[0], PERIOD))[1])
    assert set(statuses[1:]) == {"estimating"}
    assert np.abs(errors[1:]).max() < 1e-9


def test_the_observer_converges_from_a_guess_twice_off():
    errors, statuses = fly("observer", random_twists(50), guess=1.1)
    assert np.abs(errors[0]).max() > 0.8  # it starts from the guess
    assert np.abs(errors[25]).max() < 0.01  # 1 s later
    # What is left is the bias of interpolating the features linearly between frames.
    assert np.abs(errors[-1]).max() < 3e-3


def test_the_observer_filters_centroid_noise():
    # 1e-4 normalized is 0.06 px at f = 600 px, what rendered centroids give.
    errors, _ = fly("observer", random_twists(100), guess=1.1, noise=1e-4)
    assert np.abs(errors[50:]).max() < 0.02


@pytest.mark.parametrize("method", ["least_squares", "observer"])
@pytest.mark.parametrize("motion", ["rotation", "standstill"])
def test_a_motion_without_translation_holds_the_estimate_carried_along(method, motion):
    informative = random_twists(30)
    still = np.array([0, 0, 0, 0.1, -0.2, 0.3]) if motion == "rotation" else np.zeros(6)
    errors, statuses = fly(method, informative + [still] * 10)
    assert statuses[-10:] == ["holding"] * 10
    assert np.all(np.isfinite(errors))
    # The estimate is the 3-D point carried by the known motion, so it stays as right as it
    # was (the observer's interpolation bias aside).
    assert np.abs(errors[-10:]).max() < 3e-3


@pytest.mark.parametrize("method", ["least_squares", "observer"])
def test_a_point_lost_and_reacquired_restarts_from_its_estimate(method):
    lost = lambda k: np.array([1.0, 1.0, 1.0, 0.0 if 20 <= k < 30 else 1.0])
    errors, _ = fly(method, random_twists(40), visible=lost)
    held = errors[20:30, 3]
    # While lost its depth is held (the camera moves, so the relative error drifts a little).
    assert np.all(np.isfinite(held)) and np.abs(held).max() < 0.2
    assert np.abs(errors[-1]).max() < 0.01  # it converges again after reacquisition


@pytest.mark.parametrize("method", ["least_squares", "observer"])
def test_degenerate_input_never_divides_by_zero(method):
    estimation = DepthEstimation(method, 2, PERIOD, 0.5, 1e-6, GAIN)
    state = estimation.initial_state()
    for s, twist in [(np.zeros(4), np.zeros(6)), (np.zeros(4), np.full(6, np.nan)),
                     (np.full(4, np.nan), np.ones(6)), (np.zeros(4), np.ones(6) * 1e3),
                     (np.ones(4) * 1e6, np.ones(6))]:
        with np.errstate(all="raise"):
            state, status = estimation.update(state, s, np.ones(2), twist)
        assert status in DEPTH_STATUSES
        assert np.all(np.isfinite(estimation.depths(state)))
        assert np.all(estimation.depths(state) > 0)


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="^method: must be one of least_squares, observer"):
        DepthEstimation("kalman", 4, PERIOD, 1.0, 1e-6, GAIN)
    with pytest.raises(ValueError, match="^initial_depth: must be > 0"):
        DepthEstimation("observer", 4, PERIOD, 0.0, 1e-6, GAIN)


def test_log_body_twist_inverts_the_exact_motion():
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-9, 1e-5, 0.05, 1.0, 3.0):
        for _ in range(20):
            twist = rng.normal(size=6)
            w = twist[3:]
            twist[3:] = w / np.linalg.norm(w) * angle / PERIOD
            R, p = exp_body_twist(twist, PERIOD)
            np.testing.assert_allclose(log_body_twist(R, p, PERIOD), twist,
                                       atol=1e-9 * (1 + np.abs(twist).max()))
