"""The one camera configuration (YAML-loadable), from which every camera is made: the
synthetic camera's model, the rendered camera's `CameraInfo` and render ranges.

The intrinsics have one path: ``CameraConfig`` -> ``CameraConfig.model()`` (a
``PinholeCamera``, which validates them) -> ``to_camera_info`` (Drake's ``CameraInfo``). Drake's
own ``pydrake.systems.sensors.CameraConfig`` was considered: it has no skew, no synthetic
camera, and ``ApplyCameraConfig`` adds its own sensor wrapper and LCM publishers, where the
extractor must evaluate the sensor itself (once per frame, in its periodic update). This config
keeps Drake's field names where they overlap (``width``, ``height``, ``renderer_name``,
``clipping_near``, ``clipping_far``).
"""

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from pydrake.systems.sensors import CameraInfo

import numpy as np

from cameras.calibration_files import Intrinsics, read_intrinsics
from cameras.lens import check_distortion, undistort_pixels

from ibvs.camera import PinholeCamera
from ibvs.validation import (FieldError, require_at_most, require_choice, require_count,
                             require_non_negative, require_positive, shown)

CAMERA_KINDS = ("synthetic", "rendered")
RENDERERS = ("vtk", "gl")  # Drake's RenderEngineVtk, RenderEngineGl (faster; an X display)
# Sanity limits on the image's sides (px): the renderer's, and the exact projection's.
MAX_IMAGE_SIDE = {"rendered": 8192, "synthetic": 1_000_000}


@dataclass
class CameraConfig:
    """Intrinsics (pixels), which camera sees the target, and how a rendered one renders.

    ``fov_y_deg > 0`` replaces fx, fy (square pixels, principal point at the image centre).
    ``bounded_image``: the synthetic camera drops points that leave the image unless this is
    false (the textbook's examples assume an unbounded image plane). The rendered camera adds
    Gaussian noise of ``noise_stddev`` (0-255 levels) from ``noise_seed`` to its color image.
    ``distortion``: the lens's OpenCV coefficients (k1, k2, p1, p2[, k3]); empty = none.
    ``latency``: seconds from taking an image to its measurement reaching the controller.
    ``renderer``: ``vtk`` (Drake's RenderEngineVtk, anti-aliased) or ``gl`` (RenderEngineGl,
    faster, on an X display or a virtual one started for it; VTK with a warning where neither
    can be had).
    """

    kind: str = "synthetic"
    width: int = 640
    height: int = 480
    fx: float = 800.0
    fy: float = 800.0
    cx: float = 319.5
    cy: float = 239.5
    skew: float = 0.0
    fov_y_deg: float = 0.0
    bounded_image: bool = True
    noise_stddev: float = 0.0
    noise_seed: int = 0
    clipping_near: float = 0.01
    clipping_far: float = 10.0
    depth_min: float = 0.05
    depth_max: float = 5.0
    renderer: str = "vtk"
    renderer_name: str = "ibvs_renderer"
    distortion: list[float] = field(default_factory=list)
    latency: float = 0.0

    def model(self) -> PinholeCamera:
        """The camera model: every field checked, in the config's own terms (``fx``)."""
        require_choice("kind", self.kind, CAMERA_KINDS)
        for name in ("width", "height"):
            require_at_most(name, getattr(self, name), MAX_IMAGE_SIDE[self.kind], " px")
        if self.fov_y_deg:
            camera = PinholeCamera.from_fov(self.width, self.height, self.fov_y_deg)
        else:
            camera = PinholeCamera(self.width, self.height, self.fx, self.fy, self.cx, self.cy,
                                   self.skew)
        self.check_rendering(camera)
        return camera

    def check_rendering(self, camera: PinholeCamera) -> None:
        require_non_negative("noise_stddev", self.noise_stddev)
        require_at_most("noise_stddev", self.noise_stddev, 255.0)
        if int(self.noise_seed) != self.noise_seed or self.noise_seed < 0:
            raise FieldError("noise_seed", f"must be an integer >= 0 (got {self.noise_seed})")
        if self.kind == "rendered" and camera.skew != 0:
            raise FieldError("skew", "must be 0 with kind rendered (the renderer has no skew; "
                             f"got {camera.skew})")
        require_positive("clipping_near", self.clipping_near)
        if not self.clipping_far > self.clipping_near:
            raise FieldError("clipping_far", f"must be > clipping_near ({self.clipping_near}) "
                             f"(got {self.clipping_far})")
        if not self.clipping_near <= self.depth_min < self.clipping_far:
            raise FieldError("depth_min", f"must be in [clipping_near, clipping_far) = "
                             f"[{self.clipping_near}, {self.clipping_far}) (got {self.depth_min})")
        if not self.depth_min < self.depth_max <= self.clipping_far:
            raise FieldError("depth_max", f"must be in (depth_min, clipping_far] = "
                             f"({self.depth_min}, {self.clipping_far}] (got {self.depth_max})")
        require_choice("renderer", self.renderer, RENDERERS)
        if not self.renderer_name:
            raise FieldError("renderer_name", "must not be empty")
        check_distortion(self.distortion)
        if any(self.distortion):
            border = image_border(camera)
            if not np.all(np.isfinite(undistort_pixels(border, camera, self.distortion))):
                raise FieldError("distortion", "must have an inverse over the whole image (the "
                                 f"model folds over inside it; got {shown(self.distortion)})")
        require_non_negative("latency", self.latency)

    def validate(self) -> None:
        self.model()


