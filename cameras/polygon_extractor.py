"""The polygon extractor: a dark polygon on a light board in a color image -> its corners as
features s and depths Z, for the features that the polygon's edges and region make
(``features: lines``, ``moments``).

Each side's line is fitted to the edge crossings along it and consecutive lines intersected
(`cameras.polygon_edges`), near where the corners were in the last frame; the first frame,
and any frame after the polygon was lost, finds the polygon as the largest dark region's
contour simplified to N corners, matched to the desired image's corners up to a similarity
(which corner is which: the cyclic order that fits best). A side that is not found (out of
the image, occluded) loses its two corners, as a dot is lost. The outputs are the dot
extractor's (`cameras.feature_extractor`), so the same controller reads either.
"""

import time
from enum import IntEnum

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from cameras.feature_extractor import ExtractorSettings, FrameTimes, to_gray
from cameras.held_state import HeldState
from cameras.lens import distort_normalized
from cameras.polygon_edges import plane_depths, refine_polygon
from ibvs.camera import PinholeCamera
from ibvs.validation import FieldError, require_positive

DEPTH_SOURCES = ("depth_image", "constant")
WINDOW_FRACTION = 0.15  # of the shortest side: the half-width of the edge profiles
MAX_WINDOW_PX = 8.0
MAX_SHIFT_FRACTION = 0.25  # of the shortest side: how far a corner may move from its guess
APPROXIMATION = (0.01, 0.02, 0.03, 0.05)  # contour simplifications tried, of its perimeter


class PolygonStatus(IntEnum):
    """The ``status`` output."""

    OK = 0  # every corner found
    PARTIAL = 1  # some corners not found
    LOST = 2  # no corner found
    NO_IMAGE = 3  # no frame processed yet


