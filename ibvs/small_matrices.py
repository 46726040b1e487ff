"""Compiled kernels for the small matrices of one controller sample, written out because a LAPACK
call through numba or numpy costs more overhead on matrices this small than the arithmetic
(benchmarks/bench_batch.py, bench_arm_control.py): the thin SVD of a task matrix or an arm's
Jacobian (one-sided Jacobi), and for the 6 x 6 normal matrix ``G = L_hat^T L_hat`` a Cholesky
factorization and solve, and G's smallest eigenvalue by subspace inverse iteration from a warm
start, certified by the factorization of a shifted G. The normal-matrix kernels work in place
on caller-owned arrays so that a loop over samples allocates nothing; they read only the lower
triangle of a symmetric matrix."""

from __future__ import annotations

import math

import numpy as np
from ibvs.jit import njit

# A certified smallest eigenvalue r satisfies r (1 - CERTIFIED_RELATIVE) < lambda_min <= r.
CERTIFIED_RELATIVE = 1e-7
JACOBI_MAX_SWEEPS = 40  # one-sided Jacobi converges quadratically: about 6 sweeps at 8 x 6


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def thin_svd(A):
    """``A = U diag(sigma) Vt`` with ``k = min(m, n)`` singular values in decreasing order, U
    (m x k) and Vt (k x n) orthonormal, as numpy's ``svd(A, full_matrices=False)`` (signs may
    differ). One-sided Jacobi (Hestenes) on the taller of A and A^T: plane rotations of its
    columns until every pair is orthogonal to rounding, accurate to rounding in every singular
    value, small ones included."""
    m, n = A.shape
    tall = m >= n
    C = np.copy(A.T) if tall else np.copy(A)  # k x r, k <= r: the taller matrix's columns
    k, r = C.shape
    # Entries far from 1 are scaled by a power of two (exactly) so that no square under- or
    # overflows; sigma is scaled back at the end.
    largest = 0.0
    for j in range(k):
        for i in range(r):
            largest = max(largest, abs(C[j, i]))
    exponent = 0
    if largest > 0 and not 1e-100 < largest < 1e100:
        exponent = math.frexp(largest)[1]
        for j in range(k):
            for i in range(r):
                C[j, i] = math.ldexp(C[j, i], -exponent)
    W = np.zeros((k, k))  # the rotations, as rows: C_final = W C_initial
    for j in range(k):
        W[j, j] = 1.0
    squared = np.empty(k)  # the columns' squared norms, updated with each rotation
    tolerance = r * 2.220446049250313e-16
    for _ in range(JACOBI_MAX_SWEEPS):
        for j in range(k):  # afresh at each sweep, so the updates do not drift
            total = 0.0
            for i in range(r):
                total += C[j, i] * C[j, i]
            squared[j] = total
        rotated = False
        for p in range(k - 1):
            for q in range(p + 1, k):
                alpha, beta = squared[p], squared[q]
                gamma = 0.0
                for i in range(r):
                    gamma += C[p, i] * C[q, i]
                if not abs(gamma) > tolerance * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for i in range(r):
                    cp, cq = C[p, i], C[q, i]
                    C[p, i], C[q, i] = c * cp - s * cq, s * cp + c * cq
                for i in range(k):
                    wp, wq = W[p, i], W[q, i]
                    W[p, i], W[q, i] = c * wp - s * wq, s * wp + c * wq
                squared[p], squared[q] = alpha - t * gamma, beta + t * gamma
        if not rotated:
            break
    norms = np.empty(k)
    for j in range(k):
        total = 0.0
        for i in range(r):
            total += C[j, i] * C[j, i]
        norms[j] = math.sqrt(total)
    # Decreasing order by insertion (k <= 9 here; numba's argsort costs seconds to compile).
    order = np.empty(k, dtype=np.int64)
    sigma = np.empty(k)
    for j in range(k):
        at = j
        while at > 0 and sigma[at - 1] < norms[j]:
            sigma[at], order[at] = sigma[at - 1], order[at - 1]
            at -= 1
        sigma[at], order[at] = norms[j], j
    left = np.zeros((k, r))  # C's normalized rows: the left vectors of the taller matrix
    for j in range(k):
        row = order[j]
        if sigma[j] > tolerance * sigma[0]:
            for i in range(r):
                left[j, i] = C[row, i] / sigma[j]
            continue
        # C's row is rounding: a unit vector orthogonal to the others instead (twice
        # orthogonalized against them, which keeps it orthogonal to rounding)
        for e in range(r):
            for i in range(r):
                left[j, i] = 1.0 if i == e else 0.0
            for _ in range(2):
                for other in range(j):
                    overlap = 0.0
                    for i in range(r):
                        overlap += left[other, i] * left[j, i]
                    for i in range(r):
                        left[j, i] -= overlap * left[other, i]
            total = 0.0
            for i in range(r):
                total += left[j, i] * left[j, i]
            if total > 0.25:
                for i in range(r):
                    left[j, i] /= math.sqrt(total)
                break
    for j in range(k):
        sigma[j] = math.ldexp(sigma[j], exponent)
    right = np.empty((k, k))  # W's rows in sigma's order
    for j in range(k):
        for i in range(k):
            right[j, i] = W[order[j], i]
    if tall:
        return _transposed(left), sigma, right
    return _transposed(right), sigma, left


