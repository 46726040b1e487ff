"""From a camera twist to a desired joint trajectory (resolved-rate motion control), with
what a real arm imposes (``ibvs.arm_control``).

The camera-frame Jacobian comes from the plant; a solver (pseudo-inverse, variable damping, or
Drake's differential-IK QP) maps the camera twist to joint velocities; secondary tasks act in
its null space; the command is scaled down near singularities and within the joints' speed
limits (one factor for all joints, so the camera keeps its direction), halted at a joint's
position limit, smoothed by a first-order filter, and integrated into (q_d, qdot_d, qddot_d)
that any chapter-6 controller can track.
"""

from __future__ import annotations

import numpy as np
from ibvs.jit import njit
from pydrake.multibody.inverse_kinematics import (DifferentialInverseKinematicsParameters,
                                                  DifferentialInverseKinematicsStatus,
                                                  DoDifferentialInverseKinematics)
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from diagrams.plants.robots import prismatic_positions
from ibvs.arm_control import (ArmControl, all_finite, approaching_singularity, arm_condition,
                              command_parameters, joint_command, singularity_scale)
from ibvs.layout import Layout
from ibvs.rigid_motion import textbook_rows_from_drake
from ibvs.validation import FieldError, fields_of, require_positive

UNLIMITED = 1e6  # a joint's speed or acceleration bound where the model gives none
NO_GRADIENT = np.empty(0)  # `joint_command` then projects with the classic projector
ORIGIN = np.zeros(3)
HALT_SCALE = 0.01  # a singularity scale below which the arm, approaching it, halts


def camera_jacobian(plant, plant_context, camera_frame, reference_frame=None) -> np.ndarray:
    """J_c (6 x nv), textbook row order: ``[v; w] = J_c qdot``, both in the camera frame C
    (the spatial velocity of C measured in ``reference_frame``, the frame the target is fixed
    in: the world, or for a camera fixed in the world the target's frame on the arm;
    expressed in C)."""
    return textbook_rows_from_drake(spatial_velocity_jacobian(plant, plant_context,
                                                              camera_frame, reference_frame))


def spatial_velocity_jacobian(plant, plant_context, camera_frame, reference_frame=None
                              ) -> np.ndarray:
    """`camera_jacobian` in Drake's row order ``[w; v]``."""
    return plant.CalcJacobianSpatialVelocity(
        plant_context, JacobianWrtVariable.kV, camera_frame, ORIGIN,
        reference_frame or plant.world_frame(), camera_frame)


@njit(cache=True)
def limit_joint_velocity(qdot: np.ndarray, q: np.ndarray, q_lower, q_upper, v_limit,
                         halt_arm: bool) -> tuple[np.ndarray, bool, float]:
    """``qdot`` with position and speed limits: a joint at a position bound commanded beyond it
    halts the arm (``halt_arm``, MoveIt's halt) or only itself; then ``qdot`` is scaled as a
    whole into ``v_limit``. Returns (qdot, whether a position bound acted, the speed scale)."""
    limited = qdot.copy()
    stopped = False
    for i in range(qdot.shape[0]):
        if (q[i] <= q_lower[i] and qdot[i] < 0) or (q[i] >= q_upper[i] and qdot[i] > 0):
            limited[i] = 0.0
            stopped = True
    if stopped and halt_arm:
        limited[:] = 0.0
    ratio = 0.0
    for i in range(qdot.shape[0]):
        ratio = max(ratio, abs(limited[i]) / v_limit[i])
    scale = 1.0
    if ratio > 1.0:
        scale = 1.0 / ratio
        limited *= scale
    return limited, stopped, scale


def state_layout(num_joints: int) -> Layout:
    """The resolved-rate layer's state: the desired trajectory, whether a position bound
    stops the motion, the joint command before the limits (what `filtered_step` reads), and
    what the arm control measured at the last sample: the speed scale (within the speed limits,
    times the singularity scale), the singularity scale, the Jacobian's condition number, and
    whether a singularity halts the arm, or the bounds the `qp` solver (Drake's kStuck)."""
    n = num_joints
    return Layout(q_d=n, qdot_d=n, qddot_d=n, at_joint_limit=1, speed_scale=1,
                  raw_command=n, singularity_scale=1, condition_number=1, singular=1, stuck=1)


