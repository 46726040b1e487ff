"""When an IBVS task has converged: one test for the controller's flag and the run's status."""

from __future__ import annotations

import math

import numpy as np

from ibvs.camera import PinholeCamera


class ConvergenceTest:
    """Every point seen and the error norm below ``tolerance`` (normalized coordinates), or,
    when ``tolerance_px > 0``, the norm of the pixel error vector below ``tolerance_px``."""

    def __init__(self, camera: PinholeCamera, s_desired: np.ndarray, tolerance: float,
                 tolerance_px: float = 0.0):
        self.camera = camera
        self.desired_px = camera.normalized_to_pixel(s_desired)
        self.tolerance, self.tolerance_px = tolerance, tolerance_px
        # Pixels are an affine map of normalized coordinates: u - u* = K[:2, :2] (s - s*).
        self._K2_T = camera.K[:2, :2].T.copy()

    def error_norms(self, error: np.ndarray) -> tuple[float, float]:
        """(|e| in normalized coordinates, |e| of the pixel error vector), both over the same
        points: the rows of ``error = s - s*`` (zero for points not seen)."""
        e_px = error.reshape(-1, 2) @ self._K2_T
        return math.sqrt(error @ error), math.sqrt(float(np.vdot(e_px, e_px)))

    def converged(self, error_norm: float, error_px: float, visible: np.ndarray) -> bool:
        if not visible.all():
            return False
        if self.tolerance_px > 0:
            return error_px < self.tolerance_px
        return error_norm < self.tolerance
