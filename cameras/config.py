"""The rendered camera's configuration, and its conversions to the `ibvs` camera model and to
Drake's `CameraInfo`.

The intrinsics live in one place, `RenderedCameraConfig.pinhole()`; `CameraInfo` is derived
from it (`to_camera_info`) and read back with `PinholeCamera.from_camera_info`.
"""


import math
from dataclasses import dataclass, field, replace

from pydrake.common.schema import Transform
from pydrake.systems.sensors import CameraInfo

from ibvs.camera import PinholeCamera
from ibvs.validation import require_finite, require_non_negative, require_positive


@dataclass
class RenderedCameraConfig:
    """An offscreen pinhole camera mounted on a body (YAML-loadable).

    Intrinsics in pixels: ``fx, fy`` or, when ``fov_y_deg`` is set, square pixels with that
    vertical field of view; ``cx, cy`` default to the image centre ``(w/2 - 0.5, h/2 - 0.5)``.
    ``X_BC`` is the pose of the camera frame C (+z forward, +x right, +y down) on its parent
    body B. Images are rendered at ``rate_hz``: color always, depth when ``depth`` is set.
    ``noise_stddev`` adds Gaussian noise (in 0-255 intensity levels) to the color image,
    reproducibly from ``noise_seed``.
    """

    width: int = 640
    height: int = 480
    fx: float = 600.0
    fy: float = 600.0
    fov_y_deg: float | None = None
    cx: float | None = None
    cy: float | None = None
    clipping_near: float = 0.01
    clipping_far: float = 10.0
    depth_min: float = 0.05
    depth_max: float = 5.0
    X_BC: Transform = field(default_factory=Transform)
    rate_hz: float = 30.0
    depth: bool = False
    noise_stddev: float = 0.0
    noise_seed: int = 0
    renderer_name: str = "ibvs_vtk"

    def pinhole(self, prefix: str = "camera") -> PinholeCamera:
        """The `ibvs` camera model (validates the intrinsics)."""
        fx, fy = self.fx, self.fy
        if self.fov_y_deg is not None:
            fov = require_finite(f"{prefix}.fov_y_deg", self.fov_y_deg)
            if not 0 < fov < 180:
                raise ValueError(f"{prefix}.fov_y_deg must be in (0, 180) degrees (got {fov})")
            fx = fy = self.height / (2.0 * math.tan(math.radians(fov) / 2.0))
        cx = self.width / 2.0 - 0.5 if self.cx is None else self.cx
        cy = self.height / 2.0 - 0.5 if self.cy is None else self.cy
        try:
            return PinholeCamera(self.width, self.height, fx, fy, cx, cy)
        except ValueError as error:
            raise ValueError(str(error).replace("camera.", f"{prefix}.", 1)) from None

    def validate(self, prefix: str = "camera") -> None:
        self.pinhole(prefix)
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_positive(f"{prefix}.clipping_near", self.clipping_near)
        if not self.clipping_far > self.clipping_near:
            raise ValueError(f"{prefix}.clipping_far must be > clipping_near "
                             f"({self.clipping_near}) (got {self.clipping_far})")
        if not self.clipping_near <= self.depth_min < self.clipping_far:
            raise ValueError(f"{prefix}.depth_min must be in [clipping_near, clipping_far) = "
                             f"[{self.clipping_near}, {self.clipping_far}) (got {self.depth_min})")
        if not self.depth_min < self.depth_max <= self.clipping_far:
            raise ValueError(f"{prefix}.depth_max must be in (depth_min, clipping_far] = "
                             f"({self.depth_min}, {self.clipping_far}] (got {self.depth_max})")
        require_non_negative(f"{prefix}.noise_stddev", self.noise_stddev)
        if not self.renderer_name:
            raise ValueError(f"{prefix}.renderer_name must not be empty")
        try:
            self.X_BC.GetDeterministicValue()
        except Exception as error:
            raise ValueError(f"{prefix}.X_BC must be a deterministic pose ({error})") from None

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def with_intrinsics(self, camera: PinholeCamera) -> "RenderedCameraConfig":
        """A copy whose image size and intrinsics are those of ``camera``."""
        return replace(self, width=camera.width, height=camera.height, fx=camera.fx,
                       fy=camera.fy, fov_y_deg=None, cx=camera.cx, cy=camera.cy)


def to_camera_info(camera: PinholeCamera) -> CameraInfo:
    """Drake's `CameraInfo` with the same K. Raises a ValueError for what it cannot hold
    (skew, a principal point on the image border)."""
    if camera.skew != 0:
        raise ValueError(f"camera.skew: Drake's CameraInfo has no skew (got {camera.skew})")
    for name, value, size in (("cx", camera.cx, camera.width), ("cy", camera.cy, camera.height)):
        if not 0 < value < size:
            raise ValueError(f"camera.{name} must be in (0, {size}) px for CameraInfo "
                             f"(got {value})")
    return CameraInfo(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
