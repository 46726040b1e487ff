"""When an IBVS task has converged: one test for the controller's flag and the run's status."""

from __future__ import annotations

import math

import numpy as np

from ibvs.camera import PinholeCamera


class ConvergenceTest:
    """Every point seen and the error norm below ``tolerance`` (normalized coordinates), or,
    when ``tolerance_px > 0``, the norm of the pixel error vector below ``tolerance_px``. With
    ``on_task_error`` (a pose-based law) the norm of the task's own error vector below
    ``tolerance``, as ViSP's ``task.getError()``."""

    def __init__(self, camera: PinholeCamera, s_desired: np.ndarray, tolerance: float,
                 tolerance_px: float = 0.0, on_task_error: bool = False):
        self.camera = camera
        self.desired_px = camera.normalized_to_pixel(s_desired)
        self.tolerance, self.tolerance_px = tolerance, tolerance_px
        self.on_task_error = on_task_error
        # Pixels are an affine map of normalized coordinates: u - u* = K[:2, :2] (s - s*).
        self._K2_T = camera.K[:2, :2].T.copy()

    def error_norms(self, error: np.ndarray, image_error: np.ndarray | None = None
                    ) -> tuple[float, float]:
        """(|e| of the task's error, the norm of the pixel error vector of ``image_error`` =
        s - s*, zero for points not seen; ``error`` itself when the task's error is that; NaN
        when ``image_error`` is empty)."""
        image_error = error if image_error is None else image_error
        if image_error.size == 0:  # a task on no image points (photometric)
            return math.sqrt(error @ error), math.nan
        e_px = image_error.reshape(-1, 2) @ self._K2_T
        return math.sqrt(error @ error), math.sqrt(float(np.vdot(e_px, e_px)))

    def converged(self, error_norm: float, error_px: float, visible: np.ndarray) -> bool:
        if not visible.all():
            return False
        if self.tolerance_px > 0 and not self.on_task_error:
            return error_px < self.tolerance_px
        return error_norm < self.tolerance
