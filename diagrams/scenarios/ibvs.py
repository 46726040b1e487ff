"""What every IBVS scenario is configured with: the target, the desired image, the camera, the
law, and the run-ending rules. The free camera and the eye-in-hand arm add how the camera moves.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from cameras.config import BelievedIntrinsics, CameraConfig
from cameras.feature_extractor import ExtractorSettings
from cameras.lens import distort_normalized, undistort_pixels
from cameras.marker_extractor import DEPTH_SOURCES as MARKER_DEPTH_SOURCES
from cameras.markers import MarkerBoardConfig, corner_points
from cameras.pose_estimation import MIN_PNP_POINTS
from cameras.targets import NotPlanar, TargetBoardConfig
from diagrams.scenarios.base import Scenario
from ibvs.camera import PinholeCamera
from ibvs.convergence import ConvergenceTest
from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.interaction import interaction_matrix
from ibvs.pose_laws import POSE_LAWS, PoseBasedLaw
from ibvs.validation import (require_at_most, require_choice, require_non_negative,
                             require_positive)

RENDERED_TOLERANCE_PX = 0.5
# What the camera servos on: a board of dots at target_points, or a board of fiducial markers
# whose corners are the target points.
TARGETS = ("dots", "markers")
# Depth sources for which the synthetic camera's measurement is sampled and held
# (cameras.depth_estimator.SampledMeasurement), as the rendered camera's extractor holds its.
SAMPLED_DEPTHS = ("estimated", "constant")


@dataclass
class ControllerConfig(IbvsSettings):
    """The IBVS law's settings plus its sampling and stopping rule, and what it believes of
    the camera: its ``intrinsics`` and, on an arm, its mount ``camera_mount`` (X_FC; None =
    the true mount). The law converts pixels and forms L_hat with what it believes."""

    period: float = 0.04  # seconds between samples; 0 = continuous-time law
    tolerance: float = 1e-6  # stop when the norm of e (normalized coordinates) falls below
    tolerance_px: float = 0.0  # if > 0: stop on the norm of the pixel error vector instead
    intrinsics: BelievedIntrinsics = field(default_factory=BelievedIntrinsics)
    camera_mount: Optional[Transform] = None

    def law_settings(self) -> IbvsSettings:
        names = [f.name for f in dataclasses.fields(IbvsSettings)]
        return IbvsSettings(**{name: getattr(self, name) for name in names})

    def validate(self, prefix: str = "controller") -> None:
        super().validate(prefix)
        require_non_negative(f"{prefix}.period", self.period)
        require_non_negative(f"{prefix}.tolerance_px", self.tolerance_px)
        if self.tolerance_px == 0:
            require_positive(f"{prefix}.tolerance", self.tolerance)
        if self.period == 0:
            for name in ("max_linear_acceleration", "max_angular_acceleration"):
                if getattr(self, name) > 0:
                    raise ValueError(f"{prefix}.{name} needs {prefix}.period > 0 (it limits the "
                                     f"change between samples; got {getattr(self, name)})")


@dataclass
class IbvsScenario(Scenario):
    """What every IBVS scenario has: the target, the desired image, the camera, the law, and
    the rules that end a run. Scenarios add how the camera moves."""

    target_points: list[list[float]] = field(default_factory=lambda: [
        [-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
    camera_pose_desired: Transform = field(
        default_factory=lambda: Transform(RigidTransform([0.0, 0.0, -0.75])))
    desired_features_px: list[list[float]] = field(default_factory=list)
    camera: CameraConfig = field(default_factory=CameraConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    target: str = "dots"
    # How the rendered board of dots looks; its dots sit at target_points.
    target_board: TargetBoardConfig = field(default_factory=TargetBoardConfig)
    # The markers of `target: markers`: their corners replace target_points.
    marker_board: MarkerBoardConfig = field(default_factory=MarkerBoardConfig)
    extractor: ExtractorSettings = field(default_factory=ExtractorSettings)
    # `features_lost` once fewer than 3 points were seen for this long (s).
    lost_grace_time: float = 1.0
    # Run-ending rules: `diverged` once a depth exceeds this multiple of the largest desired
    # depth; `stalled` once the error norm changed by less than `stall_tolerance` (relative)
    # over `stall_time` seconds without converging.
    divergence_depth_factor: float = 1000.0
    stall_time: float = 2.0
    stall_tolerance: float = 1e-9

    def validate(self) -> None:
        super().validate()
        require_choice("target", self.target, TARGETS)
        if self.target == "markers":
            self.marker_board.validate()
            self.target_points = corner_points(self.marker_board).tolist()
        points = np.asarray(self.target_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError("target_points must be a list of [x, y, z] points in metres "
                             f"(got {self.target_points})")
        check_target_geometry(points)
        self.camera.validate()
        camera = self.camera.model()
        self.controller.validate()
        check_limits(self)
        require_non_negative("lost_grace_time", self.lost_grace_time)
        if self.camera.kind == "rendered" and self.controller.period <= 0:
            raise ValueError("controller.period must be > 0 with camera.kind rendered (the "
                             f"camera renders once per period; got {self.controller.period})")
        self.controller_camera()
        self.latency_frames()
        self.extractor.validate()
        self.check_measurement(len(points))
        if self.target == "dots" and self.camera.kind == "rendered":
            self.check_board()
        require_positive("divergence_depth_factor", self.divergence_depth_factor)
        require_positive("stall_time", self.stall_time)
        require_positive("stall_tolerance", self.stall_tolerance)
        if self.desired_features_px:
            desired = np.asarray(self.desired_features_px, dtype=float)
            if desired.shape != points[:, :2].shape or not np.all(np.isfinite(desired)):
                raise ValueError(
                    f"desired_features_px must hold one finite [u, v] pixel pair per target "
                    f"point ({len(points)} points, got {self.desired_features_px})")
            if self.camera.bounded_image and not np.all(camera.in_image(desired)):
                raise ValueError(
                    f"desired_features_px must lie inside the {camera.width} x {camera.height} "
                    f"image (got {self.desired_features_px})")
        s_desired, Z_desired = self.desired_features(camera)
        if self.camera.kind == "rendered":
            self.check_render_range(Z_desired)
        if not np.all(np.isfinite(s_desired)):
            name = ("camera.distortion" if self.controller.intrinsics.distortion is None
                    else "controller.intrinsics.distortion")
            raise ValueError(f"{name} must have an inverse at the desired image (the lens "
                             f"model the controller believes folds over there; got "
                             f"{list(self.controller_camera()[1])})")
        if self.camera.bounded_image:
            desired_px, _ = self.desired_image_px(camera)
            outside = np.flatnonzero(~camera.in_image(desired_px))
            if outside.size:
                raise ValueError(
                    f"camera_pose_desired: target_points[{outside[0]}] falls outside the "
                    f"{camera.width} x {camera.height} image at the desired pose (got pixel "
                    f"{np.round(desired_px[outside[0]], 1).tolist()})")
        sigma = np.linalg.svd(interaction_matrix(s_desired, Z_desired), compute_uv=False)
        if sigma[-1] <= 1e-9 * sigma[0]:
            where = ("desired_features_px: the desired image's" if self.desired_features_px
                     else "target_points: the")
            raise ValueError(f"{where} interaction matrix at the desired pose has "
                             "rank below 6, so the task does not fix the camera (got singular "
                             f"values {np.array2string(sigma, precision=3)})")

    def check_measurement(self, num_points: int) -> None:
        """The measurement's settings against the camera, the law and the target."""
        extractor, period = self.extractor, self.controller.period
        if extractor.depth_source in SAMPLED_DEPTHS and period <= 0:
            raise ValueError(f"extractor.depth_source {extractor.depth_source} needs "
                             f"controller.period > 0 (a camera's frames; a continuous law "
                             f"takes controller.interaction constant_depth instead; got "
                             f"{period})")
        if extractor.pose_source == "truth" and (self.measurement_held
                                                 or self.camera.latency > 0):
            raise ValueError("extractor.pose_source truth is the synthetic camera's bypass of "
                             "PnP: it needs camera.kind synthetic, a measured depth and no "
                             "camera.latency (the true pose is neither held nor delayed; got "
                             f"camera.kind {self.camera.kind}, extractor.depth_source "
                             f"{extractor.depth_source}, camera.latency {self.camera.latency})")
        if (self.controller.law in POSE_LAWS or extractor.depth_source == "pose") \
                and num_points < MIN_PNP_POINTS:
            raise ValueError(f"target_points must be at least {MIN_PNP_POINTS} for a pose by "
                             f"PnP (controller.law {self.controller.law}, extractor."
                             f"depth_source {extractor.depth_source}; got {num_points})")
        if self.controller.law in POSE_LAWS:
            require_positive("controller.tolerance", self.controller.tolerance)
        if self.target == "markers" and extractor.depth_source not in MARKER_DEPTH_SOURCES:
            raise ValueError(f"extractor.depth_source must be one of "
                             f"{', '.join(MARKER_DEPTH_SOURCES)} with target markers (got "
                             f"{extractor.depth_source!r})")

    def check_board(self) -> None:
        """The rendered camera's board of dots: the dots on one plane (a board carries them),
        not overlapping."""
        try:
            self.target_board.validate(self.target_points, self.desired_camera_position())
        except NotPlanar as error:
            raise ValueError(f"target_points: camera.kind rendered draws the dots on one planar "
                             f"board, but these {error}; a 3-D target needs camera.kind "
                             f"synthetic (got {self.target_points})") from None

    def check_render_range(self, Z_desired: np.ndarray) -> None:
        """The rendered camera sees the target at the desired pose: its depths lie within the
        clipping range, and within the depth image's range when the extractor reads it."""
        camera = self.camera
        near, far = float(Z_desired.min()), float(Z_desired.max())
        if not (camera.clipping_near < near and far < camera.clipping_far):
            which = "clipping_near" if near <= camera.clipping_near else "clipping_far"
            raise ValueError(f"camera.{which}: the renderer draws depths in "
                             f"({camera.clipping_near:g}, {camera.clipping_far:g}) m, but the "
                             f"target lies at {near:.4g} to {far:.4g} m at camera_pose_desired "
                             f"(got clipping_near {camera.clipping_near:g}, clipping_far "
                             f"{camera.clipping_far:g})")
        if self.extractor.depth_source == "depth_image" and not (
                camera.depth_min <= near and far <= camera.depth_max):
            which = "depth_min" if near < camera.depth_min else "depth_max"
            raise ValueError(f"camera.{which}: extractor.depth_source depth_image reads depths "
                             f"in [{camera.depth_min:g}, {camera.depth_max:g}] m, but the target "
                             f"lies at {near:.4g} to {far:.4g} m at camera_pose_desired (got "
                             f"depth_min {camera.depth_min:g}, depth_max {camera.depth_max:g})")

    def desired_camera_position(self) -> np.ndarray:
        """p_TC*: where the camera is at the goal, in the target frame (the board faces it)."""
        return self.camera_pose_desired.GetDeterministicValue().translation()

    @property
    def measurement_held(self) -> bool:
        """Whether the measurement is held by its source over each period: the rendered
        camera's extractor, or the synthetic camera sampled with a monocular depth."""
        return self.camera.kind == "rendered" or self.extractor.depth_source in SAMPLED_DEPTHS

    def controller_camera(self) -> tuple[PinholeCamera, tuple[float, ...]]:
        """The camera model and distortion the controller believes (``controller.intrinsics``
        over the camera's)."""
        return (self.controller.intrinsics.model(self.camera.model()),
                self.controller.intrinsics.lens(self.camera.distortion))

    def synthetic_lens(self) -> tuple | None:
        """The synthetic camera's ``lens`` (``cameras.synthetic.PointProjection``): None when
        the controller reads the exact normalized features (no distortion, no calibration
        error)."""
        believed, distortion = self.controller_camera()
        if believed == self.camera.model() and not any(distortion) \
                and not any(self.camera.distortion):
            return None
        return (tuple(self.camera.distortion), believed, distortion)

    def latency_frames(self) -> int:
        """``camera.latency`` in controller periods (validated: a whole number of them)."""
        latency, period = self.camera.latency, self.controller.period
        require_non_negative("camera.latency", latency)
        if latency == 0:
            return 0
        if period <= 0:
            raise ValueError("camera.latency needs controller.period > 0 (a delay of whole "
                             f"frames; got controller.period {period})")
        frames = latency / period
        if abs(frames - round(frames)) > 1e-9 or round(frames) < 1:
            raise ValueError(f"camera.latency must be a whole number of controller.period "
                             f"({period:g} s; got {latency:g} s)")
        return int(round(frames))

    def desired_image_px(self, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
        """(the desired image in the camera's pixels, through its lens, (N, 2); the points in
        the camera frame at the desired pose p_CP (N, 3)): ``desired_features_px`` when given,
        else the target seen from ``camera_pose_desired``."""
        X_CT = self.camera_pose_desired.GetDeterministicValue().inverse()
        p_CP = (X_CT.rotation().matrix() @ np.asarray(self.target_points, float).T).T \
            + X_CT.translation()
        if np.any(p_CP[:, 2] <= 0):
            i = int(np.flatnonzero(p_CP[:, 2] <= 0)[0])
            raise ValueError(f"target_points[{i}] is behind the camera at camera_pose_desired "
                             f"(depth {p_CP[i, 2]:.3g} m); the depth must be > 0")
        if self.desired_features_px:
            return np.asarray(self.desired_features_px, dtype=float), p_CP
        ideal = camera.project_normalized(p_CP)
        return camera.normalized_to_pixel(distort_normalized(ideal, self.camera.distortion)), p_CP

    def desired_features(self, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
        """(s*, Z*): the desired image (``desired_image_px``) as the controller reads it,
        through what it believes of the camera, and the depths at the desired pose."""
        px, p_CP = self.desired_image_px(camera)
        return undistort_pixels(px, *self.controller_camera()).reshape(-1), p_CP[:, 2]

    def make_law(self) -> tuple[PinholeCamera, np.ndarray, IbvsLaw]:
        """Validates the scenario; returns its camera model, the desired features s* and the
        IBVS law for them, what every builder starts from. s* is what the controller reads of
        the desired image (through its believed intrinsics)."""
        self.validate()
        camera_model = self.camera.model()
        s_desired, Z_desired = self.desired_features(camera_model)
        settings = self.controller.law_settings()
        if settings.law not in POSE_LAWS:
            return camera_model, s_desired, IbvsLaw(settings, s_desired, Z_desired)
        X_DT = self.camera_pose_desired.GetDeterministicValue().inverse()
        return camera_model, s_desired, PoseBasedLaw(
            settings, s_desired, Z_desired, X_DT.rotation().matrix(), X_DT.translation(),
            np.mean(np.asarray(self.target_points, float), axis=0))

    def convergence(self, s_desired: np.ndarray) -> ConvergenceTest:
        """The stopping rule of ``controller.tolerance`` / ``controller.tolerance_px``. A
        rendered camera with no ``tolerance_px`` stops on RENDERED_TOLERANCE_PX: the normalized
        tolerance (1e-6 by default) is below what centroids in a rendered image resolve (about
        0.05 px). A pose-based law stops on the norm of its own error below
        ``controller.tolerance`` (metres and radians)."""
        tolerance_px = self.controller.tolerance_px
        if tolerance_px == 0 and self.camera.kind == "rendered":
            tolerance_px = RENDERED_TOLERANCE_PX
        return ConvergenceTest(self.controller_camera()[0], s_desired,
                               self.controller.tolerance, tolerance_px,
                               on_task_error=self.controller.law in POSE_LAWS)


# Sanity limits (generous: large gains, for one, stay open to whoever explores instability).
LIMITS = {"controller.gain": 1e4, "controller.gain_at_zero": 1e4, "camera.fx": 1e6,
          "camera.fy": 1e6, "max_time": 1e5, "controller.period": 1e5,
          "camera.noise_stddev": 255.0}
MAX_IMAGE_SIDE = {"rendered": 8192, "synthetic": 1_000_000}


def check_limits(scenario: IbvsScenario) -> None:
    """The sanity limits of LIMITS and MAX_IMAGE_SIDE, and the tolerances' ranges."""
    for name, limit in LIMITS.items():
        owner, _, field_name = name.rpartition(".")
        value = getattr(getattr(scenario, owner) if owner else scenario, field_name)
        require_at_most(name, value, limit)
    side = MAX_IMAGE_SIDE[scenario.camera.kind]
    for name in ("width", "height"):
        require_at_most(f"camera.{name}", getattr(scenario.camera, name), side, " px")
    controller = scenario.controller
    if not controller.rank_threshold < 1:
        raise ValueError("controller.rank_threshold must be < 1 (relative to the largest "
                         f"singular value; got {controller.rank_threshold})")
    if controller.tolerance_px == 0 and not controller.tolerance < 1:
        raise ValueError("controller.tolerance must be < 1 (normalized image coordinates; got "
                         f"{controller.tolerance})")
    diagonal = math.hypot(scenario.camera.width, scenario.camera.height)
    require_at_most("controller.tolerance_px", controller.tolerance_px, diagonal,
                    " px (the image diagonal)")


def check_target_geometry(points: np.ndarray) -> None:
    """At least 3 distinct points, not all on one line."""
    distinct = np.unique(np.round(points, 9), axis=0)
    if len(distinct) < 3:
        raise ValueError(f"target_points: the task needs at least 3 distinct points "
                         f"(got {len(distinct)} distinct of {len(points)})")
    spread = np.linalg.svd(distinct - distinct.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-9 * spread[0]:
        raise ValueError(f"target_points: the points must not lie on one line "
                         f"(got {points.tolist()})")
