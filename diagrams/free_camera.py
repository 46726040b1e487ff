"""The free-flying camera scenario as a Drake diagram: KinematicCamera -> camera -> IbvsController
-> back to the camera, run by Drake's Simulator until the run ends with a status.

Statuses: ``converged`` (error norm below the tolerance), ``max_time``, ``diverged`` (a depth
beyond ``divergence_depth_factor`` times the largest desired depth, or a non-finite value),
``stalled`` (the error stopped changing without converging, e.g. at a degenerate equilibrium of
the law), ``features_lost`` (fewer than three points seen for ``lost_grace_time``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator, ResetIntegratorFromFlags
from pydrake.systems.framework import DiagramBuilder, EventStatus

from cameras.config import RenderedCameraConfig
from cameras.rendering import add_rendered_camera
from cameras.targets import TargetBoardConfig, add_target_board
from diagrams.free_camera_config import FreeCameraScenario
from diagrams.kinematic_camera import KinematicCamera, SyntheticPointCamera, project_or_zero
from ibvs.camera import PinholeCamera
from ibvs.feature_extractor import FeatureExtractor
from ibvs.ibvs_controller import IbvsController
from ibvs.ibvs_law import MIN_POINTS, IbvsLaw

CONTINUOUS_INTEGRATOR = "runge_kutta5"
CONTINUOUS_ACCURACY = 1e-10
CONTINUOUS_RECORD_PERIOD = 0.01


def desired_features(scenario: FreeCameraScenario, camera: PinholeCamera
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(s*, Z*): the normalized image of the target seen from ``camera_pose_desired``, or the
    ``desired_features_px`` when given (their depths still come from the desired pose)."""
    X_CT = scenario.camera_pose_desired.GetDeterministicValue().inverse()
    p_CP = (X_CT.rotation().matrix() @ np.asarray(scenario.target_points, float).T).T \
        + X_CT.translation()
    if np.any(p_CP[:, 2] <= 0):
        i = int(np.flatnonzero(p_CP[:, 2] <= 0)[0])
        raise ValueError(f"target_points[{i}] is behind the camera at camera_pose_desired "
                         f"(depth {p_CP[i, 2]:.3g} m); the depth must be > 0")
    if scenario.desired_features_px:
        s_desired = camera.pixel_to_normalized(scenario.desired_features_px).reshape(-1)
    else:
        s_desired = camera.project_normalized(p_CP).reshape(-1)
    return s_desired, p_CP[:, 2]


@dataclass
class FreeCameraLoop:
    """The built diagram and the handles a run needs."""

    scenario: FreeCameraScenario
    camera_model: PinholeCamera
    law: IbvsLaw
    diagram: object
    kinematic_camera: KinematicCamera
    point_camera: SyntheticPointCamera
    controller: IbvsController
    extractor: FeatureExtractor | None = None  # the rendered camera's; None when synthetic
    build_time_s: float = 0.0

    def measurement(self, root_context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, Z, visible) as the controller sees them: the synthetic camera's, or what the
        extractor found in the last rendered frame."""
        source = self.extractor or self.point_camera
        context = source.GetMyContextFromRoot(root_context)
        return tuple(source.GetOutputPort(name).Eval(context)
                     for name in ("features", "depths", "visible"))


def build_free_camera(scenario: FreeCameraScenario) -> FreeCameraLoop:
    """Builds the diagram of ``scenario`` (validated here: bad input raises ValueError)."""
    start = time.perf_counter()
    scenario.validate()
    camera_model = scenario.camera.model()
    settings = scenario.controller.law_settings()
    s_desired, Z_desired = desired_features(scenario, camera_model)
    law = IbvsLaw(settings, s_desired, Z_desired)
    X_TC0 = scenario.camera_pose_initial.GetDeterministicValue()
    period = scenario.controller.period
    rendered = scenario.camera.kind == "rendered"

    builder = DiagramBuilder()
    scene_graph = add_target_scene(builder, scenario) if rendered else None
    kinematic_camera = builder.AddSystem(KinematicCamera(X_TC0, period, scene_graph))
    point_camera = builder.AddSystem(SyntheticPointCamera(
        scenario.target_points, camera_model, scenario.camera.bounded_image))
    builder.Connect(kinematic_camera.GetOutputPort("X_WC"), point_camera.GetInputPort("X_WC"))
    extractor = None
    if rendered:
        builder.Connect(kinematic_camera.GetOutputPort("geometry_pose"),
                        scene_graph.get_source_pose_port(kinematic_camera.source_id))
        extractor = add_camera_and_extractor(builder, scene_graph, scenario, camera_model,
                                             s_desired, kinematic_camera.frame_id)
    # The extractor samples the image at each period and holds its outputs, so with a rendered
    # camera the law is evaluated on them directly (no second sampler, no added frame of delay).
    controller = builder.AddSystem(IbvsController(law, 0.0 if rendered else period))
    measured = extractor or point_camera
    for name in ("features", "depths", "visible"):
        builder.Connect(measured.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("camera_twist"),
                    kinematic_camera.GetInputPort("camera_twist"))
    diagram = builder.Build()
    return FreeCameraLoop(scenario, camera_model, law, diagram, kinematic_camera,
                          point_camera, controller, extractor, time.perf_counter() - start)


def target_board(scenario: FreeCameraScenario) -> TargetBoardConfig:
    """The rendered board whose dot centres are the scenario's target points."""
    return TargetBoardConfig(points=[list(p) for p in scenario.target_points],
                             dot_radius=scenario.dot_radius,
                             marker_radius_scale=scenario.marker_radius_scale)


