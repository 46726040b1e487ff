"""What every IBVS scenario is configured with: the target, the desired image, the camera, the
law, and the run-ending rules. The free camera and the eye-in-hand arm add how the camera moves.

A scenario is resolved once (`IbvsScenario.resolve`): every setting is checked, by the
component it configures, and turned into what the systems take, into one `ResolvedIbvs` that
the builders read. This is also the one place that says which field of the file a component's
error is about (``fields_of``): the camera names its ``fx``, the file has ``camera.fx``.
"""

import logging
import math
from dataclasses import dataclass, field, fields
from typing import Optional

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from cameras.calibration import believed_intrinsics
from cameras.config import BelievedIntrinsics, CameraConfig, far_from
from cameras.feature_extractor import ExtractorSettings
from cameras.lens import distort_normalized, undistort_pixels
from cameras.marker_extractor import DEPTH_SOURCES as MARKER_DEPTH_SOURCES
from cameras.markers import MarkerBoardConfig, corner_points
from cameras.photometric_camera import PhotometricConfig
from cameras.pose_estimation import MIN_PNP_POINTS
from cameras.targets import NotPlanar, TargetBoardConfig, board_frame, in_board_frame
from diagrams.plants.robots import RobotConfig
from diagrams.scenarios.base import Scenario
from diagrams.scenarios.families import Family, family_of
from ibvs.camera import PinholeCamera
from ibvs.convergence import ConvergenceTest
from ibvs.depth_estimation import DepthEstimation
from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.interaction import interaction_matrix
from ibvs.moments import INVARIANTS
from ibvs.pose_laws import POSE_LAWS
from ibvs.target_motion import TargetMotion
from ibvs.validation import (FieldError, fields_of, require_at_most, require_choice,
                             require_non_negative, require_positive, shown)

LOGGER = logging.getLogger("ibvs")
# What the camera servos on: a board of dots at target_points, or a board of fiducial markers
# whose corners are the target points.
TARGETS = ("dots", "markers")
# Depth sources for which the synthetic camera's measurement is sampled and held
# (cameras.depth_estimator.SampledMeasurement), as the rendered camera's extractor holds its.
SAMPLED_DEPTHS = ("estimated", "constant")
MAX_PERIOD = 1e5  # s: a sanity limit on controller.period
# The extractor's settings that configure the depth estimator, by the estimator's own names.
DEPTH_ESTIMATION_FIELDS = {"method": "extractor.depth_estimator",
                           "initial_depth": "extractor.constant_depth",
                           "min_parallax": "extractor.min_parallax_px",
                           "observer_gain": "extractor.observer_gain",
                           "period": "controller.period"}


@dataclass
class ControllerConfig(IbvsSettings):
    """The IBVS law's settings plus its sampling and stopping rule, and what it believes of
    the camera: its ``intrinsics`` and, on an arm, its mount ``camera_mount`` (X_FC; None =
    the true mount) and the arm's model ``robot`` (None: the world's ``robot``). The law
    converts pixels and forms L_hat with what it believes."""

    period: float = 0.04  # seconds between samples; 0 = continuous-time law
    tolerance: float = 1e-6  # stop when the norm of e (normalized coordinates) falls below
    tolerance_px: float = 0.0  # if > 0: stop on the norm of the pixel error vector instead
    intrinsics: BelievedIntrinsics = field(default_factory=BelievedIntrinsics)
    camera_mount: Optional[Transform] = None
    robot: Optional[RobotConfig] = None

    def law_settings(self) -> IbvsSettings:
        """The law's own settings (checked when the law is made)."""
        return IbvsSettings(**{f.name: getattr(self, f.name) for f in fields(IbvsSettings)})

    def check_sampling(self, image_diagonal: float, photometric: bool = False) -> None:
        """The sampling and the stopping rule, in the controller's own terms (a photometric
        task's tolerance is in grey levels)."""
        require_non_negative("period", self.period)
        require_at_most("period", self.period, MAX_PERIOD, " s")
        require_non_negative("tolerance_px", self.tolerance_px)
        require_at_most("tolerance_px", self.tolerance_px, image_diagonal,
                        " px (the image diagonal)")
        if self.tolerance_px == 0:
            require_positive("tolerance", self.tolerance)
            if not photometric and not self.tolerance < 1:
                raise FieldError("tolerance", "must be < 1 (normalized image coordinates; got "
                                 f"{self.tolerance})")
        if self.period == 0:
            for name in ("max_linear_acceleration", "max_angular_acceleration"):
                if getattr(self, name) > 0:
                    raise FieldError(name, "needs period > 0 (it limits the change between "
                                     f"samples; got {getattr(self, name)})")


