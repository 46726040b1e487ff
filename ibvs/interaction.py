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
from ibvs.jit import njit

from ibvs.camera import PinholeCamera


def interaction_matrix(s: np.ndarray, Z: np.ndarray, compiled: bool = True) -> np.ndarray:
    """The system interaction matrix L_sys (2N, 6) of stacked normalized features
    ``s = [x0, y0, x1, y1, ...]`` (2N,) at depths ``Z`` (N,): eq. 7.9 for each point, stacked
    as eq. 7.16. ``compiled=False`` runs the same code in Python: for a single call (a
    scenario's check), where loading the compiled code costs a second."""
    function = _interaction_matrix if compiled else _interaction_matrix.py_func
    with np.errstate(divide="ignore"):
        return function(np.ascontiguousarray(s, dtype=float).reshape(-1),
                        np.ascontiguousarray(Z, dtype=float).reshape(-1))


@njit(cache=True, error_model="numpy")  # a zero depth gives inf, as numpy does, not an error
def _interaction_matrix(s, Z):
    # Compiled: this runs at every controller sample, where numpy's per-call overhead on
    # 2N x 6 arrays costs more than the arithmetic (benchmarks/bench_ibvs_law.py).
    L = np.empty((s.shape[0], 6))
    for i in range(Z.shape[0]):
        x, y, inv_Z = s[2 * i], s[2 * i + 1], 1.0 / Z[i]
        L[2 * i, 0], L[2 * i, 1], L[2 * i, 2] = -inv_Z, 0.0, x * inv_Z
        L[2 * i, 3], L[2 * i, 4], L[2 * i, 5] = x * y, -1.0 - x * x, y
        L[2 * i + 1, 0], L[2 * i + 1, 1], L[2 * i + 1, 2] = 0.0, -inv_Z, y * inv_Z
        L[2 * i + 1, 3], L[2 * i + 1, 4], L[2 * i + 1, 5] = 1.0 + y * y, -x * y, -x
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
