"""Image moments as visual features, pure numpy and numba: the decoupled features of a planar
object (Tahri & Chaumette, "Point-based and region-based image moments for visual servoing of
planar objects", IEEE T-RO 21(6), 2005), as ViSP's ``vpFeatureMomentCommon`` computes them
for a dense polygon (``vpMomentObject::DENSE_POLYGON``): the object is the target polygon (its
points in order, closed) as the camera sees it, filled.

s = [x_n, y_n, a_n, alpha, c_1, c_2]:

- ``a_n = Z* sqrt(a* / a)`` (a = m00, the area; a* and Z* at the desired pose, Z* the depth of
  the plane at the desired centre of gravity), ``x_n = a_n x_g``, ``y_n = a_n y_g``;
- ``alpha = atan2(2 mu11, mu20 - mu02) / 2``, turned by pi where the third-order moments,
  rotated by alpha - alpha*, disagree in sign with the desired ones (ViSP's
  ``vpMomentAlpha``; its error wrapped into [-pi, pi]);
- two rotation invariants: (P_x, P_y) = (I1 / I3^2, a I2 / I3^3) for an object without
  symmetry, (S_x, S_y) (ViSP's ``vpMomentCInvariant``) for a symmetric one (its third-order
  moments vanish, and P_y with them).

The interaction matrices are ViSP's (dense: delta 1, epsilon 4) with the object plane written
``1/Z = A x + B y + C``, except one entry: ViSP 3.5's L_xn[vx] is ``-a_n C - A x_n - B y_n``,
where the derivative is ``-a_n C - A x_n / 2 - B y_n`` (checked by finite differences; it
matters only while the plane is tilted about the image's y axis).
"""

from __future__ import annotations

import math

import numpy as np
from ibvs.jit import njit

from ibvs.ibvs_law import CONSTANT_DEPTH, DESIRED, INTERACTIONS, MEAN, IbvsLaw, IbvsSettings
from ibvs.lines import plane_through
from ibvs.validation import FieldError, require_choice

INVARIANTS = ("auto", "pxpy", "sxsy")
ORDER = 5  # moments m_pq with p + q < ORDER: the third-order features' matrices need order 4
SYMMETRIC = 1e-6  # third-order moments below this, relative to I3^(3/2): a symmetric object


BINOMIAL = np.array([[math.comb(n, k) for k in range(2 * ORDER)] for n in range(2 * ORDER)],
                    dtype=float)  # C(n, k), a constant of the compiled functions


@njit(cache=True)
def _binomial(n, k):
    return BINOMIAL[n, k]


@njit(cache=True)
def _polygon_moments(s):
    """m_pq (ORDER x ORDER, p + q < ORDER) of the filled polygon of vertices s (2N,) by
    Green's theorem, signed so that m00 > 0 whichever way the vertices run."""
    n = s.shape[0] // 2
    m = np.zeros((ORDER, ORDER))
    for p in range(ORDER):
        for q in range(ORDER - p):
            total = 0.0
            for i in range(n):
                x0, y0 = s[2 * i - 2 if i > 0 else 2 * n - 2], s[2 * i - 1 if i > 0 else 2 * n - 1]
                x1, y1 = s[2 * i], s[2 * i + 1]
                inner = 0.0
                for k in range(p + 1):
                    for l in range(q + 1):
                        inner += (_binomial(k + l, l) * _binomial(p + q - k - l, q - l)
                                  * x1 ** k * x0 ** (p - k) * y1 ** l * y0 ** (q - l))
                total += inner * (x0 * y1 - x1 * y0)
            m[p, q] = total / ((p + q + 2) * (p + q + 1) * _binomial(p + q, p))
    if m[0, 0] < 0:
        m = -m
    return m


@njit(cache=True)
def _turn(s, a, b, c):
    """The cross product (b - a) x (c - a) of the polygon s's vertices a, b, c."""
    return ((s[2 * b] - s[2 * a]) * (s[2 * c + 1] - s[2 * a + 1])
            - (s[2 * b + 1] - s[2 * a + 1]) * (s[2 * c] - s[2 * a]))


