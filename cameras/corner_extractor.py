"""What the extractors of corners share (fiducial markers, `cameras.marker_extractor`; a
dark polygon, `cameras.polygon_extractor`): the dot extractor's outputs
(`cameras.feature_extractor`), so the same controller reads any of them; one periodic update
at the camera rate, the only place the image is evaluated; depths from the plane fitted to
the depth image over what was found, estimated from the motion, or constant. A subclass finds
the corners in a frame (`find_corners`); a corner not found keeps its last feature, pixel and
depth.
"""

import time
from enum import IntEnum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from cameras.depth_estimator import EstimatedDepths
from cameras.feature_extractor import ExtractorSettings, FrameTimes, to_gray
from cameras.held_state import HeldState
from cameras.lens import distort_normalized
from cameras.polygon_edges import plane_depths
from ibvs.camera import PinholeCamera
from ibvs.depth_estimation import DepthEstimation
from ibvs.validation import FieldError, require_positive


class CornerStatus(IntEnum):
    """The ``status`` output."""

    OK = 0  # every corner found
    PARTIAL = 1  # some corners not found
    LOST = 2  # no corner found
    NO_IMAGE = 3  # no frame processed yet


class CornerExtractor(LeafSystem):
    """N corners found in each frame of a color image, output as features and depths at
    ``period`` seconds; ``depth_sources``: those of ``settings.depth_source`` a subclass
    allows; ``initial_xy`` (N, 2): the features before the first frame.

    Its ports (a subclass documents them in the pydrake_system block):

    - ``color_image``: ImageRgba8U. ``depth_image`` (when depth_source is depth_image):
      ImageDepth32F (m). ``camera_twist`` (when depth_source is estimated).
    - ``features``: s (2N), the corners normalized through ``believed`` (intrinsics) and
      ``distortion`` (OpenCV's k1, k2, p1, p2, k3), what the controller believes of the camera
      (by default, the camera itself).
    - ``depths``: Z (N), m; ``visible``: N values, 1 for the corners found in the last frame;
      ``status``: one `CornerStatus` value; ``features_px``: the corners in pixels (2N).
    """

    Status = CornerStatus

    def __init__(self, camera: PinholeCamera, period: float, settings: ExtractorSettings,
                 depth_sources: tuple, initial_xy: np.ndarray, what: str,
                 believed: PinholeCamera | None = None, distortion=(),
                 estimation: DepthEstimation | None = None):
        super().__init__()
        settings.validate()
        if settings.depth_source not in depth_sources:
            raise FieldError("depth_source", f"must be one of {', '.join(depth_sources)} "
                             f"with {what} (got {settings.depth_source!r})")
        require_positive("period", period)
        self._settings = settings
        self._camera, self._believed = camera, believed or camera
        self._distortion = tuple(distortion)
        n = len(initial_xy)
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._depth = None
        if settings.depth_source == "depth_image":
            self._depth = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(camera.width, camera.height)))
        initial = {
            "features": np.asarray(initial_xy, float).reshape(-1),
            "depths": np.full(n, settings.constant_depth),
            "visible": np.zeros(n),
            "status": [float(CornerStatus.NO_IMAGE)],
            "features_px": self.to_pixels(initial_xy).reshape(-1),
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
        and ``extract_time_s`` (finding the corners, the depths), so far in ``context``."""
        return self._times.stats(context)

    def to_pixels(self, xy) -> np.ndarray:
        """Normalized points (N, 2) in the believed camera's pixels, through its lens."""
        return self._believed.normalized_to_pixel(distort_normalized(xy, self._distortion))

    def find_corners(self, gray: np.ndarray, px: np.ndarray, tracked: np.ndarray):
        """(normalized (N, 2), pixels (N, 2), found (N,), the pixel polygons whose interiors
        the depth image's plane is fitted over) of the corners in ``gray``, given the last
        frame's pixels ``px`` and which were found then (``tracked``)."""
        raise NotImplementedError

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        color = self._color.Eval(context)
        depth = self._depth.Eval(context) if self._depth is not None else None
        rendered = time.perf_counter()
        xy = self._held.value(context, "features").reshape(-1, 2).copy()
        px = self._held.value(context, "features_px").reshape(-1, 2).copy()
        Z = self._held.value(context, "depths").copy()
        tracked = self._held.value(context, "visible") > 0.5
        xy_new, px_new, found, polygons = self.find_corners(to_gray(color.data), px, tracked)
        xy[found], px[found] = xy_new[found], px_new[found]
        if self._estimated is not None:
            Z = self._estimated.update(context, discrete_state, xy.reshape(-1), found)
        elif depth is not None and found.any():
            Z_plane = plane_depths(depth.data[:, :, 0], polygons, xy, self._believed,
                                   self._distortion)
            valid = found & (Z_plane > 0)
            Z[valid] = Z_plane[valid]
        status = (CornerStatus.OK if found.all() else
                  CornerStatus.PARTIAL if found.any() else CornerStatus.LOST)
        self._held.set(discrete_state, {
            "features": xy.reshape(-1), "depths": Z, "visible": found.astype(float),
            "status": [float(status)], "features_px": px.reshape(-1)})
        self._times.add(context, discrete_state, rendered - start,
                        time.perf_counter() - rendered)
