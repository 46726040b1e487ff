"""Dot detection and correspondence (numpy + OpenCV, no Drake).

- `detect_blobs`: dark, compact blobs of a grayscale image (threshold, outer contours); sub-pixel
  centroids are darkness-weighted image moments (pixel centres at integer coordinates).
- `acquire`: the initial correspondence of blobs to the N reference dots, for any rotation,
  scale and translation of the pattern: it tries the similarity transforms that map every pair
  of reference dots onto every pair of blobs and keeps the one whose dots land on blobs of the
  right relative size (the larger marker dot breaks the symmetry of a square).
- `track`: frame-to-frame correspondence: each dot keeps the nearest blob within a gate of its
  last position; a lost dot is looked for where a similarity fit of the others puts it.

Each dot gets a `PointStatus`; a dot counts as visible only when its blob is complete: not on
the image border, not merged with another blob, not shrunk by an occlusion.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import cv2
import numpy as np

MAX_ACQUIRE_BLOBS = 16  # acquisition tries O(N^2 M^2) hypotheses; keep M bounded
UNMATCHED_COST = 10.0  # in squared residuals (of at most 1 each)
TIE_BREAK = 1e-3  # per radian of rotation: equal dots in a symmetric layout keep the nearest
RING_PX = 2  # the background ring around a blob for its weighted centroid
MIN_CONTRAST = 10.0  # gray levels; below it the centroid is the plain pixel mean
_RING_KERNEL = np.ones((2 * RING_PX + 1, 2 * RING_PX + 1), np.uint8)
_EDGE_KERNEL = np.ones((3, 3), np.uint8)


class PointStatus(IntEnum):
    """Why a dot is or is not visible in the current frame."""

    TRACKED = 0  # matched to a complete blob
    OUT_OF_VIEW = 1  # its blob touches the image border, or it is predicted off the image
    OCCLUDED = 2  # predicted inside the image with no blob there, or its blob shrank
    MERGED = 3  # its blob grew or is shared with another dot
    LOST = 4  # no blob and no prediction (too few dots seen to predict it)


class Blobs(NamedTuple):
    """Blobs of one image, M of them."""

    centroids: np.ndarray  # (M, 2) pixel coordinates (u, v)
    areas: np.ndarray  # (M,) pixels
    boxes: np.ndarray  # (M, 4) x, y, width, height of the bounding box
    on_border: np.ndarray  # (M,) bool: touches the image border
    masks: list  # (M,) (x0, y0, inside): the blob's pixels in a window at (x0, y0)


class Tracks(NamedTuple):
    """The state of the N dots after a frame."""

    px: np.ndarray  # (N, 2) pixel position; when not visible, predicted from the others
    visible: np.ndarray  # (N,) bool
    areas: np.ndarray  # (N,) blob area when last seen, px (0 = never seen)
    status: np.ndarray  # (N,) PointStatus
    blob: np.ndarray  # (N,) index of the dot's blob in this frame's Blobs, -1 if none
    spurious: int  # blobs matched to no dot


def detect_blobs(gray: np.ndarray, threshold: float, min_area: int, max_area: int,
                 max_elongation: float = 4.0) -> Blobs:
    """Blobs of pixels darker than ``threshold`` with ``min_area <= area <= max_area`` and an
    elongation (major over minor axis of their second moments) up to ``max_elongation``: a
    dot seen at up to about 75 degrees, not an edge or a line.

    The centroid weighs each pixel of the blob and of a two-pixel ring around it by its
    darkness between the mean of the ring's outer pixels (background) and the blob's mean (dot),
    so that the partly covered pixels of an anti-aliased edge count for what they cover."""
    _, mask = cv2.threshold(gray, threshold - 0.5, 1, cv2.THRESH_BINARY_INV)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    h, w = gray.shape
    blobs = []
    for contour in contours:
        x, y, bw, bh = cv2.boundingRect(contour)
        if bw * bh < min_area:
            continue
        x0, y0 = max(x - RING_PX, 0), max(y - RING_PX, 0)
        x1, y1 = min(x + bw + RING_PX, w), min(y + bh + RING_PX, h)
        inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(inside, [contour], -1, 1, -1, offset=(-x0, -y0))
        inside &= mask[y0:y1, x0:x1]
        area = int(np.count_nonzero(inside))
        if not min_area <= area <= max_area:
            continue
        centroid, elongation = _moments(gray[y0:y1, x0:x1], inside)
        if elongation <= max_elongation:
            blobs.append((centroid + (x0, y0), area, (x, y, bw, bh), (x0, y0, inside)))
    if not blobs:
        return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 4), int), np.zeros(0, bool), [])
    centroids, areas, boxes, masks = zip(*blobs)
    boxes = np.array(boxes)
    on_border = ((boxes[:, 0] == 0) | (boxes[:, 1] == 0) | (boxes[:, 0] + boxes[:, 2] == w)
                 | (boxes[:, 1] + boxes[:, 3] == h))
    return Blobs(np.array(centroids), np.array(areas, float), boxes, on_border, list(masks))


def _moments(window: np.ndarray, inside: np.ndarray) -> tuple[np.ndarray, float]:
    """The darkness-weighted centroid (u, v) of a blob in its window (see `detect_blobs`) and
    its elongation."""
    near = cv2.dilate(inside, _RING_KERNEL)
    ring = near - cv2.dilate(inside, _EDGE_KERNEL)
    background = cv2.mean(window, ring)[0] if ring.any() else 255.0
    dot = cv2.mean(window, inside)[0]
    if background - dot < MIN_CONTRAST:
        weight = inside.astype(np.float32)
    else:
        darkness = (background - window.astype(np.float32)) / (background - dot)
        weight = np.clip(darkness, 0.0, 1.0) * near
    m = cv2.moments(weight)
    half_trace = 0.5 * (m["mu20"] + m["mu02"])
    spread = np.hypot(0.5 * (m["mu20"] - m["mu02"]), m["mu11"])
    elongation = np.sqrt((half_trace + spread) / max(half_trace - spread, 1e-12))
    return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]]), float(elongation)


def no_tracks(reference_px: np.ndarray) -> Tracks:
    """The tracks before any dot has been seen (positions: the reference)."""
    n = len(reference_px)
    return Tracks(np.array(reference_px, dtype=float).reshape(n, 2), np.zeros(n, bool),
                  np.zeros(n), np.full(n, PointStatus.LOST, dtype=int), np.full(n, -1), 0)


def _as_complex(p: np.ndarray) -> np.ndarray:
    return p[..., 0] + 1j * p[..., 1]


def acquire(blobs: Blobs, reference_px: np.ndarray, relative_areas: np.ndarray,
            tolerance: float = 0.45, area_weight: float = 2.0) -> np.ndarray:
    """The blob index of each reference dot (N,), -1 where none; all -1 if fewer than two
    complete blobs. ``tolerance`` is the largest residual as a fraction of the smallest distance
    between reference dots (after scaling); ``area_weight`` weighs the spread of
    ``log(area / relative_area)`` over the matched dots against the squared residuals; each
    dot left unmatched costs ``UNMATCHED_COST``, so the hypothesis that matches most dots wins
    and the sizes decide between the symmetric ones (then the smallest rotation)."""
    n = len(reference_px)
    candidates = np.flatnonzero(~blobs.on_border)
    if len(candidates) > MAX_ACQUIRE_BLOBS:  # keep the blobs closest to the typical size
        log_a = np.log(blobs.areas[candidates])
        candidates = candidates[np.argsort(np.abs(log_a - np.median(log_a)))[:MAX_ACQUIRE_BLOBS]]
    if len(candidates) < 2:
        return np.full(n, -1)
    if len(candidates) == n >= 4:
        in_order = acquire_in_perspective(blobs.centroids[candidates], blobs.areas[candidates],
                                          reference_px, relative_areas)
        if in_order is not None:
            return candidates[in_order]
    q = _as_complex(np.asarray(reference_px, dtype=float))
    p = _as_complex(blobs.centroids[candidates])
    log_area = np.log(blobs.areas[candidates])
    log_rel = np.log(np.asarray(relative_areas, dtype=float))
    pairs_i, pairs_j = np.triu_indices(n, 1)
    blobs_a, blobs_b = np.nonzero(~np.eye(len(p), dtype=bool))
    i, j = np.repeat(pairs_i, len(blobs_a)), np.repeat(pairs_j, len(blobs_a))
    a, b = np.tile(blobs_a, len(pairs_i)), np.tile(blobs_b, len(pairs_i))
    scale = (p[b] - p[a]) / (q[j] - q[i])  # rotation and scale, as a complex number (H,)
    predicted = scale[:, None] * (q[None, :] - q[i][:, None]) + p[a][:, None]  # (H, N)
    spacing = np.min(np.abs(q[:, None] - q[None, :]) + np.diag(np.full(n, np.inf)))
    gate = tolerance * spacing * np.abs(scale)  # (H,)
    distance = np.abs(predicted[:, :, None] - p[None, None, :])  # (H, N, M)
    nearest = np.argmin(distance, axis=2)  # (H, N)
    residual = np.take_along_axis(distance, nearest[:, :, None], axis=2)[:, :, 0] / gate[:, None]
    matched = residual < 1.0
    # a blob claimed by two dots counts for neither
    claims = (nearest[:, :, None] == nearest[:, None, :]) & matched[:, :, None] & matched[:, None]
    matched &= claims.sum(axis=2) == 1
    size = np.where(matched, log_area[nearest] - log_rel[None, :], np.nan)
    centre = np.nanmedian(np.where(matched.any(axis=1, keepdims=True), size, 0.0), axis=1)
    spread = np.nansum(np.abs(size - centre[:, None]), axis=1)
    cost = (np.where(matched, residual ** 2, UNMATCHED_COST).sum(axis=1)
            + area_weight * spread + TIE_BREAK * np.abs(np.angle(scale)))
    best = int(np.argmin(cost))
    found = matched[best]
    assignment = np.where(found, nearest[best], -1)
    if 3 <= np.count_nonzero(found) < n:  # perspective: look again where an affine fit says
        ref = np.column_stack([reference_px, np.ones(n)])
        blob_px = blobs.centroids[candidates]
        A = np.linalg.lstsq(ref[found], blob_px[assignment[found]], rcond=None)[0]
        distance = np.linalg.norm((ref @ A)[:, None] - blob_px[None], axis=2)
        for k in np.flatnonzero(~found):
            m = int(np.argmin(distance[k]))
            if distance[k, m] < gate[best] and m not in assignment:
                assignment[k] = m
    return np.where(assignment >= 0, candidates[np.maximum(assignment, 0)], -1)


def acquire_in_perspective(centroids: np.ndarray, areas: np.ndarray, reference_px: np.ndarray,
                           relative_areas: np.ndarray, margin: float = 0.3) -> np.ndarray | None:
    """The blob of each reference dot when there are exactly as many blobs as dots, all in
    convex position, seen from the front at any rotation and any perspective (a steep tilt at
    close range makes near dots look larger than the marker: a similarity fit of sizes fails
    there). A homography keeps the cyclic order of a convex polygon, so the candidates are the
    N cyclic shifts of the angular order; each is scored by how well the blob areas match the
    relative areas once scaled by the homography's local area change, ``det(H)/(h3 . p)^3``.
    Returns None when the dots are not in convex position or no shift wins by ``margin`` (in
    log area), e.g. for a pattern with no marker."""
    n = len(reference_px)
    reference_px = np.asarray(reference_px, dtype=float)
    ref_order, blob_order = _convex_order(reference_px), _convex_order(centroids)
    if ref_order is None or blob_order is None:
        return None
    ref = reference_px[ref_order]
    ref_h = np.column_stack([ref, np.ones(n)])
    log_rel = np.log(np.asarray(relative_areas, dtype=float)[ref_order])
    spreads = []
    for shift in range(n):
        blobs_in_order = np.roll(blob_order, -shift)
        H, _ = cv2.findHomography(ref, centroids[blobs_in_order], 0)
        if H is None:
            spreads.append(np.inf)
            continue
        w = ref_h @ H[2]
        local_scale = np.abs(np.linalg.det(H) / w ** 3)
        size = np.log(areas[blobs_in_order]) - log_rel - np.log(local_scale)
        spreads.append(float(size.max() - size.min()))
    ranked = np.argsort(spreads)
    if not spreads[ranked[0]] + margin < spreads[ranked[1]]:
        return None
    assignment = np.empty(n, dtype=int)
    assignment[ref_order] = np.roll(blob_order, -ranked[0])
    return assignment


def _convex_order(points: np.ndarray) -> np.ndarray | None:
    """Indices of ``points`` in counter-clockwise order (image axes) if they are the vertices
    of a convex polygon, else None."""
    hull = cv2.convexHull(points.astype(np.float32), returnPoints=False)
    if hull is None or len(hull) != len(points):
        return None
    order = hull.reshape(-1)
    x, y = points[order].T
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        order = order[::-1]
    return order


def _fit_similarity(source: np.ndarray, target: np.ndarray):
    """Least-squares complex similarity ``z -> s z + t`` mapping ``source`` onto ``target``
    (complex arrays, at least two distinct points)."""
    ms, mt = source.mean(), target.mean()
    ds, dt = source - ms, target - mt
    s = np.vdot(ds, dt) / np.vdot(ds, ds).real
    return s, mt - s * ms


def track(blobs: Blobs, previous: Tracks, reference_px: np.ndarray, relative_areas: np.ndarray,
          image_size: tuple[int, int], gate_px: float, area_ratio: float) -> Tracks:
    """The tracks after this frame. With fewer than two dots visible in ``previous`` it starts
    over with `acquire` (which uses ``relative_areas``). A dot's blob must be within
    ``gate_px`` of where the dot was and keep its area within a factor ``area_ratio`` of the
    area last seen."""
    n = len(reference_px)
    relative_areas = np.asarray(relative_areas, dtype=float)
    q = _as_complex(np.asarray(reference_px, dtype=float))
    if np.count_nonzero(previous.visible) < 2:
        assignment = acquire(blobs, reference_px, relative_areas)
        found = assignment >= 0
        predicted = np.full(n, np.nan + 0j)
        if np.count_nonzero(found) >= 2:
            s, t = _fit_similarity(q[found], _as_complex(blobs.centroids[assignment[found]]))
            predicted = s * q + t
        return _predict_hidden(q, _classify(blobs, previous, assignment, predicted, area_ratio,
                                            image_size, relative_areas, fresh=True))
    last = _as_complex(previous.px)
    s, t = _fit_similarity(q[previous.visible], last[previous.visible])
    predicted = np.where(previous.visible, last, s * q + t)
    distance = np.abs(predicted[:, None] - _as_complex(blobs.centroids)[None, :])  # (N, M)
    assignment = np.full(n, -1)
    taken = np.zeros(len(blobs.areas), bool)
    for k, m in zip(*np.unravel_index(np.argsort(distance, axis=None), distance.shape)):
        if distance[k, m] >= gate_px:
            break
        if assignment[k] < 0 and not taken[m]:
            assignment[k], taken[m] = m, True
    # a dot with no blob of its own whose nearest blob is within the gate may share it
    shared = np.full(n, -1)
    if len(blobs.areas):
        nearest = np.argmin(distance, axis=1)
        near = (assignment < 0) & (distance[np.arange(n), nearest] < gate_px)
        shared[near] = nearest[near]
    return _predict_hidden(q, _classify(blobs, previous, assignment, predicted, area_ratio,
                                        image_size, relative_areas, shared=shared))


def _predict_hidden(q: np.ndarray, tracks: Tracks) -> Tracks:
    """Puts the dots not visible where a similarity fit of the visible ones to the reference
    ``q`` (complex) places them, when at least two are visible."""
    if np.count_nonzero(tracks.visible) < 2 or np.all(tracks.visible):
        return tracks
    s, t = _fit_similarity(q[tracks.visible], _as_complex(tracks.px[tracks.visible]))
    fit = s * q + t
    px = np.where(tracks.visible[:, None], tracks.px, np.column_stack([fit.real, fit.imag]))
    return tracks._replace(px=px)


def _classify(blobs: Blobs, previous: Tracks, assignment: np.ndarray, predicted: np.ndarray,
              area_ratio: float, image_size: tuple[int, int], relative_areas: np.ndarray,
              fresh: bool = False, shared: np.ndarray | None = None) -> Tracks:
    """The tracks given each dot's blob (``assignment``, -1 = none), its predicted position
    (complex, NaN = unknown) and the blob it shares with another dot (``shared``, -1 = none).
    ``fresh``: just acquired, so there is no area to compare with. A dot not seen keeps the
    area the seen ones say it has now (their areas scaled by ``relative_areas``), so that it is
    found again however long it was hidden while the camera moved."""
    n = len(assignment)
    w, h = image_size
    has = assignment >= 0
    m = np.where(has, assignment, 0)
    if len(blobs.areas):
        centroids, area, on_border = blobs.centroids[m], blobs.areas[m], blobs.on_border[m]
    else:
        centroids, area, on_border = np.zeros((n, 2)), np.zeros(n), np.zeros(n, bool)
    area = np.where(has, area, 0.0)
    expected = area if fresh else previous.areas
    ratio = np.divide(area, expected, out=np.ones(n), where=has & (expected > 0))
    merged = has & (ratio > area_ratio)
    if shared is not None:
        merged |= (shared >= 0) & np.isin(shared, assignment[merged])
    px_pred = np.column_stack([predicted.real, predicted.imag])
    known = np.isfinite(px_pred[:, 0])
    in_image = ((px_pred[:, 0] >= 0) & (px_pred[:, 0] <= w - 1)
                & (px_pred[:, 1] >= 0) & (px_pred[:, 1] <= h - 1))
    status = np.full(n, PointStatus.LOST, dtype=int)
    status[known & in_image] = PointStatus.OCCLUDED
    status[known & ~in_image] = PointStatus.OUT_OF_VIEW
    status[has] = PointStatus.TRACKED
    status[has & (ratio < 1.0 / area_ratio)] = PointStatus.OCCLUDED
    status[has & on_border] = PointStatus.OUT_OF_VIEW
    status[merged] = PointStatus.MERGED
    visible = status == PointStatus.TRACKED
    estimate = np.where(known[:, None], px_pred, previous.px)
    px = np.where(visible[:, None], centroids, estimate)
    areas = np.where(visible, area, previous.areas)
    if np.any(visible) and not np.all(visible):
        scale = float(np.median(area[visible] / relative_areas[visible]))
        areas = np.where(visible, area, scale * relative_areas)
    spurious = len(blobs.areas) - len(np.unique(assignment[has]))
    return Tracks(px, visible, areas, status, np.where(visible, assignment, -1), spurious)