class PolygonExtractor(LeafSystem):
    """Finds the N corners of the dark polygon whose desired normalized image is
    ``desired_features`` (2N, the corners in order around it) and outputs them as features
    with their depths, at ``period`` seconds.

    .. pydrake_system::

        name: PolygonExtractor
        input_ports:
        - color_image
        - depth_image (when depth_source is depth_image)
        output_ports:
        - features
        - depths
        - visible
        - status
        - features_px

    - ``features``: s (2N), the corners normalized through ``believed`` and ``distortion``
      (what the controller believes of the camera).
    - ``depths``: Z (N), m: on the plane fitted to the depth image over the polygon, or
      ``constant_depth``; the last valid depth where there is none.
    - ``visible``: N values, 1 for the corners found in the last frame (both their sides).
      A corner not found keeps its last feature and pixel.
    - ``status``: one `PolygonStatus` value.
    - ``features_px``: the corners in pixels (2N).
    """

    Status = PolygonStatus

    def __init__(self, camera: PinholeCamera, desired_features, period: float,
                 settings: ExtractorSettings | None = None,
                 believed: PinholeCamera | None = None, distortion=()):
        super().__init__()
        self._settings = settings = settings or ExtractorSettings(depth_source="constant")
        settings.validate()
        if settings.depth_source not in DEPTH_SOURCES:
            raise FieldError("depth_source", f"must be one of {', '.join(DEPTH_SOURCES)} "
                             f"with a polygon (got {settings.depth_source!r})")
        require_positive("period", period)
        self._camera, self._believed = camera, believed or camera
        self._distortion = tuple(distortion)
        s_desired = np.asarray(desired_features, dtype=float).reshape(-1, 2)
        n = len(s_desired)
        self._reference_px = self._to_pixels(s_desired)
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._depth = None
        if settings.depth_source == "depth_image":
            self._depth = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(camera.width, camera.height)))
        initial = {
            "features": s_desired.reshape(-1),
            "depths": np.full(n, settings.constant_depth),
            "visible": np.zeros(n),
            "status": [float(PolygonStatus.NO_IMAGE)],
            "features_px": self._reference_px.reshape(-1),
        }
        self._held = HeldState(self, initial)
        self._times = FrameTimes(self)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @property
    def camera(self) -> PinholeCamera:
        return self._camera

    def stats(self, context) -> dict:
        """``frames_rendered``, ``render_time_s`` and ``extract_time_s`` so far."""
        return self._times.stats(context)

    def _to_pixels(self, xy) -> np.ndarray:
        return self._believed.normalized_to_pixel(distort_normalized(xy, self._distortion))

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        color = self._color.Eval(context)
        depth = self._depth.Eval(context) if self._depth is not None else None
        rendered = time.perf_counter()
        n = len(self._reference_px)
        xy = self._held.value(context, "features").reshape(n, 2).copy()
        px = self._held.value(context, "features_px").reshape(n, 2).copy()
        Z = self._held.value(context, "depths").copy()
        gray = to_gray(color.data)
        found = np.zeros(n, dtype=bool)
        tracked = self._held.value(context, "visible") > 0.5
        # Near the last frame's corners; else (or when that loses the polygon) found anew.
        for guess in ([px] if tracked.any() else []) + [None]:
            guess = self._acquire(gray) if guess is None else guess
            if guess is None:
                break
            xy_k, px_k, found_k = self._refine(gray, guess)
            if found_k.sum() >= 3:
                found = found_k
                xy[found], px[found] = xy_k[found], px_k[found]
                break
        if depth is not None and found.any():
            Z_plane = plane_depths(depth.data[:, :, 0], [px], xy, self._believed,
                                   self._distortion)
            valid = found & (Z_plane > 0)
            Z[valid] = Z_plane[valid]
        status = (PolygonStatus.OK if found.all() else
                  PolygonStatus.PARTIAL if found.any() else PolygonStatus.LOST)
        self._held.set(discrete_state, {
            "features": xy.reshape(-1), "depths": Z, "visible": found.astype(float),
            "status": [float(status)], "features_px": px.reshape(-1)})
        self._times.add(context, discrete_state, rendered - start,
                        time.perf_counter() - rendered)

    def _refine(self, gray: np.ndarray, guess: np.ndarray):
        shortest = np.linalg.norm(np.roll(guess, -1, axis=0) - guess, axis=1).min()
        return refine_polygon(
            gray.astype(np.float32), guess, self._believed, self._distortion,
            lambda sides: np.clip(WINDOW_FRACTION * sides.min(), 1.0, MAX_WINDOW_PX),
            max(3.0, MAX_SHIFT_FRACTION * shortest))

    def _acquire(self, gray: np.ndarray) -> np.ndarray | None:
        """The corners (N, 2) of the largest dark region wholly in the image, simplified to N
        and put in the desired image's order, or None."""
        n = len(self._reference_px)
        _, dark = cv2.threshold(gray, self._settings.threshold, 255, cv2.THRESH_BINARY_INV)
        contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        contour = max(contours, key=cv2.contourArea)
        x, y, w, h = cv2.boundingRect(contour)
        if (cv2.contourArea(contour) < self._settings.min_area_px or x == 0 or y == 0
                or x + w >= gray.shape[1] or y + h >= gray.shape[0]):
            return None  # nothing, or part of it out of the image
        perimeter = cv2.arcLength(contour, True)
        for fraction in APPROXIMATION:
            corners = cv2.approxPolyDP(contour, fraction * perimeter, True).reshape(-1, 2)
            if len(corners) == n:
                return in_reference_order(corners.astype(float), self._reference_px)
        return None


def signed_area(px: np.ndarray) -> float:
    x, y = px[:, 0], px[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def in_reference_order(corners: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``corners`` (N, 2) turned to run the way ``reference`` does and rolled to the cyclic
    order that a similarity (scale, rotation, translation) fits to it best; of orders that
    fit alike (a symmetric polygon), the one turned least."""
    if np.sign(signed_area(corners)) != np.sign(signed_area(reference)):
        corners = corners[::-1]
    z_ref = (reference[:, 0] - reference[:, 0].mean()) + 1j * (reference[:, 1]
                                                               - reference[:, 1].mean())
    fits = []
    for shift in range(len(corners)):
        rolled = np.roll(corners, -shift, axis=0)
        z = (rolled[:, 0] - rolled[:, 0].mean()) + 1j * (rolled[:, 1] - rolled[:, 1].mean())
        similarity = np.vdot(z, z_ref) / np.vdot(z, z)
        fits.append((float(np.sum(np.abs(similarity * z - z_ref) ** 2)),
                     abs(np.angle(similarity)), shift))
    best = min(misfit for misfit, _, _ in fits)
    alike = [fit for fit in fits if fit[0] <= 1.01 * best + 1e-6 * float(np.vdot(z_ref, z_ref).real)]
    return np.roll(corners, -min(alike, key=lambda fit: fit[1])[2], axis=0)
