"""The chapter-6 controllers: gains, model terms, saturation, and the 6-DOF arm closed loop."""

import numpy as np
import pytest

from diagrams.plants.robots import SIX_DOF_POSTURE
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.systems.joint_controllers import DrakeComputedTorque, make_joint_controller
from diagrams.systems.joint_control import (ComputedTorqueController, PassivityController,
                                            PassivityGains, PdGains, PdGravityController,
                                            SlidingModeController, SlidingModeSettings,
                                            coriolis_product, gain_matrix)
from diagrams.systems.task_space_control import TaskSpaceComputedTorqueController


def test_gain_matrix_accepts_scalars_lists_and_spd_matrices():
    np.testing.assert_array_equal(gain_matrix("g", 2.0, 3), 2 * np.eye(3))
    np.testing.assert_array_equal(gain_matrix("g", [1, 2, 3], 3), np.diag([1, 2, 3]))
    G = [[2.0, 0.5], [0.5, 1.0]]
    np.testing.assert_array_equal(gain_matrix("g", G, 2), G)


@pytest.mark.parametrize("value, diagonal, message", [
    (0.0, False, r"gains.g0: must be > 0"),
    ([1, -1, 2], False, r"gains.g0: must be positive definite"),
    ([1, 2], False, r"gains.g0: must be a scalar, 3 values or a 3x3 matrix"),
    ([[1, 0.2, 0], [0, 1, 0], [0, 0, 1]], False, r"gains.g0: must be symmetric"),
    ([[1, 2, 0], [2, 1, 0], [0, 0, 1]], False, r"gains.g0: must be positive definite"),
    ([[1, 0.1, 0], [0.1, 1, 0], [0, 0, 1]], True, r"gains.g0: must be diagonal"),
    ([1, np.inf, 1], False, r"gains.g0: must be finite"),
])
def test_bad_gains_name_the_field(value, diagonal, message):
    with pytest.raises(ValueError, match=message):
        gain_matrix("gains.g0", value, 3, diagonal)


