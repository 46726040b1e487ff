"""The feature extractor: dots in a color image -> features s, depths Z, interaction matrix L.

All the image work happens in one periodic discrete update at the camera rate, which is also
the only place the camera's image is evaluated (so the camera renders once per frame); the
outputs publish the results from the discrete state. It never raises at run time: what a real
camera does (a dot leaving the image, occluded, merged, a spurious blob, a blank image) shows
in the ``visible`` mask and the ``status``.
"""

import time
from dataclasses import dataclass
from enum import IntEnum

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from cameras.depth_estimator import EstimatedDepths
from cameras.dot_detection import PointStatus, Tracks, detect_blobs, no_tracks, track
from cameras.held_state import HeldState
from cameras.lens import distort_normalized, undistort_pixels
from cameras.pose_estimation import POSE_SOURCES
from ibvs.camera import PinholeCamera
from ibvs.depth_estimation import DEPTH_ESTIMATORS, DepthEstimation
from ibvs.interaction import interaction_matrix
from ibvs.validation import FieldError, require_choice, require_positive

DEPTH_SOURCES = ("depth_image", "constant", "input", "estimated", "pose")
# How a marker's corners are refined (cameras.marker_extractor): its fitted sides, or one of
# cv2.aruco's refinements.
CORNER_REFINEMENTS = ("edges", "subpix", "contour", "apriltag")


class ExtractorStatus(IntEnum):
    """The ``status`` output: the most severe condition of the frame (higher = worse)."""

    OK = 0  # every dot tracked
    SPURIOUS = 1  # every dot tracked; blobs that match no dot were ignored
    OUT_OF_VIEW = 2  # a dot left the image (or touches its border)
    OCCLUDED = 3  # a dot expected inside the image was not found, or its blob shrank
    MERGED = 4  # two dots (or a dot and another blob) merged into one blob
    LOST = 5  # a dot could be neither found nor predicted (too few dots seen)
    NO_FEATURES = 6  # not a single blob: a blank image
    NO_IMAGE = 7  # no frame processed yet


_POINT_TO_FRAME = {PointStatus.OUT_OF_VIEW: ExtractorStatus.OUT_OF_VIEW,
                   PointStatus.OCCLUDED: ExtractorStatus.OCCLUDED,
                   PointStatus.MERGED: ExtractorStatus.MERGED,
                   PointStatus.LOST: ExtractorStatus.LOST}


class FrameTimes:
    """The counters behind an extractor's ``stats``, in discrete state on ``system``: frames
    processed (the camera renders once for each), seconds evaluating the input images (so
    rendering) and seconds on the image work."""

    def __init__(self, system: LeafSystem):
        self.index = system.DeclareDiscreteState(3)

    def stats(self, context) -> dict:
        frames, render, extract = context.get_discrete_state(self.index).value()
        return {"frames_rendered": int(frames), "render_time_s": float(render),
                "extract_time_s": float(extract)}

    def add(self, context, discrete_state, render_s: float, extract_s: float) -> None:
        """Counts one more frame, which took these times."""
        frames, render, extract = context.get_discrete_state(self.index).value()
        discrete_state.get_mutable_vector(self.index).SetFromVector(
            [frames + 1, render + render_s, extract + extract_s])


@dataclass
class ExtractorSettings:
    """Settings of the extractor (YAML-loadable). Intensities in 0-255 gray levels."""

    threshold: float = 100.0  # dot pixels are darker than this
    min_area_px: int = 12  # smaller blobs are noise
    max_area_fraction: float = 0.05  # larger blobs (of the image area) are not dots
    max_elongation: float = 4.0  # longer blobs (major / minor axis) are edges, not dots
    gate_px: float = 25.0  # a dot moves less than this between frames
    area_ratio: float = 1.5  # a dot's blob area changes by less than this factor per frame
    # depth_image, constant, input (`depth_estimate`), estimated (from the motion), or pose
    # (from the target's pose: cameras.pose_estimation)
    depth_source: str = "depth_image"
    # m: the depth for `constant`, before one is measured, and the estimator's initial guess
    constant_depth: float = 0.75
    depth_estimator: str = "observer"  # for `estimated`: least_squares or observer
    observer_gain: float = 30.0  # 1/s: the observer's k (its error decays at k/2)
    # A point whose image moves less than this over a frame through the camera's translation
    # gets no depth information from it (its estimate is carried along with the motion).
    min_parallax_px: float = 0.5
    # The target's pose for the pose-based laws: pnp (cv2.solvePnP on the measured points) or
    # truth (the synthetic camera's true pose, no PnP).
    pose_source: str = "pnp"
    corner_refinement: str = "edges"  # a marker board's: edges, subpix, contour or apriltag

    def validate(self) -> None:
        if not 0 < self.threshold <= 255:
            raise FieldError("threshold", f"must be in (0, 255] (got {self.threshold})")
        if int(self.min_area_px) != self.min_area_px or self.min_area_px < 1:
            raise FieldError("min_area_px", f"must be an integer >= 1 (got {self.min_area_px})")
        if not 0 < self.max_area_fraction <= 1:
            raise FieldError("max_area_fraction", f"must be in (0, 1] "
                             f"(got {self.max_area_fraction})")
        if not self.max_elongation >= 1:
            raise FieldError("max_elongation", f"must be >= 1 (got {self.max_elongation})")
        require_positive("gate_px", self.gate_px)
        if not self.area_ratio > 1:
            raise FieldError("area_ratio", f"must be > 1 (got {self.area_ratio})")
        require_choice("depth_source", self.depth_source, DEPTH_SOURCES)
        require_positive("constant_depth", self.constant_depth)
        require_choice("depth_estimator", self.depth_estimator, DEPTH_ESTIMATORS)
        require_positive("observer_gain", self.observer_gain)
        require_positive("min_parallax_px", self.min_parallax_px)
        require_choice("pose_source", self.pose_source, POSE_SOURCES)
        require_choice("corner_refinement", self.corner_refinement, CORNER_REFINEMENTS)

    def depth_estimation(self, num_points: int, period: float, fx: float
                         ) -> DepthEstimation | None:
        """The estimator of ``depth_source: estimated`` for a camera of focal length ``fx``
        (px) seeing a frame every ``period`` seconds; None for the other sources."""
        if self.depth_source != "estimated":
            return None
        return DepthEstimation(self.depth_estimator, num_points, period, self.constant_depth,
                               self.min_parallax_px / fx, self.observer_gain)


