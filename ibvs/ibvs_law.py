"""The IBVS control law ``v_c = -lambda * pinv(L_hat) * e`` (eq. 7.26), pure numpy.

Like ViSP's ``vpServo``, the task (desired features, the choice of ``L_hat``, the inverse and the
gain) is separated from the features: ``IbvsLaw`` is built once from ``IbvsSettings`` and the
desired features, then ``IbvsLaw.step(s, Z)`` gives the camera twist for the current features.

Settings, each a parameter rather than a rewrite:

- ``interaction``: ``current`` (L(s, Z)), ``desired`` (L(s*, Z*)), ``mean`` ((L + L*)/2), or
  ``constant_depth`` (L(s, Z_c) with a constant depth Z_c).
- ``pseudo_inverse``: ``svd`` (singular values below ``rank_threshold * sigma_max`` are
  dropped) or ``damped`` (damped least squares, ``sigma / (sigma^2 + damping^2)``).
- gain: constant ``gain``, or adaptive when ``gain_at_zero > 0`` (ViSP's ``vpAdaptiveGain``):
  ``lambda(x) = (l0 - linf) exp(-l0p / (l0 - linf) x) + linf`` with ``x`` the infinity norm of
  ``pinv(L_hat) e``, ``l0 = gain_at_zero``, ``linf = gain``, ``l0p = gain_slope_at_zero``.
- speed limits: the twist is scaled as a whole, so its direction is kept.
- a smooth start (``smooth_start`` = mu > 0, Mansard & Chaumette 2007, ViSP's
  ``computeControlLaw(t)``): the law servos on ``e - e(0) exp(-mu t)``, so the twist starts
  from zero; the caller keeps e(0) and t (``error_offset``).
- acceleration limits: the change of the twist between samples is scaled as a whole
  (``limit_change``), so its direction is kept; the caller keeps the previous twist.
"""


import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from ibvs.jit import njit

from ibvs.interaction import _interaction_matrix, interaction_matrix
from ibvs.small_matrices import numerical_rank, svd_solve, thin_svd
from ibvs.validation import (FieldError, require_at_most, require_choice, require_non_negative,
                             require_positive, shown)

INTERACTIONS = ("current", "desired", "mean", "constant_depth")
CURRENT, DESIRED, MEAN, CONSTANT_DEPTH = range(len(INTERACTIONS))  # their codes, compiled
# `ibvs` servos on image points; `pbvs` and `2.5d` on errors from the target's pose
# (ibvs.pose_laws), through the same pseudo-inverse, gain and limits.
LAWS = ("ibvs", "pbvs", "2.5d")
PSEUDO_INVERSES = ("svd", "damped")
MIN_POINTS = 3
# A sanity limit on the gains (1/s): large gains stay open to whoever explores instability.
MAX_GAIN = 1e4

# Step statuses: `ok`; `rank_deficient` (L_hat lost rank: the twist uses what is left);
# `not_enough_features` (too few points, or no pose for a pose-based law), `invalid_depth` and
# `waiting` (nothing measured yet: a camera's first delayed frame has not arrived); the twist
# is then held at zero.
STEP_STATUSES = ("ok", "rank_deficient", "not_enough_features", "invalid_depth", "waiting")
NO_JACOBIAN = np.empty((0, 0))  # `solve_task` without a camera Jacobian


FEEDFORWARDS = ("none", "difference", "kalman")  # estimates of a moving target's de/dt


