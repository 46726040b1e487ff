"""The compiled SVD every controller sample takes (ibvs.small_matrices.thin_svd), against
LAPACK's through numpy, on the shapes the loop gives it: a task matrix (2N x 6), an arm's J_c
(6 x n, n > 6), and the rank-deficient ones (coincident points, held joints)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ibvs.small_matrices import null_space_projector, svd_solve, thin_svd

SHAPES = [(8, 6), (6, 7), (6, 6), (6, 9), (12, 6), (3, 5), (5, 1), (1, 4)]


def check_decomposition(A: np.ndarray) -> None:
    U, sigma, Vt = thin_svd(A)
    k = min(A.shape)
    assert U.shape == (A.shape[0], k) and sigma.shape == (k,) and Vt.shape == (k, A.shape[1])
    scale = max(1.0, float(np.abs(A).max()))
    np.testing.assert_allclose(sigma, np.linalg.svd(A, compute_uv=False), rtol=0,
                               atol=1e-13 * scale)
    assert np.all(np.diff(sigma) <= 0)
    np.testing.assert_allclose(U @ np.diag(sigma) @ Vt, A, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(U.T @ U, np.eye(k), atol=1e-12)
    np.testing.assert_allclose(Vt @ Vt.T, np.eye(k), atol=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
def test_thin_svd_equals_lapack_and_keeps_its_vectors_orthonormal(shape):
    rng = np.random.default_rng(sum(shape))
    for trial in range(50):
        A = rng.normal(size=shape)
        if trial % 3 == 1 and shape[1] > 1:  # two proportional columns: rank deficient
            A[:, 0] = 2.0 * A[:, 1]
        if trial % 3 == 2:  # a zero column (a held joint)
            A[:, -1] = 0.0
        check_decomposition(A)
    check_decomposition(np.zeros(shape))  # every column zero: U still orthonormal


@pytest.mark.parametrize("size", [2.2e-309, 1e-200, 4.5e-160, 1e160, 1e200, 1e307])
def test_thin_svd_of_tiny_and_huge_entries(size):
    """Entries whose squares under- or overflow, subnormal ones too (hypothesis found 4.5e-160
    everywhere, whose left vector came out 1.9e-7 off unit length, then 2.2e-309): as
    accurate, relative to the entries."""
    rng = np.random.default_rng(3)
    for A in (rng.normal(size=(8, 6)) * size, np.full((8, 6), size),
              rng.normal(size=(6, 9)) * size):
        U, sigma, Vt = thin_svd(A)
        k = min(A.shape)
        np.testing.assert_allclose(sigma / size, np.linalg.svd(A / size, compute_uv=False),
                                   rtol=0, atol=1e-13)
        np.testing.assert_allclose(U @ np.diag(sigma / size) @ Vt, A / size, rtol=0, atol=1e-13)
        np.testing.assert_allclose(U.T @ U, np.eye(k), atol=1e-12)
        np.testing.assert_allclose(Vt @ Vt.T, np.eye(k), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.sampled_from(SHAPES), elements=st.floats(-1e3, 1e3)))
def test_thin_svd_on_any_matrix(A):
    check_decomposition(A)


def test_the_solve_and_the_projector_from_the_factors():
    rng = np.random.default_rng(7)
    J, x = rng.normal(size=(6, 7)), rng.normal(size=6)
    U, sigma, Vt = thin_svd(J)
    np.testing.assert_allclose(svd_solve(U, sigma, Vt, x, 1e-9, 0.0), np.linalg.pinv(J) @ x,
                               atol=1e-12)
    damped = svd_solve(U, sigma, Vt, x, 1e-9, 0.1)
    np.testing.assert_allclose(damped, J.T @ np.linalg.solve(J @ J.T + 0.01 * np.eye(6), x),
                               atol=1e-12)
    P = null_space_projector(sigma, Vt, 1e-9)
    np.testing.assert_allclose(P, np.eye(7) - np.linalg.pinv(J) @ J, atol=1e-12)
