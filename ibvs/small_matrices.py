"""Compiled kernels for the small matrices of one IBVS step (a 6 x 6 normal matrix), written
out because a LAPACK call through numba costs microseconds of overhead on matrices this small
(benchmarks/bench_batch.py): the extreme eigenvalues of a symmetric matrix and a Cholesky
solve, both in place on caller-owned scratch arrays so that a loop over samples allocates
nothing."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def symmetric_eigenvalues(a: np.ndarray) -> np.ndarray:
    """The eigenvalues (ascending) of the symmetric matrix ``a``, read from its lower
    triangle."""
    work = np.array(a, dtype=float)
    n = work.shape[0]
    d, e = np.empty(n), np.empty(n)
    symmetric_eigenvalues_into(work, n, d, e)
    return np.sort(d)


@njit(cache=True)
def symmetric_eigenvalues_into(a, n, d, e):
    """The eigenvalues of the symmetric ``n x n`` leading block of ``a`` (its lower triangle;
    overwritten) into ``d`` (unsorted; ``e`` is scratch): Householder reduction to tridiagonal
    form, then the implicit QL iteration with Wilkinson shifts (tred2 and tqli without
    eigenvectors). Returns False if the QL iteration did not converge (never seen in practice)."""
    for i in range(n - 1, 0, -1):
        h = 0.0
        if i > 1:
            scale = 0.0
            for k in range(i):
                scale += abs(a[i, k])
            if scale == 0.0:
                e[i] = a[i, i - 1]
            else:
                for k in range(i):
                    a[i, k] /= scale
                    h += a[i, k] * a[i, k]
                f = a[i, i - 1]
                g = -math.sqrt(h) if f >= 0.0 else math.sqrt(h)
                e[i] = scale * g
                h -= f * g
                a[i, i - 1] = f - g
                f = 0.0
                for j in range(i):
                    g = 0.0
                    for k in range(j + 1):
                        g += a[j, k] * a[i, k]
                    for k in range(j + 1, i):
                        g += a[k, j] * a[i, k]
                    e[j] = g / h
                    f += e[j] * a[i, j]
                hh = f / (h + h)
                for j in range(i):
                    f = a[i, j]
                    g = e[j] - hh * f
                    e[j] = g
                    for k in range(j + 1):
                        a[j, k] -= f * e[k] + g * a[i, k]
        else:
            e[i] = a[i, i - 1]
        d[i] = h
    for i in range(n):
        d[i] = a[i, i]
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0
    for l in range(n):
        iterations = 0
        while True:
            m = l
            while m < n - 1:
                dd = abs(d[m]) + abs(d[m + 1])
                if abs(e[m]) <= 2.2e-16 * dd:
                    break
                m += 1
            if m == l:
                break
            iterations += 1
            if iterations > 60:
                return False
            g = (d[l + 1] - d[l]) / (2.0 * e[l])
            r = math.hypot(g, 1.0)
            g = d[m] - d[l] + e[l] / (g + (r if g >= 0.0 else -r))
            s, c, p = 1.0, 1.0, 0.0
            underflow = False
            i = m - 1
            while i >= l:
                f = s * e[i]
                b = c * e[i]
                r = math.hypot(f, g)
                e[i + 1] = r
                if r == 0.0:
                    d[i + 1] -= p
                    e[m] = 0.0
                    underflow = True
                    break
                s = f / r
                c = g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if underflow:
                continue
            d[l] -= p
            e[l] = g
            e[m] = 0.0
    return True


@njit(cache=True)
def cholesky_solve_into(a, n, b, x):
    """Solves ``a x = b`` for the symmetric positive definite ``n x n`` leading block of ``a``
    (its lower triangle; overwritten by the Cholesky factor). Returns False (``x`` unset) when
    ``a`` is not numerically positive definite."""
    for j in range(n):
        diagonal = a[j, j]
        for k in range(j):
            diagonal -= a[j, k] * a[j, k]
        if not diagonal > 0.0:
            return False
        diagonal = math.sqrt(diagonal)
        a[j, j] = diagonal
        for r in range(j + 1, n):
            value = a[r, j]
            for k in range(j):
                value -= a[r, k] * a[j, k]
            a[r, j] = value / diagonal
    for r in range(n):  # L y = b
        value = b[r]
        for k in range(r):
            value -= a[r, k] * x[k]
        x[r] = value / a[r, r]
    for r in range(n - 1, -1, -1):  # L^T x = y
        value = x[r]
        for k in range(r + 1, n):
            value -= a[k, r] * x[k]
        x[r] = value / a[r, r]
    return True