@njit(cache=True)
def _between(s, a, b, c):
    """Whether the vertex c, on the line through a and b, lies on the segment ab."""
    x, y = s[2 * c], s[2 * c + 1]
    return (min(s[2 * a], s[2 * b]) <= x <= max(s[2 * a], s[2 * b])
            and min(s[2 * a + 1], s[2 * b + 1]) <= y <= max(s[2 * a + 1], s[2 * b + 1]))


@njit(cache=True)
def _edges_meet(s, a, b, c, d):
    """Whether the segments ab and cd of the polygon s's vertices cross or touch."""
    t1, t2, t3, t4 = _turn(s, a, b, c), _turn(s, a, b, d), _turn(s, c, d, a), _turn(s, c, d, b)
    if t1 * t2 < 0 and t3 * t4 < 0:
        return True
    return ((t1 == 0 and _between(s, a, b, c)) or (t2 == 0 and _between(s, a, b, d))
            or (t3 == 0 and _between(s, c, d, a)) or (t4 == 0 and _between(s, c, d, b)))


@njit(cache=True)
def _crossing_edges(s):
    """(i, j), the first two edges of the polygon s (2N,) that meet though they are not
    neighbours (edge i runs from vertex i to i + 1), or (-1, -1): the polygon is simple."""
    n = s.shape[0] // 2
    for i in range(n):
        for j in range(i + 2, n - 1 if i == 0 else n):
            if _edges_meet(s, i, i + 1, j, (j + 1) % n):
                return i, j
    return -1, -1


@njit(cache=True)
def _is_region(s):
    """Whether the polygon s (2N,) bounds a region: simple, with an area."""
    return _crossing_edges(s)[0] < 0 and _polygon_moments(s)[0, 0] > 0


@njit(cache=True)
def _centred(m):
    """(mu_ij, x_g, y_g): the moments about the centre of gravity."""
    xg, yg = m[1, 0] / m[0, 0], m[0, 1] / m[0, 0]
    mu = np.zeros((ORDER, ORDER))
    for i in range(ORDER):
        for j in range(ORDER - i):
            total = 0.0
            for k in range(i + 1):
                for l in range(j + 1):
                    total += (_binomial(i, k) * _binomial(j, l) * (-xg) ** (i - k)
                              * (-yg) ** (j - l) * m[k, l])
            mu[i, j] = total
    return mu, xg, yg


@njit(cache=True)
def _rotated_third_order(mu, angle):
    """mu30, mu21, mu12, mu03 of the object turned by ``angle`` (ViSP's vpMomentAlpha)."""
    r11, r12 = math.cos(angle), math.sin(angle)
    r21, r22 = -r12, r11
    out = np.empty(4)
    for index in range(4):
        i, j = 3 - index, index
        total = 0.0
        for k in range(i + 1):
            for l in range(j + 1):
                total += (_binomial(i, k) * _binomial(j, l) * r11 ** k * r21 ** l
                          * r12 ** (i - k) * r22 ** (j - l) * mu[k + l, i + j - k - l])
        out[index] = total
    return out


@njit(cache=True)
def _third_order(mu):
    return np.array([mu[3, 0], mu[2, 1], mu[1, 2], mu[0, 3]])


@njit(cache=True)
def _g(mu, i, j):
    return mu[i, j] if i >= 0 and j >= 0 and i + j < ORDER else 0.0


