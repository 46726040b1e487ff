"""Rigid-motion helpers: the one place where twist conventions are converted, and the exact
integration of a constant body twist.

The textbook's camera twist is ``[v; w]`` (linear first); Drake's spatial velocity is ``[w; v]``
(angular first). Both are expressed in the camera frame C here.
"""

from __future__ import annotations

import numpy as np


def drake_from_textbook(twist_C: np.ndarray) -> np.ndarray:
    """Textbook twist ``[v; w]`` -> Drake spatial velocity ordering ``[w; v]``."""
    twist_C = np.asarray(twist_C, dtype=float)
    return np.concatenate([twist_C[3:6], twist_C[0:3]])


def textbook_from_drake(V_C: np.ndarray) -> np.ndarray:
    """Drake spatial velocity ``[w; v]`` -> textbook twist ``[v; w]``."""
    V_C = np.asarray(V_C, dtype=float)
    return np.concatenate([V_C[3:6], V_C[0:3]])


def drake_rows_from_textbook(J: np.ndarray) -> np.ndarray:
    """Reorders the six rows of a Jacobian from Drake's ``[w; v]`` to the textbook's ``[v; w]``."""
    return np.vstack([J[3:6], J[0:3]])


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_body_twist(twist_C: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion X_C0C1 = exp(dt [v; w]^) produced by holding the body twist ``[v; w]``
    (in the moving frame C) for ``dt`` seconds. Returns (R_C0C1, p_C0C1), exact."""
    v = np.asarray(twist_C[0:3], dtype=float) * dt
    phi = np.asarray(twist_C[3:6], dtype=float) * dt
    theta2 = float(phi @ phi)
    W = skew(phi)
    W2 = W @ W
    if theta2 < 1e-12:
        # Taylor series, accurate to O(theta^4) relative error.
        a, b, c = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = np.sqrt(theta2)
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta2
        c = (theta - np.sin(theta)) / (theta2 * theta)
    R = np.eye(3) + a * W + b * W2
    V = np.eye(3) + b * W + c * W2
    return R, V @ v