@dataclass(frozen=True, kw_only=True)
class ResolvedIbvs:
    """An IBVS scenario, resolved: what its systems are built from, each made once."""

    scenario: "IbvsScenario"  # the settings as the file gave them (names, the extractor's)
    camera: PinholeCamera  # the true intrinsics: the camera renders (or projects) with these
    distortion: tuple  # the lens's (k1, k2, p1, p2, k3)
    believed: PinholeCamera  # the intrinsics the controller believes
    believed_distortion: tuple
    target_points: np.ndarray  # p_TP (N, 3): the dots, or the markers' corners
    board_frame: RigidTransform  # X_TB: the dot board's plane (cameras.targets.board_frame)
    desired_px: np.ndarray  # the desired image in the camera's pixels, through its lens (N, 2)
    # p_CP (N, 3) at camera_pose_desired; None when desired_features_px gives the image
    desired_p_CP: Optional[np.ndarray]
    law: IbvsLaw
    convergence: ConvergenceTest
    latency_frames: int  # camera.latency in controller periods
    held: bool  # the measurement is held by its source over each period
    depth_estimation: Optional[DepthEstimation]  # for extractor.depth_source estimated
    synthetic_lens: Optional[tuple]  # the synthetic camera's (cameras.synthetic)
    texture: Optional[np.ndarray] = None  # features photometric: its texture (grey levels)

    @property
    def period(self) -> float:
        return self.scenario.controller.period

    @property
    def num_points(self) -> int:
        return len(self.target_points)

    @property
    def rendered(self) -> bool:
        return self.scenario.camera.kind == "rendered"


DEFAULT_TARGET_POINTS = [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]]