@njit(cache=True)
def _L_centred(mu, xg, yg, m00, A, B, C, i, j):
    """The interaction row of mu_ij (ViSP's vpFeatureMomentCentered, dense)."""
    n11, n20, n02 = mu[1, 1] / m00, mu[2, 0] / m00, mu[0, 2] / m00
    wx = ((i + j + 3) * _g(mu, i, j + 1) + (i + 2 * j + 3) * yg * _g(mu, i, j)
          + i * xg * _g(mu, i - 1, j + 1) - 4 * i * n11 * _g(mu, i - 1, j)
          - 4 * j * n02 * _g(mu, i, j - 1))
    wy = (-(i + j + 3) * _g(mu, i + 1, j) - (2 * i + j + 3) * xg * _g(mu, i, j)
          - j * yg * _g(mu, i + 1, j - 1) + 4 * i * n20 * _g(mu, i - 1, j)
          + 4 * j * n11 * _g(mu, i, j - 1))
    row = np.empty(6)
    row[0] = -(i + 1) * A * _g(mu, i, j) - i * B * _g(mu, i - 1, j + 1)
    row[1] = -j * A * _g(mu, i + 1, j - 1) - (j + 1) * B * _g(mu, i, j)
    row[2] = -A * wy + B * wx + (i + j + 2) * C * _g(mu, i, j)
    row[3], row[4] = wx, wy
    row[5] = i * _g(mu, i - 1, j + 1) - j * _g(mu, i + 1, j - 1)
    return row


@njit(cache=True)
def _L_over_K(value, L_value, a, I1, I3, La, LI1, LI3):
    """The interaction row of value / K, K = I1 I3^(3/2) / sqrt(a) (S_x, S_y)."""
    root = math.sqrt(a)
    return (L_value * root / I1 * I3 ** -1.5 + value / root / I1 * I3 ** -1.5 * La / 2
            - value * root / I1 ** 2 * I3 ** -1.5 * LI1 - 1.5 * value * root / I1 * I3 ** -2.5 * LI3)


