"""Rigid-motion helpers: the one place where twist conventions are converted, and the exact
integration of a constant body twist.

The textbook's camera twist is ``[v; w]`` (linear first); Drake's spatial velocity is ``[w; v]``
(angular first). Both are expressed in the camera frame C here.
"""

from __future__ import annotations

import math

import numpy as np
from ibvs.jit import njit


SWAPPED_HALVES = np.array([3, 4, 5, 0, 1, 2])


def textbook_rows_from_drake(J: np.ndarray) -> np.ndarray:
    """Reorders the six rows of a Jacobian (or the entries of a twist) from Drake's ``[w; v]``
    to the textbook's ``[v; w]``; the same swap goes back."""
    return J[SWAPPED_HALVES]


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@njit(cache=True)
def exp_body_twist(twist_C: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion X_C0C1 = exp(dt [v; w]^) produced by holding the body twist ``[v; w]``
    (in the moving frame C) for ``dt`` seconds. Returns (R_C0C1, p_C0C1), exact."""
    R, p = np.empty((3, 3)), np.empty(3)
    exp_body_twist_into(twist_C, dt, R, p)
    return R, p


@njit(cache=True, error_model="numpy")  # theta > 0 where it divides: no checks needed
def exp_body_twist_into(twist_C, dt, R, p):
    """``exp_body_twist`` into the caller's arrays ``R`` (3 x 3) and ``p`` (3,), for loops
    that allocate nothing.

    ``R = I + a W + b W^2`` and ``p = (I + b W + c W^2) v dt`` with ``W = [w dt]x`` (Rodrigues),
    compiled because it runs at every controller sample."""
    vx, vy, vz = twist_C[0] * dt, twist_C[1] * dt, twist_C[2] * dt
    wx, wy, wz = twist_C[3] * dt, twist_C[4] * dt, twist_C[5] * dt
    theta2 = wx * wx + wy * wy + wz * wz
    if theta2 < 1e-12:
        # Taylor series, accurate to O(theta^4) relative error.
        a, b, c = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = math.sqrt(theta2)
        sin, cos = math.sin(theta), math.cos(theta)
        a, b, c = sin / theta, (1.0 - cos) / theta2, (theta - sin) / (theta2 * theta)
    # W^2 = w w^T dt^2 - theta^2 I, so W^2 v = w (w . v) - theta^2 v, and W v = w x v.
    xx, yy, zz, xy, xz, yz = wx * wx, wy * wy, wz * wz, wx * wy, wx * wz, wy * wz
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - b * (yy + zz), b * xy - a * wz, b * xz + a * wy
    R[1, 0], R[1, 1], R[1, 2] = b * xy + a * wz, 1.0 - b * (xx + zz), b * yz - a * wx
    R[2, 0], R[2, 1], R[2, 2] = b * xz - a * wy, b * yz + a * wx, 1.0 - b * (xx + yy)
    wv = wx * vx + wy * vy + wz * vz
    p[0] = vx + b * (wy * vz - wz * vy) + c * (wx * wv - theta2 * vx)
    p[1] = vy + b * (wz * vx - wx * vz) + c * (wy * wv - theta2 * vy)
    p[2] = vz + b * (wx * vy - wy * vx) + c * (wz * wv - theta2 * vz)


@njit(cache=True)
def advance_pose(R_WC: np.ndarray, p_WC: np.ndarray, twist_C: np.ndarray, dt: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """X_WC exp(dt [v; w]^): the pose (R_WC, p_WC) after holding the body twist for ``dt``."""
    R_step, p_step = exp_body_twist(twist_C, dt)
    return R_WC @ R_step, p_WC + R_WC @ p_step


def theta_u(R: np.ndarray) -> np.ndarray:
    """The angle-axis vector theta u of a rotation matrix (theta in [0, pi])."""
    cos = 0.5 * (np.trace(R) - 1.0)
    vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin = float(np.linalg.norm(vee))
    theta = math.atan2(sin, cos)
    if sin > 1e-6 or cos > 0:  # away from theta = pi, vee = sin(theta) u
        return vee * (theta / sin if sin > 1e-12 else 1.0)
    # Near pi: u from the symmetric part, R + I = 2 u u^T (1 - cos) + ... ; its sign from vee.
    M = 0.5 * (R + np.eye(3))
    u = M[:, int(np.argmax(np.diag(M)))]
    u = u / np.linalg.norm(u)
    if vee @ u < 0:
        u = -u
    return theta * u


def log_body_twist(R: np.ndarray, p: np.ndarray, dt: float) -> np.ndarray:
    """The body twist ``[v; w]`` that, held for ``dt`` seconds, produces the rigid motion
    X_C0C1 = (R, p): the inverse of `exp_body_twist`."""
    w = theta_u(R)
    theta = float(np.linalg.norm(w))
    theta2 = theta * theta
    if theta < 1e-2:  # the W^2 coefficient of V^-1 by its series (it cancels otherwise)
        d = 1.0 / 12.0 + theta2 / 720.0
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
        d = (1.0 - a / (2.0 * b)) / theta2
    W = skew(w)
    v = p - 0.5 * W @ p + d * W @ (W @ p)
    return np.concatenate([v, w]) / dt


def camera_pose_error(p_CP_desired: np.ndarray, p_CP: np.ndarray) -> tuple[float, float]:
    """How far the camera is from its desired pose, given the target's points (N, 3), N >= 3
    not collinear, in its frame at the desired pose and now: (the distance between the two
    camera centres in m, the angle of the rotation between them in degrees). The motion is
    the least-squares rigid fit p_CP = R p_CP_desired + t (Kabsch), so that it is exact for
    a rigid target and the same for every engine."""
    centroid_d, centroid = p_CP_desired.mean(axis=0), p_CP.mean(axis=0)
    U, _, Vt = np.linalg.svd((p_CP - centroid).T @ (p_CP_desired - centroid_d))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    t = centroid - R @ centroid_d
    angle = float(np.linalg.norm(theta_u(R)))
    return float(np.linalg.norm(R.T @ t)), math.degrees(angle)
