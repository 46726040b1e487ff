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

import time
from enum import IntEnum

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from cameras.depth_estimator import EstimatedDepths
from cameras.feature_extractor import ExtractorSettings, FrameTimes, to_gray
from cameras.held_state import HeldState
from cameras.lens import distort_normalized, undistort_pixels
from cameras.markers import MarkerBoardConfig, corner_points
from ibvs.camera import PinholeCamera
from ibvs.depth_estimation import DepthEstimation
from ibvs.validation import FieldError, require_positive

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
# of the edge (within the black border and the quiet zone), at most MAX_WINDOW_PX, sampled
# every PROFILE_STEP_PX.
EDGE_WINDOW_CELLS = 0.4
MAX_WINDOW_PX = 8.0
PROFILE_STEP_PX = 0.25
EDGE_STEP_PX = 1.0  # between profiles along a side
MIN_EDGE_POINTS = 3
MIN_CONTRAST = 20.0  # gray levels between the black border and the quiet zone
# From the detector's corners (within a pixel or so) and again from the first fit's, which
# the profiles then cross square on (a third fit left the RMS error as it was, to 0.001 px).
REFINE_ITERATIONS = 2
DEPTH_SAMPLES = 12  # per side of a marker's interior, for the depth image's plane


class MarkerStatus(IntEnum):
    """The ``status`` output."""

    OK = 0  # every marker found
    PARTIAL = 1  # some markers not found
    LOST = 2  # no marker found
    NO_IMAGE = 3  # no frame processed yet


