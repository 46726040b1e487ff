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

import cv2
import numpy as np

from cameras.corner_extractor import CornerExtractor
from cameras.feature_extractor import ExtractorSettings
from cameras.polygon_edges import refine_polygon
from ibvs.camera import PinholeCamera

DEPTH_SOURCES = ("depth_image", "constant")
WINDOW_FRACTION = 0.15  # of the shortest side: the half-width of the edge profiles
MAX_WINDOW_PX = 8.0
MAX_SHIFT_FRACTION = 0.25  # of the shortest side: how far a corner may move from its guess
APPROXIMATION = (0.01, 0.02, 0.03, 0.05)  # contour simplifications tried, of its perimeter


class PolygonExtractor(CornerExtractor):
    """Finds the N corners of the dark polygon whose desired normalized image is
    ``desired_features`` (2N, the corners in order around it) and outputs them as features
    with their depths, at ``period`` seconds (`CornerExtractor`'s outputs).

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

    - ``depths``: on the plane fitted to the depth image over the polygon, or
      ``constant_depth``.
    - ``visible``: 1 for the corners found in the last frame (both their sides).
    """

    def __init__(self, camera: PinholeCamera, desired_features, period: float,
                 settings: ExtractorSettings | None = None,
                 believed: PinholeCamera | None = None, distortion=()):
        s_desired = np.asarray(desired_features, dtype=float).reshape(-1, 2)
        super().__init__(camera, period, settings or ExtractorSettings(
            depth_source="constant"), DEPTH_SOURCES, s_desired, "a polygon", believed,
            distortion)
        self._reference_px = self.to_pixels(s_desired)

    def find_corners(self, gray, px, tracked):
        # Near the last frame's corners; else (or when that loses the polygon) found anew.
        for guess in ([px] if tracked.any() else []) + [None]:
            guess = self._acquire(gray) if guess is None else guess
            if guess is None:
                break
            xy, px_new, found = self._refine(gray, guess)
            if found.sum() >= 3:
                return xy, px_new, found, [np.where(found[:, None], px_new, px)]
        return np.full_like(px, np.nan), px, np.zeros(len(px), dtype=bool), []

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
