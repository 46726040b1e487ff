"""What a real arm imposes on a joint command: damped inversion near singularities, scaling
down towards a singularity, velocity limits, and secondary tasks (joint-limit avoidance,
posture) in the null space of the primary task.

Pure numpy on (J, qdot, q): the Drake layer (``diagrams.systems.twist_to_joints``) evaluates
J and calls these; the ViSP peer test calls them on ViSP's own fixed Jacobian.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from numba import njit

from ibvs.validation import (FieldError, fields_of, require_at_most, require_choice,
                             require_non_negative, require_positive)

FORMS = ("twist", "direct")
SOLVERS = ("pseudo-inverse", "damped", "qp")
PROJECTIONS = ("classic", "large")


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
    model's limits."""

    form: str = "twist"
    solver: str = "pseudo-inverse"
    damping: Damping = field(default_factory=Damping)
    singularity: Optional[SingularityScaling] = None
    joint_limit_margin_deg: float = 0.0
    joint_limit_margin_m: float = 0.0
    joint_limit_time: float = 1.0
    velocity_scale: float = 1.0
    secondary: SecondaryTasks = field(default_factory=SecondaryTasks)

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


def variable_damping(sigma_min: float, epsilon: float, max_damping: float) -> float:
    """mu^2 of damped least squares with variable damping (Nakamura & Hanafusa 1986; Chiaverini
    1997): 0 while the smallest singular value ``sigma_min`` is at least ``epsilon``, rising to
    ``max_damping``^2 as it falls to 0."""
    if sigma_min >= epsilon:
        return 0.0
    return (1.0 - (sigma_min / epsilon) ** 2) * max_damping ** 2


def damped_least_squares(J: np.ndarray, x: np.ndarray, epsilon: float, max_damping: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``J^T (J J^T + mu^2 I)^-1 x`` with mu^2 from ``variable_damping``: the pseudo-inverse
    ``pinv(J) x`` far from singularities, bounded joint speeds near them; and J's singular
    values."""
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    mu2 = variable_damping(sigma[-1], epsilon, max_damping)
    with np.errstate(divide="ignore", invalid="ignore"):
        gains = np.where(sigma > 1e-12 * sigma[0], sigma / (sigma ** 2 + mu2), 0.0)
    return Vt.T @ (gains * (U.T @ x)), sigma


def condition_number(J: np.ndarray, sigma: np.ndarray | None = None) -> float:
    """sigma_max / sigma_min of J (inf when J loses rank), from its singular values ``sigma``
    when they are known."""
    sigma = np.linalg.svd(J, compute_uv=False) if sigma is None else sigma
    return float(sigma[0] / sigma[-1]) if sigma[-1] > 0 else math.inf


def towards_singularity(J: np.ndarray, jacobian_at, q: np.ndarray) -> np.ndarray:
    """The task-space direction (unit, J's rows) in which J loses rank fastest: the left
    singular vector of sigma_min, its sign (arbitrary in an SVD) chosen by looking a small step
    ahead (``jacobian_at(q)``: J at another configuration), as MoveIt Servo does."""
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    direction = U[:, -1]
    step = Vt.T @ ((U.T @ direction / 100.0) / np.where(sigma > 0, sigma, np.inf))
    if condition_number(jacobian_at(q + step)) <= condition_number(J):
        direction = -direction
    return direction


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


def velocity_scale(qdot: np.ndarray, v_limit: np.ndarray, fraction: float = 1.0) -> float:
    """The largest s in (0, 1] with |s qdot_i| <= fraction v_limit_i for every joint: one
    factor for all joints keeps the command's direction (and the camera's)."""
    ratio = np.max(np.abs(qdot) / (fraction * v_limit), initial=0.0)
    return 1.0 if ratio <= 1.0 else float(1.0 / ratio)


def classic_projection(J: np.ndarray) -> np.ndarray:
    """I - pinv(J) J: the projector onto J's null space (motions the task does not see)."""
    return _classic_projection(np.ascontiguousarray(J, dtype=float))


@njit(cache=True)
def _classic_projection(J):
    # Compiled: numpy's SVD wrapper costs more than the 6 x 7 factorization it calls.
    _, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    rank = np.sum(sigma > 1e-9 * sigma[0])  # sigma is sorted: the row space is Vt[:rank]
    row_space = np.ascontiguousarray(Vt[:rank])
    return np.eye(J.shape[1]) - np.ascontiguousarray(row_space.T) @ row_space


def large_projection(classic: np.ndarray, gradient: np.ndarray, error_norm: float,
                     e0: float = 0.1, e1: float = 0.7) -> np.ndarray:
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
    squared = float(gradient @ gradient)
    along_norm = (np.eye(n) - np.outer(gradient, gradient) / squared if squared > 0
                  else np.eye(n))
    return weight * along_norm + (1.0 - weight) * classic


def joint_limit_avoidance(q: np.ndarray, dq: np.ndarray, q_min: np.ndarray,
                          q_max: np.ndarray, P: np.ndarray, rho: float = 0.1,
                          rho1: float = 0.3, lambda_tune: float = 0.7) -> np.ndarray:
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
        b = abs(dq[i]) / diagonal if diagonal >= 10 * np.finfo(float).eps else 1.0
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


def posture_task(q: np.ndarray, q_nominal: np.ndarray, gain: float, P: np.ndarray
                 ) -> np.ndarray:
    """Joint centring in the null space: ``-gain P (q - q_nominal)``."""
    return -gain * (P @ (q - q_nominal))
