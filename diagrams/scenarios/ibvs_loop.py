"""The built IBVS loop (free camera or arm): its recorded series, its statuses and metrics, and
the builders' shared parts (the target scene, the rendered camera with its extractor, the
controller and the loggers).

The series are recorded by Drake's ``VectorLogSink``s (C++, no Python call per sample) at each
controller sample; the monitor reads only what decides how the run ends, from the controller's
own outputs (the law runs once per sample, in the controller). Each record pairs what the
controller used with the truth at the instant it was measured. Drake's simulator publishes and
calls the monitor at the end of each step, before the discrete updates of its end time: at
sample k a sampled controller (or the rendered camera's extractor) still holds its results for
sample k - 1. So with ``period > 0`` the truth is sampled by a hold in the controller's own
update and everything is read one sample later; nothing is judged before the first sample's
results exist.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.primitives import ZeroOrderHold

from cameras.depth_estimator import SampledMeasurement
from cameras.marker_extractor import MarkerExtractor
from cameras.pose_estimation import PoseEstimation, TruePose
from cameras.rendering import RenderedCamera, add_rendered_camera, connect_to_extractor
from cameras.synthetic import SyntheticPointCamera
from cameras.markers import add_marker_board
from diagrams.scenarios.loop import Loop, Observation, add_logs
from diagrams.scenarios.ibvs import ResolvedIbvs
from diagrams.systems.ibvs_controller import IbvsController
from diagrams.systems.measurement_delay import MeasurementDelay
from ibvs.camera import PinholeCamera
from ibvs.depth_estimation import DEPTH_STATUSES
from ibvs.ibvs_law import MIN_POINTS, STEP_STATUSES
from ibvs.pose_laws import POSE_LAWS
from ibvs.rigid_motion import camera_pose_error
from ibvs.target_motion import steady_lag_px

MEASUREMENT_PORTS = ("features", "depths", "visible")
# Depth sources that measure no depth: the records keep their error.
MONOCULAR_DEPTHS = ("estimated", "constant", "pose")
NOT_ENOUGH_FEATURES = STEP_STATUSES.index("not_enough_features")


class Measurement(NamedTuple):
    """The measurement chain as built: ``point_camera`` (the exact projection: the synthetic
    camera's measurement, and the truth a run records whatever the camera), the rendered
    camera's ``extractor`` (None when synthetic), what the controller reads (``ports``:
    features, depths, visible), ``held`` by their source over each period (then the controller
    samples nothing itself), the system whose ``camera_twist`` input the builder connects when
    the depth is estimated, how many samples late a log of the ports records a frame (None: the
    ports are the exact projection's, which is logged anyway), and the target's pose port (13)
    for a pose-based law or depth."""

    point_camera: SyntheticPointCamera
    extractor: object | None
    ports: dict
    held: bool
    depth_estimator: object | None
    log_shift: int | None
    pose: object | None


def add_measurement(builder, resolved: ResolvedIbvs, X_WC_port, X_WT: RigidTransform,
                    rendered: RenderedCamera | None = None, hidden=None) -> Measurement:
    """The one measurement chain, for every camera: camera -> extractor -> depth -> latency ->
    pose -> what the law reads. The exact projection of the target at X_WT from the camera at
    ``X_WC_port`` (with the point ``hidden`` = (point, start, end) left out, an occlusion of
    the synthetic camera); the extractor reading the ``rendered`` camera's images, or the
    synthetic camera itself (sampled and held with an estimated or constant depth when
    ``extractor.depth_source`` asks for one; it measures the exact depth otherwise); then the
    camera's latency; then the target's pose when a law or the depth needs it (PnP on what
    arrived, or the true pose)."""
    scenario, settings = resolved.scenario, resolved.scenario.extractor
    period, n, held = resolved.period, resolved.num_points, resolved.held
    p_WP = X_WT.multiply(resolved.target_points.T).T
    # A photometric task's corners are recorded wherever they are (the plate may fill the view).
    point_camera = builder.AddNamedSystem("synthetic_camera", SyntheticPointCamera(
        p_WP, resolved.camera, scenario.camera.bounded_image and not scenario.family.image_task,
        hidden,
        None if rendered is not None else resolved.synthetic_lens))
    builder.Connect(X_WC_port, point_camera.GetInputPort("X_WC"))
    own = scenario.family.image_source(builder, resolved, X_WC_port, p_WP, rendered)
    if own is not None:
        source, extractor = own
        return Measurement(point_camera, extractor,
                           {name: source.GetOutputPort(name) for name in MEASUREMENT_PORTS},
                           rendered is not None, None, None, None)
    extractor = None if rendered is None else add_extractor(builder, resolved, rendered)
    source = extractor or point_camera
    if extractor is None and held:
        source = builder.AddNamedSystem("sampled_measurement", SampledMeasurement(
            n, period, settings.constant_depth, resolved.depth_estimation))
        for name in ("features", "visible"):
            builder.Connect(point_camera.GetOutputPort(name), source.GetInputPort(name))
    return measured_by(builder, resolved, source, extractor, point_camera, X_WC_port, X_WT)


def measured_by(builder, resolved: ResolvedIbvs, source, extractor, point_camera=None,
                X_WC_port=None, X_WT: RigidTransform | None = None) -> Measurement:
    """The measurement chain after the camera's ``source`` (the extractor, or the synthetic
    camera): depth -> latency -> pose -> what the law reads. Without the truth
    (``point_camera``, ``X_WC_port``: None, as beside a real arm) the target's pose can only
    be estimated (``pose_source: pnp``)."""
    scenario, settings = resolved.scenario, resolved.scenario.extractor
    n, period, held = resolved.num_points, resolved.period, resolved.held
    depth_estimator = source if settings.depth_source == "estimated" else None
    ports = {name: source.GetOutputPort(name) for name in MEASUREMENT_PORTS}
    frames = resolved.latency_frames
    if frames:
        delay = builder.AddNamedSystem("camera_latency", MeasurementDelay(n, period, frames))
        for name, port in ports.items():
            builder.Connect(port, delay.GetInputPort(name))
        ports = {name: delay.GetOutputPort(name) for name in MEASUREMENT_PORTS}
    pose = None
    if scenario.controller.law in POSE_LAWS or settings.depth_source == "pose":
        if settings.pose_source == "truth":
            estimator = builder.AddNamedSystem("true_pose", TruePose(X_WT,
                                                                     resolved.target_points))
            builder.Connect(X_WC_port, estimator.GetInputPort("X_WC"))
        else:
            estimator = builder.AddNamedSystem("pose_estimation", PoseEstimation(
                resolved.target_points, settings.constant_depth,
                squares=scenario.target == "markers"))
            for name in ("features", "visible"):
                builder.Connect(ports[name], estimator.GetInputPort(name))
        pose = estimator.GetOutputPort("target_pose")
        if settings.depth_source == "pose":
            ports["depths"] = estimator.GetOutputPort("depths")
    logged = source is not point_camera or frames > 0 or settings.depth_source == "pose"
    return Measurement(point_camera, extractor, ports, held, depth_estimator,
                       frames + held if logged else None, pose)


def add_ibvs_logs(builder, resolved: ResolvedIbvs, controller: IbvsController,
                  measurement: Measurement, truth_ports: dict | None = None,
                  discrete_plant: bool = False) -> tuple[dict, dict]:
    """The loggers of an IBVS loop and how many samples late each logs its record: the exact
    projection's whole measurement (one logger), the ``truth_ports``, the controller's outputs
    (one logger) and what the controller measured, when it is not the exact projection.

    A sampled controller's results are logged one sample late. The truth is logged as it is,
    unless a ``discrete_plant`` steps at the controller's instants: then the truth the
    controller used is the plant's state after that step, so it goes through a
    ``ZeroOrderHold`` that samples it in the controller's own update, and is one sample late
    too. Either way each record pairs the controller's results with the truth they came from."""
    period = resolved.period
    truth = {"exact": measurement.point_camera.measurement_port(), **(truth_ports or {})}
    held = period > 0 and discrete_plant
    if held:
        for name, port in truth.items():
            hold = builder.AddNamedSystem(f"{name}_sample", ZeroOrderHold(period, port.size()))
            builder.Connect(port, hold.get_input_port())
            truth[name] = hold.get_output_port()
    shifts = {name: int(held) for name in truth}
    shifts["controller"] = int(period > 0) + resolved.latency_frames
    results = {"controller": controller.outputs_port()}
    if measurement.log_shift is not None:
        results.update(measurement.ports)
        shifts.update({name: measurement.log_shift for name in measurement.ports})
    if measurement.depth_estimator is not None:  # held by the estimator: one sample late
        results["depth_status"] = measurement.depth_estimator.GetOutputPort("depth_status")
        shifts["depth_status"] = 1
    return add_logs(builder, {**truth, **results}, period), shifts