@njit(cache=True)
def filtered_step(x: np.ndarray, raw_command: np.ndarray, q_lower, q_upper, v_limit,
                  halt_arm: bool, dt: float, smoothing_time: float) -> np.ndarray:
    """The next [q_d; qdot_d; qddot_d; at_joint_limit; speed_scale] (``state_layout``'s first
    parts) from ``x``: the command limited (``limit_joint_velocity``, at the position where
    each joint would come to rest if halted now, so that a halt stops it before its bound), filtered with
    ``smoothing_time`` and integrated over ``dt``; a joint the integration carries past a
    position bound stops at it. Compiled: it runs at every plant step."""
    n = raw_command.shape[0]
    q, qdot = x[:n], x[n:2 * n]
    # Where each joint would stop if its command fell to zero now (the filter's travel).
    stopping = q + smoothing_time * qdot
    command, limited, scale = limit_joint_velocity(raw_command, stopping, q_lower, q_upper,
                                                   v_limit, halt_arm)
    out = np.empty(3 * n + 2)
    for i in range(n):
        qddot = (command[i] - qdot[i]) / smoothing_time
        qdot_next = qdot[i] + dt * qddot
        q_next = q[i] + dt * qdot_next
        if q_next < q_lower[i] or q_next > q_upper[i]:
            q_next, qdot_next = min(max(q_next, q_lower[i]), q_upper[i]), 0.0
        out[i], out[n + i], out[2 * n + i] = q_next, qdot_next, qddot
    out[3 * n] = 1.0 if limited else 0.0
    out[3 * n + 1] = scale
    return out


