"""Rigid-motion helpers: the one place where twist conventions are converted, and the exact
integration of a constant body twist.

The textbook's camera twist is ``[v; w]`` (linear first); Drake's spatial velocity is ``[w; v]``
(angular first). Both are expressed in the camera frame C here.
"""

from __future__ import annotations

import math

import numpy as np


def textbook_rows_from_drake(J: np.ndarray) -> np.ndarray:
    """Reorders the six rows of a Jacobian from Drake's ``[w; v]`` to the textbook's ``[v; w]``."""
    return np.vstack([J[3:6], J[0:3]])


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_body_twist(twist_C: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion X_C0C1 = exp(dt [v; w]^) produced by holding the body twist ``[v; w]``
    (in the moving frame C) for ``dt`` seconds. Returns (R_C0C1, p_C0C1), exact.

    ``R = I + a W + b W^2`` and ``p = (I + b W + c W^2) v dt`` with ``W = [w dt]x`` (Rodrigues),
    written with scalar math because this runs at every controller sample.
    """
    vx, vy, vz, wx, wy, wz = (value * dt for value in np.asarray(twist_C, dtype=float).tolist())
    theta2 = wx * wx + wy * wy + wz * wz
    if theta2 < 1e-12:
        # Taylor series, accurate to O(theta^4) relative error.
        a, b, c = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = math.sqrt(theta2)
        sin, cos = math.sin(theta), math.cos(theta)
        a, b, c = sin / theta, (1.0 - cos) / theta2, (theta - sin) / (theta2 * theta)
    W = np.array(((0.0, -wz, wy), (wz, 0.0, -wx), (-wy, wx, 0.0)))
    W2 = W @ W
    v = np.array((vx, vy, vz))
    return IDENTITY + a * W + b * W2, v + (b * W + c * W2) @ v


IDENTITY = np.eye(3)