@dataclass
class IbvsSettings:
    """Settings of the IBVS law. Field names are those of the scenario YAML ``controller``."""

    gain: float = 0.5
    law: str = "ibvs"
    interaction: str = "current"
    constant_depth: float = 0.0  # Z_c for `constant_depth`; 0 = the mean desired depth
    pseudo_inverse: str = "svd"
    rank_threshold: float = 1e-9  # relative to the largest singular value
    damping: float = 0.0  # for `damped`
    gain_at_zero: float = 0.0  # 0 = constant gain
    gain_slope_at_zero: float = 0.0
    max_linear_speed: float = 0.0  # m/s; 0 = unlimited
    max_angular_speed: float = 0.0  # rad/s; 0 = unlimited
    smooth_start: float = 0.0  # mu (1/s); 0 = none
    max_linear_acceleration: float = 0.0  # m/s^2 between samples; 0 = unlimited
    max_angular_acceleration: float = 0.0  # rad/s^2 between samples; 0 = unlimited
    # The error's own motion (a moving target's) estimated and compensated, -pinv(L_hat)
    # de/dt: `difference` takes (e_k - e_k-1) / T - L_hat v_k-1, low-passed over
    # `feedforward_time_constant` (s; 0: unfiltered); `kalman` filters each feature with a
    # constant-rate model driven by L_hat v, the rate a random walk of `kalman_rate_noise`
    # (1/s per sqrt(s), normalized coordinates) seen through `kalman_measurement_noise` (the
    # features' standard deviation, normalized).
    feedforward: str = "none"
    feedforward_time_constant: float = 0.1
    kalman_rate_noise: float = 0.05
    kalman_measurement_noise: float = 1e-3

    def validate(self) -> None:
        """Each setting in range, in the law's own terms (``gain``, ``interaction``)."""
        require_positive("gain", self.gain)
        require_at_most("gain", self.gain, MAX_GAIN, " /s")
        require_choice("law", self.law, LAWS)
        require_choice("interaction", self.interaction, INTERACTIONS)
        require_non_negative("constant_depth", self.constant_depth)
        require_choice("pseudo_inverse", self.pseudo_inverse, PSEUDO_INVERSES)
        require_positive("rank_threshold", self.rank_threshold)
        if not self.rank_threshold < 1:
            raise FieldError("rank_threshold", "must be < 1 (relative to the largest singular "
                             f"value; got {self.rank_threshold})")
        require_non_negative("damping", self.damping)
        if self.pseudo_inverse == "damped":
            require_positive("damping", self.damping)
        require_non_negative("gain_at_zero", self.gain_at_zero)
        require_at_most("gain_at_zero", self.gain_at_zero, MAX_GAIN, " /s")
        require_non_negative("gain_slope_at_zero", self.gain_slope_at_zero)
        if self.gain_at_zero > 0:
            if self.gain_at_zero <= self.gain:
                raise FieldError("gain_at_zero", "must be > gain (the gain at infinity) for an "
                                 f"adaptive gain (got {self.gain_at_zero} <= {self.gain})")
            require_positive("gain_slope_at_zero", self.gain_slope_at_zero)
        for name in ("max_linear_speed", "max_angular_speed", "smooth_start",
                     "max_linear_acceleration", "max_angular_acceleration",
                     "feedforward_time_constant"):
            require_non_negative(name, getattr(self, name))
        for name in ("kalman_rate_noise", "kalman_measurement_noise"):
            require_positive(name, getattr(self, name))
        require_choice("feedforward", self.feedforward, FEEDFORWARDS)

    @property
    def limits_acceleration(self) -> bool:
        return self.max_linear_acceleration > 0 or self.max_angular_acceleration > 0


class IbvsStep(NamedTuple):
    """One evaluation of the law."""

    twist: np.ndarray  # (6,) textbook [v; w] in the camera frame
    error: np.ndarray  # the task's error: (2N,) s - s* (zero rows for features not visible)
    min_singular_value: float  # of L_hat, or of L_hat J_c (NaN when none was formed)
    rank: int
    status: str
    joint_velocity: np.ndarray | None = None  # (nq,) with a camera Jacobian (direct form)
    image_error: np.ndarray | None = None  # (2N,) s - s* (the task's error too, for IBVS)
    # (7,) [L_hat^T e; |e|] of the task servoed on (for a secondary task's large projection)
    task_gradient: np.ndarray | None = None