class FeatureExtractor(LeafSystem):
    """Tracks N dots whose desired normalized features are ``desired_features`` (2N) and
    outputs their features, depths and interaction matrix, at ``period`` seconds.

    .. pydrake_system::

        name: FeatureExtractor
        input_ports:
        - color_image
        - depth_image (when depth_source is depth_image)
        - depth_estimate (when depth_source is input)
        - camera_twist (when depth_source is estimated)
        output_ports:
        - features
        - depths
        - interaction_matrix
        - visible
        - status
        - features_px
        - point_status
        - depth_status (when depth_source is estimated)

    - ``color_image``: ImageRgba8U, dark dots on a light background.
    - ``depth_image``: ImageDepth32F (m); a dot's depth is the median over its blob.
    - ``depth_estimate``: N depths (m) from elsewhere (an observer, the plant).
    - ``camera_twist``: the camera's body twist ``[v; w]`` (6) over the last frame period,
      from which ``estimated`` depths come (``ibvs.depth_estimation``); ``depth_status`` says
      whether the last frame gave depth information.
    - ``features``: s (2N), normalized ``[x0, y0, x1, y1, ...]``: the centroids undistorted
      through ``believed`` (intrinsics) and ``distortion`` (OpenCV's k1, k2, p1, p2, k3), what
      the controller believes of the camera (by default, the camera itself).
    - ``depths``: Z (N), m. The last valid depth where there is none now.
    - ``interaction_matrix``: L_sys (2N x 6) of eq. 7.16, row-major (12N); reshape(2N, 6).
    - ``visible``: N values, 1 where the dot was measured in the last frame, else 0.
    - ``status``: one `ExtractorStatus` value.
    - ``features_px``: the pixel centroids (2N). A dot not visible keeps the position
      predicted from the others (or its last one), in ``features`` too.
    - ``point_status``: N `PointStatus` values.

    ``relative_areas`` (N): each dot's area relative to the others (the marker is larger);
    it is how the initial correspondence tells the dots of a symmetric pattern apart.
    ``estimation``: the depth estimator of ``depth_source: estimated`` (by default, the one
    ``settings`` make).
    """

    Status = ExtractorStatus  # the values of the ``status`` output

    def __init__(self, camera: PinholeCamera, desired_features, period: float,
                 settings: ExtractorSettings | None = None, relative_areas=None,
                 believed: PinholeCamera | None = None, distortion=(),
                 estimation: DepthEstimation | None = None):
        super().__init__()
        self._settings = settings = settings or ExtractorSettings()
        settings.validate()
        require_positive("period", period)
        s_desired = np.asarray(desired_features, dtype=float).reshape(-1)
        if len(s_desired) < 2 or len(s_desired) % 2 or not np.all(np.isfinite(s_desired)):
            raise FieldError("desired_features", f"must be 2N finite numbers "
                             f"(got {s_desired.tolist()})")
        n = len(s_desired) // 2
        self._believed, self._distortion = believed or camera, tuple(distortion)
        reference_px = self._believed.normalized_to_pixel(
            distort_normalized(s_desired.reshape(n, 2), self._distortion))
        spacing = np.linalg.norm(reference_px[:, None] - reference_px[None], axis=2)
        if n < 2 or np.min(spacing + np.diag(np.full(n, np.inf))) < 1.0:
            raise FieldError("desired_features", f"must be at least 2 points at least "
                             f"1 px apart (got {s_desired.tolist()})")
        areas = np.ones(n) if relative_areas is None else np.asarray(relative_areas, float)
        if areas.shape != (n,) or not np.all(areas > 0):
            raise FieldError("relative_areas", f"must be {n} positive numbers "
                             f"(got {areas.tolist()})")
        self._camera, self._n, self._relative_areas = camera, n, areas
        self._reference_px = reference_px
        self._max_area = int(settings.max_area_fraction * camera.width * camera.height)

        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._depth = self._estimate = None
        if settings.depth_source == "depth_image":
            self._depth = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(camera.width, camera.height)))
        elif settings.depth_source == "input":
            self._estimate = self.DeclareVectorInputPort("depth_estimate", n)

        first = no_tracks(self._reference_px)
        Z0 = np.full(n, settings.constant_depth)
        initial = {
            "features": s_desired,
            "depths": Z0,
            "interaction_matrix": interaction_matrix(s_desired, Z0).reshape(-1),
            "visible": np.zeros(n),
            "status": [float(ExtractorStatus.NO_IMAGE)],
            "features_px": first.px.reshape(-1),
            "point_status": first.status.astype(float),
        }
        self._held = HeldState(self, initial, {"areas": np.zeros(n)})
        self._times = FrameTimes(self)
        estimation = estimation or settings.depth_estimation(n, period, self._believed.fx)
        self._estimated = None if estimation is None else EstimatedDepths(self, estimation)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @property
    def camera(self) -> PinholeCamera:
        return self._camera

    def stats(self, context) -> dict:
        """``frames_rendered`` (frames processed: the camera renders once for each),
        ``render_time_s`` (evaluating the input images, so rendering) and ``extract_time_s``
        (the image work), so far in ``context``."""
        return self._times.stats(context)

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        color = self._color.Eval(context)
        depth = self._depth.Eval(context) if self._depth is not None else None
        rendered = time.perf_counter()
        n = self._n
        held = {name: self._held.value(context, name)
                for name in ("features_px", "visible", "areas", "point_status")}
        previous = Tracks(held["features_px"].reshape(n, 2), held["visible"] > 0.5,
                          held["areas"], held["point_status"].astype(int), np.full(n, -1), 0)
        gray = to_gray(color.data)
        blobs = detect_blobs(gray, self._settings.threshold, self._settings.min_area_px,
                             self._max_area, self._settings.max_elongation)
        tracks = track(blobs, previous, self._reference_px, self._relative_areas,
                       (gray.shape[1], gray.shape[0]), self._settings.gate_px,
                       self._settings.area_ratio)
        s = undistort_pixels(tracks.px, self._believed, self._distortion)
        unmapped = ~np.isfinite(s).all(axis=1)  # where the believed lens has no inverse
        if unmapped.any():
            tracks = tracks._replace(visible=tracks.visible & ~unmapped)
            s[unmapped] = self._held.value(context, "features").reshape(n, 2)[unmapped]
        s = s.reshape(-1)
        Z = self._depths(context, discrete_state, depth, blobs, tracks, s)
        values = {
            "features": s,
            "depths": Z,
            "interaction_matrix": interaction_matrix(s, Z).reshape(-1),
            "visible": tracks.visible.astype(float),
            "status": [float(frame_status(tracks, len(blobs.areas)))],
            "features_px": tracks.px.reshape(-1),
            "point_status": tracks.status.astype(float),
            "areas": tracks.areas,
        }
        self._held.set(discrete_state, values)
        self._times.add(context, discrete_state, rendered - start,
                        time.perf_counter() - rendered)

    def _depths(self, context, discrete_state, depth, blobs, tracks, s) -> np.ndarray:
        """Each dot's depth: measured (or estimated) where possible, else the last valid one."""
        if self._estimated is not None:
            return self._estimated.update(context, discrete_state, s, tracks.visible)
        Z = self._held.value(context, "depths").copy()
        if self._estimate is not None:
            estimate = self._estimate.Eval(context)
            valid = np.isfinite(estimate) & (estimate > 0)
            Z[valid] = estimate[valid]
            return Z
        if self._depth is None:
            return Z  # constant
        for k in np.flatnonzero(tracks.visible):
            Z_k = blob_depth(depth.data, blobs, tracks.blob[k])
            if Z_k > 0:
                Z[k] = Z_k
        return Z


def to_gray(rgba: np.ndarray) -> np.ndarray:
    """An RGBA image (H, W, 4) as 8-bit gray."""
    return cv2.cvtColor(rgba, cv2.COLOR_RGBA2GRAY)


def blob_depth(depth: np.ndarray, blobs, k: int) -> float:
    """The median depth over blob ``k``'s pixels that have a valid depth, or 0 if none has."""
    x0, y0, inside = blobs.masks[k]
    h, w = inside.shape
    values = depth[y0:y0 + h, x0:x0 + w].reshape(h, w)[inside > 0]
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.median(values)) if len(values) else 0.0


def frame_status(tracks: Tracks, num_blobs: int) -> ExtractorStatus:
    """The frame's `ExtractorStatus` from its dots' statuses and the number of blobs."""
    if num_blobs == 0:
        return ExtractorStatus.NO_FEATURES
    worst = max((_POINT_TO_FRAME[PointStatus(p)] for p in tracks.status
                 if p != PointStatus.TRACKED), default=ExtractorStatus.OK)
    if worst == ExtractorStatus.OK and tracks.spurious > 0:
        return ExtractorStatus.SPURIOUS
    return worst
