"""What a real arm imposes on a joint command: damped inversion near singularities, scaling
down towards a singularity, velocity limits, and secondary tasks (joint-limit avoidance,
posture) in the null space of the primary task.

Numpy on (J, qdot, q), compiled where a controller sample runs it: the Drake layer
(``diagrams.systems.twist_to_joints``) evaluates J and calls `joint_command`, which runs the
solver, the projector and the secondary tasks in one compiled call; the ViSP peer test calls
the parts on ViSP's own fixed Jacobian.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from ibvs.jit import njit

from ibvs.ibvs_law import MAX_GAIN
from ibvs.small_matrices import null_space_projector, svd_solve, thin_svd
from ibvs.validation import (FieldError, fields_of, require_at_most, require_choice,
                             require_non_negative, require_positive)

FORMS = ("twist", "direct")
SOLVERS = ("pseudo-inverse", "damped", "qp")
PSEUDO_INVERSE, DAMPED, GIVEN = 0, 1, 2  # `joint_command`'s solver codes (GIVEN: no solve)
PROJECTIONS = ("classic", "large")
SMOOTHINGS = ("none", "butterworth", "ruckig")  # stages between the joint command and driver
MAX_BUTTERWORTH_COEFFICIENT = 1e3  # a sanity bound: the filter's lag grows with it
DOUBLE_EPSILON = 2.220446049250313e-16
# Singular values of J below these fractions of the largest are dropped: by the undamped
# solvers, the null-space projector (JACOBIAN_), and the `damped` solver (DAMPED_).
JACOBIAN_RANK_THRESHOLD = 1e-9
DAMPED_RANK_THRESHOLD = 1e-12
LOOK_AHEAD = 1e-3  # rad or m: `approaching_singularity`'s step
COMMAND_PARAMETERS = ("solver", "constant_damping", "epsilon", "max_damping", "avoidance_gain",
                      "rho", "rho1", "lambda_tune", "posture_gain", "large_projection", "e0",
                      "e1")
(SOLVER, CONSTANT_DAMPING, EPSILON, MAX_DAMPING, AVOIDANCE_GAIN, RHO, RHO1, LAMBDA_TUNE,
 POSTURE_GAIN, LARGE_PROJECTION, E0, E1) = range(len(COMMAND_PARAMETERS))


@dataclass
class Damping:
    """``constant``: the `pseudo-inverse` solver's damping, sigma / (sigma^2 + constant^2) (0:
    the exact pseudo-inverse); ``epsilon`` and ``max``: the `damped` solver's variable damping
    (``variable_damping``)."""

    constant: float = 0.01
    epsilon: float = 0.05
    max: float = 0.1


@dataclass
class SingularityScaling:
    """MoveIt Servo's thresholds on the condition number of the camera Jacobian
    (``singularity_scale``; its defaults)."""

    lower_condition: float = 17.0
    hard_condition: float = 30.0
    leaving_multiplier: float = 2.0


@dataclass
class JointLimitAvoidance:
    """``joint_limit_avoidance``'s parameters, ``gain`` multiplying its term (ViSP: 1)."""

    gain: float = 1.0
    rho: float = 0.1
    rho1: float = 0.3
    lambda_tune: float = 0.7


@dataclass
class Posture:
    """Joint centring on ``q`` (empty: the initial posture) with ``gain`` (1/s)."""

    gain: float = 0.5
    q: list[float] = field(default_factory=list)


@dataclass
class SecondaryTasks:
    """Tasks in the primary task's null space, through the ``projection`` `classic` or `large`
    (``large_projection``, blended between ``e0`` and ``e1``)."""

    joint_limit_avoidance: Optional[JointLimitAvoidance] = None
    posture: Optional[Posture] = None
    projection: str = "classic"
    e0: float = 0.1
    e1: float = 0.7

    @property
    def any(self) -> bool:
        return self.joint_limit_avoidance is not None or self.posture is not None