def add_target_scene(builder, scenario: FreeCameraScenario):
    """A plant holding only the target board (frame T = world) and its SceneGraph."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_target_board(plant, target_board(scenario), RigidTransform())
    plant.Finalize()
    return scene_graph


def add_camera_and_extractor(builder, scene_graph, scenario: FreeCameraScenario,
                             camera_model: PinholeCamera, s_desired, parent_frame_id
                             ) -> FeatureExtractor:
    """The rendered camera on ``parent_frame_id`` and the extractor reading its images."""
    extractor_settings = scenario.extractor
    config = RenderedCameraConfig(
        rate_hz=1.0 / scenario.controller.period,
        depth=extractor_settings.depth_source == "depth_image",
        noise_stddev=scenario.camera.noise_stddev,
        noise_seed=scenario.camera.noise_seed).with_intrinsics(camera_model)
    camera = add_rendered_camera(builder, scene_graph, config, parent_frame_id)
    extractor = builder.AddSystem(FeatureExtractor(
        camera.camera, s_desired, camera.period, extractor_settings,
        target_board(scenario).relative_dot_areas()))
    builder.Connect(camera.color_image, extractor.GetInputPort("color_image"))
    if camera.depth_image is not None:
        builder.Connect(camera.depth_image, extractor.GetInputPort("depth_image"))
    return extractor


@dataclass
class RunResult:
    """What a run produced: its metrics (JSON-ready) and time series (for `.npz`)."""

    metrics: dict
    series: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        return self.metrics["status"]


class RunMonitor:
    """Records the run at each simulator step and decides when and how it ends."""

    def __init__(self, loop: FreeCameraLoop):
        self.loop = loop
        self.scenario = loop.scenario
        self.lost_grace_time = loop.scenario.lost_grace_time
        # Detection error of the rendered camera: the extractor's centroids of frame k against
        # the exact projection at frame k (recorded one monitor call earlier, at t_k).
        self.exact_px_of_last_frame = None
        self.detection_sq_sum, self.detection_count = 0.0, 0
        self.depth_limit = self.scenario.divergence_depth_factor * float(np.max(loop.law.Z_desired))
        self.desired_px = loop.camera_model.normalized_to_pixel(loop.law.s_desired)
        self.records = {name: [] for name in (
            "t", "p_CP", "features", "visible", "twist", "error_norm", "error_px_norm",
            "min_singular_value", "camera_position", "camera_rotation")}
        self.status = "max_time"
        self.iterations = None
        self.stall_reference = None
        self.lost_since = None
        self.last_record_time = -np.inf
        self.max_depth = -np.inf
        self.min_sv = np.inf

    def error_norms(self, step, s) -> tuple[float, float]:
        e_px = self.loop.camera_model.normalized_to_pixel(s) - self.desired_px
        return float(np.linalg.norm(step.error)), float(np.linalg.norm(e_px))

    def __call__(self, root_context) -> EventStatus:
        loop = self.loop
        t = root_context.get_time()
        camera_context = loop.point_camera.GetMyContextFromRoot(root_context)
        pose_context = loop.kinematic_camera.GetMyContextFromRoot(root_context)
        p_CP = loop.point_camera.points_in_camera(camera_context)
        s, Z, visible = loop.measurement(root_context)
        visible = visible > 0.5
        step = loop.law.step(s, Z, visible)
        error_norm, error_px = self.error_norms(step, s)
        if loop.extractor is not None:
            self.accumulate_detection_error(root_context, p_CP)

        period = self.scenario.controller.period
        if period > 0 or t - self.last_record_time >= CONTINUOUS_RECORD_PERIOD - 1e-12:
            self.last_record_time = t
            X_WC = loop.kinematic_camera.pose(pose_context)
            for name, value in (("t", t), ("p_CP", p_CP), ("features", s),
                                ("visible", visible), ("twist", step.twist),
                                ("error_norm", error_norm), ("error_px_norm", error_px),
                                ("min_singular_value", step.min_singular_value),
                                ("camera_position", X_WC.translation()),
                                ("camera_rotation", X_WC.rotation().matrix())):
                self.records[name].append(np.copy(value))
        self.max_depth = max(self.max_depth, float(np.max(p_CP[:, 2])))
        if np.isfinite(step.min_singular_value):
            self.min_sv = min(self.min_sv, step.min_singular_value)

        status = self.classify(t, step, error_norm, error_px, p_CP, visible)
        if status is None:
            return EventStatus.DidNothing()
        self.status = status
        if status == "converged" and period > 0:
            self.iterations = int(round(t / period))
        return EventStatus.ReachedTermination(loop.diagram, status)

    def accumulate_detection_error(self, root_context, p_CP):
        extractor = self.loop.extractor
        context = extractor.GetMyContextFromRoot(root_context)
        if self.exact_px_of_last_frame is not None:
            seen = extractor.GetOutputPort("visible").Eval(context) > 0.5
            detected = extractor.GetOutputPort("features_px").Eval(context).reshape(-1, 2)
            distances = np.linalg.norm(detected - self.exact_px_of_last_frame, axis=1)[seen]
            self.detection_sq_sum += float(distances @ distances)
            self.detection_count += len(distances)
        in_front = p_CP[:, 2] > 0
        self.exact_px_of_last_frame = np.where(
            in_front[:, None], self.loop.camera_model.normalized_to_pixel(
                project_or_zero(p_CP)), np.nan)

    def classify(self, t, step, error_norm, error_px, p_CP, visible) -> str | None:
        """The status that ends the run at time ``t``, or None to go on."""
        controller = self.scenario.controller
        if not (np.all(np.isfinite(p_CP)) and np.all(np.isfinite(step.twist))) \
                or np.max(p_CP[:, 2]) > self.depth_limit:
            return "diverged"
        if np.count_nonzero(visible) < MIN_POINTS:
            self.lost_since = t if self.lost_since is None else self.lost_since
            return "features_lost" if t - self.lost_since >= self.lost_grace_time else None
        self.lost_since = None
        if np.all(visible):
            if controller.tolerance_px > 0 and error_px < controller.tolerance_px:
                return "converged"
            if controller.tolerance_px == 0 and error_norm < controller.tolerance:
                return "converged"
        if self.stall_reference is None or error_norm != error_norm:
            self.stall_reference = (t, error_norm)
        elif t - self.stall_reference[0] >= self.scenario.stall_time:
            t_ref, e_ref = self.stall_reference
            if abs(error_norm - e_ref) <= self.scenario.stall_tolerance * max(e_ref, 1e-300):
                return "stalled"
            self.stall_reference = (t, error_norm)
        return None


def run_free_camera(scenario: FreeCameraScenario) -> RunResult:
    """Builds and runs ``scenario``; returns its metrics and time series."""
    loop = build_free_camera(scenario)
    simulator = Simulator(loop.diagram)
    if scenario.controller.period == 0:
        integrator = ResetIntegratorFromFlags(simulator, CONTINUOUS_INTEGRATOR, 0.05)
        integrator.set_target_accuracy(CONTINUOUS_ACCURACY)
    monitor = RunMonitor(loop)
    simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    if monitor.status == "max_time":
        simulator.AdvanceTo(scenario.max_time)
    wall_time = time.perf_counter() - start
    return RunResult(run_metrics(loop, monitor, simulator, wall_time), series(loop, monitor))


def run_metrics(loop: FreeCameraLoop, monitor: RunMonitor, simulator, wall_time: float) -> dict:
    records = monitor.records
    X_WC = loop.kinematic_camera.pose(
        loop.kinematic_camera.GetMyContextFromRoot(simulator.get_context()))
    sim_time = simulator.get_context().get_time()
    metrics = {
        "scenario": loop.scenario.name,
        "status": monitor.status,
        "converged": monitor.status == "converged",
        "iterations": monitor.iterations,
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "build_time_s": loop.build_time_s,
        "realtime_factor": sim_time / wall_time if wall_time > 0 else None,
        "final_error_norm": records["error_norm"][-1],
        "final_error_px": records["error_px_norm"][-1],
        "max_depth": monitor.max_depth,
        "min_singular_value": monitor.min_sv,
        "camera_pose_final": {
            "translation": X_WC.translation(),
            "rpy_deg": np.degrees(X_WC.rotation().ToRollPitchYaw().vector()),
        },
        "controller": {"interaction": loop.scenario.controller.interaction,
                       "period": loop.scenario.controller.period,
                       "gain": loop.scenario.controller.gain},
        "camera_kind": loop.scenario.camera.kind,
    }
    if loop.extractor is not None:
        metrics.update(loop.extractor.stats(
            loop.extractor.GetMyContextFromRoot(simulator.get_context())))
        metrics["detection_error_px"] = (
            np.sqrt(monitor.detection_sq_sum / monitor.detection_count)
            if monitor.detection_count else None)
    return metrics


def series(loop: FreeCameraLoop, monitor: RunMonitor) -> dict:
    """The recorded time series, with the image points also in pixels."""
    arrays = {name: np.asarray(values) for name, values in monitor.records.items()}
    n = loop.law.num_points
    arrays["p_CP"] = arrays["p_CP"].reshape(-1, n, 3)
    arrays["features_px"] = loop.camera_model.normalized_to_pixel(
        arrays["features"].reshape(-1, 2)).reshape(-1, n, 2)
    arrays["desired_features"] = loop.law.s_desired
    arrays["desired_features_px"] = monitor.desired_px
    camera = loop.camera_model
    arrays["camera_K"] = camera.K
    arrays["image_size"] = np.array([camera.width, camera.height])
    arrays["bounded_image"] = np.array(loop.scenario.camera.bounded_image)
    return arrays
