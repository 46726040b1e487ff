"""The visual-servoing law (ibvs.ibvs_law, or ibvs.pose_laws for PBVS and 2 1/2-D) as a Drake
system, continuous-time or sampled."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from cameras.pose_estimation import POSE_SIZE, pose_from_vector
from ibvs.convergence import ConvergenceTest
from ibvs.ibvs_law import STEP_STATUSES, IbvsLaw, limit_change
from ibvs.layout import Layout


INITIAL_RATE_VARIANCE = 1.0  # (1/s)^2: a Kalman filter's rate, unknown when it (re)starts


def output_layout(error_size: int, num_joints: int) -> Layout:
    """The controller's outputs, stacked in this order (``error_size``: the task's)."""
    return Layout(camera_twist=6, error=error_size, error_norms=2, min_singular_value=1,
                  step_status=1, converged=1, task_gradient=7,
                  **({"joint_velocity": num_joints} if num_joints else {}))


def memory_layout(error_size: int, num_joints: int) -> Layout:
    """What a smooth start, the acceleration limits and a feedforward remember between
    samples: whether e(0) was taken and when, the last sample's time, e(0), the last twist and
    joint command, and whether the last sample saw every point, its error and the estimate
    of de/dt."""
    return Layout(taken=1, taken_at=1, last_time=1, e0=error_size, twist=6, command=num_joints,
                  seen_all=1, last_error=error_size, error_rate=error_size,
                  covariance=3 * error_size)


class IbvsLawEvaluation(LeafSystem):
    """One evaluation of the law on its inputs, every output of ``IbvsController`` stacked in
    one vector ``outputs`` (sampled: held in discrete state; continuous: computed when the
    inputs change). ``IbvsController`` splits it into named ports.

    A smooth start and acceleration limits need a memory (the first error e(0) and its time,
    the last sample's time and twist), kept in discrete state and updated at each sample: the
    law's own (sampled) or, for a law evaluated continuously on inputs held by their source,
    the source's (``memory_period``); a continuous law's e(0) is taken at initialization."""

    def __init__(self, law: IbvsLaw, period: float, num_joints: int,
                 convergence: ConvergenceTest | None, memory_period: float = 0.0):
        super().__init__()
        self.law, self.num_joints, self.convergence = law, num_joints, convergence
        settings = law.settings
        self._memory = None
        self._memory_period = period or memory_period
        # Inputs held by their source: at a sample they still hold the sample before's frame.
        self._held_inputs = period == 0 and memory_period > 0
        # A photometric task's error (a value per pixel) is not published: its norm is.
        self._publishes_error = law.publishes_error
        error_size = law.error_size if law.publishes_error else 1
        self.layout = output_layout(error_size, num_joints)
        self.memory_layout = memory_layout(error_size, num_joints)
        self._feedforward = settings.feedforward != "none"
        if settings.smooth_start > 0 or settings.limits_acceleration or self._feedforward:
            self._memory = self.DeclareDiscreteState(np.zeros(self.memory_layout.size))
        self.inputs = tuple(self.DeclareVectorInputPort(name, size) for name, size in
                            zip(("features", "depths", "visible"), law.input_sizes))
        self.jacobian = (self.DeclareVectorInputPort("camera_jacobian", 6 * num_joints)
                         if num_joints else None)
        self.pose = (self.DeclareVectorInputPort("target_pose", POSE_SIZE) if law.needs_pose
                     else None)
        size = self.layout.size
        if period > 0:
            self._outputs = self.DeclareDiscreteState(size)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareStateOutputPort("outputs", self._outputs)
        else:
            prerequisites = {port.ticket() for port in self.inputs
                             + tuple(port for port in (self.jacobian, self.pose) if port)}
            if self._memory is not None:
                prerequisites.add(self.discrete_state_ticket(self._memory))
                if not self._held_inputs:  # a continuous law's smooth start reads the time
                    prerequisites.add(self.time_ticket())
                if memory_period > 0:
                    self.DeclarePeriodicDiscreteUpdateEvent(memory_period, 0.0,
                                                            self._update_memory)
                else:
                    self.DeclareInitializationDiscreteUpdateEvent(self._update_memory)
            self._output = self.DeclareVectorOutputPort(
                "outputs", size, lambda context, output: output.SetFromVector(
                    self.evaluate(context)), prerequisites_of_calc=prerequisites)

    def evaluate(self, context, estimate=None) -> np.ndarray:
        """The law's step on the inputs: every output's value, stacked in order; ``estimate``:
        `_error_rate`'s at this sample, when the caller has it."""
        features, depths, visible = (port.Eval(context) for port in self.inputs)
        if visible.min() < 0:  # nothing measured yet (MeasurementDelay's first frames)
            return self.layout.stack(error=np.full(self.layout.sizes["error"], np.nan),
                                     error_norms=(np.nan, np.nan), min_singular_value=np.nan,
                                     step_status=STEP_STATUSES.index("waiting"))
        seen = visible > 0.5
        memory = None if self._memory is None else context.get_discrete_state(
            self._memory).value()
        offset = self._error_offset(context, memory)
        if self._feedforward:  # servoing on e + (de/dt) / lambda adds -pinv(L_hat) de/dt
            rate = (estimate or self._error_rate(memory, features, depths, seen))[0]
            offset = (0.0 if offset is None else offset) - rate / self.law.settings.gain
        pose = None if self.pose is None else pose_from_vector(self.pose.Eval(context))
        J_c = None if self.jacobian is None else self.jacobian.Eval(context).reshape(
            6, self.num_joints)
        step = self.law.step(features, depths, seen, J_c, offset, pose)
        joint_velocity = () if J_c is None else (
            np.zeros(self.num_joints) if step.joint_velocity is None else step.joint_velocity)
        twist = step.twist
        settings = self.law.settings
        remembered = None if memory is None else self.memory_layout.split(memory)
        if settings.smooth_start > 0 and remembered["taken"][0] < 0.5:
            # Before e(0) is taken the law servos on e - e(0) = 0: it stays at rest.
            twist, joint_velocity = np.zeros(6), np.zeros_like(joint_velocity)
        if memory is not None and settings.limits_acceleration:
            previous_twist = remembered["twist"]
            scale = limit_change(twist, previous_twist, self._memory_period,
                                 settings.max_linear_acceleration,
                                 settings.max_angular_acceleration)
            twist = previous_twist + scale * (twist - previous_twist)
            if J_c is not None:
                previous_command = remembered["command"]
                joint_velocity = previous_command + scale * (joint_velocity - previous_command)
        norms, converged = (0.0, 0.0), False
        if self.convergence is not None:
            norms = self.convergence.error_norms(step.error, step.image_error)
            converged = self.convergence.converged(*norms, seen)
        return self.layout.stack(
            camera_twist=twist,
            error=step.error if self._publishes_error else math.sqrt(step.error @ step.error),
            error_norms=norms,
            min_singular_value=step.min_singular_value,
            step_status=STEP_STATUSES.index(step.status), converged=float(converged),
            task_gradient=np.zeros(7) if step.task_gradient is None else step.task_gradient,
            **({"joint_velocity": joint_velocity} if self.num_joints else {}))

    def _error_offset(self, context, memory) -> np.ndarray | None:
        """A smooth start's ``e(0) exp(-mu (t - t0))``, t the last sample's time (a held
        twist); None before e(0) is taken."""
        mu = self.law.settings.smooth_start
        if memory is None or mu <= 0:
            return None
        remembered = self.memory_layout.split(memory)
        if remembered["taken"][0] < 0.5:
            return None
        t = remembered["last_time"][0] if self._held_inputs else context.get_time()
        return remembered["e0"] * np.exp(-mu * (t - remembered["taken_at"][0]))

    def _error_rate(self, memory, features, depths, seen) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]:
        """The estimate of the error's own rate de/dt (a moving target's), the error as
        estimated and the estimate's covariance (per coordinate: P_ee, P_er, P_rr), from the
        last sample's: `difference` ``(e_k - e_k-1) / T - L_hat v_k-1`` low-passed over
        ``feedforward_time_constant``; `kalman` a constant-rate filter on each coordinate,
        driven by L_hat v_k-1. Reset to the measured error and no rate unless this sample and
        the last saw every point."""
        remembered = self.memory_layout.split(memory)
        settings, T = self.law.settings, self._memory_period
        e = features - self.law.s_desired
        kalman = settings.feedforward == "kalman"
        if remembered["seen_all"][0] < 0.5 or not seen.all():
            size = e.size
            noise = settings.kalman_measurement_noise ** 2
            covariance = np.concatenate([np.full(size, noise), np.zeros(size),
                                         np.full(size, INITIAL_RATE_VARIANCE)])
            return np.zeros(size), e, covariance
        driven = self.law.interaction_estimate(features, depths) @ remembered["twist"]
        if not kalman:
            raw = (e - remembered["last_error"]) / T - driven
            tau = settings.feedforward_time_constant
            keep = math.exp(-T / tau) if tau > 0 else 0.0
            return (keep * remembered["error_rate"] + (1.0 - keep) * raw, e,
                    remembered["covariance"])
        return kalman_step(remembered["last_error"], remembered["error_rate"],
                           remembered["covariance"], e, driven, T,
                           settings.kalman_rate_noise ** 2,
                           settings.kalman_measurement_noise ** 2)

    def _next_memory(self, context, memory, outputs, estimate=None) -> np.ndarray:
        """The memory after a sample whose outputs are ``outputs``: e(0) taken at the first
        sample that saw enough features, this sample's time, and the twist (and command)."""
        t = context.get_time()
        memory = memory.copy()
        remembered, outputs = self.memory_layout.split(memory), self.layout.split(outputs)
        status = STEP_STATUSES[int(outputs["step_status"][0])]
        if remembered["taken"][0] < 0.5 and status in ("ok", "rank_deficient"):
            remembered["taken"][0] = 1.0
            remembered["taken_at"][0] = t - self._memory_period if self._held_inputs else t
            remembered["e0"][:] = outputs["error"]
        if self._feedforward:  # (from the memory before this sample)
            visible = self.inputs[2].Eval(context)
            (remembered["error_rate"][:], remembered["last_error"][:],
             remembered["covariance"][:]) = estimate or self._estimate(context, memory)
            remembered["seen_all"][0] = float(visible.min() >= 0 and (visible > 0.5).all())
        remembered["last_time"][0] = t
        remembered["twist"][:] = outputs["camera_twist"]
        if self.num_joints:
            remembered["command"][:] = outputs["joint_velocity"]
        return memory

    def _estimate(self, context, memory):
        """`_error_rate` on this sample's inputs."""
        features, depths, visible = (port.Eval(context) for port in self.inputs)
        return self._error_rate(memory, features, depths, visible > 0.5)

    def _update(self, context, discrete_state):
        # A feedforward's estimate, made once: the step and the next memory both use it.
        estimate = (self._estimate(context, context.get_discrete_state(self._memory).value())
                    if self._feedforward else None)
        outputs = self.evaluate(context, estimate)
        discrete_state.get_mutable_vector(self._outputs).SetFromVector(outputs)
        if self._memory is not None:
            memory = context.get_discrete_state(self._memory).value()
            discrete_state.get_mutable_vector(self._memory).SetFromVector(
                self._next_memory(context, memory, outputs, estimate))

    def _update_memory(self, context, discrete_state):
        memory = context.get_discrete_state(self._memory).value()
        outputs = self._output.Eval(context)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(
            self._next_memory(context, memory, outputs))