class IbvsLoop(Loop):
    """A built IBVS diagram. Subclasses may add series, a status and metrics of their own."""

    own_statuses = ("tracked",)

    def __init__(self, resolved: ResolvedIbvs, diagram, build_time_s: float, hooks,
                 controller: IbvsController, measurement: Measurement,
                 logs: tuple[dict, dict]):
        scenario = resolved.scenario
        super().__init__(scenario, diagram, build_time_s, hooks)
        self.resolved = resolved
        self.camera_model = resolved.camera  # the camera's true intrinsics
        # What the controller believes: its pixels are the measured ones, undistorted.
        self.believed_camera = resolved.believed
        self.law = resolved.law
        self.controller = controller
        self.point_camera = measurement.point_camera  # exact projection: the truth
        self.extractor = measurement.extractor  # the rendered camera's; None when synthetic
        self.logs, self.log_shifts = logs
        self.record_period = resolved.period
        self.lagged = resolved.period > 0
        self.lost_grace_time = scenario.lost_grace_time
        self.tracking = scenario.target_motion is not None
        self.stall_rule = stall_rule(scenario)
        self.depth_limit = scenario.divergence_depth_factor * float(np.max(self.law.Z_desired))
        # The ports the monitor reads (looked up once: a lookup by name costs more than a read).
        self._status_ports = [controller.GetOutputPort(name) for name in
                              ("camera_twist", "error_norms", "step_status", "converged")]
        self._p_CP_port = self.point_camera.GetOutputPort("p_CP")

    def extra_status(self, root_context) -> tuple[bool, str | None]:
        """(diverged, a status of the loop's own) now."""
        return False, None

    def scene_points(self, root_context):
        """The target points and the camera, where they are in ``root_context``."""
        context = self.point_camera.GetMyContextFromRoot(root_context)
        X_WC = self.point_camera.GetInputPort("X_WC").Eval(context)
        return np.vstack([self.point_camera.projection.p_WP, X_WC.translation()])

    def extra_series(self, arrays: dict) -> dict:
        """Series the loop derives from the recorded ones."""
        return {}

    def extra_metrics(self, arrays: dict) -> dict:
        return {}

    def lag_theory_px(self, arrays: dict) -> float | None:
        """The proportional law's steady lag that theory predicts for a target translating at
        a constant velocity; None for any other motion, or where the theory does not hold
        (an adaptive gain, another law or feature family, a desired image given in pixels)."""
        scenario = self.resolved.scenario
        motion, controller = scenario.target_motion.constant_velocity, scenario.controller
        if (motion is None or np.any(motion.angular) or self.resolved.desired_p_CP is None
                or not scenario.family.point_task or controller.law != "ibvs"
                or controller.gain_at_zero > 0):
            return None
        R_WT = np.asarray(arrays["target_pose"][0][3:]).reshape(3, 3)
        R_TC = scenario.camera_pose_desired.GetDeterministicValue().rotation().matrix()
        velocity_C = (R_WT @ R_TC).T @ np.asarray(motion.linear, dtype=float)
        return steady_lag_px(self.camera_model, self.resolved.desired_p_CP, velocity_C,
                             controller.gain)

    def final_status(self, status: str, arrays: dict) -> str:
        return run_end(self.resolved.scenario, status)

    def initialize(self, root_context) -> None:
        # The monitor's reads, per sample: the subsystems' contexts are found once per run.
        self._contexts = (self.controller.GetMyContextFromRoot(root_context),
                          self.point_camera.GetMyContextFromRoot(root_context))

    def observe(self, root_context) -> Observation:
        controller, camera = self._contexts
        twist, (error_norm, _), (status,), (converged,) = (
            port.Eval(controller) for port in self._status_ports)
        p_CP = self._p_CP_port.Eval(camera)
        truth = (math.isfinite(p_CP.sum()), p_CP[2::3].max())
        if self.lagged:  # the truth of the sample whose results the controller holds
            truth, self._pending_truth = self._pending_truth, truth
        diverged, own_status = self.extra_status(root_context)
        diverged = (diverged or not (truth[0] and math.isfinite(twist.sum()))
                    or truth[1] > self.depth_limit)
        t = root_context.get_time() - (self.record_period if self.lagged else 0.0)
        return Observation(t, {}, diverged=diverged, seen=status != NOT_ENOUGH_FEATURES,
                           converged=has_converged(self.scenario, converged),
                           error_norm=error_norm, status=own_status)

    def skip(self, root_context) -> None:
        """The first sample of a lagged loop: nothing to judge, its truth kept for later."""
        p_CP = self._p_CP_port.Eval(self._contexts[1])
        self._pending_truth = (math.isfinite(p_CP.sum()), p_CP[2::3].max())

    def series(self, arrays: dict, root_context) -> dict:
        """The records from the logs (truth and results paired), the image points also in
        pixels, the desired image and the camera (for figures)."""
        n = self.law.num_points
        logs = {name: logger.FindLog(root_context) for name, logger in self.logs.items()}
        times = logs["exact"].sample_times()
        shifts = self.log_shifts  # how many samples late each logs its record
        count = max(0, min(len(log.sample_times()) - shifts[name] for name, log in logs.items()))
        logged = {name: log.data().T[shifts[name]:shifts[name] + count]
                  for name, log in logs.items()}
        exact = self.point_camera.projection.layout.split(logged.pop("exact"))
        outputs = self.controller.layout.split(logged.pop("controller"))
        if "features" not in logged:  # the controller read the exact projection
            logged.update({name: exact[name] for name in MEASUREMENT_PORTS})
        pose = exact["camera_pose"]
        series = {
            "t": times[:count], "p_CP": exact["p_CP"].reshape(-1, n, 3),
            "camera_position": pose[:, :3], "camera_rotation": pose[:, 3:].reshape(-1, 3, 3),
            "features": logged.pop("features"), "depths": logged.pop("depths"),
            "visible": logged.pop("visible") > 0.5, "twist": outputs["camera_twist"],
            "error_norm": outputs["error_norms"][:, 0],
            "error_px_norm": outputs["error_norms"][:, 1],
            "min_singular_value": outputs["min_singular_value"][:, 0], **logged}
        camera = self.believed_camera
        series.update({
            "features_px": camera.normalized_to_pixel(
                series["features"].reshape(-1, 2)).reshape(-1, n, 2),
            "desired_features": self.law.s_desired,
            "desired_features_px": camera.normalized_to_pixel(self.law.s_desired),
            "camera_K": camera.K,
            "image_size": np.array([camera.width, camera.height]),
            "bounded_image": np.array(self.scenario.camera.bounded_image)})
        if self.scenario.extractor.depth_source in MONOCULAR_DEPTHS:
            with np.errstate(divide="ignore", invalid="ignore"):
                series["depth_error"] = series["depths"] / series["p_CP"][..., 2] - 1.0
        if "depth_status" in series:  # an index into ibvs.depth_estimation.DEPTH_STATUSES
            series["depth_status"] = series["depth_status"][:, 0].astype(int)
        series.update(self.extra_series(series))
        return series

    def metrics(self, run, root_context, arrays: dict) -> dict:
        scenario = self.scenario
        period = scenario.controller.period
        recorded = len(arrays["t"]) > 0
        # The final errors are over the points seen in the last record, and only measured
        # when enough of them were seen to define the task.
        seen = int(np.count_nonzero(arrays["visible"][-1])) if recorded else 0
        counts = np.count_nonzero(arrays["visible"], axis=1) if recorded else np.zeros(1)
        judged = scenario.family.judged(seen, recorded)
        final = {key: float(arrays[key][-1]) if judged and math.isfinite(arrays[key][-1])
                 else None
                 for key in ("error_norm", "error_px_norm")}
        depths = arrays["p_CP"][..., 2]
        in_front = depths[depths > 0]
        X_WC = None  # where the camera was at the last record: the final values' instant
        if recorded:
            X_WC = RigidTransform(RotationMatrix(arrays["camera_rotation"][-1]),
                                  arrays["camera_position"][-1])
        sv = arrays["min_singular_value"]
        metrics = {
            "iterations": (int(round(run.end_time / period))
                           if run.status == "converged" and period > 0 else None),
            "final_error_norm": final["error_norm"],
            "final_error_px": final["error_px_norm"],
            "final_visible_points": seen,
            "first_visible_points": int(counts[0]),
            "most_visible_points": int(counts.max()),
            "target_points": int(arrays["visible"].shape[1]) if recorded else None,
            "target_never_seen": bool(counts.max() < MIN_POINTS),
            "max_depth": float(in_front.max()) if in_front.size else None,
            "min_singular_value": float(np.nanmin(sv)) if np.any(np.isfinite(sv)) else None,
            "camera_pose_final": None if X_WC is None else {
                "translation": X_WC.translation(),
                "rpy_deg": np.degrees(X_WC.rotation().ToRollPitchYaw().vector()),
            },
            **final_pose_error(self.resolved.desired_p_CP, arrays["p_CP"][-1] if recorded
                               else None),
            "controller": {"law": scenario.controller.law,
                           "interaction": scenario.controller.interaction,
                           "period": period, "gain": scenario.controller.gain},
            "camera_kind": scenario.camera.kind,
        }
        if recorded:
            metrics.update(self.extra_metrics(arrays))
        if self.tracking:
            metrics.update(tracking_metrics(arrays, scenario.target_motion.settling_time, run))
            metrics["tracking_lag_theory_px"] = self.lag_theory_px(arrays) if recorded else None
        if "depth_error" in arrays:
            metrics.update(depth_errors(arrays))
        if self.extractor is not None:
            metrics.update(self.extractor.stats(self.extractor.GetMyContextFromRoot(root_context)))
            metrics["detection_error_px"] = (None if scenario.family.image_task else
                                             detection_error_px(self.camera_model, arrays))
        return metrics


