"""Choosing a joint-space controller by name, its gains from a bandwidth, and Drake's C++
computed torque wrapped with the same ports as ours.

``make_joint_controller`` builds the book's laws (``diagrams.systems.joint_control``, the
reference implementation of chapter 6). ``DrakeComputedTorque`` is Theorem 6.3 computed by
Drake's ``InverseDynamicsController`` (C++, no Python callback at each plant step), with the
desired trajectory split by a ``Demultiplexer`` and the torques clipped by a ``Saturation``
to the effort limits, as ours are; ``tests/test_joint_control.py`` checks that both give the
same torques.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Saturation

from diagrams.systems.joint_control import (ComputedTorqueController, PassivityController,
                                            PassivityGains, PdGains, PdGravityController,
                                            SlidingModeController, SlidingModeSettings,
                                            gain_matrix)
from ibvs.validation import FieldError, require_choice

JOINT_CONTROLLERS = ("computed-torque", "pd-gravity", "sliding-mode",
                     "sliding-mode-regularized", "passivity")


def make_joint_controller(name: str, plant, gains, model_scale: float = 1.0,
                          sliding_mode_k: float = 7.0):
    """The chapter-6 controller ``name`` of ``plant`` with the gain pair ``gains``: (g0, g1)
    for computed torque, PD and sliding mode, (lambda, k) for passivity; each a scalar, a
    per-joint list or a matrix."""
    require_choice("controller", name, JOINT_CONTROLLERS)
    if len(gains) != 2:
        raise FieldError("gains", f"must be a pair (got {list(gains)})")
    a, b = gains
    if name == "computed-torque":
        return ComputedTorqueController(plant, PdGains(a, b), model_scale)
    if name == "pd-gravity":
        return PdGravityController(plant, PdGains(a, b), model_scale)
    if name == "passivity":
        return PassivityController(plant, PassivityGains(lam=a, k=b), model_scale)
    regularized = name == "sliding-mode-regularized"
    return SlidingModeController(plant, SlidingModeSettings(
        g0=a, g1=b, k=sliding_mode_k, epsilon=0.01 if regularized else 1e-12,
        regularized=regularized), model_scale)


def bandwidth_gains(plant, name: str, omega: float, posture) -> tuple:
    """Gains that give each joint the natural frequency ``omega`` (critically damped).

    The laws that multiply their outer loop by M take them as they are; the PD and passivity
    laws, whose feedback is a torque, scale them by each joint's effective inertia
    ``1 / (M^-1)_ii`` at ``posture``, so light wrist joints are not overdriven (nor unstable at
    a 1 ms step)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, posture)
    inertia = 1.0 / np.diag(np.linalg.inv(plant.CalcMassMatrix(context)))
    return {"pd-gravity": (omega**2 * inertia, 2 * omega * inertia),
            "passivity": (omega, 2 * omega * inertia)}.get(name, (omega**2, 2 * omega))


class DrakeComputedTorque(Diagram):
    """Theorem 6.3 (exact computed torque with a PD outer loop) by Drake's
    ``InverseDynamicsController``, torques clipped to the effort limits.

    .. pydrake_system::

        name: DrakeComputedTorque
        input_ports:
        - estimated_state
        - desired_trajectory
        output_ports:
        - torque

    The ports are those of ``diagrams.systems.joint_control.JointController``:
    ``desired_trajectory`` stacks (q_d, qdot_d, qddot_d). ``plant`` must be fully actuated with
    the identity actuation matrix (the generalized force is the torque).
    """

    def __init__(self, plant, gains: PdGains):
        super().__init__()
        n = plant.num_velocities()
        if not np.array_equal(plant.MakeActuationMatrix(), np.eye(n)):
            raise FieldError("joint_controller", "computed-torque needs one actuator per "
                             "joint, in the joints' order (this model's actuation matrix is "
                             "not I): pd-gravity runs it")
        kp = np.diag(gain_matrix("gains.g0", gains.g0, n, diagonal=True))
        kd = np.diag(gain_matrix("gains.g1", gains.g1, n, diagonal=True))
        builder = DiagramBuilder()
        inverse_dynamics = builder.AddNamedSystem("inverse_dynamics", InverseDynamicsController(
            plant, kp, np.zeros(n), kd, has_reference_acceleration=True))
        split = builder.AddNamedSystem("split_desired", Demultiplexer([2 * n, n]))
        limit = plant.GetEffortUpperLimits()
        clip = builder.AddNamedSystem("effort_limits", Saturation(-limit, limit))
        builder.Connect(split.get_output_port(0),
                        inverse_dynamics.get_input_port_desired_state())
        builder.Connect(split.get_output_port(1),
                        inverse_dynamics.get_input_port_desired_acceleration())
        builder.Connect(inverse_dynamics.get_output_port_control(), clip.get_input_port())
        builder.ExportInput(inverse_dynamics.get_input_port_estimated_state(), "estimated_state")
        builder.ExportInput(split.get_input_port(), "desired_trajectory")
        builder.ExportOutput(clip.get_output_port(), "torque")
        builder.BuildInto(self)

    def get_estimated_state_input_port(self):
        return self.GetInputPort("estimated_state")

    def get_desired_input_port(self):
        return self.GetInputPort("desired_trajectory")

    def get_torque_output_port(self):
        return self.GetOutputPort("torque")
