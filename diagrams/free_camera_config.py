"""Configuration of the free-flying camera scenarios (chapter 7, section 7.2), and the built-in
named scenarios: `free-camera` (the default), the textbook's `example-7.1`, `example-7.2`, and
the rotations of `table-7-1`.

Loaded with ``pydrake.common.yaml.yaml_load_typed``; every field has a default, so a scenario
runs with no file at all and a file only names what it changes.
"""


import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RotationMatrix

from ibvs.camera import PinholeCamera
from ibvs.feature_extractor import ExtractorSettings
from ibvs.ibvs_law import IbvsSettings
from ibvs.validation import require_choice, require_non_negative, require_positive

CAMERA_KINDS = ("synthetic", "rendered")


@dataclass
class CameraConfig:
    """Intrinsics (pixels) and which camera sees the target. ``fov_y_deg > 0`` replaces fx, fy
    (square pixels, centred principal point)."""

    kind: str = "synthetic"
    width: int = 640
    height: int = 480
    fx: float = 800.0
    fy: float = 800.0
    cx: float = 319.5
    cy: float = 239.5
    skew: float = 0.0
    fov_y_deg: float = 0.0
    # The synthetic camera drops points that leave the image unless this is false (the
    # textbook's examples assume an unbounded image plane).
    bounded_image: bool = True
    # The rendered camera: Gaussian noise on the color image (0-255 levels) and its seed.
    noise_stddev: float = 0.0
    noise_seed: int = 0

    def model(self) -> PinholeCamera:
        require_choice("camera.kind", self.kind, CAMERA_KINDS)
        if self.fov_y_deg:
            return PinholeCamera.from_fov(self.width, self.height, self.fov_y_deg)
        return PinholeCamera(self.width, self.height, self.fx, self.fy, self.cx, self.cy,
                             self.skew)


@dataclass
class ControllerConfig(IbvsSettings):
    """The IBVS law's settings plus its sampling and stopping rule."""

    period: float = 0.04  # seconds between samples; 0 = continuous-time law
    tolerance: float = 1e-6  # stop when the norm of e (normalized coordinates) falls below
    tolerance_px: float = 0.0  # if > 0: stop on the norm of the pixel error vector instead

    def law_settings(self) -> IbvsSettings:
        names = [f.name for f in dataclasses.fields(IbvsSettings)]
        return IbvsSettings(**{name: getattr(self, name) for name in names})

    def validate(self, prefix: str = "controller") -> None:
        super().validate(prefix)
        require_non_negative(f"{prefix}.period", self.period)
        require_non_negative(f"{prefix}.tolerance_px", self.tolerance_px)
        if self.tolerance_px == 0:
            require_positive(f"{prefix}.tolerance", self.tolerance)


