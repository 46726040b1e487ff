"""Interaction matrices of image points (chapter 7, section 7.1.3), pure numpy.

The camera twist is the textbook's ``[v; w]`` (linear first), both expressed in the camera frame C:
``v`` the velocity of C's origin in the world, ``w`` the angular velocity of C in the world.
The target points are fixed in the world.

- ``point_interaction_matrices``: Theorem 7.1, eq. 7.9 (normalized coordinates, f = 1).
- ``focal_interaction_matrices``: Problem 7.10 (image plane coordinates for focal length f).
- ``pixel_interaction_matrices``: pixel coordinates, ``L_px = K[:2, :2] L``.
- ``depth_jacobians``: the matrix D of eq. 7.11, ``Xdot = D(X, Y, Z) [v; w]``.
- ``stack`` turns per-point blocks (N, r, 6) into the system matrix (rN, 6): L_sys, D_sys.
"""

from __future__ import annotations

import numpy as np

from ibvs.camera import PinholeCamera


def interaction_matrix(s: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """The system interaction matrix L_sys (2N, 6) of stacked normalized features
    ``s = [x0, y0, x1, y1, ...]`` (2N,) at depths ``Z`` (N,): eq. 7.9 for each point, stacked
    as eq. 7.16. Filled column by column on the even (x) and odd (y) rows, because this runs
    at every controller sample."""
    s = np.asarray(s, dtype=float).reshape(-1)
    x, y = s[0::2], s[1::2]
    inv_Z = 1.0 / np.asarray(Z, dtype=float).reshape(-1)
    xy = x * y
    L = np.empty((len(s), 6))
    Lx, Ly = L[0::2], L[1::2]
    Lx[:, 0] = -inv_Z
    Lx[:, 1] = 0.0
    Lx[:, 2] = x * inv_Z
    Lx[:, 3] = xy
    Lx[:, 4] = -1.0 - x * x
    Lx[:, 5] = y
    Ly[:, 0] = 0.0
    Ly[:, 1] = -inv_Z
    Ly[:, 2] = y * inv_Z
    Ly[:, 3] = 1.0 + y * y
    Ly[:, 4] = -xy
    Ly[:, 5] = -x
    return L


def point_interaction_matrices(xy: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Per-point interaction matrices (N, 2, 6) of normalized image points ``xy`` (N, 2) at
    depths ``Z`` (N,), eq. 7.9."""
    return interaction_matrix(xy, Z).reshape(-1, 2, 6)


def focal_interaction_matrices(uv: np.ndarray, Z: np.ndarray, f: float) -> np.ndarray:
    """Per-point interaction matrices (N, 2, 6) for image-plane coordinates ``uv = f X/Z``
    (Problem 7.10): ``f`` times eq. 7.9 evaluated at ``uv / f``."""
    return f * point_interaction_matrices(np.asarray(uv, dtype=float) / f, Z)


def pixel_interaction_matrices(uv_px: np.ndarray, Z: np.ndarray,
                               camera: PinholeCamera) -> np.ndarray:
    """Per-point interaction matrices (N, 2, 6) of pixel coordinates: ``K[:2, :2] L``."""
    L = point_interaction_matrices(camera.pixel_to_normalized(uv_px), Z)
    return np.einsum("ij,njk->nik", camera.K[:2, :2], L)


def depth_jacobians(p_CP: np.ndarray) -> np.ndarray:
    """Per-point matrices D (N, 3, 6) of eq. 7.11 for camera-frame points ``p_CP`` (N, 3):
    ``d/dt p_CP = -v - w x p_CP = D [v; w]``."""
    p = np.asarray(p_CP, dtype=float).reshape(-1, 3)
    X, Y, Z = p[:, 0], p[:, 1], p[:, 2]
    D = np.zeros((len(p), 3, 6))
    D[:, 0, 0] = D[:, 1, 1] = D[:, 2, 2] = -1.0
    D[:, 0, 4], D[:, 0, 5] = -Z, Y
    D[:, 1, 3], D[:, 1, 5] = Z, -X
    D[:, 2, 3], D[:, 2, 4] = -Y, X
    return D


def stack(blocks: np.ndarray) -> np.ndarray:
    """Stacks per-point blocks (N, r, 6) into the system matrix (rN, 6) (eqs. 7.16, 7.18)."""
    return blocks.reshape(-1, blocks.shape[-1])
