"""Image lines as visual features, pure numpy: the edges of the target's polygon (its
consecutive points, closed) as (rho, theta), ``x cos(theta) + y sin(theta) - rho = 0`` in
normalized coordinates, with the interaction matrix of a line lying in a plane
``A X + B Y + C Z + D = 0`` of the camera frame (Chaumette; ViSP's ``vpFeatureLine``).

Conventions are ViSP's, so that the numbers compare: a line of the camera frame through the
point P with direction u projects to the image line whose normal is ``n = P x u``;
``theta = atan2(n_y, n_x)`` in (-pi, pi] and ``rho = -n_z / |n_xy|`` is signed. An edge runs
from point i to point i + 1, so that u is the edge's direction and ``n`` is, up to a positive
factor, ``(x_i, y_i, 1) x (x_i+1, y_i+1, 1)`` of its endpoints' images. The error on theta is
wrapped into [-pi, pi] (``vpFeatureLine::error``). Which way an edge runs is a choice: the
reverse gives (-rho, theta +- pi), the same error up to its sign and the same servo.
"""

from __future__ import annotations

import math

import numpy as np
from ibvs.jit import njit

from ibvs.ibvs_law import CONSTANT_DEPTH, DESIRED, INTERACTIONS, MEAN, IbvsLaw, IbvsSettings
from ibvs.validation import FieldError, shown

MIN_LINES = 3


def edge_lines(s: np.ndarray) -> np.ndarray:
    """(rho, theta) of each edge of the closed polygon whose vertices' normalized images are
    ``s`` = [x0, y0, x1, y1, ...] (2N,): [rho0, theta0, rho1, theta1, ...] (2N,)."""
    return _edge_lines(np.array(s, dtype=float).reshape(-1))  # writable, C: compiled once


