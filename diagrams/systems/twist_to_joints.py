"""From a camera twist to a desired joint trajectory (resolved-rate motion control).

The camera-frame Jacobian comes from the plant; a damped pseudo-inverse maps the camera twist to
joint velocities, which are limited (speed limits scale the whole vector, so the camera keeps
its direction of motion; a joint at a position limit does not move further), smoothed by a
first-order filter, and integrated into (q_d, qdot_d, qddot_d) that any chapter-6 controller
can track.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from ibvs.ibvs_law import pseudo_inverse_solve
from ibvs.layout import Layout
from ibvs.rigid_motion import textbook_rows_from_drake
from ibvs.validation import FieldError, require_choice, require_non_negative, require_positive


# Without damping, J_c's singular values below this fraction of the largest are dropped.
JACOBIAN_RANK_THRESHOLD = 1e-9


def camera_jacobian(plant, plant_context, camera_frame, reference_frame=None) -> np.ndarray:
    """J_c (6 x nv), textbook row order: ``[v; w] = J_c qdot``, both in the camera frame C
    (the spatial velocity of C measured in ``reference_frame``, the frame the target is fixed
    in: the world, or for a camera fixed in the world the target's frame on the arm;
    expressed in C)."""
    J = plant.CalcJacobianSpatialVelocity(
        plant_context, JacobianWrtVariable.kV, camera_frame, np.zeros(3),
        reference_frame or plant.world_frame(), camera_frame)
    return textbook_rows_from_drake(J)


@njit(cache=True)
def limit_joint_velocity(qdot: np.ndarray, q: np.ndarray, q_lower, q_upper, v_limit
                         ) -> tuple[np.ndarray, bool]:
    """Scales ``qdot`` as a whole into the speed limits ``v_limit`` and stops joints that sit at a
    position limit and would go beyond it. Returns (qdot, whether a position limit acted)."""
    limited = qdot.copy()
    stopped = False
    ratio = 0.0
    for i in range(qdot.shape[0]):
        if (q[i] <= q_lower[i] and qdot[i] < 0) or (q[i] >= q_upper[i] and qdot[i] > 0):
            limited[i] = 0.0
            stopped = True
        ratio = max(ratio, abs(limited[i]) / v_limit[i])
    if ratio > 1.0:
        limited /= ratio
    return limited, stopped


def state_layout(num_joints: int) -> Layout:
    """The resolved-rate layer's state: the desired trajectory, whether a position limit
    stops the motion, and the joint command before the limits (what `filtered_step` writes)."""
    n = num_joints
    return Layout(q_d=n, qdot_d=n, qddot_d=n, at_joint_limit=1, raw_command=n)


@njit(cache=True)
def filtered_step(x: np.ndarray, raw_command: np.ndarray, q_lower, q_upper, v_limit,
                  dt: float, smoothing_time: float) -> np.ndarray:
    """The next state (``state_layout``, in its order) from ``x``: the command limited,
    filtered with ``smoothing_time`` and integrated over ``dt``; a joint the integration
    carries past a position limit stops at it. Compiled: it runs at every plant step."""
    n = raw_command.shape[0]
    q, qdot = x[:n], x[n:2 * n]
    command, limited = limit_joint_velocity(raw_command, q, q_lower, q_upper, v_limit)
    out = np.empty(4 * n + 1)
    for i in range(n):
        qddot = (command[i] - qdot[i]) / smoothing_time
        qdot_next = qdot[i] + dt * qddot
        q_next = q[i] + dt * qdot_next
        if q_next < q_lower[i] or q_next > q_upper[i]:
            q_next, qdot_next = min(max(q_next, q_lower[i]), q_upper[i]), 0.0
        out[i], out[n + i], out[2 * n + i] = q_next, qdot_next, qddot
        out[3 * n + 1 + i] = raw_command[i]
    out[3 * n] = 1.0 if limited else 0.0
    return out


class CameraTwistToJointTrajectory(LeafSystem):
    """Resolved-rate layer between the IBVS controller and a joint-space controller.

    .. pydrake_system::

        name: CameraTwistToJointTrajectory
        input_ports:
        - camera_twist (or joint_velocity)
        output_ports:
        - desired_trajectory
        - at_joint_limit
        - camera_jacobian

    - ``camera_twist`` (6): the textbook's ``[v; w]`` of the camera frame, in the camera frame.
      With ``command_input="joint_velocity"`` the input is instead ``joint_velocity`` (nq), a
      joint-space command (ViSP's direct form) that the layer limits, smooths and integrates.
    - ``desired_trajectory`` (3 nq): ``[q_d; qdot_d; qddot_d]``, the input of the chapter-6
      controllers in ``diagrams.systems.joint_control``.
    - ``at_joint_limit`` (1): 1 while a position limit stops a joint the twist would move.
    - ``camera_jacobian`` (6 nq, row-major): J_c(q_d), for a direct-form IBVS controller.

    Every ``command_period`` (default: every ``time_step``), one ``time_step`` after each
    sample, the command ``J_c(q_d)^+ twist`` (damped, limited) is recomputed; set it to the period at which the twist changes (the
    camera's) to skip recomputing an unchanged command. Every ``time_step`` the command is
    filtered with the time constant ``smoothing_time`` (``qddot_d = (qdot_cmd - qdot_d) / smoothing_time``) and
    integrated, so qddot_d stays bounded when the twist jumps at each camera sample. The
    Jacobian is evaluated at the desired configuration q_d (the layer is self-contained; the
    image closes the loop on the real camera pose). ``position_limits`` (lower, upper) narrow
    the plant's joint limits. ``reference_frame``: the frame the twist is measured in (the
    world, or the target's frame on the arm for a camera fixed in the world). ``held`` (nq,
    bool): joints the layer never moves (not the arm's: a gripper's), their columns of J_c
    taken as zero.
    """

    def __init__(self, plant, camera_frame, q0: np.ndarray, time_step: float,
                 damping: float = 0.01, smoothing_time: float = 0.05,
                 position_limits: tuple[np.ndarray, np.ndarray] | None = None,
                 command_period: float | None = None, command_input: str = "camera_twist",
                 reference_frame=None, held: np.ndarray | None = None):
        super().__init__()
        require_choice("command_input", command_input, ("camera_twist", "joint_velocity"))
        require_positive("time_step", time_step)
        self.command_period = require_positive("command_period", command_period or time_step)
        require_non_negative("damping", damping)
        require_positive("smoothing_time", smoothing_time)
        self.plant = plant
        self.plant_context = plant.CreateDefaultContext()
        self.camera_frame, self.reference_frame = camera_frame, reference_frame
        self.time_step = float(time_step)
        self.damping = float(damping)
        self.smoothing_time = float(smoothing_time)
        n = plant.num_positions()
        if plant.num_velocities() != n:
            raise FieldError("CameraTwistToJointTrajectory", "needs a plant with qdot = v")
        self.n = n
        self.held = np.zeros(n, dtype=bool) if held is None else np.asarray(held, dtype=bool)
        self.q_lower, self.q_upper = position_limits or (plant.GetPositionLowerLimits(),
                                                         plant.GetPositionUpperLimits())
        v_limit = plant.GetVelocityUpperLimits()
        self.v_limit = np.where(np.isfinite(v_limit), v_limit, 1e6)
        self.command_port = self.DeclareVectorInputPort(
            command_input, 6 if command_input == "camera_twist" else n)
        self.command_is_twist = command_input == "camera_twist"
        self.layout = layout = state_layout(n)
        state = self.DeclareDiscreteState(BasicVector(layout.stack(q_d=q0)))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._update)
        ticket = {self.discrete_state_ticket(state)}
        trajectory = slice(0, layout["qddot_d"].stop)  # [q_d; qdot_d; qddot_d]
        self.DeclareVectorOutputPort(
            "desired_trajectory", 3 * n, lambda context, out: out.SetFromVector(
                context.get_discrete_state(0).value()[trajectory]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "at_joint_limit", 1, lambda context, out: out.SetFromVector(
                context.get_discrete_state(0).value()[layout["at_joint_limit"]]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "camera_jacobian", 6 * n, lambda context, out: out.SetFromVector(
                self.jacobian(context.get_discrete_state(0).value()[layout["q_d"]]).reshape(-1)),
            prerequisites_of_calc=ticket)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_c at ``q``."""
        self.plant.SetPositions(self.plant_context, q)
        J = camera_jacobian(self.plant, self.plant_context, self.camera_frame,
                            self.reference_frame)
        J[:, self.held] = 0.0
        return J

    def joint_velocity_command(self, q: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The joint velocities (not limited) for the input: ``J_c(q)^+ twist`` (damped), or
        the joint velocities themselves."""
        if not self.command_is_twist:
            return np.where(self.held, 0.0, command)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(command))):
            return np.zeros(self.n)  # hold still; the run's monitor reports what went wrong
        return pseudo_inverse_solve(self.jacobian(q), command, JACOBIAN_RANK_THRESHOLD,
                                    self.damping)[0]

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(0).value()
        raw_command = x[self.layout["raw_command"]]
        # The command is read one step after each sample: at the sample itself the IBVS
        # controller's (or the extractor's) update of that instant has not taken effect yet.
        samples = (context.get_time() - self.time_step) / self.command_period
        if abs(samples - round(samples)) < 1e-6:
            raw_command = self.joint_velocity_command(x[self.layout["q_d"]],
                                                      self.command_port.Eval(context))
        discrete_state.set_value(0, filtered_step(
            x, np.ascontiguousarray(raw_command, dtype=float), self.q_lower, self.q_upper,
            self.v_limit, self.time_step, self.smoothing_time))
