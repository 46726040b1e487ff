"""The textbook's own formulation of the IBVS closed loop (Theorem 7.2, section 7.2.2), pure numpy.

State ``x = (e, u, X)``: image error, image points (normalized, f = 1) and camera coordinates of
the N points, integrated with the classical fixed-step Runge-Kutta method:

    e' = -lambda L_sys L_sys^+ e,   u' = -lambda L_sys L_sys^+ e,   X' = -lambda D_sys L_sys^+ e

with ``L_sys = L(u, Z)`` the current interaction matrix and ``L^+`` its pseudo-inverse.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ibvs.interaction import depth_jacobians, interaction_matrix, stack


class ClosedLoopTrajectory(NamedTuple):
    t: np.ndarray  # (T,)
    e: np.ndarray  # (T, 2N)
    u: np.ndarray  # (T, 2N)
    X: np.ndarray  # (T, N, 3)
    min_singular_value: np.ndarray  # (T,) of L_sys


def initial_conditions(p_CfP: np.ndarray, R_f0: np.ndarray, d_f0_f: np.ndarray):
    """Steps (i) to (iv) of section 7.2.2: from the points in the final camera frame (N, 3), the
    rotation ``R_f^0`` that maps final-frame coordinates to initial-frame coordinates, and the
    offset ``d_{f,0}^f`` of the initial origin from the final one in final-frame coordinates,
    returns ``(e0, u0, X0, u_star)``."""
    p_CfP = np.asarray(p_CfP, dtype=float).reshape(-1, 3)
    R_f0 = np.asarray(R_f0, dtype=float)
    X0 = (R_f0 @ (p_CfP - np.asarray(d_f0_f, dtype=float)).T).T  # eqs. 7.33-7.34
    u0 = (X0[:, :2] / X0[:, 2:3]).reshape(-1)  # eq. 7.35
    u_star = (p_CfP[:, :2] / p_CfP[:, 2:3]).reshape(-1)
    return u0 - u_star, u0, X0, u_star  # eq. 7.36


def closed_loop_rates(e, u, X, gain):
    """(e', u', X') of Theorem 7.2 and the smallest singular value of L_sys."""
    L = interaction_matrix(u, X[:, 2])
    U, sigma, Vt = np.linalg.svd(L, full_matrices=False)
    twist = -gain * (Vt.T @ ((U.T @ e) / sigma))
    u_dot = L @ twist
    return u_dot, u_dot, (stack(depth_jacobians(X)) @ twist).reshape(-1, 3), sigma[-1]


def textbook_closed_loop(p_CfP, R_f0, d_f0_f, gain: float = 1.0, t_final: float = 20.0,
                         dt: float = 1e-3, record_every: int = 10) -> ClosedLoopTrajectory:
    """Integrates Theorem 7.2 from the initial conditions of section 7.2.2 over ``t_final``."""
    e, u, X, _ = initial_conditions(p_CfP, R_f0, d_f0_f)
    steps = int(round(t_final / dt))
    records = ([], [], [], [], [])

    def rates(state):
        de, du, dX, _ = closed_loop_rates(*state, gain)
        return de, du, dX

    for k in range(steps + 1):
        if k % record_every == 0:
            sigma = closed_loop_rates(e, u, X, gain)[3]
            for record, value in zip(records, (k * dt, e, u, X, sigma)):
                record.append(np.copy(value))
        if k == steps:
            break
        state = (e, u, X)
        k1 = rates(state)
        k2 = rates(tuple(s + 0.5 * dt * r for s, r in zip(state, k1)))
        k3 = rates(tuple(s + 0.5 * dt * r for s, r in zip(state, k2)))
        k4 = rates(tuple(s + dt * r for s, r in zip(state, k3)))
        e, u, X = (s + dt / 6.0 * (a + 2 * b + 2 * c + d)
                   for s, a, b, c, d in zip(state, k1, k2, k3, k4))
    return ClosedLoopTrajectory(*(np.asarray(r) for r in records))
