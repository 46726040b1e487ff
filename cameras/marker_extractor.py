"""The marker extractor: fiducial markers in a color image -> their corners as features s and
depths Z (the board's pose is the measurement chain's: `cameras.pose_estimation`).

It mirrors `cameras.feature_extractor.FeatureExtractor` (the same ``features``, ``depths``,
``visible`` and ``status`` outputs, one periodic update at the camera rate, which is the only
place the image is evaluated) so the same controller reads either. It never raises at run time:
a marker out of view, occluded or too small to read just loses its four corners.

Corners. RenderEngineVtk point-samples the scene (no multisampling) and then runs FXAA, which
greys the pixels near a black square's corner, so detectors that refine a corner from the
pixels around it are biased (OpenCV's CORNER_REFINE_SUBPIX is off by 0.3 to 0.4 px RMS). The
default refinement, ``edges``, fits a line to each side of the marker's black square instead,
from the sub-pixel edge crossings along it (the mean of each normal profile, which any
symmetric blur leaves in place), in undistorted normalized coordinates so the lens's curvature
does not bend it, and intersects the lines (0.01 to 0.02 px RMS at 0.5 m; a texture finer than
the image aliases, see `cameras.markers`). The cv2.aruco refinements remain to compare against.
"""

import cv2
import numpy as np

from cameras.corner_extractor import CornerExtractor, CornerStatus
from cameras.feature_extractor import ExtractorSettings
from cameras.lens import undistort_pixels
from cameras.markers import MarkerBoardConfig, corner_points
from cameras.polygon_edges import refine_polygon
from ibvs.camera import PinholeCamera
from ibvs.depth_estimation import DepthEstimation

# Where the depths come from: the depth image (the board's plane fitted to it), the motion
# (estimated), else the constant (`pose`: the measurement chain replaces them).
DEPTH_SOURCES = ("depth_image", "constant", "estimated", "pose")
_CV_REFINEMENT = {"edges": cv2.aruco.CORNER_REFINE_NONE,
                  "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
                  "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
                  "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG}
# CORNER_REFINE_APRILTAG reports AprilTag's pixel coordinates, which put a pixel's centre at
# (0.5, 0.5) where OpenCV's (and this project's) put it at (0, 0).
APRILTAG_PIXEL_CENTRE = 0.5

# The edge refinement: each side's normal profile spans EDGE_WINDOW_CELLS cells either side
# of the edge (within the black border and the quiet zone), at most MAX_WINDOW_PX.
EDGE_WINDOW_CELLS = 0.4
MAX_WINDOW_PX = 8.0


MarkerStatus = CornerStatus  # OK: every marker found; PARTIAL: some; LOST: none


class MarkerExtractor(CornerExtractor):
    """Finds the markers of ``board`` and outputs their N = 4M corners (`corner_points`'
    order: markers by ascending id, cv2.aruco's corner order) as features and their depths,
    at ``period`` seconds, with the settings ``corner_refinement`` and ``depth_source`` (one
    of DEPTH_SOURCES) of the shared `ExtractorSettings` (`CornerExtractor`'s outputs).

    .. pydrake_system::

        name: MarkerExtractor
        input_ports:
        - color_image
        - depth_image (when depth_source is depth_image)
        - camera_twist (when depth_source is estimated)
        output_ports:
        - features
        - depths
        - visible
        - status
        - features_px
        - depth_status (when depth_source is estimated)

    - ``color_image``: dark markers on a light board.
    - ``depths``: from the depth image's plane over the markers found, estimated from the
      motion (as the dot extractor's), or ``constant_depth``.
    - ``visible``: 1 for the corners of the markers found in the last frame.

    Before the first frame the features and pixels are those of the board seen from
    X_TC = (0, 0, -constant_depth), unrotated.
    """

    def __init__(self, camera: PinholeCamera, board: MarkerBoardConfig, period: float,
                 settings: ExtractorSettings | None = None,
                 believed: PinholeCamera | None = None, distortion=(),
                 estimation: DepthEstimation | None = None):
        board.validate()
        settings = settings or ExtractorSettings(depth_source="constant")
        settings.validate()  # before its constant depth makes the first features
        points = corner_points(board)
        super().__init__(camera, period, settings, DEPTH_SOURCES,
                         points[:, :2] / settings.constant_depth, "a marker board",
                         believed, distortion, estimation)
        self._points = points
        self._index = {m.id: k for k, m in enumerate(board.ordered_markers())}
        self._cells = board.aruco_dictionary().markerSize + 2
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = _CV_REFINEMENT[settings.corner_refinement]
        self._detector = cv2.aruco.ArucoDetector(board.aruco_dictionary(), parameters)

    def find_corners(self, gray, px, tracked):
        n = len(self._points)
        xy, px, found = np.full((n, 2), np.nan), px.copy(), np.zeros(n, dtype=bool)
        markers = self._find(gray)
        for k, (xy_k, px_k) in markers.items():
            rows = slice(4 * k, 4 * k + 4)
            xy[rows], px[rows], found[rows] = xy_k, px_k, True
        return xy, px, found, [px[4 * k:4 * k + 4] for k in markers]

    def _find(self, gray: np.ndarray) -> dict:
        """{marker index: (its corners normalized (4, 2), in pixels (4, 2))} for the board's
        markers found once each in ``gray``, their corners refined."""
        try:
            corners, ids, _ = self._detector.detectMarkers(gray)
        except cv2.error:
            return {}
        if ids is None:
            return {}
        ids = ids.ravel().tolist()
        found = {}
        image = None
        for marker_id, c in zip(ids, corners):
            if marker_id not in self._index or ids.count(marker_id) > 1:
                continue  # not on the board, or ambiguous
            px = c.reshape(4, 2).astype(float)
            if self._settings.corner_refinement == "edges":
                image = gray.astype(np.float32) if image is None else image
                refined = refine_edges(image, px, self._cells, self._believed,
                                       self._distortion)
                if refined is None:
                    continue
                xy, px = refined
            else:
                if self._settings.corner_refinement == "apriltag":
                    px -= APRILTAG_PIXEL_CENTRE
                xy = undistort_pixels(px, self._believed, self._distortion)
                if not np.isfinite(xy).all():
                    continue  # where the believed lens has no inverse
            found[self._index[marker_id]] = (xy, px)
        return found

def refine_edges(gray: np.ndarray, px: np.ndarray, cells: int, camera: PinholeCamera,
                 distortion=()) -> tuple[np.ndarray, np.ndarray] | None:
    """A marker's corners from its four sides (`cameras.polygon_edges.refine_polygon`): ``px``
    (4, 2), its corners in pixels to within a pixel or so, in cv2.aruco's order; ``cells``
    the cells across it (border included), which size the profiles (EDGE_WINDOW_CELLS of a
    cell, at most MAX_WINDOW_PX). Returns (the corners normalized (4, 2), in pixels (4, 2)),
    or None when a side has too few clear edge points or a corner wanders off by more than
    half a cell."""
    px = np.asarray(px, dtype=float)
    cell = np.linalg.norm(np.roll(px, -1, axis=0) - px, axis=1).min() / cells
    xy, px, found = refine_polygon(
        gray, px, camera, distortion,
        lambda sides: np.clip(EDGE_WINDOW_CELLS * sides.min() / cells, 1.0, MAX_WINDOW_PX),
        0.5 * cell)
    return (xy, px) if found.all() else None
