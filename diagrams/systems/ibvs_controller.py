"""The IBVS law (ibvs.ibvs_law) as a Drake system, continuous-time or sampled."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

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
        - error_norms
        - min_singular_value
        - step_status
        - converged
        - joint_velocity (direct form only)

    - ``features`` (2N): current normalized image points s.
    - ``depths`` (N): their depths Z (> 0), used by the `current` and `mean` estimates.
    - ``visible`` (N): 1 where the point is seen, 0 where not; a point not seen is left out of
      the task, and while fewer than three are seen the twist is zero.
    - ``camera_twist`` (6): ``-lambda pinv(L_hat) e``.
    - ``error`` (2N): ``s - s*`` of the last evaluation.
    - ``error_norms`` (2): |e| in normalized coordinates and the norm of the pixel error vector,
      as ``convergence`` measures them (zeros without one).
    - ``min_singular_value`` (1): of L_hat (or L_hat J_c); NaN when none was formed.
    - ``step_status`` (1): index into ``ibvs.ibvs_law.STEP_STATUSES``.
    - ``converged`` (1): 1 when ``convergence`` (an ``ibvs.convergence.ConvergenceTest``) says
      the task is done, else 0 (always 0 without one).
    - ``camera_jacobian`` (6 nq, row-major): J_c with ``twist = J_c qdot``, and
      ``joint_velocity`` (nq): ViSP's direct form ``-lambda pinv(L_hat J_c) e``, declared when
      ``num_joints > 0``; ``camera_twist`` is then ``J_c qdot``.

    With ``period > 0`` the law is evaluated at ``t = k period`` and its outputs are held in
    between: each output is a discrete state group, published by a state output port, so reading
    an output costs no evaluation. With ``period == 0`` it is evaluated continuously (direct
    feedthrough), once per change of its inputs (a cache entry that every output reads).
    """

    def __init__(self, law: IbvsLaw, period: float, num_joints: int = 0,
                 convergence: ConvergenceTest | None = None):
        super().__init__()
        n = law.num_points
        self.law = law
        self.period = float(period)
        self.num_joints = num_joints
        self.convergence = convergence
        self._inputs = tuple(self.DeclareVectorInputPort(name, size) for name, size in
                             (("features", 2 * n), ("depths", n), ("visible", n)))
        self._jacobian = (self.DeclareVectorInputPort("camera_jacobian", 6 * num_joints)
                          if num_joints else None)
        sizes = {"camera_twist": 6, "error": 2 * n, "error_norms": 2, "min_singular_value": 1,
                 "step_status": 1, "converged": 1}
        if num_joints:
            sizes["joint_velocity"] = num_joints
        self._names = tuple(sizes)
        if self.period > 0:
            groups = [self.DeclareDiscreteState(size) for size in sizes.values()]
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
            for name, group in zip(self._names, groups):
                self.DeclareStateOutputPort(name, group)
            return
        inputs = {port.ticket() for port in self._inputs + (self._jacobian,) if port}
        self._step = self.DeclareCacheEntry(
            "step", ValueProducer(allocate=lambda: AbstractValue.Make(()),
                                  calc=lambda context, value: value.set_value(
                                      self._evaluate(context))),
            prerequisites_of_calc=inputs)
        for i, (name, size) in enumerate(sizes.items()):
            self.DeclareVectorOutputPort(
                name, size, lambda context, output, i=i: output.SetFromVector(
                    self._step.Eval(context)[i]),
                prerequisites_of_calc={self._step.ticket()})

    def _evaluate(self, context) -> tuple:
        """The law's step on the inputs: one value per output, in declaration order."""
        features, depths, visible = (port.Eval(context) for port in self._inputs)
        seen = visible > 0.5
        if self._jacobian is None:
            step = self.law.step(features, depths, seen)
        else:
            J_c = self._jacobian.Eval(context).reshape(6, self.num_joints)
            step = self.law.step(features, depths, seen, J_c)
        norms, converged = (0.0, 0.0), False
        if self.convergence is not None:
            norms = self.convergence.error_norms(features, step.error)
            converged = self.convergence.converged(*norms, seen)
        values = (step.twist, step.error, norms, (step.min_singular_value,),
                  (STEP_STATUSES.index(step.status),), (float(converged),))
        if self._jacobian is not None:
            values += (np.zeros(self.num_joints) if step.joint_velocity is None
                       else step.joint_velocity,)
        return values

    def _update(self, context, discrete_state):
        for i, value in enumerate(self._evaluate(context)):
            discrete_state.get_mutable_vector(i).SetFromVector(value)
