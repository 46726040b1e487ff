"""When an IBVS task has converged: one test for the controller's flag and the run's status."""

from __future__ import annotations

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

    def error_norms(self, s: np.ndarray, error: np.ndarray) -> tuple[float, float]:
        """(|e| in normalized coordinates, |e| of the pixel error vector)."""
        e_px = self.camera.normalized_to_pixel(s) - self.desired_px
        return float(np.linalg.norm(error)), float(np.linalg.norm(e_px))

    def converged(self, error_norm: float, error_px: float, visible: np.ndarray) -> bool:
        if not np.all(visible):
            return False
        if self.tolerance_px > 0:
            return error_px < self.tolerance_px
        return error_norm < self.tolerance