@njit(cache=True)
def _transposed(A):
    """A copy of A's transpose, C-ordered (written out: cheaper to compile than numpy's)."""
    m, n = A.shape
    T = np.empty((n, m))
    for i in range(m):
        for j in range(n):
            T[j, i] = A[i, j]
    return T


@njit(cache=True)
def svd_solve(U, sigma, Vt, b, rank_threshold, damping):
    """``pinv(A) b`` from A's `thin_svd` (U, sigma, Vt): singular values below
    ``rank_threshold`` times the largest are dropped; with ``damping > 0`` it is damped least
    squares instead, ``sigma / (sigma^2 + damping^2)``."""
    threshold = rank_threshold * sigma[0]
    coefficients = U.T @ b
    for i in range(sigma.shape[0]):
        if damping > 0:
            coefficients[i] *= sigma[i] / (sigma[i] * sigma[i] + damping * damping)
        elif sigma[i] > threshold:
            coefficients[i] /= sigma[i]
        else:
            coefficients[i] = 0.0
    return Vt.T @ coefficients


@njit(cache=True)
def numerical_rank(sigma, rank_threshold):
    """How many of the singular values ``sigma`` are above ``rank_threshold`` times the
    largest."""
    rank = 0
    for value in sigma:
        rank += value > rank_threshold * sigma[0]
    return rank


