"""Depth of image points from their motion and the camera's: what a monocular camera has
instead of a depth image. Pure numpy.

A static point seen at normalized ``m = (x, y, 1)`` with inverse depth ``chi = 1/Z`` moves in
the image as ``sdot = Omega(s, v) chi + f(s, w)`` with ``Omega = (-v_x + x v_z, -v_y + y v_z)``
(the translational columns of eq. 7.9 times Z), and ``chidot = v_z chi^2 + (y w_x - x w_y) chi``.
Only the translation tells the depth, through ``Omega``: a pure rotation or a standstill carries
no depth information, and each method then carries its estimate along with the known motion
(``holding``).

- ``least_squares``: two frames, as Corke's ``IBVS(depthest=True)``, but exact for the motion
  over the period: with ``(R, p) = X_C0C1`` the camera's displacement between the frames, the
  point satisfies ``Z0 R^T m0 - Z1 m1 = R^T p``, solved for (Z0, Z1) in least squares.
- ``observer``: the nonlinear observer of De Luca, Oriolo & Robuffo Giordano, "Feature depth
  observation for image-based visual servoing: theory and experiments", IJRR 27(10), 2008:
  ``shatdot = Omega chihat + f + k (s - shat)``,
  ``chihatdot = v_z chihat^2 + (y w_x - x w_y) chihat + g Omega^T (s - shat)``. The gain
  ``g = (k^2/4) / (|Omega|^2 + eps^2)`` is normalized, which places both poles of the error
  along ``Omega`` at ``-k/2`` whatever the speed, and k is raised, point by point, to four
  times the rate of the estimate's own dynamics ``|2 v_z chihat + y w_x - x w_y|``: a far
  approach with a depth guessed too small would otherwise drive chihat up (the Riccati term)
  faster than the correction pulls it back. It is integrated between frames (RK4, the
  measured s interpolated linearly).

A point's estimate is held while it is not seen, and a point reacquired restarts from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ibvs.rigid_motion import exp_body_twist
from ibvs.validation import require_choice, require_positive

DEPTH_ESTIMATORS = ("least_squares", "observer")
# A frame's status: `estimating` (some point's parallax gave depth information) or `holding`
# (none did: every estimate was carried along with the motion).
DEPTH_STATUSES = ("estimating", "holding")
# The state per point: previous features, seen at the previous frame, inverse depth, and the
# observer's feature estimate.
STATE_COLUMNS = 6
_PREV_X, _PREV_Y, _SEEN, _INV_Z, _HAT_X, _HAT_Y = range(STATE_COLUMNS)
# RK4 steps of the observer per frame at most (k h <= 0.5 below it): a bound on the work a
# frame costs whatever the speed.
MAX_OBSERVER_STEPS = 200


@dataclass(frozen=True)
class DepthEstimation:
    """One depth estimator for ``num_points`` points seen every ``period`` seconds, starting at
    ``initial_depth`` (m). A point whose translational image motion over a period is below
    ``min_parallax`` (normalized units) gets no depth information from that frame.
    ``observer_gain`` is the observer's k (1/s)."""

    method: str
    num_points: int
    period: float
    initial_depth: float
    min_parallax: float
    observer_gain: float

    def __post_init__(self):
        require_choice("method", self.method, DEPTH_ESTIMATORS)
        require_positive("period", self.period)
        require_positive("initial_depth", self.initial_depth)
        require_positive("min_parallax", self.min_parallax)
        require_positive("observer_gain", self.observer_gain)

    def initial_state(self) -> np.ndarray:
        """The state before any frame (flat, ``STATE_COLUMNS`` per point)."""
        state = np.zeros((self.num_points, STATE_COLUMNS))
        state[:, _INV_Z] = 1.0 / self.initial_depth
        return state.reshape(-1)

    @staticmethod
    def depths(state: np.ndarray) -> np.ndarray:
        """The estimated depth of each point (m)."""
        return 1.0 / state.reshape(-1, STATE_COLUMNS)[:, _INV_Z]

    def update(self, state: np.ndarray, s: np.ndarray, visible: np.ndarray,
               twist: np.ndarray) -> tuple[np.ndarray, str]:
        """The state after a frame with features ``s`` (2N) seen where ``visible`` (N), the
        camera having moved with the body twist ``twist`` ([v; w], held) since the last frame.
        Returns (new state, frame status). Never raises and never divides by zero."""
        state = state.reshape(-1, STATE_COLUMNS).copy()
        s = np.asarray(s, dtype=float).reshape(-1, 2)
        visible = (np.asarray(visible) > 0.5) & np.all(np.isfinite(s), axis=1)
        twist = np.asarray(twist, dtype=float)
        if not np.all(np.isfinite(twist)):
            twist = np.zeros(6)
        tracked = visible & (state[:, _SEEN] > 0.5)
        informed = np.zeros(len(state), dtype=bool)
        if np.any(tracked):
            previous = state[tracked, _PREV_X:_PREV_Y + 1]
            if self.method == "least_squares":
                state[tracked, _INV_Z], informed[tracked] = self._two_frame_inverse_depths(
                    previous, s[tracked], state[tracked, _INV_Z], twist)
            else:
                # The image motion the translation causes, at the depth estimated so far.
                parallax = (np.linalg.norm(omega(previous, twist[:3]), axis=1)
                            * state[tracked, _INV_Z] * self.period)
                informed[tracked] = parallax >= self.min_parallax
                state[tracked] = self._observe(state[tracked], s[tracked], twist)
        fresh = visible & ~tracked  # first seen, or reacquired: restart from the estimate held
        state[fresh, _HAT_X:_HAT_Y + 1] = s[fresh]
        state[visible, _PREV_X:_PREV_Y + 1] = s[visible]
        state[:, _SEEN] = visible
        return state.reshape(-1), DEPTH_STATUSES[0 if np.any(informed) else 1]

    def _two_frame_inverse_depths(self, m0: np.ndarray, m1: np.ndarray, inverse_depths,
                                  twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(1/Z1, informed): 1/Z1 from Z0 R^T m0 - Z1 m1 = R^T p where the frame is
        informative (the two bearings, the rotation taken out, are at least ``min_parallax``
        apart: the parallax measured, whatever the estimate), elsewhere the previous estimate
        carried along with the motion."""
        R, p = exp_body_twist(twist, self.period)
        a = np.column_stack([m0, np.ones(len(m0))]) @ R  # rows: (R^T m0)^T
        b = R.T @ p
        m = np.column_stack([m1, np.ones(len(m1))])
        carried = np.asarray(1.0 / inverse_depths)[:, None] * a - b  # P1 = R^T (Z0 m0 - p)
        inverse = 1.0 / carried[:, 2]
        aa, am, mm = np.sum(a * a, 1), np.sum(a * m, 1), np.sum(m * m, 1)
        ab, mb = a @ b, m @ b
        determinant = aa * mm - am * am  # |a x m|^2
        informed = (determinant >= self.min_parallax ** 2 * aa * mm) & (b @ b > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            Z1 = (aa * -mb + am * ab) / determinant  # Cramer on the 2 x 2 normal equations
        good = informed & np.isfinite(Z1) & (Z1 > 0)
        inverse[good] = 1.0 / Z1[good]
        return np.where(np.isfinite(inverse) & (inverse > 0), inverse, inverse_depths), good

    def _observe(self, rows: np.ndarray, s1: np.ndarray, twist: np.ndarray) -> np.ndarray:
        """The observer integrated over one period, s interpolated from the previous frame."""
        s0 = rows[:, _PREV_X:_PREV_Y + 1]
        x = np.column_stack([rows[:, _HAT_X:_HAT_Y + 1], rows[:, _INV_Z]])
        v, w = twist[:3], twist[3:]
        own_rate = np.abs(2 * v[2] * x[:, 2] + s0[:, 1] * w[0] - s0[:, 0] * w[1])
        k = np.maximum(self.observer_gain, 4 * own_rate)
        steps = min(MAX_OBSERVER_STEPS, max(1, math.ceil(k.max() * self.period / 0.5)))
        h = self.period / steps
        eps2 = (self.min_parallax / self.period) ** 2

        def rate(tau, x):
            s = s0 + (s1 - s0) * (tau / self.period)
            return observer_rate(s, x, twist, k, eps2)

        for i in range(steps):
            tau = i * h
            k1 = rate(tau, x)
            k2 = rate(tau + h / 2, x + h / 2 * k1)
            k3 = rate(tau + h / 2, x + h / 2 * k2)
            k4 = rate(tau + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out = rows.copy()
        valid = np.all(np.isfinite(x), axis=1) & (x[:, 2] > 0)
        out[valid, _HAT_X:_HAT_Y + 1] = x[valid, :2]
        out[valid, _INV_Z] = x[valid, 2]
        return out


def omega(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Omega(s, v) (N, 2): the image velocity of each point per unit inverse depth."""
    x, y = s[:, 0], s[:, 1]
    return np.column_stack([-v[0] + x * v[2], -v[1] + y * v[2]])


def observer_rate(s: np.ndarray, x_hat: np.ndarray, twist: np.ndarray, gain: np.ndarray,
                  eps2: float) -> np.ndarray:
    """d/dt of the observer's state (N, 3) = (shat, chihat) given the measured features s and
    each point's gain k (N,)."""
    v, w = twist[:3], twist[3:]
    x, y = s[:, 0], s[:, 1]
    chi = x_hat[:, 2]
    Om = omega(s, v)
    f = np.column_stack([x * y * w[0] - (1 + x * x) * w[1] + y * w[2],
                         (1 + y * y) * w[0] - x * y * w[1] - x * w[2]])
    e = s - x_hat[:, :2]
    g = 0.25 * gain * gain / (np.sum(Om * Om, axis=1) + eps2)
    s_rate = Om * chi[:, None] + f + gain[:, None] * e
    chi_rate = v[2] * chi * chi + (y * w[0] - x * w[1]) * chi + g * np.sum(Om * e, axis=1)
    return np.column_stack([s_rate, chi_rate])