def stall_rule(scenario) -> tuple[float, float] | None:
    """The (stall_time, stall_tolerance) a run stalls by; None for a run that tracks a moving
    target: it neither converges nor stalls, it runs its time."""
    return None if scenario.target_motion is not None else (scenario.stall_time,
                                                              scenario.stall_tolerance)


def has_converged(scenario, converged: float) -> bool:
    """The controller's ``converged`` output (1: its error is within tolerance) as the run's:
    a run that tracks a moving target never converges, it runs its time."""
    return converged > 0.5 and scenario.target_motion is None


def run_end(scenario, status: str) -> str:
    """A run's final status: a moving target tracked to max_time is `tracked`."""
    return "tracked" if scenario.target_motion is not None and status == "max_time" else status


def tracking_metrics(arrays: dict, settling_time: float, run) -> dict:
    """How a run tracked a moving target after ``settling_time``: the RMS and the largest of
    each seen point's pixel error |s - s*|, and its mean (u, v): the steady error's
    direction; ``lost_at``, when the run lost its features (None: never)."""
    lost_at = run.end_time if run.status == "features_lost" else None
    settled = np.asarray(arrays["t"]) >= settling_time
    error = arrays["features_px"][settled] - arrays["desired_features_px"].reshape(1, -1, 2)
    seen = arrays["visible"][settled]
    if not seen.any():
        return {"tracking_error_rms_px": None, "tracking_error_max_px": None,
                "tracking_error_mean_px": None, "tracking_settling_time": settling_time,
                "lost_at": lost_at}
    errors = error[seen]
    size = np.linalg.norm(errors, axis=1)
    return {"tracking_error_rms_px": float(np.sqrt(np.mean(size ** 2))),
            "tracking_error_max_px": float(size.max()),
            "tracking_error_mean_px": errors.mean(axis=0),
            "tracking_settling_time": settling_time, "lost_at": lost_at}


