"""The arm models against the book's closed forms (Examples 6.6, 6.10, 7.4, 7.5) and UR5's DH."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from diagrams.plants.robots import (SPHERICAL_ARM_D_OP, SPHERICAL_ARM_D_PQ, SPHERICAL_ARM_MASS,
                                    SPHERICAL_ARM_Y_QC2, add_six_dof_arm, require_within_limits)

m = SPHERICAL_ARM_MASS
d_pq, y_qc2, d_op, g = SPHERICAL_ARM_D_PQ, SPHERICAL_ARM_Y_QC2, SPHERICAL_ARM_D_OP, 9.81


@pytest.fixture(scope="module")
def spherical_context(spherical):
    plant, arm = spherical
    return plant, arm, plant.CreateDefaultContext()


def random_states(count=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform([-3, -3, 0.2], [3, 3, 2.0]), rng.normal(size=3)


def book_mass_matrix(q):
    """M(q) of Example 6.6."""
    _, t2, r = q
    s2, c2 = np.sin(t2), np.cos(t2)
    return np.array([
        [m * (d_pq**2 + s2**2 * r**2) + m * (d_pq - y_qc2)**2, m * c2 * d_pq * r, m * s2 * d_pq],
        [m * c2 * d_pq * r, m * r**2, 0.0],
        [m * s2 * d_pq, 0.0, m]])


def book_dV_dq(q):
    """dV/dq of Example 6.10."""
    _, t2, r = q
    return np.array([0.0, m * g * r * np.sin(t2), -m * g * np.cos(t2)])


def book_tip(q):
    """x(q) of Example 7.4."""
    t1, t2, r = q
    return np.array([d_pq * np.sin(t1) + r * np.cos(t1) * np.sin(t2),
                     -d_pq * np.cos(t1) + r * np.sin(t1) * np.sin(t2),
                     d_op - r * np.cos(t2)])


def test_mass_matrix_and_gravity_equal_the_book(spherical_context):
    plant, _, context = spherical_context
    for q, v in random_states():
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        np.testing.assert_allclose(plant.CalcMassMatrix(context), book_mass_matrix(q),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(-plant.CalcGravityGeneralizedForces(context), book_dV_dq(q),
                                   rtol=0, atol=1e-9)


def christoffel_matrix(q, v, h=1e-5):
    """C(q, v) from the book's M(q) by central differences of its Christoffel symbols."""
    n = len(q)
    dM = []  # dM[k] = dM/dq_k
    for k in range(n):
        step = np.zeros(n)
        step[k] = h
        dM.append((book_mass_matrix(q + step) - book_mass_matrix(q - step)) / (2 * h))
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * v[k] for k in range(n))
    return C, sum(dM[k] * v[k] for k in range(n))


def test_bias_term_equals_the_christoffel_form_and_mdot_minus_2c_is_skew(spherical_context):
    plant, _, context = spherical_context
    for q, v in random_states(seed=1):
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        C, Mdot = christoffel_matrix(q, v)
        np.testing.assert_allclose(plant.CalcBiasTerm(context), C @ v, rtol=0, atol=1e-7)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, rtol=0, atol=1e-7)
        assert np.abs(S).max() > 1e-3  # the test is about a non-trivial matrix


def test_tip_frame_is_the_books_frame_3(spherical_context):
    plant, arm, context = spherical_context
    for q, v in random_states(seed=2):
        plant.SetPositions(context, q)
        t1, t2, r = q
        s1, c1, s2, c2 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)
        X_W3 = arm.tool.CalcPoseInWorld(context)
        np.testing.assert_allclose(X_W3.translation(), book_tip(q), atol=1e-12)
        # Example 7.5: z3 along the arm (from q to r), y3 along the joint-2 axis.
        R = X_W3.rotation().matrix()
        np.testing.assert_allclose(R[:, 2], [c1 * s2, s1 * s2, -c2], atol=1e-12)
        np.testing.assert_allclose(R[:, 1], [s1, -c1, 0.0], atol=1e-12)
        world = plant.world_frame()
        J_v = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, arm.tool, np.zeros(3), world, world)
        np.testing.assert_allclose(J_v, [  # Example 7.4's task Jacobian
            [d_pq * c1 - r * s1 * s2, r * c1 * c2, c1 * s2],
            [d_pq * s1 + r * c1 * s2, r * s1 * c2, s1 * s2],
            [0.0, r * s2, -c2]], atol=1e-12)
        J_3 = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, arm.tool, np.zeros(3), world, arm.tool)
        # Example 7.5's J is [v; w] in frame 3. Its printed (1, 1) entry reads d_qr cos t2;
        # differentiating the tip position gives d_pq cos t2 (v . x3, x3 = y3 x z3).
        np.testing.assert_allclose(J_3[3:], [[d_pq * c2, r, 0], [-r * s2, 0, 0],
                                             [d_pq * s2, 0, 1]], atol=1e-12)
        np.testing.assert_allclose(J_3[:3], [[s2, 0, 0], [0, 1, 0], [-c2, 0, 0]], atol=1e-12)


UR5_DH = [(0.089159, 0.0, np.pi / 2), (0.0, -0.425, 0.0), (0.0, -0.39225, 0.0),
          (0.10915, 0.0, np.pi / 2), (0.09465, 0.0, -np.pi / 2), (0.0823, 0.0, 0.0)]


def dh_flange_pose(q):
    T = np.eye(4)
    for theta, (d, a, alpha) in zip(q, UR5_DH):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def test_six_dof_arm_follows_the_ur5_parameters_and_carries_the_camera():
    plant = MultibodyPlant(0.0)
    X_FC = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.02, -0.05, 0.07])
    arm = add_six_dof_arm(plant, X_FC)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    q = np.random.default_rng(3).uniform(-3, 3, 6)
    plant.SetPositions(context, q)
    X_WF = arm.flange.CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WF.GetAsMatrix4(), dh_flange_pose(q), atol=1e-9)
    X_WC = arm.tool.CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WC.GetAsMatrix4(), (X_WF @ X_FC).GetAsMatrix4(), atol=1e-12)
    np.testing.assert_allclose(plant.GetEffortUpperLimits(), [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(plant.GetVelocityUpperLimits(), np.full(6, np.pi))
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), np.full(6, 2 * np.pi))
    masses = [plant.GetBodyByName(f"link{i}").default_mass() for i in range(1, 7)]
    np.testing.assert_allclose(masses, [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])


def test_states_outside_the_limits_are_rejected_with_the_field_name(spherical_context):
    plant, _, _ = spherical_context
    np.testing.assert_array_equal(require_within_limits(plant, "q0", [0, 0, 1], "position"),
                                  [0, 0, 1])
    with pytest.raises(ValueError, match=r"q0\[2\]: must be within the position limits"):
        require_within_limits(plant, "q0", [0, 0, 3.0], "position")
    with pytest.raises(ValueError, match=r"v0\[0\]: must be within the velocity limits"):
        require_within_limits(plant, "v0", [11.0, 0, 0], "velocity")
    with pytest.raises(ValueError, match="q0: must have 3 entries"):
        require_within_limits(plant, "q0", [0, 0], "position")
    with pytest.raises(ValueError, match=r"q0\[1\]"):
        require_within_limits(plant, "q0", [0, np.nan, 1], "position")
