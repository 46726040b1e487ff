"""Pinhole camera model (pure numpy): intrinsics K, projection, pixel <-> normalized coordinates.

Conventions: the camera frame C has +z along the line of sight, +x right, +y down;
pixel (0, 0) is the centre of the top-left pixel; normalized coordinates are
``[x, y, 1] = K^-1 [u, v, 1]``, so ``x = (u - cx)/fx`` when the skew is zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ibvs.validation import require_finite, require_positive


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of an ideal pinhole camera (no distortion).

    ``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` in pixels. Construction validates every
    field: positive focal lengths and size, principal point inside the image, finite values.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    skew: float = 0.0

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or value <= 0:
                raise ValueError(f"camera.{name} must be a positive integer (got {value})")
        for name in ("fx", "fy"):
            require_positive(f"camera.{name}", getattr(self, name))
        require_finite("camera.skew", self.skew)
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = require_finite(f"camera.{name}", getattr(self, name))
            if not -0.5 <= value <= size - 0.5:
                raise ValueError(
                    f"camera.{name} must lie inside the image, in [-0.5, {size - 0.5}] px "
                    f"(got {value})")

    @staticmethod
    def from_fov(width: int, height: int, fov_y_deg: float) -> PinholeCamera:
        """Square pixels, the given vertical field of view, principal point at the centre."""
        fov = require_finite("camera.fov_y_deg", fov_y_deg)
        if not 0 < fov < 180:
            raise ValueError(f"camera.fov_y_deg must be in (0, 180) degrees (got {fov})")
        f = height / (2.0 * math.tan(math.radians(fov) / 2.0))
        return PinholeCamera(width, height, f, f, width / 2.0 - 0.5, height / 2.0 - 0.5)

    @staticmethod
    def from_camera_info(info) -> PinholeCamera:
        """From Drake's ``CameraInfo`` (read through its accessors; Drake is not imported)."""
        K = np.asarray(info.intrinsic_matrix())
        return PinholeCamera(info.width(), info.height(), info.focal_x(), info.focal_y(),
                             info.center_x(), info.center_y(), float(K[0, 1]))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def K_inv(self) -> np.ndarray:
        return np.array([
            [1.0 / self.fx, -self.skew / (self.fx * self.fy),
             (self.skew * self.cy - self.cx * self.fy) / (self.fx * self.fy)],
            [0.0, 1.0 / self.fy, -self.cy / self.fy],
            [0.0, 0.0, 1.0]])

    def normalized_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Normalized coordinates (N, 2) -> pixel coordinates (N, 2)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        u = self.fx * xy[:, 0] + self.skew * xy[:, 1] + self.cx
        v = self.fy * xy[:, 1] + self.cy
        return np.column_stack([u, v])

    def pixel_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) -> normalized coordinates (N, 2), through K^-1."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        y = (uv[:, 1] - self.cy) / self.fy
        x = (uv[:, 0] - self.cx - self.skew * y) / self.fx
        return np.column_stack([x, y])

    def project_normalized(self, p_CP: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) -> normalized image points (N, 2).

        Raises a ValueError if a point is not in front of the camera (Z <= 0).
        """
        p_CP = np.asarray(p_CP, dtype=float).reshape(-1, 3)
        Z = p_CP[:, 2]
        if np.any(~(Z > 0)):
            i = int(np.flatnonzero(~(Z > 0))[0])
            raise ValueError(f"point {i} has depth Z = {Z[i]} <= 0: it is behind the camera")
        return p_CP[:, :2] / Z[:, None]

    def project(self, p_CP: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) -> pixel coordinates (N, 2)."""
        return self.normalized_to_pixel(self.project_normalized(p_CP))

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """Boolean mask (N,) of pixel points that fall on the image (pixel centres at integers)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return ((uv[:, 0] >= -0.5) & (uv[:, 0] <= self.width - 0.5)
                & (uv[:, 1] >= -0.5) & (uv[:, 1] <= self.height - 0.5))

    def observe(self, p_CP: np.ndarray, bounded_image: bool = True
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What an ideal camera measures of camera-frame points ``p_CP`` (N, 3): the normalized
        features s (2N,; (0, 0) for a point with Z <= 0), the depths Z (N,) and the visible
        mask (N,): in front of the camera and, when ``bounded_image``, inside the image."""
        Z = p_CP[:, 2]
        in_front = Z > 0
        xy = p_CP[:, :2] / np.where(in_front, Z, 1.0)[:, None]
        xy[~in_front] = 0.0
        visible = in_front
        if bounded_image:
            visible = in_front & self.in_image(self.normalized_to_pixel(xy))
        return xy.reshape(-1), Z.copy(), visible
