"""Many runs of the synthetic free-camera sampled loop at once, compiled and parallel over runs:
the engine of a sweep (``diagrams.sweep``) where its scenarios allow.

Each run is the Drake diagram's loop (``diagrams.scenarios.free_camera`` with the synthetic
camera and ``controller.period > 0``), sample for sample: the exact projection at the camera
pose X_k, the law's step on it (``ibvs.ibvs_law.IbvsLaw.step``: every `interaction`, `svd` with
its rank threshold and `damped`, constant and adaptive gain, speed limits), the run monitor's
rules (``diagrams.run.monitor``) on what it gives, and the exact rigid motion of the held twist
to X_k+1. Like the diagram, sample k is judged when the simulator reaches (k + 1) T, so a run
ends at the first such instant that decides it, and ``max_time`` when none does.

The one difference is numerical: the twist solves the 6 x 6 normal equations by Cholesky,
and the smallest singular value is the square root of their smallest eigenvalue, found by
subspace inverse iteration from the previous sample's and certified to 1e-7
(``ibvs.small_matrices``), where the law takes an SVD of L_hat. They agree to about
``cond(L_hat)^2`` ulps; when L_hat is ill-conditioned (cond above about 1e3), its smallest
singular value is near the rank threshold, or the eigenvalue is not certified, the step takes
the law's own SVD instead (``ibvs.ibvs_law._pseudo_inverse_solve``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import prange

from ibvs.camera import PinholeCamera
from ibvs.jit import njit
from ibvs.ibvs_law import (CONSTANT_DEPTH, DESIRED, INTERACTIONS, MEAN, MIN_POINTS, IbvsLaw,
                           _pseudo_inverse_solve, adaptive_gain, scale_within)
from ibvs.interaction import _interaction_matrix
from ibvs.rigid_motion import camera_pose_error, exp_body_twist_into
from ibvs.run_rules import CONVERGED, GOING_ON, MAX_TIME, RUN_STATUSES, judge
from ibvs.small_matrices import (CERTIFIED_RELATIVE, cholesky_into, smallest_eigenvalue_into,
                                 solve_factored_into, starting_subspace)

# The Cholesky path's condition: lambda_min > FAST_PATH_CONDITION * trace of L^T L.
FAST_PATH_CONDITION = 1e-6
EIGEN_ITERATIONS = 8  # inverse iterations for lambda_min before the step takes the SVD

PARAMETERS = np.dtype([(name, np.float64) for name in (
    "fx", "fy", "cx", "cy", "skew", "width", "height", "bounded_image",
    "interaction", "damping", "rank_threshold", "depth_c", "gain", "gain_at_zero",
    "gain_slope_at_zero", "max_linear_speed", "max_angular_speed",
    "period", "max_time", "tolerance", "tolerance_px", "lost_grace_time", "depth_limit",
    "stall_time", "stall_tolerance")])


@dataclass(frozen=True)
class BatchRun:
    """One run of the synthetic free-camera sampled loop: the law (its settings and desired
    image), the camera, the world points ``p_WP`` (N, 3), the initial pose (R_WC0, p_WC0), and
    the rules that end the run, as the scenario gives them."""

    law: IbvsLaw
    camera: PinholeCamera
    bounded_image: bool
    p_WP: np.ndarray
    R_WC0: np.ndarray
    p_WC0: np.ndarray
    period: float
    max_time: float
    tolerance: float
    tolerance_px: float
    lost_grace_time: float
    depth_limit: float
    stall_time: float
    stall_tolerance: float
    p_CP_desired: np.ndarray | None = None  # the target in the camera at the desired pose

    def parameters(self) -> tuple:
        """The run's scalars, in the order of PARAMETERS."""
        c, st = self.camera, self.law.settings
        return (c.fx, c.fy, c.cx, c.cy, c.skew, c.width, c.height, float(self.bounded_image),
                INTERACTIONS.index(st.interaction),
                st.damping if st.pseudo_inverse == "damped" else 0.0, st.rank_threshold,
                self.law.depth_c, st.gain, st.gain_at_zero, st.gain_slope_at_zero,
                st.max_linear_speed, st.max_angular_speed, self.period, self.max_time,
                self.tolerance, self.tolerance_px, self.lost_grace_time, self.depth_limit,
                self.stall_time, self.stall_tolerance)


