"""The resolved-rate layer: the camera Jacobian from the plant and the joint trajectory it makes."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.systems.twist_to_joints import (CameraTwistToJointTrajectory, camera_jacobian,
                                              limit_joint_velocity)
from ibvs.arm_control import ArmControl, Damping
from ibvs.rigid_motion import exp_body_twist

Q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.3])


def camera_pose(plant, context, frame, q):
    plant.SetPositions(context, q)
    return frame.CalcPoseInWorld(context)


def test_camera_jacobian_gives_the_textbook_twist(six_dof):
    """[v; w] = J_c qdot, checked against the relative camera motion over a small joint step."""
    plant, arm = six_dof
    context = plant.CreateDefaultContext()
    qdot = np.random.default_rng(3).normal(size=6)
    h = 1e-6
    X_plus = camera_pose(plant, context, arm.tool, Q0 + h * qdot)
    X_minus = camera_pose(plant, context, arm.tool, Q0 - h * qdot)
    X_0 = camera_pose(plant, context, arm.tool, Q0)
    J_c = camera_jacobian(plant, context, arm.tool)
    twist = J_c @ qdot
    # The twist held for +-h moves the camera from X_0 to X_plus and X_minus.
    for sign, X in ((1, X_plus), (-1, X_minus)):
        R, p = exp_body_twist(twist, sign * h)
        np.testing.assert_allclose(X_0.rotation().matrix() @ R, X.rotation().matrix(), atol=1e-10)
        np.testing.assert_allclose(X_0.translation() + X_0.rotation().matrix() @ p,
                                   X.translation(), atol=1e-10)


def damped(constant: float) -> ArmControl:
    return ArmControl(damping=Damping(constant=constant))


def test_velocity_limits_keep_the_direction_and_position_limits_stop():
    qdot, limited, scale = limit_joint_velocity(np.array([4.0, -1.0]), np.zeros(2), -np.ones(2),
                                                np.ones(2), np.array([2.0, 2.0]), True)
    np.testing.assert_allclose(qdot, [2.0, -0.5])
    assert not limited and scale == 0.5
    # A joint at its bound commanded beyond it: the arm halts (MoveIt), or that joint stops.
    for halt_arm, expected in ((True, [0.0, 0.0]), (False, [0.0, -1.0])):
        qdot, limited, _ = limit_joint_velocity(np.array([1.0, -1.0]), np.array([1.0, 0.0]),
                                                -np.ones(2), np.ones(2), np.array([2.0, 2.0]),
                                                halt_arm)
        np.testing.assert_allclose(qdot, expected)
        assert limited


def test_constant_twist_moves_the_camera_as_commanded(six_dof):
    plant, arm = six_dof
    builder = DiagramBuilder()
    layer = builder.AddSystem(CameraTwistToJointTrajectory(plant, arm.tool, Q0, 1e-3,
                                                           damped(1e-4)))
    builder.ExportInput(layer.get_input_port(0), "twist")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    twist = np.array([0.02, -0.01, 0.03, 0.05, 0.0, -0.1])
    diagram.get_input_port(0).FixValue(context, twist)
    simulator.AdvanceTo(1.0)
    layer_context = layer.GetMyContextFromRoot(context)
    q_d, qdot_d, acceleration = np.split(
        layer.GetOutputPort("desired_trajectory").Eval(layer_context), 3)
    plant_context = plant.CreateDefaultContext()
    X_0 = camera_pose(plant, plant_context, arm.tool, Q0)
    X_1 = camera_pose(plant, plant_context, arm.tool, q_d)
    # After 20 filter time constants the desired joint velocity moves the camera with the twist
    # (up to the filter's lag behind the slowly changing Jacobian).
    np.testing.assert_allclose(camera_jacobian(plant, plant_context, arm.tool) @ qdot_d, twist,
                               atol=1e-3)
    # The filter lags the command by its time constant (0.05 s): the motion is that of the
    # twist held for 1 - 0.05 s, to first order in the lag.
    R, p = exp_body_twist(twist, 1.0 - 0.05)
    np.testing.assert_allclose(X_0.rotation().matrix().T @ X_1.rotation().matrix(), R, atol=1e-3)
    np.testing.assert_allclose(X_0.rotation().matrix().T @ (X_1.translation() - X_0.translation()),
                               p, atol=1e-3)
    assert np.max(np.abs(acceleration)) < 0.1  # smooth: no spike from the filter


def test_without_damping_a_singular_jacobian_gives_a_finite_command(six_dof):
    """At the stretched-out singularity (q = 0 but the shoulder) J_c loses rank; with no damping
    the pseudo-inverse drops the lost direction instead of failing."""
    plant, arm = six_dof
    layer = CameraTwistToJointTrajectory(plant, arm.tool, np.zeros(6), 1e-3, damped(0.0))
    context = plant.CreateDefaultContext()
    q = np.array([0.0, -1.5707963, 0.0, -1.5707963, 0.0, 0.0])  # arm straight up
    plant.SetPositions(context, q)
    assert np.linalg.matrix_rank(camera_jacobian(plant, context, arm.tool), tol=1e-9) < 6
    qdot = layer.joint_velocity_command(q, np.array([0.01, 0.0, 0.02, 0.0, 0.05, 0.0]))[0]
    assert np.all(np.isfinite(qdot))


def test_held_joints_never_move_and_the_others_make_the_twist_alone(six_dof):
    """A joint the layer holds (a gripper's, or one left out of robot.arm_joints) keeps its
    start; the camera twist then comes from the other five, as far as they can make it."""
    plant, arm = six_dof
    held = np.array([False, False, False, False, False, True])
    builder = DiagramBuilder()
    layer = builder.AddSystem(CameraTwistToJointTrajectory(plant, arm.tool, Q0, 1e-3,
                                                           damped(1e-4), held=held))
    builder.ExportInput(layer.get_input_port(0), "twist")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.array([0.02, -0.01, 0.03, 0.05, 0.0, -0.1]))
    simulator.AdvanceTo(0.5)
    q_d = layer.GetOutputPort("desired_trajectory").Eval(
        layer.GetMyContextFromRoot(context))[:6]
    assert q_d[5] == Q0[5]
    assert np.all(np.abs(q_d[:5] - Q0[:5]) > 1e-4)