class IbvsLaw:
    """The IBVS task for fixed desired features ``s_desired`` (2N,) at depths ``Z_desired`` (N,)."""

    def __init__(self, settings: IbvsSettings, s_desired: np.ndarray, Z_desired: np.ndarray):
        settings.validate()
        self.settings = settings
        self.s_desired = np.asarray(s_desired, dtype=float).reshape(-1).copy()
        self.Z_desired = np.asarray(Z_desired, dtype=float).reshape(-1).copy()
        n = len(self.Z_desired)
        if len(self.s_desired) != 2 * n:
            raise FieldError("s_desired", f"must be 2 coordinates per depth ({n} depths, got "
                             f"{len(self.s_desired)} coordinates)")
        if n < MIN_POINTS:
            raise FieldError("points", f"the task needs at least {MIN_POINTS} (got {n})")
        if np.any(~(self.Z_desired > 0)) or not np.all(np.isfinite(self.Z_desired)):
            raise FieldError("Z_desired", f"must be finite and > 0 (got "
                             f"{shown(self.Z_desired)})")
        if not np.all(np.isfinite(self.s_desired)):
            raise FieldError("s_desired", f"must be finite (got {shown(self.s_desired)})")
        self.L_desired = interaction_matrix(self.s_desired, self.Z_desired, compiled=False)
        self.depth_c = settings.constant_depth or float(np.mean(self.Z_desired))
        self.interaction_code = INTERACTIONS.index(settings.interaction)
        self._all_seen = np.ones(n, dtype=np.bool_)
        # The gain and the speed limits, as the compiled `servo_command` reads them.
        self.servo_parameters = np.array([
            settings.gain, settings.gain_at_zero, settings.gain_slope_at_zero,
            settings.max_linear_speed, settings.max_angular_speed])

    @property
    def num_points(self) -> int:
        return len(self.Z_desired)

    @property
    def error_size(self) -> int:
        """The size of the task's error vector."""
        return 2 * self.num_points

    @property
    def input_sizes(self) -> tuple[int, int, int]:
        """The sizes of what `step` reads: the features s, the depths Z, the visible mask."""
        n = self.num_points
        return 2 * n, n, n

    needs_pose = False  # whether `step` needs the target's pose
    publishes_error = True  # whether a controller publishes the task's whole error
    servos_on_image = True  # whether the task's error is the image error s - s*

    def task(self, s: np.ndarray, Z: np.ndarray, image_error: np.ndarray, visible, pose
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | str:
        """(the task's matrix and error over what is seen, its whole error, and which of its
        rows are used (None: all)) at this sample, or the status of a step it cannot take:
        here L_hat and s - s*."""
        L, valid = _point_task(s, Z, self._all_seen if visible is None else visible,
                               self.L_desired, self.interaction_code, self.depth_c)
        if not valid:
            return "invalid_depth"
        if visible is None:
            return L, image_error, image_error, None
        rows = np.repeat(visible, 2)
        return L[rows], image_error[rows], image_error, rows

    def interaction_estimate(self, s: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """L_hat (2N, 6) for the current features ``s`` and depths ``Z``."""
        return _point_task(np.asarray(s, dtype=float), np.asarray(Z, dtype=float),
                           self._all_seen, self.L_desired, self.interaction_code,
                           self.depth_c)[0]

    def gain(self, x: float) -> float:
        """The gain for ``x``, the infinity norm of ``pinv(L_hat) e``."""
        st = self.settings
        return adaptive_gain(float(x), st.gain, st.gain_at_zero, st.gain_slope_at_zero)

    def stopped(self, image_error: np.ndarray, status: str) -> IbvsStep:
        """A step not taken: a zero twist, the image error as the task's (the error of a task
        on other features is then not known: NaN)."""
        error = image_error if self.servos_on_image else np.full(self.error_size, np.nan)
        return IbvsStep(np.zeros(6), error, np.nan, 0, status, image_error=image_error)

    def step(self, s: np.ndarray, Z: np.ndarray, visible: np.ndarray | None = None,
             camera_jacobian: np.ndarray | None = None,
             error_offset: np.ndarray | None = None, pose=None) -> IbvsStep:
        """The camera twist for features ``s`` (2N,) at depths ``Z`` (N,), using only the points
        flagged in ``visible`` (N,) when given. Never raises and never returns NaN: a step it
        cannot take returns a zero twist and says why in ``status``.

        With ``camera_jacobian`` J_c (6 x nq, ``twist = J_c qdot``) it is ViSP's direct form
        ``qdot = -lambda pinv(L_hat J_c) e``: ``joint_velocity`` is qdot and ``twist`` is
        ``J_c qdot``; the speed limits scale both alike. With ``error_offset`` (the task
        error's size) the law servos on ``e - error_offset`` (a smooth start's
        ``e(0) exp(-mu t)``); ``error`` is still the task's error. ``pose`` = (R_CT, p_CT), the
        target's pose, for the laws that need it (None: not known)."""
        # C order whatever the caller's layout (a column of points, a block of a Jacobian):
        # each kernel compiles once for every caller.
        s = np.ascontiguousarray(s, dtype=float)
        Z = np.ascontiguousarray(Z, dtype=float)
        if camera_jacobian is not None:
            camera_jacobian = np.ascontiguousarray(camera_jacobian, dtype=float)
        error = s - self.s_desired
        if visible is not None and np.count_nonzero(visible) == len(visible):
            visible = None
        if visible is not None:
            visible = np.asarray(visible, dtype=bool)
            error = np.where(np.repeat(visible, 2), error, 0.0)
        if visible is not None and np.count_nonzero(visible) < MIN_POINTS:
            return self.stopped(error, "not_enough_features")
        if not math.isfinite(error.dot(error)):
            return self.stopped(np.nan_to_num(error), "invalid_depth")
        task = self.task(s, Z, error, visible, pose)
        if isinstance(task, str):
            return self.stopped(error, task)
        task, e, task_error, rows = task
        settings = self.settings
        if error_offset is not None:
            e = e - (error_offset if rows is None else error_offset[rows])
        return self.servo(*solve_task(
            task, e, NO_JACOBIAN if camera_jacobian is None else camera_jacobian,
            settings.rank_threshold,
            settings.damping if settings.pseudo_inverse == "damped" else 0.0,
            self.servo_parameters), task_error, error, camera_jacobian)

    def servo(self, command: np.ndarray, twist: np.ndarray, min_singular_value: float,
              rank: int, full_rank: bool, gradient: np.ndarray, task_error: np.ndarray,
              image_error: np.ndarray, camera_jacobian: np.ndarray | None) -> IbvsStep:
        """The step from `servo_command`'s results (and the task's gradient), for every family
        of features."""
        return IbvsStep(twist, task_error, min_singular_value, rank,
                        "ok" if full_rank else "rank_deficient",
                        None if camera_jacobian is None else command, image_error, gradient)


@njit(cache=True)
def adaptive_gain(x, gain, gain_at_zero, slope):
    """The gain for ``x``, the infinity norm of ``pinv(L_hat) e``: ``gain``, or adaptive when
    ``gain_at_zero`` > 0 (`IbvsSettings`)."""
    if gain_at_zero <= 0:
        return gain
    span = gain_at_zero - gain
    return span * math.exp(-slope / span * x) + gain


@njit(cache=True)
def servo_command(direction, sigma, rank, camera_jacobian, parameters):
    """From the task's solution ``direction`` = pinv(L_hat [J_c]) e, its singular values and
    rank: the command -gain direction and the twist (through J_c, or `NO_JACOBIAN`), both
    scaled within the speed limits (``parameters`` = `IbvsLaw.servo_parameters`), and the
    smallest singular value, the rank and whether it is full among the (at most 6) that
    count: L_hat has 6 columns, so a task through a redundant arm's J_c has rank <= 6."""
    full_rank = min(sigma.shape[0], 6)
    gain = adaptive_gain(np.abs(direction).max(), parameters[0], parameters[1], parameters[2])
    command = -gain * direction
    twist = command
    if camera_jacobian.shape[0] > 0:
        twist = np.ascontiguousarray(camera_jacobian) @ command
    if parameters[3] > 0 or parameters[4] > 0:
        scale = scale_within(twist, parameters[3], parameters[4])
        if scale < 1.0:
            twist, command = twist * scale, command * scale
    return command, twist, sigma[full_rank - 1], min(rank, full_rank), rank >= full_rank


def pseudo_inverse_solve(A: np.ndarray, b: np.ndarray, rank_threshold: float,
                         damping: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """``pinv(A) b`` through the SVD, and A's singular values and rank (those above
    ``rank_threshold`` times the largest). Singular values below the threshold are dropped; with
    ``damping > 0`` it is damped least squares instead, ``sigma / (sigma^2 + damping^2)``."""
    return _pseudo_inverse_solve(np.ascontiguousarray(A, dtype=float),
                                 np.ascontiguousarray(b, dtype=float), float(rank_threshold),
                                 float(damping))


@njit(cache=True)
def _pseudo_inverse_solve(A, b, rank_threshold, damping):
    U, sigma, Vt = thin_svd(A)
    return (svd_solve(U, sigma, Vt, b, rank_threshold, damping), sigma,
            numerical_rank(sigma, rank_threshold))


@njit(cache=True)
def solve_task(task, e, camera_jacobian, rank_threshold, damping, servo_parameters):
    """One compiled call for the step of any task with matrix ``task`` (rows x 6) and error
    ``e``: `servo_command` on ``pinv(task [J_c]) e`` (`_pseudo_inverse_solve`), and [task^T e;
    |e|], the gradient a large projection needs. ``camera_jacobian`` J_c (6 x nq) for the
    direct form, or `NO_JACOBIAN`."""
    gradient = np.empty(7)
    gradient[:6] = task.T @ e
    gradient[6] = math.sqrt(np.sum(e * e))
    A = np.ascontiguousarray(task)
    if camera_jacobian.shape[0] > 0:
        A = A @ np.ascontiguousarray(camera_jacobian)
    direction, sigma, rank = _pseudo_inverse_solve(A, np.ascontiguousarray(e), rank_threshold,
                                                   damping)
    command, twist, min_singular_value, rank, full_rank = servo_command(
        direction, sigma, rank, camera_jacobian, servo_parameters)
    return command, twist, min_singular_value, rank, full_rank, gradient


@njit(cache=True, error_model="numpy")  # a zero depth gives inf, as numpy does, not an error
def _point_task(s, Z, visible, L_desired, interaction, depth_c):
    """(L_hat (2N, 6) of the interaction estimate with code ``interaction``, whether the depths
    it reads are > 0 and finite where ``visible``)."""
    valid = True
    if interaction == CURRENT or interaction == MEAN:
        for i in range(Z.shape[0]):
            if visible[i] and not (Z[i] > 0 and math.isfinite(Z[i])):
                valid = False
    if interaction == DESIRED:
        return L_desired, valid
    if interaction == CONSTANT_DEPTH:
        return _interaction_matrix(s, np.full(Z.shape[0], depth_c)), valid
    L = _interaction_matrix(s, Z)
    if interaction == MEAN:
        L = 0.5 * (L + L_desired)
    return L, valid


@njit(cache=True)
def scale_within(twist, max_linear, max_angular):
    """The fraction (0 to 1) of ``twist`` whose linear and angular parts have norms within
    ``max_linear`` and ``max_angular`` (0 = no limit): scaling it as a whole keeps its
    direction. One rule for the speed limits (of a twist) and the acceleration limits (of its
    change between samples)."""
    scale = 1.0
    for start, limit in ((0, max_linear), (3, max_angular)):
        if limit > 0:
            norm = math.sqrt(twist[start] ** 2 + twist[start + 1] ** 2 + twist[start + 2] ** 2)
            if norm > limit:
                scale = min(scale, limit / norm)
    return scale


def limit_change(new: np.ndarray, previous: np.ndarray, dt: float, max_linear: float,
                 max_angular: float) -> float:
    """The fraction of the change ``new - previous`` of a twist over ``dt`` seconds that keeps
    it within the accelerations ``max_linear`` and ``max_angular`` (`scale_within`)."""
    return scale_within(new - previous, max_linear * dt, max_angular * dt)


def saturate(twist: np.ndarray, max_linear: float, max_angular: float) -> np.ndarray:
    """Scales the whole twist so that |v| <= max_linear and |w| <= max_angular (0 = no limit),
    keeping its direction."""
    scale = scale_within(twist, max_linear, max_angular)
    return twist * scale if scale < 1.0 else twist
