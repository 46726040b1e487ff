"""The sampled free-camera IBVS loop as a plain numpy loop: the same law and the same exact rigid
motion as the Drake diagram (diagrams.scenarios.free_camera), for speed and as a cross-check."""

from __future__ import annotations

import numpy as np

from ibvs.ibvs_law import IbvsLaw
from ibvs.rigid_motion import exp_body_twist


def run_sampled_loop(law: IbvsLaw, p_WP: np.ndarray, R_WC: np.ndarray, p_WC: np.ndarray,
                     period: float, num_samples: int):
    """Runs ``num_samples`` controller samples from the camera pose (R_WC, p_WC), holding each
    twist for ``period``. Returns the camera pose after the last sample and the error norm of
    each sample (num_samples,)."""
    p_WP = np.asarray(p_WP, dtype=float)
    R, p = np.array(R_WC, dtype=float), np.array(p_WC, dtype=float)
    error_norms = np.empty(num_samples)
    for k in range(num_samples):
        p_CP = (p_WP - p) @ R  # R^T (p_WP - p_WC), row by row
        step = law.step((p_CP[:, :2] / p_CP[:, 2:3]).reshape(-1), p_CP[:, 2])
        error_norms[k] = np.sqrt(step.error @ step.error)
        R_step, p_step = exp_body_twist(step.twist, period)
        p = p + R @ p_step
        R = R @ R_step
    return R, p, error_norms