@dataclass
class ArmControl:
    """How a camera command becomes joint velocities on an arm. ``form``: `twist` (the camera
    twist through the ``solver``) or `direct` (ViSP's qdot = -lambda pinv(L_hat J_c) e, formed
    by the IBVS controller). ``singularity``: MoveIt-style scaling (None: off). No command takes
    a joint within ``joint_limit_margin_deg`` (revolute) or ``joint_limit_margin_m``
    (prismatic) of its limit: the `pseudo-inverse` and `damped` solvers halt the arm there, and
    a halt that lasts ``joint_limit_time`` (s) ends the run `joint_limit`; `qp` keeps within
    the bounds. Joint speeds are scaled, all by one factor, within ``velocity_scale`` of the
    model's limits. ``smoothing``: a stage between the joint command and the driver (`none`;
    `butterworth`: MoveIt Servo's filter of coefficient ``butterworth_coefficient`` > 1;
    `ruckig`: Ruckig's jerk-limited trajectories, within the driver's limits)."""

    form: str = "twist"
    solver: str = "pseudo-inverse"
    damping: Damping = field(default_factory=Damping)
    singularity: Optional[SingularityScaling] = None
    joint_limit_margin_deg: float = 0.0
    joint_limit_margin_m: float = 0.0
    joint_limit_time: float = 1.0
    velocity_scale: float = 1.0
    secondary: SecondaryTasks = field(default_factory=SecondaryTasks)
    smoothing: str = "none"
    butterworth_coefficient: float = 1.5

    def check(self) -> None:
        """Refuses settings out of range, naming the field (relative to this section)."""
        require_choice("form", self.form, FORMS)
        require_choice("solver", self.solver, SOLVERS)
        if self.form == "direct" and self.solver != "pseudo-inverse":
            raise FieldError("solver", "must be pseudo-inverse with form direct (the IBVS "
                             f"controller inverts L_hat J_c itself; got {self.solver})")
        with fields_of("damping"):
            require_non_negative("constant", self.damping.constant)
            require_positive("epsilon", self.damping.epsilon)
            require_positive("max", self.damping.max)
        if self.singularity is not None:
            with fields_of("singularity"):
                scaling = self.singularity
                require_positive("lower_condition", scaling.lower_condition)
                if not scaling.hard_condition > scaling.lower_condition:
                    raise FieldError("hard_condition", "must be > lower_condition (got "
                                     f"{scaling.hard_condition} <= {scaling.lower_condition})")
                require_positive("leaving_multiplier", scaling.leaving_multiplier)
        require_non_negative("joint_limit_margin_deg", self.joint_limit_margin_deg)
        require_non_negative("joint_limit_margin_m", self.joint_limit_margin_m)
        require_non_negative("joint_limit_time", self.joint_limit_time)
        require_positive("velocity_scale", self.velocity_scale)
        require_at_most("velocity_scale", self.velocity_scale, 1.0)
        require_choice("smoothing", self.smoothing, SMOOTHINGS)
        if not 1 < self.butterworth_coefficient <= MAX_BUTTERWORTH_COEFFICIENT:
            raise FieldError("butterworth_coefficient", f"must be in (1, "
                             f"{MAX_BUTTERWORTH_COEFFICIENT:g}] (got "
                             f"{self.butterworth_coefficient})")
        secondary = self.secondary
        with fields_of("secondary"):
            require_choice("projection", secondary.projection, PROJECTIONS)
            require_positive("e0", secondary.e0)
            if not secondary.e1 > secondary.e0:
                raise FieldError("e1", f"must be > e0 (got {secondary.e1} <= {secondary.e0})")
            if secondary.joint_limit_avoidance is not None:
                with fields_of("joint_limit_avoidance"):
                    avoidance = secondary.joint_limit_avoidance
                    require_positive("gain", avoidance.gain)
                    for name, most in (("rho", 0.5), ("rho1", 1.0)):  # zones inside the range
                        require_positive(name, getattr(avoidance, name))
                        require_at_most(name, getattr(avoidance, name), most)
                    require_non_negative("lambda_tune", avoidance.lambda_tune)
            if secondary.posture is not None:
                with fields_of("posture"):
                    require_positive("gain", secondary.posture.gain)
                    require_at_most("gain", secondary.posture.gain, MAX_GAIN, " /s")