@njit(cache=True)
def _moment_features(s, a_desired, Z_desired, mu3_desired, alpha_desired, sxsy, plane, want_L):
    """(s (6,), L (6, 6) or zeros when not ``want_L``) of the polygon s (2N,), the plane
    (A, B, C) of 1/Z = A x + B y + C."""
    m = _polygon_moments(s)
    mu, xg, yg = _centred(m)
    a = m[0, 0]
    an = Z_desired * math.sqrt(a_desired / a)
    xn, yn = an * xg, an * yg
    alpha = 0.5 * math.atan2(2 * mu[1, 1], mu[2, 0] - mu[0, 2])
    rotated = _rotated_third_order(mu, alpha - alpha_desired)
    scale = SYMMETRIC * (mu[2, 0] + mu[0, 2]) ** 1.5
    flip = False
    for k in range(4):
        if (abs(rotated[k]) > scale and abs(mu3_desired[k]) > scale
                and rotated[k] * mu3_desired[k] < 0):
            flip = True
    if flip:
        alpha = alpha + math.pi if alpha < 0 else alpha - math.pi
    c1, s1 = mu[2, 0] - mu[0, 2], 2 * mu[1, 1]
    c2, s2 = mu[0, 3] - 3 * mu[2, 1], mu[3, 0] - 3 * mu[1, 2]
    c3, s3 = c1 * c1 - s1 * s1, 2 * s1 * c1
    I1, I2, I3 = c1 * c1 + s1 * s1, c2 * c2 + s2 * s2, mu[2, 0] + mu[0, 2]
    features = np.empty(6)
    features[0], features[1], features[2], features[3] = xn, yn, an, alpha
    K = I1 * I3 ** 1.5 / math.sqrt(a)
    if sxsy:
        features[4], features[5] = (c2 * c3 + s2 * s3) / K, (s2 * c3 - c2 * s3) / K
    else:
        features[4], features[5] = I1 / I3 ** 2, a * I2 / I3 ** 3
    L = np.zeros((6, 6))
    if not want_L:
        return features, L
    A, B, C = plane[0], plane[1], plane[2]
    n11, n20, n02 = mu[1, 1] / a, mu[2, 0] / a, mu[0, 2] / a
    xnwx = -0.5 * xg * yn + 4 * an * n11
    xnwy = 0.5 * (-2 - 8 * n20) * an + 0.5 * xn * xg
    ynwx = -0.5 * yn * yg + 0.5 * (2 + 8 * n02) * an
    ynwy = 0.5 * xg * yn - 4 * an * n11
    L[0, 0], L[0, 1] = -an * C - 0.5 * A * xn - B * yn, 0.5 * B * xn
    L[0, 2], L[0, 3], L[0, 4], L[0, 5] = -A * an - A * xnwy + B * xnwx, xnwx, xnwy, yn
    L[1, 0], L[1, 1] = 0.5 * A * yn, -0.5 * B * yn - C * an - A * xn
    L[1, 2], L[1, 3], L[1, 4], L[1, 5] = -A * ynwy + (-an + ynwx) * B, ynwx, ynwy, -xn
    L[2, 0], L[2, 1] = A * an / 2, B * an / 2
    L[2, 2], L[2, 3], L[2, 4] = -an * C - 1.5 * A * xn - 1.5 * B * yn, -1.5 * yn, 1.5 * xn
    mu11, mu20, mu02 = mu[1, 1], mu[2, 0], mu[0, 2]
    mu12, mu21, mu03, mu30 = mu[1, 2], mu[2, 1], mu[0, 3], mu[3, 0]
    d, D = (mu20 - mu02) ** 2 + 4 * mu11 ** 2, mu20 + mu02
    awx = (5 * (mu12 * (mu20 - mu02) + mu11 * (mu03 - mu21)) + xg * (mu02 * (mu20 - mu02)
           - 2 * mu11 ** 2) + yg * mu11 * D) / d
    awy = (5 * (mu21 * (mu02 - mu20) + mu11 * (mu30 - mu12)) + xg * mu11 * D
           + yg * (mu20 * (mu02 - mu20) - 2 * mu11 ** 2)) / d
    L[3, 0] = mu11 * D * A / d + (D * mu02 + 0.5 * d - 0.5 * D ** 2) * B / d
    L[3, 1] = (D * mu02 - 0.5 * d - 0.5 * D ** 2) * A / d - B * mu11 * D / d
    L[3, 2], L[3, 3], L[3, 4], L[3, 5] = B * awx - A * awy, awx, awy, -1.0
    La = np.array([-A * a, -B * a, 3 * (A * m[1, 0] + B * m[0, 1] + C * a) - C * a,
                   3 * m[0, 1], -3 * m[1, 0], 0.0])
    L20 = _L_centred(mu, xg, yg, a, A, B, C, 2, 0)
    L02 = _L_centred(mu, xg, yg, a, A, B, C, 0, 2)
    L11 = _L_centred(mu, xg, yg, a, A, B, C, 1, 1)
    Lc2 = _L_centred(mu, xg, yg, a, A, B, C, 0, 3) - 3 * _L_centred(mu, xg, yg, a, A, B, C, 2, 1)
    Ls2 = _L_centred(mu, xg, yg, a, A, B, C, 3, 0) - 3 * _L_centred(mu, xg, yg, a, A, B, C, 1, 2)
    LI1 = 2 * c1 * (L20 - L02) + 8 * mu11 * L11
    LI2 = 2 * c2 * Lc2 + 2 * s2 * Ls2
    LI3 = L20 + L02
    if sxsy:
        Lc3 = 2 * c1 * (L20 - L02) - 8 * mu11 * L11
        Ls3 = 4 * L11 * c1 + 4 * mu11 * (L20 - L02)
        L[4] = _L_over_K(c2 * c3 + s2 * s3, Lc2 * c3 + c2 * Lc3 + Ls2 * s3 + s2 * Ls3, a, I1,
                         I3, La, LI1, LI3)
        L[5] = _L_over_K(s2 * c3 - c2 * s3, Ls2 * c3 + s2 * Lc3 - Lc2 * s3 - c2 * Ls3, a, I1,
                         I3, La, LI1, LI3)
    else:
        L[4] = LI1 / I3 ** 2 - 2 * I1 / I3 ** 3 * LI3
        L[5] = I2 / I3 ** 3 * La + a / I3 ** 3 * LI2 - 3 * a * I2 / I3 ** 4 * LI3
    return features, L


def inverse_depth_plane(plane: np.ndarray) -> np.ndarray:
    """(A, B, C) of 1/Z = A x + B y + C for the camera-frame plane (n, D), n . P + D = 0."""
    return -np.asarray(plane[:3], dtype=float) / plane[3]