class MarkerExtractor(LeafSystem):
    """Finds the markers of ``board`` and outputs their N = 4M corners (`corner_points`'
    order: markers by ascending id, cv2.aruco's corner order) as features and their depths,
    at ``period`` seconds, with the settings ``corner_refinement`` and ``depth_source`` (one
    of DEPTH_SOURCES) of the shared `ExtractorSettings`.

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

    - ``color_image``: ImageRgba8U, dark markers on a light board.
    - ``depth_image``: ImageDepth32F (m).
    - ``features``: s (2N), normalized ``[x0, y0, x1, y1, ...]``: the corners undistorted
      through ``believed`` (intrinsics) and ``distortion`` (OpenCV's k1, k2, p1, p2, k3), what
      the controller believes of the camera (by default, the camera itself).
    - ``depths``: Z (N), m: from the depth image's plane, estimated from the motion (as the
      dot extractor's), or ``constant_depth``.
    - ``visible``: N values, 1 for the corners of the markers found in the last frame, else 0.
      A corner not visible keeps its last feature, pixel and depth.
    - ``status``: one `MarkerStatus` value.
    - ``features_px``: the corners in pixels (2N), sub-pixel.

    Before the first frame the features and pixels are those of the board seen from
    X_TC = (0, 0, -constant_depth), unrotated.
    """

    Status = MarkerStatus  # the values of the ``status`` output

    def __init__(self, camera: PinholeCamera, board: MarkerBoardConfig, period: float,
                 settings: ExtractorSettings | None = None,
                 believed: PinholeCamera | None = None, distortion=(),
                 estimation: DepthEstimation | None = None):
        super().__init__()
        board.validate()
        self._settings = settings = settings or ExtractorSettings(depth_source="constant")
        settings.validate()
        if settings.depth_source not in DEPTH_SOURCES:
            raise FieldError("depth_source", f"must be one of {', '.join(DEPTH_SOURCES)} "
                             f"with a marker board (got {settings.depth_source!r})")
        require_positive("period", period)
        self._camera, self._believed = camera, believed or camera
        self._distortion = tuple(distortion)
        self._points = corner_points(board)
        self._index = {m.id: k for k, m in enumerate(board.ordered_markers())}
        self._cells = board.aruco_dictionary().markerSize + 2
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = _CV_REFINEMENT[settings.corner_refinement]
        self._detector = cv2.aruco.ArucoDetector(board.aruco_dictionary(), parameters)
        n = len(self._points)

        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._depth = None
        if settings.depth_source == "depth_image":
            self._depth = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(camera.width, camera.height)))

        Z0 = settings.constant_depth
        s0 = self._points[:, :2] / Z0
        initial = {
            "features": s0.reshape(-1),
            "depths": np.full(n, Z0),
            "visible": np.zeros(n),
            "status": [float(MarkerStatus.NO_IMAGE)],
            "features_px": self._to_pixels(s0).reshape(-1),
        }
        self._held = HeldState(self, initial)
        self._times = FrameTimes(self)
        estimation = estimation or settings.depth_estimation(n, period, self._believed.fx)
        self._estimated = None if estimation is None else EstimatedDepths(self, estimation)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @property
    def camera(self) -> PinholeCamera:
        return self._camera

    def stats(self, context) -> dict:
        """``frames_rendered``, ``render_time_s`` (evaluating the input images, so rendering)
        and ``extract_time_s`` (detection, refinement, depths), so far in ``context``."""
        return self._times.stats(context)

    def _to_pixels(self, xy) -> np.ndarray:
        return self._believed.normalized_to_pixel(distort_normalized(xy, self._distortion))

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        color = self._color.Eval(context)
        depth = self._depth.Eval(context) if self._depth is not None else None
        rendered = time.perf_counter()
        n = len(self._points)
        xy = self._held.value(context, "features").reshape(n, 2).copy()
        px = self._held.value(context, "features_px").reshape(n, 2).copy()
        Z = self._held.value(context, "depths").copy()
        visible = np.zeros(n, dtype=bool)
        found = self._find(to_gray(color.data))
        for k, (xy_k, px_k) in found.items():
            rows = slice(4 * k, 4 * k + 4)
            xy[rows], px[rows], visible[rows] = xy_k, px_k, True
        if self._estimated is not None:
            Z = self._estimated.update(context, discrete_state, xy.reshape(-1), visible)
        elif depth is not None and found:
            Z_plane = self._plane_depths(depth.data[:, :, 0], px, found, xy)
            valid = visible & (Z_plane > 0)
            Z[valid] = Z_plane[valid]
        status = (MarkerStatus.OK if len(found) == len(self._index) else
                  MarkerStatus.PARTIAL if found else MarkerStatus.LOST)
        values = {
            "features": xy.reshape(-1),
            "depths": Z,
            "visible": visible.astype(float),
            "status": [float(status)],
            "features_px": px.reshape(-1),
        }
        self._held.set(discrete_state, values)
        self._times.add(context, discrete_state, rendered - start,
                        time.perf_counter() - rendered)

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

    def _plane_depths(self, depth: np.ndarray, px: np.ndarray, found: dict,
                      xy: np.ndarray) -> np.ndarray:
        """Each corner's depth on the board's plane fitted to the depth image over the found
        markers' interiors (1/Z is affine in the normalized coordinates on a plane); 0 where
        there is no fit."""
        u = np.linspace(0.15, 0.85, DEPTH_SAMPLES)
        a, b = np.meshgrid(u, u)
        a, b = a.ravel()[:, None], b.ravel()[:, None]
        samples = np.vstack([(1 - a) * (1 - b) * px[4 * k] + a * (1 - b) * px[4 * k + 1]
                             + a * b * px[4 * k + 2] + (1 - a) * b * px[4 * k + 3]
                             for k in found])
        cols = np.clip(np.rint(samples[:, 0]).astype(int), 0, depth.shape[1] - 1)
        rows = np.clip(np.rint(samples[:, 1]).astype(int), 0, depth.shape[0] - 1)
        Z = depth[rows, cols].astype(float)
        s = undistort_pixels(samples, self._believed, self._distortion)
        ok = np.isfinite(Z) & (Z > 0) & np.isfinite(s).all(axis=1)
        if ok.sum() < 3:
            return np.zeros(len(xy))
        A = np.column_stack([s[ok], np.ones(ok.sum())])
        plane, *_ = np.linalg.lstsq(A, 1.0 / Z[ok], rcond=None)
        inverse = np.column_stack([xy, np.ones(len(xy))]) @ plane
        with np.errstate(divide="ignore"):
            return np.where(inverse > 0, 1.0 / inverse, 0.0)