@dataclass
class IbvsScenario(Scenario):
    """What every IBVS scenario has: the target, the desired image, the camera, the law, and
    the rules that end a run. Scenarios add how the camera moves."""

    target_points: list[list[float]] = field(
        default_factory=lambda: [list(point) for point in DEFAULT_TARGET_POINTS])
    camera_pose_desired: Transform = field(
        default_factory=lambda: Transform(RigidTransform([0.0, 0.0, -0.75])))
    desired_features_px: list[list[float]] = field(default_factory=list)
    camera: CameraConfig = field(default_factory=CameraConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    target: str = "dots"
    features: str = "points"
    # features moments: the two rotation invariants (auto: S_x, S_y for a symmetric object)
    moment_invariants: str = "auto"
    # features photometric: the texture on the target's rectangle, the image's downsampling
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)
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
    # A target that moves (ibvs.target_motion.TargetMotion): the run tracks it for max_time
    # (it does not end converged or stalled) and measures its tracking error. None: it stands.
    target_motion: Optional[TargetMotion] = None

    def validate(self) -> None:
        """Checks every setting (by resolving the scenario)."""
        self.resolve()

    def resolve(self) -> ResolvedIbvs:
        """The scenario resolved into what its systems are built from; raises a FieldError
        naming the file's field."""
        return ResolvedIbvs(**self.resolved_fields())

    def resolved_fields(self) -> dict:
        """`ResolvedIbvs`'s fields; a kind adds its own."""
        super().validate()
        require_choice("target", self.target, TARGETS)
        self.check_features()
        points = self.resolved_target_points()
        with fields_of("camera"):
            camera = self.camera.model()
        controller = self.controller
        with fields_of("controller"):
            controller.check_sampling(math.hypot(camera.width, camera.height),
                                      self.family.image_task)
        with fields_of("controller.intrinsics", distortion="controller.intrinsics.distortion"):
            intrinsics = believed_intrinsics(controller.intrinsics, self.camera)
            believed = intrinsics.model(camera)
            believed_distortion = intrinsics.lens(self.camera.distortion, camera)
        far = far_from(believed, camera) if intrinsics.from_calibration() else []
        if far:
            LOGGER.warning("ibvs-sim: warning: controller.intrinsics: a calibration far from "
                           "the camera it is believed for (%s): is it this camera's?",
                           "; ".join(far))
        require_non_negative("lost_grace_time", self.lost_grace_time)
        if self.camera.kind == "rendered" and controller.period <= 0:
            raise FieldError("controller.period", "must be > 0 with camera.kind rendered (the "
                             f"camera renders once per period; got {controller.period})")
        frames = self.latency_frames()
        with fields_of("extractor"):
            self.extractor.validate()
        held = self.camera.kind == "rendered" or self.extractor.depth_source in SAMPLED_DEPTHS
        self.check_measurement(len(points), held)
        X_TB = self.resolved_board_frame(points)
        require_positive("divergence_depth_factor", self.divergence_depth_factor)
        require_positive("stall_time", self.stall_time)
        require_positive("stall_tolerance", self.stall_tolerance)
        if self.target_motion is not None:
            self.target_motion.check()
        self.check_feedforward()
        desired_px, p_CP = self.desired_image(camera, points)
        s_desired = undistort_pixels(desired_px, believed, believed_distortion).reshape(-1)
        Z_desired = p_CP[:, 2]
        self.check_desired_image(camera, desired_px, s_desired, Z_desired, believed_distortion)
        family = self.family
        texture = family.texture(self)
        with fields_of("controller", points="target_points", photometric="photometric"):
            law = family.make_law(self, controller.law_settings(), s_desired, Z_desired,
                                  points, camera, believed, texture)
        tolerance, tolerance_px = family.tolerances(self, law, controller.tolerance,
                                                    controller.tolerance_px)
        estimation = None
        if self.extractor.depth_source == "estimated":
            with fields_of("extractor", **DEPTH_ESTIMATION_FIELDS):
                estimation = DepthEstimation(
                    self.extractor.depth_estimator, len(points), controller.period,
                    self.extractor.constant_depth, self.extractor.min_parallax_px / believed.fx,
                    self.extractor.observer_gain)
        lens = None
        if believed != camera or any(believed_distortion) or any(self.camera.distortion):
            lens = (tuple(self.camera.distortion), believed, believed_distortion)
        return dict(
            scenario=self, camera=camera, distortion=tuple(self.camera.distortion),
            believed=believed, believed_distortion=believed_distortion, target_points=points,
            board_frame=X_TB, desired_px=desired_px,
            desired_p_CP=None if self.desired_features_px else p_CP, law=law,
            convergence=ConvergenceTest(believed, s_desired, tolerance, tolerance_px,
                                        on_task_error=controller.law in POSE_LAWS
                                        or family.on_task_error(tolerance_px)),
            latency_frames=frames, held=held, depth_estimation=estimation, synthetic_lens=lens,
            texture=texture)

    def resolved_target_points(self) -> np.ndarray:
        """p_TP (N, 3): ``target_points``, or the corners of the markers of ``marker_board``."""
        if self.target == "markers":
            if self.target_points != DEFAULT_TARGET_POINTS:
                raise FieldError("target_points", "is not used with target markers (the "
                                 "markers' corners are the target points): give the markers in "
                                 "marker_board, and no target_points")
            with fields_of("marker_board"):
                self.marker_board.validate()
            return corner_points(self.marker_board)
        points = np.asarray(self.target_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise FieldError("target_points", "must be a list of [x, y, z] points in metres "
                             f"(got {shown(self.target_points)})")
        check_target_geometry(points)
        return points

    @property
    def family(self) -> Family:
        """The feature family ``features`` names (a FieldError naming it otherwise)."""
        return family_of(self.features)

    def check_features(self) -> None:
        """``features`` against the law, the target and the camera, by its family."""
        family = self.family
        require_choice("moment_invariants", self.moment_invariants, INVARIANTS)
        family.check(self)

    def resolved_board_frame(self, points: np.ndarray) -> RigidTransform:
        """X_TB of the rendered camera's board of dots: the dots on one plane (a board carries
        them), facing the desired camera, not overlapping; identity otherwise."""
        if self.target != "dots" or self.camera.kind != "rendered":
            return RigidTransform()
        p_TC = self.camera_pose_desired.GetDeterministicValue().translation()
        try:
            X_TB = board_frame(points, p_TC)
        except NotPlanar as error:
            raise FieldError("target_points", f"camera.kind rendered draws the dots on one "
                             f"planar board, but these {error}; a 3-D target needs camera.kind "
                             f"synthetic (got {shown(points)})") from None
        with fields_of("target_board"):
            self.target_board.validate(in_board_frame(points, X_TB))
        return X_TB

    def check_measurement(self, num_points: int, held: bool) -> None:
        """The measurement's settings against the camera, the law and the target."""
        extractor, period = self.extractor, self.controller.period
        if extractor.depth_source in SAMPLED_DEPTHS and period <= 0:
            raise FieldError("extractor.depth_source", f"{extractor.depth_source} needs "
                             f"controller.period > 0 (a camera's frames; a continuous law "
                             f"takes controller.interaction constant_depth instead; got "
                             f"{period})")
        if extractor.pose_source == "truth" and (held or self.camera.latency > 0):
            raise FieldError("extractor.pose_source", "truth is the synthetic camera's bypass "
                             "of PnP: it needs camera.kind synthetic, a measured depth and no "
                             "camera.latency (the true pose is neither held nor delayed; got "
                             f"camera.kind {self.camera.kind}, extractor.depth_source "
                             f"{extractor.depth_source}, camera.latency {self.camera.latency})")
        if (self.controller.law in POSE_LAWS or extractor.depth_source == "pose") \
                and num_points < MIN_PNP_POINTS:
            raise FieldError("target_points", f"must be at least {MIN_PNP_POINTS} for a pose by "
                             f"PnP (controller.law {self.controller.law}, extractor."
                             f"depth_source {extractor.depth_source}; got {num_points})")
        if self.controller.law in POSE_LAWS:
            require_positive("controller.tolerance", self.controller.tolerance)
        if self.target == "markers" and extractor.depth_source not in MARKER_DEPTH_SOURCES:
            raise FieldError("extractor.depth_source", f"must be one of "
                             f"{', '.join(MARKER_DEPTH_SOURCES)} with target markers (got "
                             f"{extractor.depth_source!r})")

    def latency_frames(self) -> int:
        """``camera.latency`` in controller periods: a whole number of them, within the run."""
        latency, period = self.camera.latency, self.controller.period
        if latency == 0:
            return 0
        if period <= 0:
            raise FieldError("camera.latency", "needs controller.period > 0 (a delay of whole "
                             f"frames; got controller.period {period})")
        require_at_most("camera.latency", latency, self.max_time, " s (max_time)")
        frames = latency / period
        if abs(frames - round(frames)) > 1e-9 or round(frames) < 1:
            raise FieldError("camera.latency", f"must be a whole number of controller.period "
                             f"({period:g} s; got {latency:g} s)")
        return int(round(frames))

    def desired_image(self, camera: PinholeCamera, points: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(the desired image in the camera's pixels, through its lens, (N, 2); the points in
        the camera frame at the desired pose p_CP (N, 3)): ``desired_features_px`` when given,
        else the target seen from ``camera_pose_desired``."""
        X_CT = self.camera_pose_desired.GetDeterministicValue().inverse()
        p_CP = (X_CT.rotation().matrix() @ points.T).T + X_CT.translation()
        if np.any(p_CP[:, 2] <= 0):
            i = int(np.flatnonzero(p_CP[:, 2] <= 0)[0])
            name, what = self.named_point(i)
            raise FieldError(name if self.target == "markers" else f"target_points[{i}]",
                             f"{what} is behind the camera at camera_pose_desired (depth "
                             f"{p_CP[i, 2]:.3g} m); the depth must be > 0")
        if not self.desired_features_px:
            ideal = camera.project_normalized(p_CP)
            return camera.normalized_to_pixel(distort_normalized(ideal, self.camera.distortion)
                                              ), p_CP
        desired = np.asarray(self.desired_features_px, dtype=float)
        if desired.shape != points[:, :2].shape or not np.all(np.isfinite(desired)):
            raise FieldError("desired_features_px", f"must hold one finite [u, v] pixel pair "
                             f"per target point ({len(points)} points, got "
                             f"{shown(self.desired_features_px)})")
        if self.camera.bounded_image and not np.all(camera.in_image(desired)):
            raise FieldError("desired_features_px", f"must lie inside the {camera.width} x "
                             f"{camera.height} image (got {shown(self.desired_features_px)})")
        return desired, p_CP

    def check_desired_image(self, camera: PinholeCamera, desired_px, s_desired, Z_desired,
                            believed_distortion) -> None:
        """The desired image is one the camera sees and that fixes the camera: in the render
        range, where the believed lens inverts, inside the image, of rank 6."""
        if self.camera.kind == "rendered":
            self.check_render_range(Z_desired)
        if not np.all(np.isfinite(s_desired)):
            name = ("camera.distortion" if self.controller.intrinsics.distortion is None
                    else "controller.intrinsics.distortion")
            raise FieldError(name, "must have an inverse at the desired image (the lens model "
                             f"the controller believes folds over there; got "
                             f"{list(believed_distortion)})")
        if self.camera.bounded_image and not self.family.image_task:  # its corners may
            outside = np.flatnonzero(~camera.in_image(desired_px))  # lie outside the image
            if outside.size:
                name, what = self.named_point(int(outside[0]))
                raise FieldError(name, f"{what} falls outside the {camera.width} x "
                                 f"{camera.height} image at camera_pose_desired (got pixel "
                                 f"{np.round(desired_px[outside[0]], 1).tolist()})")
        sigma = np.linalg.svd(interaction_matrix(s_desired, Z_desired, compiled=False),
                              compute_uv=False)
        if sigma[-1] <= 1e-9 * sigma[0]:
            name, whose = (("desired_features_px", "the desired image's")
                           if self.desired_features_px else ("target_points", "the"))
            raise FieldError(name, f"{whose} interaction matrix at the desired pose has rank "
                             "below 6, so the task does not fix the camera (got singular "
                             f"values {np.array2string(sigma, precision=3)})")

    def check_feedforward(self) -> None:
        """``controller.feedforward`` estimates the error's own motion from L_hat v: it needs
        point features, the IBVS law, a sampled law and a constant gain."""
        controller = self.controller
        if controller.feedforward == "none":
            return
        why = ("the IBVS law (controller.law ibvs)" if controller.law != "ibvs" else
               "point features (features points)" if not self.family.point_task else
               "a sampled law (controller.period > 0)" if controller.period <= 0 else
               "a constant gain (controller.gain_at_zero 0)" if controller.gain_at_zero > 0
               else None)
        if why:
            raise FieldError("controller.feedforward", f"{controller.feedforward} estimates "
                             f"the error's motion from L_hat v: it needs {why}")

    def named_point(self, i: int) -> tuple[str, str]:
        """(the field that places target point i, the point in words): a dot is a target
        point; a marker's corner, its marker's position."""
        if self.target != "markers":
            return "camera_pose_desired", f"target_points[{i}]"
        marker = self.marker_board.ordered_markers()[i // 4]
        k = next(k for k, m in enumerate(self.marker_board.markers) if m is marker)
        return f"marker_board.markers[{k}].position", f"a corner of marker {marker.id}"

    def check_render_range(self, Z_desired: np.ndarray) -> None:
        """The rendered camera sees the target at the desired pose: its depths lie within the
        clipping range, and within the depth image's range when the extractor reads it."""
        camera = self.camera
        near, far = float(Z_desired.min()), float(Z_desired.max())
        if not (camera.clipping_near < near and far < camera.clipping_far):
            which = "clipping_near" if near <= camera.clipping_near else "clipping_far"
            raise FieldError(f"camera.{which}", f"the renderer draws depths in "
                             f"({camera.clipping_near:g}, {camera.clipping_far:g}) m, but the "
                             f"target lies at {near:.4g} to {far:.4g} m at camera_pose_desired "
                             f"(got clipping_near {camera.clipping_near:g}, clipping_far "
                             f"{camera.clipping_far:g})")
        if self.extractor.depth_source == "depth_image" and not (
                camera.depth_min <= near and far <= camera.depth_max):
            which = "depth_min" if near < camera.depth_min else "depth_max"
            raise FieldError(f"camera.{which}", f"extractor.depth_source depth_image reads "
                             f"depths in [{camera.depth_min:g}, {camera.depth_max:g}] m, but the "
                             f"target lies at {near:.4g} to {far:.4g} m at camera_pose_desired "
                             f"(got depth_min {camera.depth_min:g}, depth_max "
                             f"{camera.depth_max:g})")


def check_target_geometry(points: np.ndarray) -> None:
    """At least 3 distinct points, not all on one line."""
    distinct = np.unique(np.round(points, 9), axis=0)
    if len(distinct) < 3:
        raise FieldError("target_points", f"the task needs at least 3 distinct points "
                         f"(got {len(distinct)} distinct of {len(points)})")
    spread = np.linalg.svd(distinct - distinct.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-9 * spread[0]:
        raise FieldError("target_points", f"the points must not lie on one line "
                         f"(got {shown(points)})")