@dataclass
class SimulatedCalibration:
    """A calibration for the controller to believe (YAML ``controller.intrinsics.calibration``):
    the camera's intrinsics and lens as ``ibvs-sim calibrate-camera`` estimates them from
    ``views`` rendered views of its ``board`` (chessboard or charuco), each image pixel with
    Gaussian noise of ``noise_stddev`` (0-255 levels); the board poses and the noise drawn
    from ``seed``."""

    views: int = 20
    noise_stddev: float = 0.0
    seed: int = 0
    board: str = "chessboard"

    def validate(self, least_views: int, most_views: int, boards: tuple[str, ...]) -> None:
        require_choice("board", self.board, boards)
        for name in ("views", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value:
                raise FieldError(name, f"must be an integer (got {value})")
        require_count("views", self.views, least_views, most_views)
        if self.seed < 0:
            raise FieldError("seed", f"must be >= 0 (got {self.seed})")
        require_non_negative("noise_stddev", self.noise_stddev)
        require_at_most("noise_stddev", self.noise_stddev, 255.0)


@dataclass
class BelievedIntrinsics:
    """What the controller believes of the camera's intrinsics (YAML ``controller.intrinsics``):
    each of fx, fy, cx, cy is the camera's unless given as a value, or as a relative error
    (``fx_error: 0.1`` believes fx 10 % larger); ``distortion`` is the camera's unless given.
    ``file``: a calibration file (OpenCV's FileStorage ``camera.yaml`` or ROS's
    ``camera_info.yaml``, as ``ibvs-sim calibrate-camera`` writes them) that gives all of
    them instead; a scenario file's is read as it loads, into the values it holds
    (`calibration_values`), ``image_size`` among them: the image they calibrate, which must be
    the camera's. ``calibration``: a calibration simulated for it (`SimulatedCalibration`),
    which gives them as its file would."""

    file: str = ""
    calibration: Optional[SimulatedCalibration] = None
    fx: Optional[float] = None
    fy: Optional[float] = None
    cx: Optional[float] = None
    cy: Optional[float] = None
    fx_error: float = 0.0
    fy_error: float = 0.0
    cx_error: float = 0.0
    cy_error: float = 0.0
    skew: Optional[float] = None
    distortion: Optional[list[float]] = None
    image_size: Optional[list[int]] = None

    def values_given(self) -> list[str]:
        """The fields given as values or errors (what a file or a calibration replaces)."""
        return [name for name in ("fx", "fy", "cx", "cy", "skew", "distortion", "image_size")
                if getattr(self, name) is not None] + [
            f"{name}_error" for name in ("fx", "fy", "cx", "cy") if getattr(self, f"{name}_error")]

    def calibrated(self, camera: PinholeCamera):
        """The ``file``'s intrinsics (None without one), for a camera of ``camera``'s size;
        refuses a file given with any other field."""
        if not self.file:
            return None
        others = self.values_given()
        if others:
            raise FieldError("file", f"give a file or {', '.join(others)}, not both")
        intrinsics = read_intrinsics(Path(self.file), "file")
        check_image_size("file", f"{self.file} calibrates", intrinsics.size, camera)
        return intrinsics

    def model(self, camera: PinholeCamera) -> PinholeCamera:
        """The believed camera model for the true ``camera`` (validated)."""
        calibrated = self.calibrated(camera)
        if calibrated is not None:
            K = calibrated.K
            return PinholeCamera(camera.width, camera.height, K[0, 0], K[1, 1], K[0, 2],
                                 K[1, 2], skew=K[0, 1])
        if self.image_size is not None:
            check_image_size("image_size", "the intrinsics calibrate", self.image_size, camera)
        values = {"skew": camera.skew if self.skew is None else float(self.skew)}
        for name in ("fx", "fy", "cx", "cy"):
            error = getattr(self, f"{name}_error")
            if not math.isfinite(error) or error <= -1:
                raise FieldError(f"{name}_error", f"must be a finite number > -1 (relative; "
                                 f"got {error})")
            given = getattr(self, name)
            if given is not None and error:
                raise FieldError(name, f"give {name} or {name}_error, not both")
            values[name] = (getattr(camera, name) * (1 + error) if given is None
                            else float(given))
        return PinholeCamera(camera.width, camera.height, **values)

    def from_calibration(self) -> bool:
        """Whether the believed values are a calibration's (a file, or its values read)."""
        return bool(self.file) or self.image_size is not None

    def lens(self, camera_distortion, camera: PinholeCamera) -> tuple[float, ...]:
        """The believed distortion coefficients (of the true ``camera``'s lens
        ``camera_distortion`` unless given)."""
        calibrated = self.calibrated(camera)
        if calibrated is not None:
            return tuple(calibrated.distortion)
        return tuple(check_distortion(camera_distortion if self.distortion is None
                                      else self.distortion))


def calibration_values(intrinsics: Intrinsics) -> dict:
    """A calibration as the `BelievedIntrinsics` fields that believe it."""
    K = np.asarray(intrinsics.K, dtype=float)
    values = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    values = {name: float(value) for name, value in values.items()}
    if K[0, 1]:
        values["skew"] = float(K[0, 1])
    return {**values, "distortion": [float(v) for v in intrinsics.distortion],
            "image_size": [int(v) for v in intrinsics.size]}


def check_image_size(name: str, what: str, size, camera: PinholeCamera) -> None:
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        raise FieldError(name, f"must be [width, height] (got {size})")
    if tuple(size) != (camera.width, camera.height):
        raise FieldError(name, f"{what} a {size[0]} x {size[1]} image; the camera's is "
                         f"{camera.width} x {camera.height}")


# How far a calibration may be from the camera it is believed for before a run says so:
# calibrations of one camera agree to well within these (docs/calibration.md).
FAR_FOCAL, FAR_CENTRE = 0.05, 0.05  # relative to fx, fy; to the image's width, height


def far_from(believed: PinholeCamera, camera: PinholeCamera) -> list[str]:
    """How a believed calibration is far from the true ``camera``: each of fx, fy off by more
    than 5 %, cx, cy by more than 5 % of the image's side (empty when near)."""
    far = []
    for name in ("fx", "fy"):
        value, true = getattr(believed, name), getattr(camera, name)
        if abs(value / true - 1) > FAR_FOCAL:
            far.append(f"{name} {value:.6g} is {value / true - 1:+.1%} from the camera's "
                       f"{true:.6g}")
    for name, side in (("cx", camera.width), ("cy", camera.height)):
        value, true = getattr(believed, name), getattr(camera, name)
        if abs(value - true) > FAR_CENTRE * side:
            far.append(f"{name} {value:.6g} is {value - true:+.4g} px from the camera's "
                       f"{true:.6g}")
    return far


def image_border(camera: PinholeCamera, step: float = 4.0) -> np.ndarray:
    """Pixels along the image's edge (N, 2), every ``step`` px: where a lens bends most."""
    u = np.arange(0.0, camera.width - 1 + step, step).clip(max=camera.width - 1)
    v = np.arange(0.0, camera.height - 1 + step, step).clip(max=camera.height - 1)
    return np.vstack([np.column_stack([u, np.zeros_like(u)]),
                      np.column_stack([u, np.full_like(u, camera.height - 1)]),
                      np.column_stack([np.zeros_like(v), v]),
                      np.column_stack([np.full_like(v, camera.width - 1), v])])


def to_camera_info(camera: PinholeCamera) -> CameraInfo:
    """Drake's `CameraInfo` with the same K. Raises a ValueError for what it cannot hold
    (skew, a principal point on the image border)."""
    if camera.skew != 0:
        raise FieldError("skew", f"Drake's CameraInfo has no skew (got {camera.skew})")
    for name, value, size in (("cx", camera.cx, camera.width), ("cy", camera.cy, camera.height)):
        if not 0 < value < size:
            raise FieldError(name, f"must be in (0, {size}) px for CameraInfo "
                             f"(got {value})")
    return CameraInfo(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