@dataclass
class FreeCameraScenario:
    """A free-flying camera servoing on points fixed in the target frame T (= world)."""

    name: str = "free-camera"
    target_points: list[list[float]] = field(default_factory=lambda: [
        [-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
    camera_pose_desired: Transform = field(
        default_factory=lambda: Transform(RigidTransform([0.0, 0.0, -0.75])))
    camera_pose_initial: Transform = field(default_factory=lambda: _transform(
        [0.1, 0.0, -1.0], RotationMatrix.MakeZRotation(math.radians(45))))
    desired_features_px: list[list[float]] = field(default_factory=list)
    camera: CameraConfig = field(default_factory=CameraConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    # The rendered target board: dot radius (m); dot 0 is larger by this factor (the marker).
    dot_radius: float = 0.015
    marker_radius_scale: float = 1.5
    extractor: ExtractorSettings = field(default_factory=ExtractorSettings)
    max_time: float = 100.0
    # `features_lost` once fewer than 3 points were seen for this long (s).
    lost_grace_time: float = 1.0
    # Run-ending rules: `diverged` once a depth exceeds this multiple of the largest desired
    # depth; `stalled` once the error norm changed by less than `stall_tolerance` (relative)
    # over `stall_time` seconds without converging.
    divergence_depth_factor: float = 1000.0
    stall_time: float = 2.0
    stall_tolerance: float = 1e-9

    def validate(self) -> None:
        points = np.asarray(self.target_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError("target_points must be a list of [x, y, z] points in metres")
        if len(points) < 3:
            raise ValueError(f"target_points: the task needs at least 3 points (got {len(points)})")
        self.camera.model()
        self.controller.validate()
        require_positive("max_time", self.max_time)
        require_non_negative("lost_grace_time", self.lost_grace_time)
        if self.camera.kind == "rendered":
            if self.controller.period <= 0:
                raise ValueError("controller.period must be > 0 with camera.kind rendered (the "
                                 f"camera renders once per period; got {self.controller.period})")
            self.extractor.validate()
        require_positive("divergence_depth_factor", self.divergence_depth_factor)
        require_positive("stall_time", self.stall_time)
        require_positive("stall_tolerance", self.stall_tolerance)
        if self.desired_features_px and np.shape(self.desired_features_px) != points[:, :2].shape:
            raise ValueError(
                f"desired_features_px must hold one [u, v] pixel pair per target point "
                f"({len(points)} points, got shape {np.shape(self.desired_features_px)})")


def _transform(p, R: RotationMatrix) -> Transform:
    return Transform(RigidTransform(R, p))


def textbook_scenario(name: str, X_CfC0: RigidTransform, max_time: float = 100.0
                      ) -> FreeCameraScenario:
    """The geometry of Examples 7.1 to 7.3: points at (+-4, +-4, 8) in the final camera frame Cf,
    focal length 1 (normalized coordinates are image coordinates), an unbounded image, and the
    initial camera C0 at ``X_CfC0``. The target frame T is centred on the points with the final
    camera at (0, 0, -8)."""
    X_TCf = RigidTransform([0.0, 0.0, -8.0])
    return FreeCameraScenario(
        name=name,
        target_points=[[4.0, 4.0, 0.0], [4.0, -4.0, 0.0], [-4.0, -4.0, 0.0], [-4.0, 4.0, 0.0]],
        camera_pose_desired=Transform(X_TCf),
        camera_pose_initial=Transform(X_TCf @ X_CfC0),
        camera=CameraConfig(width=2001, height=2001, fx=1000.0, fy=1000.0, cx=1000.0,
                            cy=1000.0, bounded_image=False),
        controller=ControllerConfig(gain=1.0, period=0.0, tolerance=1e-6),
        max_time=max_time)


def example_7_1(angle: float = math.pi / 4) -> FreeCameraScenario:
    """Example 7.1 (and 7.3 for other angles): a rotation about the optical axis."""
    return textbook_scenario(f"example-7.1-rot{math.degrees(angle):g}deg",
                             RigidTransform(RotationMatrix.MakeZRotation(angle)))


def example_7_2(D: float = 8.0) -> FreeCameraScenario:
    """Example 7.2: rotated by pi/4 about x_c(tf) and offset by (0, D/sqrt2, D - D/sqrt2)."""
    offset = [0.0, D / math.sqrt(2.0), D - D / math.sqrt(2.0)]
    scenario = textbook_scenario(
        "example-7.2", RigidTransform(RotationMatrix.MakeXRotation(math.pi / 4), offset))
    return scenario


def example_7_2_rendered(scale: float = 0.05) -> FreeCameraScenario:
    """Example 7.2's geometry scaled by ``scale`` (default: the 8 x 8 square at depth 8 becomes
    0.4 m x 0.4 m at 0.4 m) for a real 640 x 480 camera with fx = fy = 300 px (the desired
    points at +-150 px), rendered, sampled at 25 Hz."""
    book = example_7_2()
    X_TC0 = book.camera_pose_initial.GetDeterministicValue()
    return FreeCameraScenario(
        name="example-7.2-rendered",
        target_points=(scale * np.asarray(book.target_points)).tolist(),
        camera_pose_desired=Transform(RigidTransform([0.0, 0.0, -8.0 * scale])),
        camera_pose_initial=Transform(RigidTransform(X_TC0.rotation(),
                                                     scale * X_TC0.translation())),
        camera=CameraConfig(kind="rendered", fx=300.0, fy=300.0),
        controller=ControllerConfig(gain=0.5, period=0.04, tolerance_px=0.5),
        max_time=60.0)


TABLE_7_1_ANGLES = (math.pi / 4, math.pi / 2, 3 * math.pi / 4, 7 * math.pi / 8,
                    99 * math.pi / 100)

NAMED_SCENARIOS = {
    "free-camera": FreeCameraScenario,
    "example-7.1": example_7_1,
    "example-7.2": example_7_2,
}


def load_scenario(path: str | Path | None, defaults: FreeCameraScenario | None = None
                  ) -> FreeCameraScenario:
    """The scenario in the YAML file ``path`` over ``defaults`` (the built-in default when
    None), validated. Raises ValueError naming the file and the problem."""
    scenario = defaults if defaults is not None else FreeCameraScenario()
    if path is not None:
        try:
            scenario = yaml_load_typed(schema=FreeCameraScenario, filename=str(path),
                                       defaults=scenario)
        except (RuntimeError, yaml.YAMLError, OSError) as error:
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
            raise ValueError(f"{path}: malformed scenario file: {first_line}") from None
    scenario.validate()
    return scenario