def test_controllers_reject_bad_settings_at_construction(spherical):
    plant, _ = spherical
    with pytest.raises(ValueError, match="gains.g1: must be > 0"):
        ComputedTorqueController(plant, PdGains(1.0, -1.0))
    with pytest.raises(ValueError, match="gains.lam: must be diagonal"):
        PassivityController(plant, PassivityGains(lam=[[1, 0.1, 0], [0.1, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="sliding_mode.k: must be > 0"):
        SlidingModeController(plant, SlidingModeSettings(k=0.0))
    with pytest.raises(ValueError, match="sliding_mode.epsilon: must be > 0"):
        SlidingModeController(plant, SlidingModeSettings(epsilon=-1.0))
    with pytest.raises(ValueError, match="model_scale: must be > 0"):
        PdGravityController(plant, PdGains(), model_scale=0.0)


def test_task_space_controller_needs_as_many_task_coordinates_as_joints(six_dof):
    plant, arm = six_dof
    with pytest.raises(ValueError, match="plant: must have 3 velocities"):
        TaskSpaceComputedTorqueController(plant, arm.tool, np.zeros(3), PdGains())


def test_coriolis_product_is_the_christoffel_form(six_dof):
    """C from C(q, v) e_j is the Christoffel form: C v = bias and Mdot - 2C is skew."""
    plant, _ = six_dof
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    q, v = rng.uniform(-3, 3, 6), rng.normal(size=6)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    C = np.column_stack([coriolis_product(plant, context, v, e) for e in np.eye(6)])
    np.testing.assert_allclose(plant.GetVelocities(context), v)  # left as it was
    np.testing.assert_allclose(C @ v, plant.CalcBiasTerm(context), atol=1e-12)
    h = 1e-6  # Mdot = dM/dt along v, central difference
    plant.SetPositions(context, q + h * v)
    M_plus = plant.CalcMassMatrix(context)
    plant.SetPositions(context, q - h * v)
    Mdot = (M_plus - plant.CalcMassMatrix(context)) / (2 * h)
    S = Mdot - 2 * C
    np.testing.assert_allclose(S, -S.T, atol=1e-7)
    assert np.abs(S).max() > 1e-2


def evaluate_torque(controller, plant, q, v, desired):
    context = controller.CreateDefaultContext()
    controller.get_estimated_state_input_port().FixValue(context, np.concatenate([q, v]))
    controller.get_desired_input_port().FixValue(context, desired)
    return controller.get_torque_output_port().Eval(context)


def test_computed_torque_is_m_w_plus_cv_minus_gravity_and_saturates(spherical):
    plant, _ = spherical
    q, v = np.array([0.4, 1.1, 0.8]), np.array([0.3, -0.2, 0.1])
    q_d, v_d, a_d = np.array([1.0, 1.0, 1.0]), np.zeros(3), np.array([0.5, 0.0, -0.5])
    desired = np.concatenate([q_d, v_d, a_d])
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    w = a_d - 3.0 * (v - v_d) - 2.0 * (q - q_d)
    expected = (plant.CalcMassMatrix(context) @ w + plant.CalcBiasTerm(context)
                - plant.CalcGravityGeneralizedForces(context))
    controller = ComputedTorqueController(plant, PdGains(g0=2.0, g1=3.0))
    np.testing.assert_allclose(evaluate_torque(controller, plant, q, v, desired), expected,
                               atol=1e-12)
    scaled = ComputedTorqueController(plant, PdGains(g0=2.0, g1=3.0), model_scale=1.2)
    np.testing.assert_allclose(evaluate_torque(scaled, plant, q, v, desired), 1.2 * expected,
                               atol=1e-12)
    stiff = ComputedTorqueController(plant, PdGains(g0=1e6, g1=1.0))
    np.testing.assert_allclose(np.abs(evaluate_torque(stiff, plant, q, v, desired)),
                               plant.GetEffortUpperLimits())


def test_sliding_mode_uses_the_books_lyapunov_matrix_and_boundary_layer(spherical):
    plant, _ = spherical
    controller = SlidingModeController(plant, SlidingModeSettings(g0=40, g1=4, k=7))
    P = controller.P  # Example 6.9, Equation (6.32)
    np.testing.assert_allclose(np.diag(P), [5.175] * 3 + [0.128125] * 3, atol=1e-12)
    np.testing.assert_allclose(np.diag(P, 3), [0.0125] * 3, atol=1e-12)
    e, edot = np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.1, 0.0])
    u = controller.sliding_term(e, edot)
    s = 0.0125 * e + 0.128125 * edot
    np.testing.assert_allclose(u, -7 * s / np.linalg.norm(s), atol=1e-12)
    tiny = np.full(3, 1e-14)
    np.testing.assert_array_equal(controller.sliding_term(tiny, tiny), np.zeros(3))
    regularized = SlidingModeController(
        plant, SlidingModeSettings(g0=40, g1=4, k=7, epsilon=0.01, regularized=True))
    small = np.array([0.01, 0.0, 0.0])
    np.testing.assert_allclose(regularized.sliding_term(small, 0 * small),
                               -7 * 0.0125 * small / 0.01, atol=1e-12)


@pytest.mark.slow
def test_six_dof_arm_holds_a_posture_under_gravity_compensation():
    """PD + gravity from a posture 0.05 rad off on every joint settles back onto it."""
    result = run(load_scenario("six-dof-tracking", overrides={
        "controller": "pd-gravity", "max_time": 3.0, "desired_amplitude": [0.0] * 6,
        "q0": (np.array(SIX_DOF_POSTURE) + 0.05).tolist()}))
    metrics, series = result.metrics, result.series
    assert metrics["final_error_norm"] < 2e-3
    assert np.all(np.abs(series["v"][:, -1]) < 1e-2)
    assert np.all(metrics["peak_torque"] < 0.9 * metrics["effort_limit"])


def test_six_dof_arm_tracks_a_smooth_trajectory_with_computed_torque():
    result = run(load_scenario("six-dof-tracking"))
    metrics, series = result.metrics, result.series
    late = series["time"] > 1.0
    assert np.abs(series["error"][:, late]).max() < 1e-4
    assert metrics["peak_error"].max() < 0.05
    assert np.all(metrics["peak_torque"] < 0.9 * metrics["effort_limit"])


def test_drake_computed_torque_equals_the_books_law(six_dof):
    """Drake's InverseDynamicsController (C++), which the main job runs, gives the torques of
    our Theorem 6.3 implementation, saturation included, at random states and targets."""
    plant, _ = six_dof
    gains = (np.linspace(100, 400, 6), np.linspace(20, 40, 6))
    ours = make_joint_controller("computed-torque", plant, gains)
    drake = DrakeComputedTorque(plant, PdGains(*gains))
    rng = np.random.default_rng(4)
    saturated = 0
    for _ in range(20):
        x, desired = rng.uniform(-2, 2, 12), rng.uniform(-2, 2, 18)
        torques = []
        for controller in (ours, drake):
            context = controller.CreateDefaultContext()
            controller.get_estimated_state_input_port().FixValue(context, x)
            controller.get_desired_input_port().FixValue(context, desired)
            torques.append(controller.get_torque_output_port().Eval(context))
        np.testing.assert_allclose(torques[1], torques[0], rtol=1e-9, atol=1e-9)
        saturated += np.sum(np.abs(torques[0]) == plant.GetEffortUpperLimits())
    assert saturated > 0  # the clipping was exercised too
