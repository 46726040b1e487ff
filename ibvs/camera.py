"""Pinhole camera model (pure numpy): intrinsics K, projection, pixel <-> normalized coordinates.

Conventions: the camera frame C has +z along the line of sight, +x right, +y down;
pixel (0, 0) is the centre of the top-left pixel; normalized coordinates are
``[x, y, 1] = K^-1 [u, v, 1]``, so ``x = (u - cx)/fx`` when the skew is zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ibvs.jit import njit

from ibvs.layout import Layout
from ibvs.validation import FieldError, require_at_most, require_finite, require_positive


MAX_FOCAL_PX = 1e6  # a sanity limit on the focal lengths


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
                raise FieldError(name, f"must be a positive integer (got {value})")
        for name in ("fx", "fy"):
            require_positive(name, getattr(self, name))
            require_at_most(name, getattr(self, name), MAX_FOCAL_PX)
        require_finite("skew", self.skew)
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = require_finite(name, getattr(self, name))
            if not -0.5 <= value <= size - 0.5:
                raise FieldError(name, f"must lie inside the image, in [-0.5, {size - 0.5}] px "
                                 f"(got {value})")
        # For the per-sample conversions: K's upper-left 2 x 2, the principal point, and the
        # centre of the bottom-right pixel's far edge.
        object.__setattr__(self, "_K2", np.array([[self.fx, self.skew], [0.0, self.fy]]))
        object.__setattr__(self, "_center", np.array([self.cx, self.cy], dtype=float))
        object.__setattr__(self, "_far_corner",
                           np.array([self.width - 0.5, self.height - 0.5], dtype=float))

    @staticmethod
    def from_fov(width: int, height: int, fov_y_deg: float) -> PinholeCamera:
        """Square pixels, the given vertical field of view, principal point at the centre."""
        fov = require_finite("fov_y_deg", fov_y_deg)
        if not 0 < fov < 180:
            raise FieldError("fov_y_deg", f"must be in (0, 180) degrees (got {fov})")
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
        return xy @ self._K2.T + self._center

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
            raise FieldError(f"p_CP[{i}]", f"has depth Z = {Z[i]} <= 0: it is behind the camera")
        return p_CP[:, :2] / Z[:, None]

    def project(self, p_CP: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) -> pixel coordinates (N, 2)."""
        return self.normalized_to_pixel(self.project_normalized(p_CP))

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """Boolean mask (N,) of pixel points that fall on the image (pixel centres at integers)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return ((uv >= -0.5) & (uv <= self._far_corner)).all(axis=1)

    def observe(self, p_WP: np.ndarray, R_WC: np.ndarray, p_WC: np.ndarray,
                bounded_image: bool = True) -> np.ndarray:
        """What an ideal camera at (R_WC, p_WC) measures of the world points ``p_WP`` (N, 3),
        stacked as ``observation_layout(N)``: the normalized features s (2N; (0, 0) for a point
        with Z <= 0), the depths Z (N), the visible mask (N; 1 in front of the camera and, when
        ``bounded_image``, inside the image) and the points in the camera frame p_CP (3N)."""
        return _observe(np.ascontiguousarray(p_WP, dtype=float),
                        np.ascontiguousarray(R_WC, dtype=float),
                        np.ascontiguousarray(p_WC, dtype=float), self.fx, self.fy, self.cx,
                        self.cy, self.skew, self.width, self.height, bounded_image)


def observation_layout(num_points: int) -> Layout:
    """What `PinholeCamera.observe` stacks, in order."""
    n = num_points
    return Layout(features=2 * n, depths=n, visible=n, p_CP=3 * n)


@njit(cache=True)
def _observe(p_WP, R_WC, p_WC, fx, fy, cx, cy, skew, width, height, bounded_image):
    # Compiled: it runs at every sample of the synthetic camera (and of a sweep's runs). It
    # writes observation_layout(n): features at 0, depths at 2n, visible at 3n, p_CP at 4n.
    n = p_WP.shape[0]
    out = np.zeros(7 * n)
    for i in range(n):
        d = p_WP[i] - p_WC
        X = R_WC[0, 0] * d[0] + R_WC[1, 0] * d[1] + R_WC[2, 0] * d[2]  # R_CW d, row by row
        Y = R_WC[0, 1] * d[0] + R_WC[1, 1] * d[1] + R_WC[2, 1] * d[2]
        Z = R_WC[0, 2] * d[0] + R_WC[1, 2] * d[1] + R_WC[2, 2] * d[2]
        out[4 * n + 3 * i], out[4 * n + 3 * i + 1], out[4 * n + 3 * i + 2] = X, Y, Z
        out[2 * n + i] = Z
        if Z > 0:
            x, y = X / Z, Y / Z
            out[2 * i], out[2 * i + 1] = x, y
            u, v = fx * x + skew * y + cx, fy * y + cy
            inside = -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5
            out[3 * n + i] = 1.0 if inside or not bounded_image else 0.0
    return out
