"""Task-space computed torque (Theorem 7.3) for the position of a point on a robot frame.

The task coordinates are ``x = p_WP``, the world position of a point P fixed on frame B (the
tip r of the spherical arm in Example 7.4). With ``J = dx/dq`` and ``Jdot qdot`` from the plant,
``tau = M w - n`` with ``w = J^-1 (xddot_d - Jdot qdot - G1 (J qdot - xdot_d) - G0 (x - x_d))``
makes the task error obey ``e_x'' + G1 e_x' + G0 e_x = 0``. The theorem needs as many task
coordinates as joints, so the plant must have three velocities.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from diagrams.systems.joint_control import PdGains, TorqueController, gain_matrix
from ibvs.validation import FieldError

TASK_SIZE = 3


class TaskSpaceComputedTorqueController(TorqueController):
    """Computed torque tracking of ``x = p_WP`` (Theorem 7.3).

    .. pydrake_system::

        name: TaskSpaceComputedTorqueController
        input_ports:
        - estimated_state
        - desired_task_trajectory
        output_ports:
        - torque
        - task_state

    ``desired_task_trajectory`` stacks (x_d, xdot_d, xddot_d), 9 values, in world coordinates.
    ``task_state`` is (x, xdot) = (p_WP, v_WP) of the estimated state.
    """

    def __init__(self, plant, frame_B, p_BP, gains: PdGains, model_scale: float = 1.0):
        if plant.num_velocities() != TASK_SIZE:
            raise FieldError("plant", f"must have {TASK_SIZE} velocities for a {TASK_SIZE}-D "
                             f"position task (got {plant.num_velocities()})")
        super().__init__(plant, "desired_task_trajectory", 3 * TASK_SIZE, model_scale)
        self._frame_B = frame_B
        self._p_BP = np.asarray(p_BP, dtype=float).reshape(3)
        self._G0 = gain_matrix("gains.g0", gains.g0, TASK_SIZE)
        self._G1 = gain_matrix("gains.g1", gains.g1, TASK_SIZE)
        self.DeclareVectorOutputPort(
            "task_state", 2 * TASK_SIZE, self._calc_task_state,
            prerequisites_of_calc={self.get_estimated_state_input_port().ticket()})

    def get_task_state_output_port(self):
        return self.GetOutputPort("task_state")

    def _task_position(self) -> np.ndarray:
        return self._plant.CalcPointsPositions(
            self._plant_context, self._frame_B, self._p_BP, self._plant.world_frame()).ravel()

    def _jacobian(self) -> np.ndarray:
        world = self._plant.world_frame()
        return self._plant.CalcJacobianTranslationalVelocity(
            self._plant_context, JacobianWrtVariable.kV, self._frame_B, self._p_BP, world, world)

    def _calc_task_state(self, context, output):
        _, v = self._set_plant_state(context)
        output.SetFromVector(np.concatenate([self._task_position(), self._jacobian() @ v]))

    def _generalized_force(self, q, v, x_d, xdot_d, xddot_d):
        world = self._plant.world_frame()
        J = self._jacobian()
        Jdot_v = self._plant.CalcBiasTranslationalAcceleration(
            self._plant_context, JacobianWrtVariable.kV, self._frame_B, self._p_BP, world,
            world).ravel()
        xddot = (xddot_d - Jdot_v - self._G1 @ (J @ v - xdot_d)
                 - self._G0 @ (self._task_position() - x_d))
        return self._computed_torque(np.linalg.solve(J, xddot))