def refine_edges(gray: np.ndarray, px: np.ndarray, cells: int, camera: PinholeCamera,
                 distortion=()) -> tuple[np.ndarray, np.ndarray] | None:
    """A marker's corners from its four sides: ``px`` (4, 2), its corners in pixels to within
    a pixel or so, in cv2.aruco's order; ``cells`` the cells across it (border included).
    Each side's line is fitted, in normalized coordinates, to the edge crossings along it and
    the lines intersected, twice. Returns (the corners normalized (4, 2), in pixels
    (4, 2)), or None when a side has too few clear edge points (the image's border, poor
    contrast) or the refinement wanders off by more than half a cell."""
    start = px = np.asarray(px, dtype=float)
    cell = np.linalg.norm(np.roll(px, -1, axis=0) - px, axis=1).min() / cells
    for _ in range(REFINE_ITERATIONS):
        sides = np.linalg.norm(np.roll(px, -1, axis=0) - px, axis=1)
        window = float(np.clip(EDGE_WINDOW_CELLS * sides.min() / cells, 1.0, MAX_WINDOW_PX))
        lines = []
        for points in _edge_points(gray, px, window):
            if len(points) < MIN_EDGE_POINTS:
                return None
            xy = undistort_pixels(points, camera, distortion)
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) < MIN_EDGE_POINTS:
                return None
            lines.append(_fit_line(xy))
        normals = np.array([normal for normal, _ in lines])
        offsets = np.array([offset for _, offset in lines])
        corners = []
        for k in range(4):  # corner k joins side k - 1 (from corner k - 1) and side k
            A = normals[[k - 1, k]]
            if abs(np.linalg.det(A)) < 1e-3:
                return None
            corners.append(np.linalg.solve(A, offsets[[k - 1, k]]))
        xy = np.array(corners)
        new = camera.normalized_to_pixel(distort_normalized(xy, distortion))
        if not np.isfinite(new).all() or np.abs(new - start).max() > 0.5 * cell:
            return None
        px = new
    return xy, px


def _edge_points(gray: np.ndarray, px: np.ndarray, window: float) -> list[np.ndarray]:
    """Sub-pixel points of the black-to-light edge near each side of the quadrilateral ``px``
    (4, 2), side k from corner k to k + 1: a list of four arrays (K_k, 2). Along a side,
    every pixel, the crossing of the profile across it (from ``window`` px inside to
    ``window`` px outside), where the profile's mean puts it."""
    d = np.roll(px, -1, axis=0) - px
    length = np.linalg.norm(d, axis=1)
    d = d / length[:, None]
    normal = d[:, ::-1] * [1.0, -1.0]
    normal[np.sum(normal * (px - px.mean(axis=0)), axis=1) < 0] *= -1.0  # outwards
    t = [np.arange(window + 1.0, L - window - 1.0 + 1e-9, EDGE_STEP_PX) for L in length]
    side = np.repeat(np.arange(4), [len(t_k) for t_k in t])
    t = np.concatenate(t)
    s = np.linspace(-window, window, 2 * int(np.ceil(window / PROFILE_STEP_PX)) + 1)
    h, w = gray.shape
    on_edge = px[side] + t[:, None] * d[side]
    ends = on_edge[:, None, :] + s[[0, -1], None] * normal[side][:, None, :]
    keep = ((ends >= 0) & (ends <= [w - 1, h - 1])).all(axis=(1, 2))  # in the image
    side, on_edge, n = side[keep], on_edge[keep], normal[side[keep]]
    if len(side) == 0:
        return [np.zeros((0, 2))] * 4
    map_x, map_y = ((on_edge[:, i, None] + s * n[:, i, None]).astype(np.float32)
                    for i in (0, 1))
    profiles = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR)
    dark, light = profiles[:, :2].mean(axis=1), profiles[:, -2:].mean(axis=1)
    contrast = light - dark
    clear = (contrast > MIN_CONTRAST) & (contrast > 0.5 * np.median(contrast))
    f = np.clip((profiles - dark[:, None]) / np.maximum(contrast, 1.0)[:, None], 0.0, 1.0)
    # A step at e over [-window, window] has the mean window - e: any symmetric blur keeps it.
    e = window - np.trapezoid(f, dx=s[1] - s[0], axis=1)
    points = on_edge + e[:, None] * n
    return [points[clear & (side == k)] for k in range(4)]


def _fit_line(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The total least-squares line of points (K, 2): its unit normal n and offset c, n.x = c."""
    mean = xy.mean(axis=0)
    d = xy - mean
    _, vectors = np.linalg.eigh(d.T @ d)
    normal = vectors[:, 0]
    return normal, float(normal @ mean)
