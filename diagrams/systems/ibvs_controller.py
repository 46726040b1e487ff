"""The IBVS law (ibvs.ibvs_law) as a Drake system, continuous-time or sampled."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from ibvs.convergence import ConvergenceTest
from ibvs.ibvs_law import STEP_STATUSES, IbvsLaw


class IbvsController(LeafSystem):
    """Task-space IBVS: camera twist ``[v; w]`` (camera frame, textbook order) from features.

    .. pydrake_system::

        name: IbvsController
        input_ports:
        - features
        - depths
        - visible
        - camera_jacobian (direct form only)
        output_ports:
        - camera_twist
        - error
        - step_status
        - converged
        - joint_velocity (direct form only)

    - ``features`` (2N): current normalized image points s.
    - ``depths`` (N): their depths Z (> 0), used by the `current` and `mean` estimates.
    - ``visible`` (N): 1 where the point is seen, 0 where not; a point not seen is left out of
      the task, and while fewer than three are seen the twist is zero.
    - ``camera_twist`` (6): ``-lambda pinv(L_hat) e``.
    - ``error`` (2N): ``s - s*`` of the last evaluation.
    - ``step_status`` (1): index into ``ibvs.ibvs_law.STEP_STATUSES``.
    - ``converged`` (1): 1 when ``convergence`` (an ``ibvs.convergence.ConvergenceTest``) says
      the task is done, else 0 (always 0 without one).
    - ``camera_jacobian`` (6 nq, row-major): J_c with ``twist = J_c qdot``, and
      ``joint_velocity`` (nq): ViSP's direct form ``-lambda pinv(L_hat J_c) e``, declared when
      ``num_joints > 0``; ``camera_twist`` is then ``J_c qdot``.

    With ``period > 0`` the law is evaluated at ``t = k period`` and its outputs are held in
    between (discrete state; the outputs do not depend on the inputs directly). With
    ``period == 0`` it is evaluated continuously (direct feedthrough).
    """

    def __init__(self, law: IbvsLaw, period: float, num_joints: int = 0,
                 convergence: ConvergenceTest | None = None):
        super().__init__()
        n = law.num_points
        self.law = law
        self.period = float(period)
        self.num_joints = num_joints
        self.convergence = convergence
        features = self.DeclareVectorInputPort("features", 2 * n)
        depths = self.DeclareVectorInputPort("depths", n)
        visible = self.DeclareVectorInputPort("visible", n)
        self._inputs = (features, depths, visible)
        self._jacobian = (self.DeclareVectorInputPort("camera_jacobian", 6 * num_joints)
                          if num_joints else None)
        slices = {"camera_twist": slice(0, 6), "error": slice(6, 6 + 2 * n),
                  "step_status": slice(6 + 2 * n, 7 + 2 * n),
                  "converged": slice(7 + 2 * n, 8 + 2 * n)}
        if num_joints:
            slices["joint_velocity"] = slice(8 + 2 * n, 8 + 2 * n + num_joints)
        size = max(part.stop for part in slices.values())
        if self.period > 0:
            # One discrete state holding every output: one evaluation serves all of them.
            state = self.DeclareDiscreteState(size)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
            prerequisites = {self.discrete_state_ticket(state)}
            values = lambda context: context.get_discrete_state(0).value()  # noqa: E731
        else:
            prerequisites = {port.ticket() for port in self._inputs + (self._jacobian,) if port}
            values = self._evaluate
        for name, part in slices.items():
            self.DeclareVectorOutputPort(
                name, part.stop - part.start, self._make_output(values, part),
                prerequisites_of_calc=prerequisites)

    def _evaluate(self, context) -> np.ndarray:
        features, depths, visible = (port.Eval(context) for port in self._inputs)
        if self._jacobian is None:
            step = self.law.step(features, depths, visible > 0.5)
            joint_velocity = []
        else:
            J_c = self._jacobian.Eval(context).reshape(6, self.num_joints)
            step = self.law.step(features, depths, visible > 0.5, J_c)
            joint_velocity = (np.zeros(self.num_joints) if step.joint_velocity is None
                              else step.joint_velocity)
        converged = self.convergence is not None and self.convergence.converged(
            *self.convergence.error_norms(features, step.error), visible > 0.5)
        return np.concatenate([step.twist, step.error, [STEP_STATUSES.index(step.status)],
                               [float(converged)], joint_velocity])

    def _update(self, context, discrete_state):
        discrete_state.set_value(0, self._evaluate(context))

    @staticmethod
    def _make_output(values, part):
        def calc(context, output):
            output.SetFromVector(values(context)[part])
        return calc