@njit(cache=True)
def variable_damping(sigma_min: float, epsilon: float, max_damping: float) -> float:
    """mu^2 of damped least squares with variable damping (Nakamura & Hanafusa 1986; Chiaverini
    1997): 0 while the smallest singular value ``sigma_min`` is at least ``epsilon``, rising to
    ``max_damping``^2 as it falls to 0."""
    if sigma_min >= epsilon:
        return 0.0
    return (1.0 - (sigma_min / epsilon) ** 2) * max_damping ** 2


@njit(cache=True)
def damped_least_squares(J: np.ndarray, x: np.ndarray, epsilon: float, max_damping: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``J^T (J J^T + mu^2 I)^-1 x`` with mu^2 from ``variable_damping``: the pseudo-inverse
    ``pinv(J) x`` far from singularities, bounded joint speeds near them; and J's singular
    values."""
    U, sigma, Vt = thin_svd(J)
    return _damped_solve(U, sigma, Vt, x, epsilon, max_damping), sigma


@njit(cache=True)
def _damped_solve(U, sigma, Vt, x, epsilon, max_damping):
    damping = math.sqrt(variable_damping(sigma[-1], epsilon, max_damping))
    return svd_solve(U, sigma, Vt, x, DAMPED_RANK_THRESHOLD, damping)


def condition_number(J: np.ndarray) -> float:
    """sigma_max / sigma_min of J (inf when J loses rank)."""
    return float(_condition(thin_svd(np.ascontiguousarray(J, dtype=float))[1]))


def approaching_singularity(condition: float, condition_at, q: np.ndarray, qdot: np.ndarray
                            ) -> bool:
    """Whether the joint velocities ``qdot`` raise the condition number of J (``condition`` at
    ``q``; ``condition_at(q)``: at another configuration): a small step ahead along them,
    LOOK_AHEAD in the joint that moves most. MoveIt Servo instead projects the command on the
    left singular vector of sigma_min, its sign set by a step pinv(J) u / 100 ahead; near a
    singularity that step is not small, the sign can come out either way and its test says
    the arm leaves while the condition number rises (measured on the Z-Y-Z wrist)."""
    largest = float(np.max(np.abs(qdot), initial=0.0))
    if not largest > 0:
        return False
    return condition_at(q + (LOOK_AHEAD / largest) * qdot) > condition


def singularity_scale(condition: float, moving_towards: bool, lower: float, hard: float,
                      leaving_multiplier: float) -> float:
    """MoveIt Servo's velocity scale near a singularity: 1 below the condition number
    ``lower``, falling linearly to 0 at ``hard`` when moving towards the singularity (more
    slowly when leaving it: the ramp ends at lower + (hard - lower) leaving_multiplier), and 0
    (halt) from ``hard`` on."""
    if condition >= hard:
        return 0.0
    if condition <= lower:
        return 1.0
    upper = hard if moving_towards else lower + (hard - lower) * leaving_multiplier
    return 1.0 - (condition - lower) / (upper - lower)


@njit(cache=True)
def classic_projection(J: np.ndarray) -> np.ndarray:
    """I - pinv(J) J: the projector onto J's null space (motions the task does not see)."""
    _, sigma, Vt = thin_svd(J)
    return null_space_projector(sigma, Vt, JACOBIAN_RANK_THRESHOLD)


@njit(cache=True)
def large_projection(classic: np.ndarray, gradient: np.ndarray, error_norm: float,
                     e0: float, e1: float) -> np.ndarray:
    """Marey & Chaumette's (ICRA 2010) large projection operator of a task with error e and
    Jacobian J, from the task's ``classic`` projector, ``gradient`` = J^T e and |e|: while |e|
    > ``e1`` only the decrease of |e| is kept, I - (J^T e)(J^T e)^T / |J^T e|^2, leaving n - 1
    directions to a secondary task; below ``e0`` the classic projector; in between a smooth
    blend (ViSP's vpServo::getLargeP, whose thresholds are 0.1 and 0.7)."""
    if error_norm < e0:
        return classic
    weight = 1.0 if error_norm > e1 else 1.0 / (
        1.0 + math.exp(-12.0 * (error_norm - e0) / (e1 - e0) + 6.0))
    n = classic.shape[0]
    squared = np.sum(gradient * gradient)
    large = (1.0 - weight) * classic
    for i in range(n):  # weight (I - g g^T / |g|^2), written out (np.outer compiles slowly)
        large[i, i] += weight
    if squared > 0:
        for i in range(n):
            for j in range(n):
                large[i, j] -= weight * gradient[i] * gradient[j] / squared
    return large


@njit(cache=True)
def joint_limit_avoidance(q: np.ndarray, dq: np.ndarray, q_min: np.ndarray,
                          q_max: np.ndarray, P: np.ndarray, rho: float, rho1: float,
                          lambda_tune: float) -> np.ndarray:
    """Marey & Chaumette's (IROS 2010) joint-limit avoidance as ViSP's
    vpServo::secondaryTaskJointLimitAvoidance after its fixes (ViSP #1945, #1979): for each
    joint in its activation zone (within rho of its range from a limit), a motion along
    P's column that pushes it back, as fast as the primary task ``dq`` pushes it out; full
    gain beyond the critical bound (rho rho1 further in), a sigmoid ramp before it. ``P``:
    the projector of the primary task (classic or large)."""
    span = q_max - q_min
    l0_min, l0_max = q_min + rho * span, q_max - rho * span
    l1_min, l1_max = l0_min - rho * rho1 * span, l0_max + rho * rho1 * span
    q2 = np.zeros(len(q))
    for i in range(len(q)):
        if l0_min[i] < q[i] < l0_max[i]:
            continue
        g = -1.0 if q[i] < l0_min[i] else 1.0
        pushed = g * P[:, i]
        diagonal = abs(pushed[i])
        b = abs(dq[i]) / diagonal if diagonal >= 10 * DOUBLE_EPSILON else 1.0
        if q[i] < l1_min[i] or q[i] > l1_max[i]:
            q2 -= (1.0 + lambda_tune) * b * pushed
            continue
        if q[i] >= l0_max[i]:
            ramp = (q[i] - l0_max[i]) / (l1_max[i] - l0_max[i])
        else:
            ramp = (q[i] - l0_min[i]) / (l1_min[i] - l0_min[i])
        weight = 1.0 / (1.0 + math.exp(-12.0 * ramp + 6.0))
        q2 -= weight * (1.0 + lambda_tune) * min(b, 1.0) * pushed
    return q2


@njit(cache=True)
def posture_task(q: np.ndarray, q_nominal: np.ndarray, gain: float, P: np.ndarray
                 ) -> np.ndarray:
    """Joint centring in the null space: ``-gain P (q - q_nominal)``."""
    return -gain * (P @ (q - q_nominal))


@njit(cache=True)
def arm_jacobian(J_drake: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """J_c in the textbook's rows [v; w] over the arm's joints ``columns``, from the camera's
    spatial-velocity Jacobian as Drake gives it (6 x nq, rows [w; v])."""
    J = np.empty((6, columns.shape[0]))
    for j in range(columns.shape[0]):
        for i in range(3):
            J[i, j], J[i + 3, j] = J_drake[i + 3, columns[j]], J_drake[i, columns[j]]
    return J


@njit(cache=True)
def arm_condition(J_drake: np.ndarray, columns: np.ndarray) -> float:
    """The condition number of `arm_jacobian` (inf when it loses rank)."""
    return _condition(thin_svd(arm_jacobian(J_drake, columns))[1])


@njit(cache=True)
def _condition(sigma):
    return sigma[0] / sigma[-1] if sigma[-1] > 0 else np.inf


def command_parameters(control: ArmControl) -> np.ndarray:
    """``control``'s constants for `joint_command`, one vector indexed by `COMMAND_PARAMETERS`
    (a compiled call takes one array faster than a dozen arguments)."""
    solver = {"pseudo-inverse": PSEUDO_INVERSE, "damped": DAMPED}.get(control.solver, GIVEN)
    if control.form == "direct":
        solver = GIVEN
    secondary = control.secondary
    avoidance, posture = secondary.joint_limit_avoidance, secondary.posture
    if control.solver == "qp":  # the QP keeps the bounds and centres the posture itself
        avoidance = posture = None
    values = {"solver": solver, "constant_damping": control.damping.constant,
              "epsilon": control.damping.epsilon, "max_damping": control.damping.max,
              "posture_gain": posture.gain if posture else 0.0,
              "large_projection": float(secondary.projection == "large"),
              "e0": secondary.e0, "e1": secondary.e1}
    if avoidance is not None:
        values.update(avoidance_gain=avoidance.gain, rho=avoidance.rho, rho1=avoidance.rho1,
                      lambda_tune=avoidance.lambda_tune)
    return np.array([values.get(name, 0.0) for name in COMMAND_PARAMETERS])


@njit(cache=True)
def joint_command(J_drake: np.ndarray, columns: np.ndarray, command: np.ndarray,
                  q: np.ndarray, task_gradient: np.ndarray, joints: np.ndarray,
                  parameters: np.ndarray) -> tuple[np.ndarray, float]:
    """One controller sample's joint velocities (nq: zero but for the arm's joints
    ``columns``), in one compiled call: the primary task through the solver (``command`` a
    camera twist) or given (``command`` the joint velocities: the direct form's, the QP's),
    plus the secondary tasks in its null space; and the condition number of the arm's J_c
    (inf when it loses rank).

    ``J_drake``: the camera's spatial-velocity Jacobian as Drake gives it (6 x nq, rows [w; v]);
    ``q`` (nq); ``task_gradient`` [L_hat^T e; |e|] of the IBVS task for a large projection
    (empty, or not finite: the classic projector); ``joints`` (3 x columns): the arm joints'
    lower and upper bounds and the posture target; ``parameters``: `command_parameters`."""
    nf = columns.shape[0]
    J = arm_jacobian(J_drake, columns)
    U, sigma, Vt = thin_svd(J)
    solver = parameters[SOLVER]
    if solver == PSEUDO_INVERSE:
        primary = svd_solve(U, sigma, Vt, command, JACOBIAN_RANK_THRESHOLD,
                            parameters[CONSTANT_DAMPING])
    elif solver == DAMPED:
        primary = _damped_solve(U, sigma, Vt, command, parameters[EPSILON],
                                parameters[MAX_DAMPING])
    else:
        primary = command.copy()
    condition = _condition(sigma)
    avoids, posture_gain = parameters[AVOIDANCE_GAIN] > 0, parameters[POSTURE_GAIN]
    if not (avoids or posture_gain > 0):
        return _over_every_joint(primary, columns, q.shape[0]), condition
    P = null_space_projector(sigma, Vt, JACOBIAN_RANK_THRESHOLD)
    if parameters[LARGE_PROJECTION] > 0 and task_gradient.shape[0] == 7 \
            and np.all(np.isfinite(task_gradient)):
        P = large_projection(P, J.T @ task_gradient[:6], task_gradient[6], parameters[E0],
                             parameters[E1])
    q_arm = np.empty(nf)
    for j in range(nf):
        q_arm[j] = q[columns[j]]
    qdot = primary.copy()
    if avoids:
        qdot += parameters[AVOIDANCE_GAIN] * joint_limit_avoidance(
            q_arm, primary, joints[0], joints[1], P, parameters[RHO], parameters[RHO1],
            parameters[LAMBDA_TUNE])
    if posture_gain > 0:
        qdot += posture_task(q_arm, joints[2], posture_gain, P)
    return _over_every_joint(qdot, columns, q.shape[0]), condition


@njit(cache=True)
def all_finite(q, command):
    """Whether every value of ``q`` and ``command`` is finite (Drake refuses other positions)."""
    for value in q:
        if not math.isfinite(value):
            return False
    for value in command:
        if not math.isfinite(value):
            return False
    return True


@njit(cache=True)
def _over_every_joint(qdot_arm, columns, nq):
    """``qdot_arm`` (of the joints ``columns``) as velocities of all nq joints, zero elsewhere."""
    qdot = np.zeros(nq)
    for j in range(columns.shape[0]):
        qdot[columns[j]] = qdot_arm[j]
    return qdot