def line_error(lines: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """``lines - desired`` with each theta's difference wrapped into [-pi, pi]."""
    return _line_error(np.ascontiguousarray(lines, dtype=float),
                       np.ascontiguousarray(desired, dtype=float))


def line_interaction_matrix(lines: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """L (2N, 6) of the lines (rho, theta) (2N,), all in the camera-frame plane
    ``plane`` = (A, B, C, D): rows
    ``[l_r c, l_r s, -l_r rho, (1 + rho^2) s, -(1 + rho^2) c, 0]`` and
    ``[l_t c, l_t s, -l_t rho, -rho c, -rho s, -1]`` with ``l_r = (A rho c + B rho s + C) / D``,
    ``l_t = (A s - B c) / D`` (c, s: cos, sin theta)."""
    return _line_interaction(np.ascontiguousarray(lines, dtype=float),
                             np.ascontiguousarray(plane, dtype=float))


def plane_through(s: np.ndarray, Z: np.ndarray) -> np.ndarray | None:
    """The camera-frame plane (A, B, C, D), unit normal and D < 0, through the points at
    normalized ``s`` (2M,) and depths ``Z`` (M,) (least squares), or None when they do not
    span one (fewer than 3, on a line, or not finite) or it holds the camera's centre (seen
    edge-on: the lines' and moments' interaction divides by D)."""
    Z = np.ascontiguousarray(Z, dtype=float)
    plane = _plane_through(np.ascontiguousarray(s, dtype=float), Z, np.ones(len(Z), np.bool_))
    return plane if plane[3] < 0 else None


# Compiled: the law runs these at every sample, where numpy's per-call overhead on 2N x 6
# arrays costs many times the arithmetic (benchmarks/bench_ibvs_law.py).
@njit(cache=True, error_model="numpy")
def _edge_lines(s):
    n = s.shape[0] // 2
    lines = np.empty(2 * n)
    for i in range(n):
        j = (i + 1) % n
        x0, y0, x1, y1 = s[2 * i], s[2 * i + 1], s[2 * j], s[2 * j + 1]
        nx, ny, nz = y0 - y1, x1 - x0, x0 * y1 - y0 * x1  # (x0, y0, 1) x (x1, y1, 1)
        lines[2 * i] = -nz / math.hypot(nx, ny)
        lines[2 * i + 1] = math.atan2(ny, nx)
    return lines


@njit(cache=True)
def _line_error(lines, desired):
    error = lines - desired
    for k in range(1, error.shape[0], 2):
        error[k] = (error[k] + math.pi) % (2 * math.pi) - math.pi
    return error


@njit(cache=True, error_model="numpy")
def _line_interaction(lines, plane):
    A, B, C, D = plane[0], plane[1], plane[2], plane[3]
    L = np.zeros((lines.shape[0], 6))
    for i in range(lines.shape[0] // 2):
        rho, theta = lines[2 * i], lines[2 * i + 1]
        c, s = math.cos(theta), math.sin(theta)
        l_rho, l_theta = (A * rho * c + B * rho * s + C) / D, (A * s - B * c) / D
        r, t = 2 * i, 2 * i + 1
        L[r, 0], L[r, 1], L[r, 2] = l_rho * c, l_rho * s, -l_rho * rho
        L[r, 3], L[r, 4] = (1 + rho * rho) * s, -(1 + rho * rho) * c
        L[t, 0], L[t, 1], L[t, 2] = l_theta * c, l_theta * s, -l_theta * rho
        L[t, 3], L[t, 4], L[t, 5] = -rho * c, -rho * s, -1.0
    return L


@njit(cache=True)
def _plane_through(s, Z, seen):
    """The plane through the points ``seen``; D is NaN when there is none."""
    count = 0
    for i in range(Z.shape[0]):
        count += seen[i]
    plane = np.full(4, np.nan)
    if count < 3:
        return plane
    points = np.empty((count, 3))
    k = 0
    for i in range(Z.shape[0]):
        if seen[i]:
            points[k, 0], points[k, 1], points[k, 2] = s[2 * i] * Z[i], s[2 * i + 1] * Z[i], Z[i]
            k += 1
    if not np.all(np.isfinite(points)):
        return plane
    centre = np.empty(3)
    for j in range(3):
        centre[j] = points[:, j].mean()
        points[:, j] -= centre[j]
    _, sigma, Vt = np.linalg.svd(points, full_matrices=False)
    if not sigma[1] > 1e-9 * sigma[0]:
        return plane
    D = -(Vt[2, 0] * centre[0] + Vt[2, 1] * centre[1] + Vt[2, 2] * centre[2])
    sign = -1.0 if D > 0 else 1.0
    plane[:3], plane[3] = sign * Vt[2], sign * D
    return plane


@njit(cache=True)
def _line_task(s, Z, seen, lines_desired, L_desired, kind, depth_c):
    """(L_hat (2N, 6), the error (2N, zero for edges not seen), the edges seen (N,), and a
    status: 0 ok, 1 too few lines, 2 no plane through the points)."""
    n = Z.shape[0]
    edges = np.empty(n, np.bool_)
    count = 0
    for i in range(n):
        edges[i] = seen[i] and seen[(i + 1) % n]
        count += edges[i]
    lines = _edge_lines(s)
    error = _line_error(lines, lines_desired)
    for i in range(n):
        if not edges[i]:
            error[2 * i], error[2 * i + 1] = 0.0, 0.0
    if count < MIN_LINES:
        return L_desired, error, edges, 1
    if kind == DESIRED:
        return L_desired, error, edges, 0
    if kind == CONSTANT_DEPTH:
        plane = np.array([0.0, 0.0, 1.0, -depth_c])
    else:
        plane = _plane_through(s, Z, seen)
        if not plane[3] < 0:
            return L_desired, error, edges, 2
    L = _line_interaction(lines, plane)
    if kind == MEAN:
        L = 0.5 * (L + L_desired)
    return L, error, edges, 0


def check_polygon(points: np.ndarray) -> None:
    """The target points as a polygon of lines: at least MIN_LINES edges, on one plane, no
    edge of zero length and no two consecutive edges on one line."""
    points = np.asarray(points, dtype=float)
    if len(points) < MIN_LINES:
        raise FieldError("target_points", f"lines need a polygon of at least {MIN_LINES} "
                         f"edges (got {len(points)} points)")
    centre = points.mean(axis=0)
    sigma = np.linalg.svd(points - centre, compute_uv=False)
    if sigma[2] > 1e-9 * sigma[0]:
        raise FieldError("target_points", "lines need the polygon on one plane (its lines' "
                         f"interaction is the plane's; got {shown(points)})")
    edges = np.roll(points, -1, axis=0) - points
    lengths = np.linalg.norm(edges, axis=1)
    if np.any(lengths <= 1e-9 * lengths.max()):
        i = int(np.argmin(lengths))
        raise FieldError(f"target_points[{i}]", "lines need edges of non-zero length: the "
                         "point equals the next one")
    turn = np.linalg.norm(np.cross(edges, np.roll(edges, -1, axis=0)), axis=1) / (
        lengths * np.roll(lengths, -1))
    if np.any(turn <= 1e-9):
        i = int(np.argmin(turn))
        raise FieldError(f"target_points[{(i + 1) % len(points)}]", "lines need each corner "
                         "to turn: the edges before and after it lie on one line")


class LineLaw(IbvsLaw):
    """IBVS on the polygon's edges (``features: lines``): the measured vertices give the
    lines and, with their depths, the plane that holds them; `IbvsLaw`'s L estimates,
    pseudo-inverse, gain and limits apply unchanged. The vertices' image error is kept for the
    records; the task's error is the lines'."""

    servos_on_image = False

    def __init__(self, settings: IbvsSettings, s_desired, Z_desired):
        super().__init__(settings, s_desired, Z_desired)
        self.lines_desired = edge_lines(self.s_desired)
        plane = plane_through(self.s_desired, self.Z_desired)
        if plane is None:
            raise FieldError("points", "lines need the polygon on a plane that is "
                             "not seen edge-on at the desired pose")
        self.L_desired_lines = line_interaction_matrix(self.lines_desired, plane)
        self._all_seen = np.ones(self.num_points, np.bool_)

    def task(self, s, Z, image_error, visible, pose):
        seen = self._all_seen if visible is None else visible
        L, error, edges, status = _line_task(
            s, Z, seen, self.lines_desired, self.L_desired_lines,
            INTERACTIONS.index(self.settings.interaction), self.depth_c)
        if status:
            return ("not_enough_features", "invalid_depth")[status - 1]
        if visible is None or edges.all():
            return L, error, error, None
        rows = np.repeat(edges, 2)
        return L[rows], error[rows], error, rows