class IbvsController(Diagram):
    """Task-space IBVS: camera twist ``[v; w]`` (camera frame, textbook order) from features.

    .. pydrake_system::

        name: IbvsController
        input_ports:
        - features
        - depths
        - visible
        - camera_jacobian (direct form only)
        - target_pose (pose-based laws only)
        output_ports:
        - camera_twist
        - error
        - error_norms
        - min_singular_value
        - step_status
        - converged
        - task_gradient
        - joint_velocity (direct form only)
        - outputs

    - ``features`` (2N): current normalized image points s.
    - ``depths`` (N): their depths Z (> 0), used by the `current` and `mean` estimates.
    - ``visible`` (N): 1 where the point is seen, 0 where not; a point not seen is left out of
      the task, and while fewer than three are seen the twist is zero. Negative: nothing is
      measured yet (a camera's latency); the twist is zero, the status ``waiting``.
    - ``camera_twist`` (6): ``-lambda pinv(L_hat) e`` (``e - e(0) exp(-mu t)`` with a smooth
      start), its change between samples limited by the acceleration limits.
    - ``target_pose`` (13): X_CT as [valid, p_CT, R_CT row by row], for `pbvs` and `2.5d`.
    - ``error``: the task's error of the last evaluation: ``s - s*`` (2N; zero rows for points
      not seen) for IBVS, the law's 6-vector for a pose-based one; for a photometric task
      (a value per pixel) its norm alone (1).
    - ``error_norms`` (2): |e| of the task's error (normalized coordinates for IBVS) and the
      norm of the pixel error vector s - s*, over the points seen, as ``convergence`` measures
      them (zeros without one).
    - ``min_singular_value`` (1): of L_hat (or L_hat J_c); NaN when none was formed.
    - ``step_status`` (1): index into ``ibvs.ibvs_law.STEP_STATUSES``.
    - ``converged`` (1): 1 when ``convergence`` (an ``ibvs.convergence.ConvergenceTest``) says
      the task is done, else 0 (always 0 without one).
    - ``task_gradient`` (7): ``[L_hat^T e; |e|]`` of the error servoed on (zeros when no step
      was taken), for a secondary task's large projection operator on an arm.
    - ``camera_jacobian`` (6 nq, row-major): J_c with ``twist = J_c qdot``, and
      ``joint_velocity`` (nq): ViSP's direct form ``-lambda pinv(L_hat J_c) e``, declared when
      ``num_joints > 0``; ``camera_twist`` is then ``J_c qdot``.
    - ``outputs``: all of the above stacked in that order (one logger records them all).

    With ``period > 0`` the law is evaluated at ``t = k period`` and its outputs are held in
    between (discrete state). With ``period == 0`` it is evaluated continuously (direct
    feedthrough); ``memory_period`` > 0 says that its inputs are held by their source over
    that period (a camera's extractor), which is when a smooth start and acceleration limits
    take their samples. Either way one evaluation (``IbvsLawEvaluation``) serves every output,
    split by a ``Demultiplexer``, so reading an output costs no Python call.
    """

    def __init__(self, law: IbvsLaw, period: float, num_joints: int = 0,
                 convergence: ConvergenceTest | None = None, memory_period: float = 0.0):
        super().__init__()
        self.law = law
        self.period = float(period)
        builder = DiagramBuilder()
        self.evaluation = builder.AddNamedSystem("law", IbvsLawEvaluation(
            law, self.period, num_joints, convergence, memory_period))
        self.layout = layout = self.evaluation.layout
        split = builder.AddNamedSystem("outputs", Demultiplexer(list(layout.sizes.values())))
        builder.Connect(self.evaluation.get_output_port(), split.get_input_port())
        evaluation = self.evaluation
        for port in evaluation.inputs + tuple(port for port in (evaluation.jacobian,
                                                                 evaluation.pose) if port):
            builder.ExportInput(port, port.get_name())
        for i, name in enumerate(layout):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.ExportOutput(self.evaluation.get_output_port(), "outputs")
        builder.BuildInto(self)

    def outputs_port(self):
        """Every output in one vector (for one logger instead of one per output)."""
        return self.GetOutputPort("outputs")


def kalman_step(e, rate, covariance, measured, driven, T, rate_noise, measurement_noise):
    """One step of the constant-rate Kalman filter on each error coordinate: the state (e, r)
    moves by e += T (driven + r) (``driven``: L_hat v, the camera's part), r a random walk of
    intensity ``rate_noise``; ``measured`` is e seen with variance ``measurement_noise``.
    Returns (r, e, covariance [P_ee; P_er; P_rr]) after the update."""
    P_ee, P_er, P_rr = np.split(covariance, 3)
    e = e + T * (driven + rate)
    P_ee = P_ee + 2 * T * P_er + T * T * P_rr + rate_noise * T ** 3 / 3
    P_er = P_er + T * P_rr + rate_noise * T * T / 2
    P_rr = P_rr + rate_noise * T
    innovation = measured - e
    S = P_ee + measurement_noise
    K_e, K_r = P_ee / S, P_er / S
    e, rate = e + K_e * innovation, rate + K_r * innovation
    P_ee, P_er, P_rr = (1 - K_e) * P_ee, (1 - K_e) * P_er, P_rr - K_r * P_er
    return rate, e, np.concatenate([P_ee, P_er, P_rr])