@njit(cache=True)
def null_space_projector(sigma, Vt, rank_threshold):
    """``I - pinv(A) A`` from A's `thin_svd` (sigma, Vt): the projector onto A's null space,
    A's rank counted by `numerical_rank`."""
    rank = numerical_rank(sigma, rank_threshold)
    row_space = np.ascontiguousarray(Vt[:rank])  # sigma is sorted
    return np.eye(Vt.shape[1]) - np.ascontiguousarray(row_space.T) @ row_space


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def cholesky_into(a, n, inverse_diagonal):
    """Overwrites the lower triangle of the ``n x n`` block of ``a`` with its Cholesky factor,
    and ``inverse_diagonal`` with the reciprocals of its diagonal (multiplications are
    cheaper than divisions). Returns False when ``a`` is not numerically positive definite."""
    for j in range(n):
        diagonal = a[j, j]
        for k in range(j):
            diagonal -= a[j, k] * a[j, k]
        if not diagonal > 0.0:
            return False
        diagonal = math.sqrt(diagonal)
        a[j, j] = diagonal
        inverse = 1.0 / diagonal
        inverse_diagonal[j] = inverse
        for r in range(j + 1, n):
            value = a[r, j]
            for k in range(j):
                value -= a[r, k] * a[j, k]
            a[r, j] = value * inverse
    return True


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def solve_factored_into(factor, inverse_diagonal, n, b, x):
    """``x = (F F^T)^-1 b`` for the lower-triangular Cholesky factor F in ``factor``."""
    for r in range(n):  # F y = b
        value = b[r]
        for k in range(r):
            value -= factor[r, k] * x[k]
        x[r] = value * inverse_diagonal[r]
    for r in range(n - 1, -1, -1):  # F^T x = y
        value = x[r]
        for k in range(r + 1, n):
            value -= factor[k, r] * x[k]
        x[r] = value * inverse_diagonal[r]


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def positive_definite_after_shift(a, n, shift, l, d):
    """Whether ``a - shift I`` is positive definite: the pivots ``d`` of its LDL^T
    factorization (``l``: scratch; ``a`` is not written) are all > 0."""
    for j in range(n):
        pivot = a[j, j] - shift
        for k in range(j):
            pivot -= l[j, k] * l[j, k] * d[k]
        if not pivot > 0.0:
            return False
        d[j] = pivot
        inverse = 1.0 / pivot
        for r in range(j + 1, n):
            value = a[r, j]
            for k in range(j):
                value -= l[r, k] * l[j, k] * d[k]
            l[r, j] = value * inverse
    return True


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def smallest_eigenvalue_into(a, factor, inverse_diagonal, n, V, W, l, d, max_iterations):
    """The smallest eigenvalue of the positive definite ``a`` (every entry; ``factor`` and
    ``inverse_diagonal``: its Cholesky factor, from ``cholesky_into``) by inverse iteration
    on a two-dimensional subspace with Rayleigh-Ritz, from the orthonormal rows of ``V`` (2 x
    n), at most ``max_iterations``. Two vectors, because the
    two smallest eigenvalues of an IBVS normal matrix come in near-equal pairs (a symmetric
    target), where one vector's Rayleigh quotient converges at their ratio, near 1; the pair
    converges at its ratio to the third. On return ``V`` spans the estimate, the next call's
    warm start. Returns the smallest Ritz value r (>= lambda_min) once ``a - r (1 -
    CERTIFIED_RELATIVE) I`` is positive definite, or -1.0 when no iterate was (``W``, ``l``,
    ``d``: scratch)."""
    first, second = W[0], W[1]
    for _ in range(max_iterations):
        solve_factored_into(factor, inverse_diagonal, n, V[0], first)
        solve_factored_into(factor, inverse_diagonal, n, V[1], second)
        norm = 0.0
        for i in range(n):
            norm += first[i] * first[i]
        norm = math.sqrt(norm)
        overlap = 0.0
        for i in range(n):
            first[i] /= norm
            overlap += first[i] * second[i]
        norm = 0.0
        for i in range(n):
            second[i] -= overlap * first[i]
            norm += second[i] * second[i]
        norm = math.sqrt(norm)
        for i in range(n):
            second[i] /= norm
        h11, h12, h22 = 0.0, 0.0, 0.0
        for i in range(n):
            row1, row2 = 0.0, 0.0
            for j in range(n):
                row1 += a[i, j] * first[j]
                row2 += a[i, j] * second[j]
            h11 += first[i] * row1
            h12 += first[i] * row2
            h22 += second[i] * row2
        ritz = 0.5 * (h11 + h22) - math.sqrt(0.25 * (h11 - h22) ** 2 + h12 * h12)
        for i in range(n):
            V[0, i], V[1, i] = first[i], second[i]
        if positive_definite_after_shift(a, n, ritz * (1.0 - CERTIFIED_RELATIVE), l, d):
            return ritz
    return -1.0


@njit(cache=True)
def starting_subspace(n: int) -> np.ndarray:
    """Two orthonormal vectors (2 x n) to start `smallest_eigenvalue_into` from, with no zero
    entry: coordinate vectors can lie in an invariant subspace of a matrix with block
    structure (diag(4, 4, 1, 1, 1, 1) from e0, e1), where the iteration never sees its
    smallest eigenvalue and certifies nothing."""
    V = np.empty((2, n))
    for i in range(n):
        V[0, i] = math.sin(1.0 + i)
        V[1, i] = math.cos(2.0 + 3.0 * i)
    norm = math.sqrt(np.sum(V[0] * V[0]))
    V[0] /= norm
    V[1] -= np.sum(V[0] * V[1]) * V[0]
    V[1] /= math.sqrt(np.sum(V[1] * V[1]))
    return V


def smallest_eigenvalue(a: np.ndarray, max_iterations: int = 50) -> float:
    """The smallest eigenvalue of the symmetric positive definite ``a``, certified to
    CERTIFIED_RELATIVE; -1.0 when ``a`` is not positive definite or no iterate was certified."""
    n = a.shape[0]
    factor, inverse_diagonal = np.array(a, dtype=float), np.empty(n)
    if not cholesky_into(factor, n, inverse_diagonal):
        return -1.0
    V = starting_subspace(n)
    return smallest_eigenvalue_into(np.asarray(a, dtype=float), factor, inverse_diagonal, n, V,
                                    np.empty((2, n)),
                                    np.empty((n, n)), np.empty(n), max_iterations)