def simulate_batch(runs: list[BatchRun], threads: int | None = None) -> dict[str, np.ndarray]:
    """Runs every run to its end; returns one array per metric, one entry per run, in order:
    ``status`` (str), ``iterations`` (-1 unless converged), ``samples`` (law steps taken),
    ``sim_time_s``, ``max_depth``, ``min_singular_value``, ``final_error_norm`` and
    ``final_error_px`` (NaN where the diagram's metric is None), ``final_visible_points``,
    ``final_position_error_m`` and ``final_rotation_error_deg`` (NaN without
    ``p_CP_desired``).
    ``threads``: numba threads for the runs (default: numba's, the cores)."""
    count = len(runs)
    out = {"status": np.full(count, MAX_TIME, dtype=np.int64),
           "iterations": np.full(count, -1, dtype=np.int64),
           "samples": np.zeros(count, dtype=np.int64),
           "final_visible_points": np.zeros(count, dtype=np.int64),
           **{name: np.full(count, np.nan) for name in (
               "sim_time_s", "max_depth", "min_singular_value", "final_error_norm",
               "final_error_px", "final_position_error_m", "final_rotation_error_deg")},
           "R_WC_final": np.zeros((count, 3, 3)), "p_WC_final": np.zeros((count, 3))}
    by_size = {}
    for index, run in enumerate(runs):
        by_size.setdefault(len(run.p_WP), []).append(index)
    # numba read its thread settings (NUMBA_NUM_THREADS) when it was imported, which may have
    # been before this process's environment was set (a Dask worker's `env` is applied after the
    # worker has started and imported its modules). Read them again before the thread pool
    # starts, or the first compile reads them and refuses to change a pool already started.
    numba.config.reload_config()
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        for indices in by_size.values():
            group = [runs[i] for i in indices]
            results = _simulate(
                np.array([run.p_WP for run in group], dtype=float),
                np.array([run.law.s_desired for run in group]),
                np.array([run.law.Z_desired for run in group]),
                np.array([run.R_WC0 for run in group], dtype=float),
                np.array([run.p_WC0 for run in group], dtype=float),
                np.array([run.parameters() for run in group], dtype=PARAMETERS))
            for name, values in zip(RESULTS, results):
                out[name][indices] = values
    finally:
        numba.set_num_threads(previous)
    out["status"] = np.array(RUN_STATUSES, dtype=object)[out["status"]]
    R_final, p_final = out.pop("R_WC_final"), out.pop("p_WC_final")
    for index, run in enumerate(runs):
        p_CP = (run.p_WP - p_final[index]) @ R_final[index]
        if run.p_CP_desired is not None and np.all(np.isfinite(p_CP)):
            out["final_position_error_m"][index], out["final_rotation_error_deg"][index] = \
                camera_pose_error(run.p_CP_desired, p_CP)
    return out


RESULTS = ("status", "iterations", "samples", "sim_time_s", "max_depth", "min_singular_value",
           "final_error_norm", "final_error_px", "final_visible_points", "R_WC_final",
           "p_WC_final")