def joint_bounds(plant, control: ArmControl, position_limits=None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The position bounds no command crosses: the joint limits (``position_limits`` or the
    plant's) narrowed by the margins; a margin that leaves no range is refused."""
    lower, upper = position_limits or (plant.GetPositionLowerLimits(),
                                       plant.GetPositionUpperLimits())
    prismatic = prismatic_positions(plant)
    margin = np.where(prismatic, control.joint_limit_margin_m,
                      np.radians(control.joint_limit_margin_deg))
    narrow = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 2 * margin)
    if np.any(narrow & (margin > 0)):
        i = int(np.flatnonzero(narrow & (margin > 0))[0])
        name = "joint_limit_margin_m" if prismatic[i] else "joint_limit_margin_deg"
        span = upper[i] - lower[i]
        raise FieldError(name, f"must leave a range: joint {i} spans only "
                         f"{span if prismatic[i] else np.degrees(span):.6g} "
                         f"{'m' if prismatic[i] else 'deg'}, less than twice the margin")
    return lower + margin, upper - margin


class CameraTwistToJointTrajectory(LeafSystem):
    """Resolved-rate layer between the IBVS controller and a joint-space controller.

    .. pydrake_system::

        name: CameraTwistToJointTrajectory
        input_ports:
        - camera_twist (or joint_velocity)
        - task_gradient (projection large only)
        output_ports:
        - desired_trajectory
        - at_joint_limit
        - camera_jacobian
        - arm_control

    - ``camera_twist`` (6): the textbook's ``[v; w]`` of the camera frame, in the camera frame.
      With ``control.form`` `direct` the input is instead ``joint_velocity`` (nq), a
      joint-space command (ViSP's direct form) that the layer limits, smooths and integrates.
    - ``task_gradient`` (7): ``[L_hat^T e; |e|]`` of the IBVS task (``IbvsController``'s), for
      the large projection operator of the secondary tasks.
    - ``desired_trajectory`` (3 nq): ``[q_d; qdot_d; qddot_d]``, the input of the chapter-6
      controllers in ``diagrams.systems.joint_control``.
    - ``at_joint_limit`` (1): 1 while a position bound (limit minus margin) stops the arm (the
      `qp` solver: while the bounds leave it no motion along the twist).
    - ``camera_jacobian`` (6 nq, row-major): J_c(q_d), for a direct-form IBVS controller.
    - ``arm_control`` (3): at the last command, the condition number of J_c (the arm's
      joints), the speed scale applied (1: none; the singularity scale times the speed limits'),
      and 1 while a singularity halts the arm.

    Every ``command_period`` (default: every ``time_step``), one ``time_step`` after each
    sample, the joint command is recomputed from the input and J_c(q_d) with ``control``
    (``ibvs.arm_control.ArmControl``: solver, secondary tasks, singularity scaling); set it to
    the period at which the twist changes (the camera's) to skip recomputing an unchanged
    command. Every ``time_step`` the command is limited (position bounds, speed limits),
    filtered with the time constant ``smoothing_time`` (``qddot_d = (qdot_cmd - qdot_d) /
    smoothing_time``) and integrated, so qddot_d stays bounded when the twist jumps at each
    camera sample. The Jacobian is evaluated at the desired configuration q_d (the layer is
    self-contained; the image closes the loop on the real camera pose). ``position_limits``
    (lower, upper) narrow the plant's joint limits. ``reference_frame``: the frame the twist is
    measured in (the world, or the target's frame on the arm for a camera fixed in the world).
    ``held`` (nq, bool): joints the layer never moves (not the arm's: a gripper's).
    """

    def __init__(self, plant, camera_frame, q0: np.ndarray, time_step: float,
                 control: ArmControl | None = None, smoothing_time: float = 0.05,
                 position_limits: tuple[np.ndarray, np.ndarray] | None = None,
                 command_period: float | None = None, reference_frame=None,
                 held: np.ndarray | None = None):
        super().__init__()
        control = control or ArmControl()
        with fields_of("arm_control"):
            control.check()
        require_positive("time_step", time_step)
        self.command_period = require_positive("command_period", command_period or time_step)
        require_positive("smoothing_time", smoothing_time)
        self.plant, self.control = plant, control
        self.plant_context = plant.CreateDefaultContext()
        self.camera_frame = camera_frame
        self.reference_frame = reference_frame or plant.world_frame()
        self.time_step = float(time_step)
        self.smoothing_time = float(smoothing_time)
        n = plant.num_positions()
        if plant.num_velocities() != n:
            raise FieldError("CameraTwistToJointTrajectory", "needs a plant with qdot = v")
        self.n = n
        self.free = np.ones(n, dtype=bool) if held is None else ~np.asarray(held, dtype=bool)
        self.held_columns = np.flatnonzero(~self.free)
        with fields_of("arm_control"):
            self.q_lower, self.q_upper = joint_bounds(plant, control, position_limits)
        v_limit = plant.GetVelocityUpperLimits()
        self.v_bound = control.velocity_scale * np.where(np.isfinite(v_limit), v_limit, UNLIMITED)
        self.q_nominal = self._posture_target(np.asarray(q0, dtype=float))
        self.columns = np.flatnonzero(self.free)
        self.arm_joints = np.array([self.q_lower[self.free], self.q_upper[self.free],
                                    self.q_nominal[self.free]])
        self.command_parameters = command_parameters(control)
        self.qp = self._qp_parameters() if control.solver == "qp" else None
        self.command_is_twist = control.form == "twist"
        self.command_port = self.DeclareVectorInputPort(
            "camera_twist" if self.command_is_twist else "joint_velocity",
            6 if self.command_is_twist else n)
        self.gradient_port = (self.DeclareVectorInputPort("task_gradient", 7)
                              if control.secondary.any and control.secondary.projection == "large"
                              else None)
        self.layout = layout = state_layout(n)
        state = self.DeclareDiscreteState(BasicVector(layout.stack(
            q_d=q0, speed_scale=1.0, singularity_scale=1.0,
            condition_number=arm_condition(self.drake_jacobian(q0), self.columns))))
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
        self.DeclareVectorOutputPort("arm_control", 3, self._arm_control,
                                     prerequisites_of_calc=ticket)

    def _posture_target(self, q0: np.ndarray) -> np.ndarray:
        """The posture task's target (nq): ``secondary.posture.q`` on the arm's joints, else q0;
        refuses a secondary task on an arm with no redundancy for it."""
        secondary, free = self.control.secondary, self.free
        if secondary.any and np.count_nonzero(free) <= 6:
            raise FieldError("arm_control.secondary", "needs an arm with more than 6 joints (a "
                             f"null space; this arm has {np.count_nonzero(free)})")
        if secondary.joint_limit_avoidance is not None and self.control.solver == "qp":
            raise FieldError("arm_control.secondary.joint_limit_avoidance", "is not for the qp "
                             "solver (it keeps within the joint bounds itself)")
        target = q0.copy()
        if secondary.posture is not None and secondary.posture.q:
            q = np.asarray(secondary.posture.q, dtype=float)
            if q.shape != (np.count_nonzero(free),):
                raise FieldError("arm_control.secondary.posture.q", f"must have "
                                 f"{np.count_nonzero(free)} entries, one per arm joint (got "
                                 f"{q.size})")
            lower, upper = self.q_lower[free], self.q_upper[free]
            outside = np.flatnonzero((q < lower) | (q > upper))
            if outside.size:
                i = outside[0]
                raise FieldError(f"arm_control.secondary.posture.q[{i}]", f"must be within the "
                                 f"joint's limits [{lower[i]:g}, {upper[i]:g}] (got {q[i]:g})")
            target[free] = q
        return target

    def _qp_parameters(self) -> DifferentialInverseKinematicsParameters:
        """Drake's differential IK over the arm's joints: the bounds, the speed limits, the
        model's acceleration limits when it gives any (on the change from the last command
        over the command period), the command period, and the posture task as its joint
        centring."""
        free, nf = self.free, int(np.count_nonzero(self.free))
        parameters = DifferentialInverseKinematicsParameters(nf, nf)
        parameters.set_time_step(self.command_period)
        parameters.set_joint_position_limits((self.q_lower[free], self.q_upper[free]))
        parameters.set_joint_velocity_limits((-self.v_bound[free], self.v_bound[free]))
        lower = self.plant.GetAccelerationLowerLimits()[free]
        upper = self.plant.GetAccelerationUpperLimits()[free]
        if np.isfinite(lower).any() or np.isfinite(upper).any():
            parameters.set_joint_acceleration_limits((
                np.where(np.isfinite(lower), lower, -UNLIMITED),
                np.where(np.isfinite(upper), upper, UNLIMITED)))
        posture = self.control.secondary.posture
        parameters.set_joint_centering_gain((posture.gain if posture else 0.0) * np.eye(nf))
        parameters.set_nominal_joint_position(self.q_nominal[free])
        return parameters

    def drake_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_c at ``q`` in Drake's row order [w; v] (`spatial_velocity_jacobian`)."""
        self.plant.SetPositions(self.plant_context, q)
        return spatial_velocity_jacobian(self.plant, self.plant_context, self.camera_frame,
                                         self.reference_frame)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_c at ``q``, zero in the columns of held joints."""
        J = textbook_rows_from_drake(self.drake_jacobian(q))
        if self.held_columns.size:
            J[:, self.held_columns] = 0.0
        return J

    def joint_velocity_command(self, q: np.ndarray, command: np.ndarray,
                               task_gradient: np.ndarray | None = None,
                               previous: np.ndarray | None = None
                               ) -> tuple[np.ndarray, float, float, bool, bool]:
        """The joint velocities for the input (before the position and speed limits), and the
        condition number of J_c, the singularity scale applied, whether it halts the arm, and
        whether the `qp` solver is stuck at the bounds; ``previous``: the last command (nq;
        None: at rest), from which the `qp` solver's acceleration limits count."""
        # Writable copies, whether a port's (read-only) or a caller's: the kernels compile once.
        q, command = np.array(q, dtype=float), np.array(command, dtype=float)
        if not all_finite(q, command):
            return np.zeros(self.n), np.nan, 1.0, False, False  # the monitor says what is wrong
        control, free, stuck = self.control, self.free, False
        J_drake = self.drake_jacobian(q)
        if not self.command_is_twist:
            command = command[free]  # a new C-ordered float array
        elif self.qp is not None:
            command, stuck = self._qp_step(q, J_drake[:, free], command,
                                           np.zeros(self.n) if previous is None else previous)
        qdot, condition = joint_command(
            J_drake, self.columns, command, q,
            NO_GRADIENT if task_gradient is None else task_gradient, self.arm_joints,
            self.command_parameters)
        scale, singular = 1.0, False
        if control.singularity is not None:
            scaling = control.singularity
            towards = approaching_singularity(condition, lambda q_free: arm_condition(
                self.drake_jacobian(self._with_free(q, q_free)), self.columns), q[free],
                qdot[free])
            scale = singularity_scale(condition, towards, scaling.lower_condition,
                                      scaling.hard_condition, scaling.leaving_multiplier)
            # The ramp only nears the hard threshold: the arm halts where it has all but
            # stopped on it.
            singular = condition >= scaling.hard_condition or (towards and scale < HALT_SCALE)
            scale = 0.0 if singular else scale
        return (qdot if scale == 1.0 else scale * qdot), condition, scale, singular, stuck

    def _with_free(self, q: np.ndarray, q_free: np.ndarray) -> np.ndarray:
        """``q`` with the arm's joints at ``q_free``."""
        q = q.copy()
        q[self.free] = q_free
        return q

    def _qp_step(self, q: np.ndarray, J_drake: np.ndarray, twist: np.ndarray,
                 previous: np.ndarray) -> tuple[np.ndarray, bool]:
        """Drake's differential IK on the twist with J_c (``J_drake``: in Drake's [w; v] row
        order, the arm's columns) from the last command ``previous``, and whether the bounds
        leave it (almost) no motion along the twist: zero when it finds no solution."""
        free = self.free
        result = DoDifferentialInverseKinematics(  # the swap of halves goes to Drake's order
            q[free], previous[free], textbook_rows_from_drake(twist), J_drake, self.qp)
        if result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound:
            return np.zeros(np.count_nonzero(free)), True
        return (np.asarray(result.joint_velocities).reshape(-1),
                result.status == DifferentialInverseKinematicsStatus.kStuck)

    def _arm_control(self, context, out):
        x = self.layout.split(context.get_discrete_state(0).value())
        out.SetFromVector([x["condition_number"][0],
                           x["speed_scale"][0] * x["singularity_scale"][0], x["singular"][0]])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(0).value()
        parts = self.layout.split(x)
        raw_command = parts["raw_command"]
        measured = (parts["singularity_scale"][0], parts["condition_number"][0],
                    parts["singular"][0], parts["stuck"][0])
        # The command is read one step after each sample: at the sample itself the IBVS
        # controller's (or the extractor's) update of that instant has not taken effect yet.
        samples = (context.get_time() - self.time_step) / self.command_period
        if abs(samples - round(samples)) < 1e-6:
            gradient = None if self.gradient_port is None else self.gradient_port.Eval(context)
            raw_command, condition, scale, singular, stuck = self.joint_velocity_command(
                parts["q_d"], self.command_port.Eval(context), gradient, raw_command)
            measured = (scale, condition, float(singular), float(stuck))
        trajectory = filtered_step(
            x, np.ascontiguousarray(raw_command, dtype=float), self.q_lower, self.q_upper,
            self.v_bound, self.qp is None, self.time_step, self.smoothing_time)
        if self.qp is not None:  # the QP keeps the bounds; it is stopped only when stuck
            trajectory[self.layout["at_joint_limit"]] = measured[3]
        discrete_state.set_value(0, np.concatenate([trajectory, raw_command, measured]))
