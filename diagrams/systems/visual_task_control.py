"""Visual task-space computed torque (section 7.4, Example 7.5): Theorem 7.3 with the task
coordinates ``x = (u, v, Z)`` of one image point, measured by a camera on the arm.

The task Jacobian is the book's product ``L J``: ``J`` the camera Jacobian (the camera frame's
``[v; w]`` in its own frame, from the plant) and ``L`` the 3 x 6 matrix whose rows are the
point's interaction matrix (eq. 7.9) and the third row of D (eq. 7.11, ``Zdot``). With
``Jt = L J``, ``tau = M a - n`` and ``a = Jt^-1 (xddot_d - Jtdot qdot - G1 (xdot - xdot_d)
- G0 (x - x_d))`` the task error obeys ``e'' + G1 e' + G0 e = 0``, where
``Jtdot qdot = Ldot J qdot + L Jdot qdot``.

The camera is sampled (e.g. 30 Hz) while the law runs at every plant step: ``x`` is the last
measurement, held between frames, and ``xdot = L(x) J(q) qdot`` uses the held ``x`` with the
present joint velocities, so the damping acts on the current motion.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from ibvs.interaction import depth_jacobians, point_interaction_matrices
from diagrams.systems.joint_control import PdGains, gain_matrix
from diagrams.systems.task_space_control import TASK_SIZE
from diagrams.systems.twist_to_joints import camera_jacobian
from ibvs.validation import FieldError


def task_interaction_matrix(x) -> np.ndarray:
    """L (3 x 6) of ``x = (u, v, Z)``: ``xdot = L [v; w]`` for the camera twist in its frame."""
    u, v, Z = np.asarray(x, dtype=float)
    L_point = point_interaction_matrices([[u, v]], [Z])[0]
    D = depth_jacobians([[u * Z, v * Z, Z]])[0]
    return np.vstack([L_point, D[2]])


def task_interaction_matrix_rate(x, xdot) -> np.ndarray:
    """Ldot (3 x 6): the time derivative of ``task_interaction_matrix(x)`` along ``xdot``."""
    u, v, Z = np.asarray(x, dtype=float)
    du, dv, dZ = np.asarray(xdot, dtype=float)
    return np.array([
        [dZ / Z**2, 0.0, du / Z - u * dZ / Z**2, du * v + u * dv, -2.0 * u * du, dv],
        [0.0, dZ / Z**2, dv / Z - v * dZ / Z**2, 2.0 * v * dv, -(u * dv + v * du), -du],
        [0.0, 0.0, 0.0, -(dv * Z + v * dZ), du * Z + u * dZ, 0.0],
    ])


def camera_jacobian_rate_product(plant, plant_context, camera_frame) -> np.ndarray:
    """``Jdot qdot`` (6) of ``camera_jacobian`` (textbook ``[v; w]`` rows, camera frame C).

    Drake's bias acceleration is the world-measured acceleration at ``qddot = 0``, expressed in
    C. J's rows are expressed in the moving frame C, so differentiating them adds the rate of
    the expression: ``d/dt (R_CW v_W) = R_CW a_W - w_C x v_C`` (and ``w x w = 0`` for the
    angular rows).
    """
    bias = plant.CalcBiasSpatialAcceleration(
        plant_context, JacobianWrtVariable.kV, camera_frame, np.zeros(3), plant.world_frame(),
        camera_frame)
    twist = camera_jacobian(plant, plant_context, camera_frame) @ plant.GetVelocities(
        plant_context)
    v_C, w_C = twist[:3], twist[3:]
    return np.concatenate([bias.translational() - np.cross(w_C, v_C), bias.rotational()])


class VisualTaskSpaceController(LeafSystem):
    """Computed torque in the task space ``x = (u, v, Z)`` of a camera on the arm (Example 7.5).

    .. pydrake_system::

        name: VisualTaskSpaceController
        input_ports:
        - estimated_state
        - task_measurement
        output_ports:
        - torque

    - ``estimated_state``: the plant state (q, v).
    - ``task_measurement`` (4): ``(u, v, Z, visible)``, the point's normalized image
      coordinates, its depth (m) and 1 when the last frame saw it; held between frames.
    - ``torque``: actuator torques, clipped to the plant's effort limits. While the point is
      not seen the arm brakes: ``a = -brake_rate qdot`` (with gravity compensated).

    ``plant`` (finalized, three actuated joints with ``qdot = v``) is evaluated in a context of
    the controller's own. ``x_desired`` is the constant setpoint ``(0, 0, Z_d)`` of the example
    (any (u, v, Z) with Z > 0 works).
    """

    def __init__(self, plant, camera_frame, x_desired, gains: PdGains, brake_rate: float = 5.0):
        super().__init__()
        n = plant.num_velocities()
        if n != TASK_SIZE or plant.num_positions() != n or plant.num_actuators() != n:
            raise FieldError("plant", f"must have {TASK_SIZE} actuated joints with qdot = v for the "
                             f"task (u, v, Z) (got {plant.num_positions()} positions, {n} "
                             f"velocities, {plant.num_actuators()} actuators)")
        self._x_desired = np.asarray(x_desired, dtype=float).reshape(TASK_SIZE)
        if not np.all(np.isfinite(self._x_desired)) or self._x_desired[2] <= 0:
            raise FieldError("x_desired", f"must be finite (u, v, Z) with Z > 0 (got "
                             f"{self._x_desired.tolist()})")
        self._G0 = gain_matrix("gains.g0", gains.g0, TASK_SIZE)
        self._G1 = gain_matrix("gains.g1", gains.g1, TASK_SIZE)
        self._brake_rate = float(brake_rate)
        self._plant, self._frame = plant, camera_frame
        self._plant_context = plant.CreateDefaultContext()
        self._n = n
        self._actuation_from_force = np.linalg.inv(plant.MakeActuationMatrix())
        self._effort_limit = plant.GetEffortUpperLimits()
        self._state_port = self.DeclareVectorInputPort("estimated_state", 2 * n)
        self._measurement_port = self.DeclareVectorInputPort("task_measurement", TASK_SIZE + 1)
        self.DeclareVectorOutputPort("torque", n, self._calc_torque,
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def get_estimated_state_input_port(self):
        return self._state_port

    def get_task_measurement_input_port(self):
        return self._measurement_port

    def get_torque_output_port(self):
        return self.GetOutputPort("torque")

    def task_jacobian(self, q, x) -> np.ndarray:
        """``Jt = L(x) J(q)`` (3 x 3)."""
        return self.task_jacobian_and_rate(q, np.zeros(self._n), x)[0]

    def task_jacobian_and_rate(self, q, v, x) -> tuple[np.ndarray, np.ndarray]:
        """(Jt, Jtdot qdot) at the state (q, v) with the task coordinates ``x``:
        ``Jtdot qdot = Ldot J qdot + L Jdot qdot``, Ldot along ``xdot = Jt qdot``."""
        self._set_state(q, v)
        return self._task_terms(x, v)

    def _set_state(self, q, v) -> None:
        self._plant.SetPositions(self._plant_context, q)
        self._plant.SetVelocities(self._plant_context, v)

    def _task_terms(self, x, v) -> tuple[np.ndarray, np.ndarray]:
        """(Jt, Jtdot qdot) at the controller context's state."""
        L = task_interaction_matrix(x)
        J = camera_jacobian(self._plant, self._plant_context, self._frame)
        Jt = L @ J
        Jt_dot_v = (task_interaction_matrix_rate(x, Jt @ v) @ J @ v
                    + L @ camera_jacobian_rate_product(self._plant, self._plant_context,
                                                       self._frame))
        return Jt, Jt_dot_v

    def _calc_torque(self, context, output):
        state = self._state_port.Eval(context)
        q, v = state[:self._n], state[self._n:]
        measurement = self._measurement_port.Eval(context)
        x, visible = measurement[:TASK_SIZE], measurement[TASK_SIZE] > 0.5
        self._set_state(q, v)
        if visible:
            Jt, Jt_dot_v = self._task_terms(x, v)
            a = np.linalg.solve(Jt, -Jt_dot_v - self._G1 @ (Jt @ v)
                                - self._G0 @ (x - self._x_desired))
        else:
            a = -self._brake_rate * v
        plant, plant_context = self._plant, self._plant_context
        force = (plant.CalcMassMatrix(plant_context) @ a + plant.CalcBiasTerm(plant_context)
                 - plant.CalcGravityGeneralizedForces(plant_context))
        u = self._actuation_from_force @ force
        output.SetFromVector(np.clip(u, -self._effort_limit, self._effort_limit))
