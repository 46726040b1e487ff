"""A dark polygon's corners found from its sides: each side's line fitted to the sub-pixel
crossings of the dark-to-light edge along it, in undistorted normalized coordinates (so the
lens's curvature does not bend it), and consecutive lines intersected. A crossing is the mean
of the normal profile across the edge, which any symmetric blur (the renderer's FXAA, a
sensor's pixel) leaves in place. Markers (`cameras.marker_extractor`) and polygon targets
(`cameras.polygon_extractor`) are found this way.
"""

from __future__ import annotations

import cv2
import numpy as np

from cameras.lens import distort_normalized, undistort_pixels
from ibvs.camera import PinholeCamera

PROFILE_STEP_PX = 0.25
EDGE_STEP_PX = 1.0  # between profiles along a side
MIN_EDGE_POINTS = 3
MIN_CONTRAST = 20.0  # gray levels between the dark side and the light one
# From the first guess (within a pixel or so) and again from the first fit's corners, which
# the profiles then cross square on (a third fit left markers' RMS error as it was, to
# 0.001 px).
REFINE_ITERATIONS = 2
MIN_TURN = 1e-3  # |sin| of the angle between two consecutive sides, for a corner


def refine_polygon(gray: np.ndarray, px: np.ndarray, camera: PinholeCamera, distortion,
                   window_px, max_shift_px: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The corners of the dark polygon near ``px`` (N, 2) pixels (its corners to within a pixel
    or so, in order around it): (normalized (N, 2), pixels (N, 2), found (N,)). A corner is
    found when both its sides have MIN_EDGE_POINTS clear edge crossings (the image's border,
    an occluder or poor contrast lose a side) and it moved by at most ``max_shift_px`` from
    ``px``; a corner not found keeps ``px`` (and NaN normalized). ``window_px(sides)``: the
    half-width of the profiles for the sides' lengths (px)."""
    start = px = np.asarray(px, dtype=float)
    n = len(px)
    found = np.zeros(n, dtype=bool)
    xy = np.full((n, 2), np.nan)
    for _ in range(REFINE_ITERATIONS):
        sides = np.linalg.norm(np.roll(px, -1, axis=0) - px, axis=1)
        lines = []
        for points in _edge_points(gray, px, float(window_px(sides))):
            normalized = undistort_pixels(points, camera, distortion)
            normalized = normalized[np.isfinite(normalized).all(axis=1)]
            lines.append(_fit_line(normalized) if len(normalized) >= MIN_EDGE_POINTS else None)
        found = np.zeros(n, dtype=bool)
        for k in range(n):  # corner k joins side k - 1 (from corner k - 1) and side k
            if lines[k - 1] is None or lines[k] is None:
                continue
            A = np.array([lines[k - 1][0], lines[k][0]])
            if abs(np.linalg.det(A)) < MIN_TURN:
                continue
            xy[k] = np.linalg.solve(A, [lines[k - 1][1], lines[k][1]])
            found[k] = True
        new = px.copy()
        new[found] = camera.normalized_to_pixel(distort_normalized(xy[found], distortion))
        moved = np.linalg.norm(new - start, axis=1)
        found &= np.isfinite(new).all(axis=1) & (moved <= max_shift_px)
        xy[~found] = np.nan
        px = np.where(found[:, None], new, px)
    return xy, px, found


def _edge_points(gray: np.ndarray, px: np.ndarray, window: float) -> list[np.ndarray]:
    """Sub-pixel points of the dark-to-light edge near each side of the polygon ``px``
    (N, 2), side k from corner k to k + 1: N arrays (K_k, 2). Along a side, every pixel, the
    crossing of the profile across it (from ``window`` px inside to ``window`` px outside),
    where the profile's mean puts it."""
    n = len(px)
    d = np.roll(px, -1, axis=0) - px
    length = np.linalg.norm(d, axis=1)
    d = d / np.maximum(length, 1e-12)[:, None]
    # Outwards: (dy, -dx) for corners with a positive signed area (x right, y down: clockwise
    # on the screen), (-dy, dx) otherwise.
    x, y = px[:, 0], px[:, 1]
    positive = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    normal = d[:, ::-1] * ([1.0, -1.0] if positive else [-1.0, 1.0])
    t = [np.arange(window + 1.0, L - window - 1.0 + 1e-9, EDGE_STEP_PX) for L in length]
    side = np.repeat(np.arange(n), [len(t_k) for t_k in t])
    t = np.concatenate(t)
    s = np.linspace(-window, window, 2 * int(np.ceil(window / PROFILE_STEP_PX)) + 1)
    h, w = gray.shape
    on_edge = px[side] + t[:, None] * d[side]
    ends = on_edge[:, None, :] + s[[0, -1], None] * normal[side][:, None, :]
    keep = ((ends >= 0) & (ends <= [w - 1, h - 1])).all(axis=(1, 2))  # in the image
    side, on_edge, normals = side[keep], on_edge[keep], normal[side[keep]]
    if len(side) == 0:
        return [np.zeros((0, 2))] * n
    map_x, map_y = ((on_edge[:, i, None] + s * normals[:, i, None]).astype(np.float32)
                    for i in (0, 1))
    profiles = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR)
    dark, light = profiles[:, :2].mean(axis=1), profiles[:, -2:].mean(axis=1)
    contrast = light - dark
    clear = (contrast > MIN_CONTRAST) & (contrast > 0.5 * np.median(contrast))
    f = np.clip((profiles - dark[:, None]) / np.maximum(contrast, 1.0)[:, None], 0.0, 1.0)
    # A step at e over [-window, window] has the mean window - e: any symmetric blur keeps it.
    e = window - np.trapezoid(f, dx=s[1] - s[0], axis=1)
    points = on_edge + e[:, None] * normals
    return [points[clear & (side == k)] for k in range(n)]