def final_pose_error(p_CP_desired, p_CP) -> dict:
    """``final_position_error_m`` and ``final_rotation_error_deg``: the camera's pose relative
    to the target at the last record against the desired one (None without a desired pose or
    a record, or with a non-finite one)."""
    if p_CP_desired is None or p_CP is None or not np.all(np.isfinite(p_CP)):
        return {"final_position_error_m": None, "final_rotation_error_deg": None}
    position, rotation = camera_pose_error(p_CP_desired, p_CP)
    return {"final_position_error_m": position, "final_rotation_error_deg": rotation}


def depth_errors(arrays: dict) -> dict:
    """The largest relative error of the depth the controller used, over the points seen, at
    the record closest to 1 s (None if the run ended before) and at the last record; with an
    estimator, how many frames gave it no depth information (``holding``)."""
    error = np.where(arrays["visible"], np.abs(arrays["depth_error"]), 0.0)
    t = arrays["t"]
    at_1s = int(np.argmin(np.abs(t - 1.0))) if len(t) and t[-1] >= 1.0 else None
    metrics = {"depth_error_at_1s": None if at_1s is None else float(error[at_1s].max()),
               "depth_error_final": float(error[-1].max()) if len(t) else None}
    if "depth_status" in arrays:
        metrics["depth_frames_holding"] = int(np.count_nonzero(
            arrays["depth_status"] == DEPTH_STATUSES.index("holding")))
    return metrics