@njit(cache=True, parallel=True)
def _simulate(p_WP, s_desired, Z_desired, R_WC0, p_WC0, parameters):
    count = p_WP.shape[0]
    status = np.empty(count, dtype=np.int64)
    iterations = np.empty(count, dtype=np.int64)
    samples = np.empty(count, dtype=np.int64)
    visible_points = np.empty(count, dtype=np.int64)
    values = np.empty((5, count))
    R_final, p_final = np.empty((count, 3, 3)), np.empty((count, 3))
    for run in prange(count):
        result = _simulate_run(p_WP[run], s_desired[run], Z_desired[run], R_WC0[run],
                               p_WC0[run], parameters[run], R_final[run], p_final[run])
        status[run], iterations[run], samples[run], visible_points[run] = result[:4]
        values[0, run], values[1, run], values[2, run], values[3, run], values[4, run] = \
            result[4:]
    return (status, iterations, samples, values[0], values[1], values[2], values[3], values[4],
            visible_points, R_final, p_final)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _simulate_run(p_WP, s_desired, Z_desired, R_WC0, p_WC0, prm, R_final, p_final):
    """One run from X_WC0; leaves in ``R_final``, ``p_final`` the pose X_WC of the last
    sample judged (the diagram's last record)."""
    n = p_WP.shape[0]
    T = prm.period
    interaction = int(prm.interaction)
    L_desired = _interaction_matrix(s_desired, Z_desired)
    R, p = R_WC0.copy(), p_WC0.copy()
    R_final[:, :], p_final[:] = R_WC0, p_WC0
    s, Z, visible = np.empty(2 * n), np.empty(n), np.empty(n, dtype=np.bool_)
    error = np.empty(2 * n)
    A, b = np.empty((2 * n, 6)), np.empty(2 * n)
    G, c, factor = np.empty((6, 6)), np.empty(6), np.empty((6, 6))
    subspace, scratch = starting_subspace(6), np.empty((2, 6))  # lambda_min's, warm start
    pivots_l, pivots_d, inverse_diagonal = np.empty((6, 6)), np.empty(6), np.empty(6)
    direction, twist = np.empty(6), np.zeros(6)
    R_step, p_step, R_new = np.empty((3, 3)), np.empty(3), np.empty((3, 3))
    max_depth, min_sigma = -np.inf, np.inf
    final_norm, final_px, final_seen = np.nan, np.nan, 0
    rules = np.full(3, np.nan)  # ibvs.run_rules.RULE_STATE
    status, iterations, sim_time = MAX_TIME, -1, prm.max_time
    k = 0
    while True:
        t_monitor = (k + 1) * T
        if t_monitor > prm.max_time:  # sample k is never judged
            break
        # The exact projection at X_k (ibvs.camera._observe).
        finite, top_depth, seen = True, -np.inf, 0
        for i in range(n):
            dx, dy, dz = p_WP[i, 0] - p[0], p_WP[i, 1] - p[1], p_WP[i, 2] - p[2]
            X = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
            Y = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
            depth = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
            finite = finite and math.isfinite(X) and math.isfinite(Y) and math.isfinite(depth)
            top_depth = max(top_depth, depth)
            Z[i] = depth
            x, y, inside = 0.0, 0.0, False
            if depth > 0:
                max_depth = max(max_depth, depth)
                x, y = X / depth, Y / depth
                u, v = prm.fx * x + prm.skew * y + prm.cx, prm.fy * y + prm.cy
                inside = (-0.5 <= u <= prm.width - 0.5 and -0.5 <= v <= prm.height - 0.5)
                inside = inside or prm.bounded_image == 0.0
            s[2 * i], s[2 * i + 1], visible[i] = x, y, inside
            seen += inside
            error[2 * i] = x - s_desired[2 * i] if inside else 0.0
            error[2 * i + 1] = y - s_desired[2 * i + 1] if inside else 0.0
        # The law's step (ibvs.ibvs_law.IbvsLaw.step).
        for j in range(6):
            twist[j] = 0.0
        sigma = np.nan
        squared = 0.0
        for j in range(2 * n):
            squared += error[j] * error[j]
        enough = seen >= MIN_POINTS
        if enough and not math.isfinite(squared):  # invalid_depth: the error as nan_to_num's
            for j in range(2 * n):
                if error[j] != error[j]:
                    error[j] = 0.0
                elif not math.isfinite(error[j]):
                    error[j] = 1.7976931348623157e308 if error[j] > 0 else -1.7976931348623157e308
        elif enough:
            rows = 0
            for i in range(n):
                if not visible[i]:
                    continue
                x, y = s[2 * i], s[2 * i + 1]
                inv_Z = 1.0 / (prm.depth_c if interaction == CONSTANT_DEPTH else Z[i])
                for r in range(2):
                    if interaction == DESIRED:
                        for j in range(6):
                            A[rows + r, j] = L_desired[2 * i + r, j]
                    elif r == 0:
                        A[rows, 0], A[rows, 1], A[rows, 2] = -inv_Z, 0.0, x * inv_Z
                        A[rows, 3], A[rows, 4], A[rows, 5] = x * y, -1.0 - x * x, y
                    else:
                        A[rows + 1, 0], A[rows + 1, 1] = 0.0, -inv_Z
                        A[rows + 1, 2], A[rows + 1, 3] = y * inv_Z, 1.0 + y * y
                        A[rows + 1, 4], A[rows + 1, 5] = -x * y, -x
                    if interaction == MEAN:
                        for j in range(6):
                            A[rows + r, j] = 0.5 * (A[rows + r, j] + L_desired[2 * i + r, j])
                    b[rows + r] = error[2 * i + r]
                rows += 2
            for r in range(6):
                c[r] = 0.0
                for q in range(rows):
                    c[r] += A[q, r] * b[q]
                for j in range(r + 1):
                    value = 0.0
                    for q in range(rows):
                        value += A[q, r] * A[q, j]
                    G[r, j], G[j, r], factor[r, j] = value, value, value
            # The Cholesky path where L_hat is well conditioned and its rank is not in doubt:
            # lambda_min of G certified, against trace(G) >= lambda_max.
            trace = G[0, 0] + G[1, 1] + G[2, 2] + G[3, 3] + G[4, 4] + G[5, 5]
            low = -1.0
            if cholesky_into(factor, 6, inverse_diagonal):
                low = smallest_eigenvalue_into(G, factor, inverse_diagonal, 6, subspace,
                                               scratch, pivots_l, pivots_d, EIGEN_ITERATIONS)
            bound = low * (1.0 - CERTIFIED_RELATIVE)
            damping2 = prm.damping * prm.damping
            fast = bound > FAST_PATH_CONDITION * trace
            if damping2 == 0:
                fast = fast and bound > 1.000001 * prm.rank_threshold ** 2 * trace
            if fast:
                sigma = math.sqrt(low)
                if damping2 > 0:
                    for r in range(6):
                        for j in range(r + 1):
                            factor[r, j] = G[r, j] + (damping2 if r == j else 0.0)
                    fast = cholesky_into(factor, 6, inverse_diagonal)
            if fast:
                solve_factored_into(factor, inverse_diagonal, 6, c, direction)
            if not fast:
                solved, sigmas, _ = _pseudo_inverse_solve(A[:rows].copy(), b[:rows].copy(),
                                                          prm.rank_threshold, prm.damping)
                direction[:] = solved
                sigma = sigmas[5]
            largest = 0.0
            for j in range(6):
                largest = max(largest, abs(direction[j]))
            gain = adaptive_gain(largest, prm.gain, prm.gain_at_zero, prm.gain_slope_at_zero)
            for j in range(6):
                twist[j] = -gain * direction[j]
            scale = scale_within(twist, prm.max_linear_speed, prm.max_angular_speed)
            if scale < 1.0:
                for j in range(6):
                    twist[j] *= scale
            if sigma == sigma:
                min_sigma = min(min_sigma, sigma)
        # The error norms and the convergence test (ibvs.convergence.ConvergenceTest).
        error_norm, px = 0.0, 0.0
        for i in range(n):
            ex, ey = error[2 * i], error[2 * i + 1]
            error_norm += ex * ex + ey * ey
            eu, ev = prm.fx * ex + prm.skew * ey, prm.fy * ey
            px += eu * eu + ev * ev
        error_norm, px = math.sqrt(error_norm), math.sqrt(px)
        converged = seen == n and (px < prm.tolerance_px if prm.tolerance_px > 0
                                   else error_norm < prm.tolerance)
        final_norm, final_px, final_seen = error_norm, px, seen
        R_final[:, :], p_final[:] = R, p
        # The run-ending rules (ibvs.run_rules), at the instant the monitor judges sample k.
        t = t_monitor - T
        twist_finite = True
        for j in range(6):
            twist_finite = twist_finite and math.isfinite(twist[j])
        ended = judge(rules, t, not (finite and twist_finite) or top_depth > prm.depth_limit,
                      enough, converged, error_norm, prm.lost_grace_time, prm.stall_time,
                      prm.stall_tolerance)
        if ended != GOING_ON:
            status, sim_time = ended, t_monitor
            if ended == CONVERGED:
                iterations = int(round(t / T))
            k += 1
            break
        # The kinematic camera's exact motion to X_k+1 (dt as the diagram's clock gives it).
        exp_body_twist_into(twist, t_monitor - k * T, R_step, p_step)
        for i in range(3):
            p[i] += R[i, 0] * p_step[0] + R[i, 1] * p_step[1] + R[i, 2] * p_step[2]
            for j in range(3):
                R_new[i, j] = (R[i, 0] * R_step[0, j] + R[i, 1] * R_step[1, j]
                               + R[i, 2] * R_step[2, j])
        R[:, :] = R_new
        k += 1
    if final_seen < MIN_POINTS:
        final_norm, final_px = np.nan, np.nan
    return (status, iterations, k, final_seen, sim_time,
            max_depth if max_depth > -np.inf else np.nan,
            min_sigma if min_sigma < np.inf else np.nan, final_norm, final_px)