def _fit_line(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The total least-squares line of points (K, 2): its unit normal n and offset c, n.x = c."""
    mean = xy.mean(axis=0)
    d = xy - mean
    _, vectors = np.linalg.eigh(d.T @ d)
    normal = vectors[:, 0]
    return normal, float(normal @ mean)


def plane_depths(depth: np.ndarray, polygons: list[np.ndarray], xy: np.ndarray,
                 camera: PinholeCamera, distortion, samples: int = 12) -> np.ndarray:
    """The depth of each normalized point ``xy`` (N, 2) on the plane fitted to the depth
    image over the interiors of ``polygons`` (each (K, 2) pixels): 1/Z is affine in the
    normalized coordinates on a plane. 0 where there is no fit."""
    u = np.linspace(0.15, 0.85, samples)
    samples_px = np.vstack([interior_points(polygon, u) for polygon in polygons])
    cols = np.clip(np.rint(samples_px[:, 0]).astype(int), 0, depth.shape[1] - 1)
    rows = np.clip(np.rint(samples_px[:, 1]).astype(int), 0, depth.shape[0] - 1)
    Z = depth[rows, cols].astype(float)
    s = undistort_pixels(samples_px, camera, distortion)
    ok = np.isfinite(Z) & (Z > 0) & np.isfinite(s).all(axis=1)
    if ok.sum() < 3:
        return np.zeros(len(xy))
    A = np.column_stack([s[ok], np.ones(ok.sum())])
    plane, *_ = np.linalg.lstsq(A, 1.0 / Z[ok], rcond=None)
    inverse = np.column_stack([xy, np.ones(len(xy))]) @ plane
    with np.errstate(divide="ignore"):
        return np.where(inverse > 0, 1.0 / inverse, 0.0)


def interior_points(polygon: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points inside the polygon (K, 2): in each triangle (centroid, corner k, corner k + 1),
    those at fractions ``u`` (in (0, 1)) from the centroid towards the side, spread along it."""
    polygon = np.asarray(polygon, dtype=float)
    centre = polygon.mean(axis=0)
    a, b = np.meshgrid(u, u)
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    return np.vstack([centre + a * ((1 - b) * (p - centre) + b * (q - centre))
                      for p, q in zip(polygon, np.roll(polygon, -1, axis=0))])