def detection_error_px(camera: PinholeCamera, arrays: dict) -> float | None:
    """RMS distance between the extractor's centroids of the points it saw, undistorted and
    in pixels as the controller reads them, and the exact pinhole projection through
    ``camera`` of the dot centres when each frame was taken (the records pair them): the
    detection error, plus the calibration error if the controller's beliefs are wrong."""
    p_CP, visible = arrays["p_CP"], arrays["visible"].astype(bool)
    seen = visible & (p_CP[..., 2] > 0)
    if not np.any(seen):
        return None
    exact = camera.normalized_to_pixel(p_CP[seen][:, :2] / p_CP[seen][:, 2:])
    distances = np.linalg.norm(arrays["features_px"][seen] - exact, axis=1)
    return float(np.sqrt(np.mean(distances ** 2)))


def target_scene(builder, resolved: ResolvedIbvs, X_WT: RigidTransform, time_step: float = 0.0):
    """A plant and SceneGraph holding the scenario's target board (of dots or markers) at X_WT
    (not finalized)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    add_target(plant, resolved, X_WT)
    return plant, scene_graph


def add_target(plant, resolved: ResolvedIbvs, X_PT: RigidTransform, parent=None) -> None:
    """The scenario's target board (of dots, of markers, or the filled polygon of lines and
    moments, or the textured rectangle of photometric features) at X_PT on the plant frame
    ``parent`` (None: the world)."""
    scenario = resolved.scenario
    if scenario.target == "markers":
        add_marker_board(plant, scenario.marker_board, X_PT, parent=parent)
    else:
        scenario.family.add_target(plant, resolved, X_PT, parent)


def add_camera(builder, scene_graph, resolved: ResolvedIbvs, parent_frame_id,
               X_PC: RigidTransform = RigidTransform()) -> RenderedCamera:
    """The rendered camera at X_PC on the SceneGraph frame ``parent_frame_id``, a frame each
    controller period (with a depth image when the extractor reads one)."""
    scenario = resolved.scenario
    return add_rendered_camera(builder, scene_graph, scenario.camera, parent_frame_id, X_PC,
                               resolved.period, scenario.extractor.depth_source == "depth_image"
                               and not scenario.family.image_task,
                               camera=resolved.camera)


def add_extractor(builder, resolved: ResolvedIbvs, camera: RenderedCamera):
    """The extractor reading the images of ``camera`` at the controller's period (of markers,
    or of what the feature family servos on), converting its points with what the controller
    believes of the camera."""
    scenario = resolved.scenario
    believed, distortion = resolved.believed, resolved.believed_distortion
    if scenario.target == "markers":
        extractor = MarkerExtractor(camera.camera, scenario.marker_board, resolved.period,
                                    scenario.extractor, believed, distortion,
                                    resolved.depth_estimation)
    else:
        extractor = scenario.family.extractor(resolved, camera)
    extractor = builder.AddNamedSystem("feature_extractor", extractor)
    connect_to_extractor(builder, camera, extractor)
    return extractor


def add_ibvs_controller(builder, resolved: ResolvedIbvs, measurement: Measurement,
                        num_joints: int = 0) -> IbvsController:
    """The IBVS controller reading ``measurement``. A measurement held by its source (the
    extractor samples the image at each period and holds its outputs) is read directly (no
    second sampler, no added frame of delay); the synthetic camera is sampled by the
    controller itself."""
    period, law = resolved.period, resolved.law
    controller = builder.AddNamedSystem("ibvs_controller", IbvsController(
        law, 0.0 if measurement.held else period, num_joints, resolved.convergence,
        period if measurement.held else 0.0))
    for name, port in measurement.ports.items():
        builder.Connect(port, controller.GetInputPort(name))
    if law.needs_pose:
        builder.Connect(measurement.pose, controller.GetInputPort("target_pose"))
    return controller