class MomentLaw(IbvsLaw):
    """IBVS on the moments of the target polygon (``features: moments``), as seen through its
    measured vertices; the plane for L from their depths. ``invariants``: ``pxpy``, ``sxsy``
    or ``auto`` (S_x, S_y when the desired object is symmetric, P_x, P_y otherwise, as ViSP's
    vpMomentCInvariant advises)."""

    servos_on_image = False

    def __init__(self, settings: IbvsSettings, s_desired, Z_desired, invariants: str = "auto"):
        super().__init__(settings, s_desired, Z_desired)
        require_choice("moment_invariants", invariants, INVARIANTS)
        i, j = _crossing_edges(self.s_desired)
        if i >= 0:
            n = len(self.s_desired) // 2
            raise FieldError("points", "moments need a simple polygon, its points in order "
                             f"around it: the edges [{i}]-[{i + 1}] and [{j}]-[{(j + 1) % n}] "
                             "cross in the desired image")
        plane = plane_through(self.s_desired, self.Z_desired)
        if plane is None:
            raise FieldError("points", "moments need the polygon on a plane that is "
                             "not seen edge-on at the desired pose")
        m = _polygon_moments(self.s_desired)
        mu, xg, yg = _centred(m)
        self.plane_desired = inverse_depth_plane(plane)
        I1 = (mu[2, 0] - mu[0, 2]) ** 2 + 4 * mu[1, 1] ** 2
        I3 = mu[2, 0] + mu[0, 2]
        if not I1 > 1e-9 * I3 ** 2:
            raise FieldError("points", "moments need an object whose orientation is "
                             "defined (mu20 != mu02 or mu11 != 0 in the desired image): a "
                             "square or a regular polygon has none; give a rectangle or any "
                             "less regular polygon")
        self.mu3_desired = _third_order(mu)
        symmetric = np.abs(self.mu3_desired).max() <= SYMMETRIC * I3 ** 1.5
        self.sxsy = invariants == "sxsy" or (invariants == "auto" and symmetric)
        self.a_desired = m[0, 0]
        self.Z_star = 1.0 / (self.plane_desired @ [xg, yg, 1.0])
        self.alpha_desired = 0.5 * math.atan2(2 * mu[1, 1], mu[2, 0] - mu[0, 2])
        self.moments_desired, self.L_desired_moments = self.features(self.s_desired,
                                                                     self.plane_desired)

    @property
    def error_size(self) -> int:
        return 6

    def features(self, s: np.ndarray, plane=None) -> tuple[np.ndarray, np.ndarray]:
        """(s (6,), L (6, 6) for the plane (A, B, C), zeros without one) of the polygon
        whose vertices' normalized images are ``s``."""
        # A writable C copy: one compiled signature whatever the caller's array.
        return _moment_features(np.array(s, dtype=float), self.a_desired,
                                self.Z_star, self.mu3_desired, self.alpha_desired, self.sxsy,
                                np.zeros(3) if plane is None else np.asarray(plane, float),
                                plane is not None)

    def moment_error(self, moments: np.ndarray) -> np.ndarray:
        error = moments - self.moments_desired
        error[3] = (error[3] + math.pi) % (2 * math.pi) - math.pi
        return error

    def task(self, s, Z, image_error, visible, pose):
        if visible is not None and not visible.all():  # the region is the whole polygon
            return "not_enough_features"
        if not _is_region(np.ascontiguousarray(s, dtype=float)):  # edge-on, or folded
            return "not_enough_features"
        kind = INTERACTIONS.index(self.settings.interaction)
        if kind == DESIRED:
            error = self.moment_error(self.features(s)[0])
            return self.L_desired_moments, error, error, None
        if kind == CONSTANT_DEPTH:
            plane = np.array([0.0, 0.0, 1.0 / self.depth_c])
        else:
            fitted = plane_through(s, Z)
            if fitted is None:
                return "invalid_depth"
            plane = inverse_depth_plane(fitted)
        moments, L = self.features(s, plane)
        if kind == MEAN:
            L = 0.5 * (L + self.L_desired_moments)
        error = self.moment_error(moments)
        return L, error, error, None
