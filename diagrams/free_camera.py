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
from pydrake.systems.analysis import Simulator, ResetIntegratorFromFlags
from pydrake.systems.framework import DiagramBuilder, EventStatus

from diagrams.free_camera_config import FreeCameraScenario
from diagrams.kinematic_camera import KinematicCamera, SyntheticPointCamera
from ibvs.camera import PinholeCamera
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
    build_time_s: float = 0.0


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

    builder = DiagramBuilder()
    kinematic_camera = builder.AddSystem(KinematicCamera(X_TC0, period))
    point_camera = builder.AddSystem(SyntheticPointCamera(
        scenario.target_points, camera_model, scenario.camera.bounded_image))
    controller = builder.AddSystem(IbvsController(law, period))
    builder.Connect(kinematic_camera.GetOutputPort("X_WC"), point_camera.GetInputPort("X_WC"))
    for name in ("features", "depths", "visible"):
        builder.Connect(point_camera.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("camera_twist"),
                    kinematic_camera.GetInputPort("camera_twist"))
    diagram = builder.Build()
    return FreeCameraLoop(scenario, camera_model, law, diagram, kinematic_camera,
                          point_camera, controller, time.perf_counter() - start)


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

    def __init__(self, loop: FreeCameraLoop, lost_grace_time: float = 1.0):
        self.loop = loop
        self.scenario = loop.scenario
        self.lost_grace_time = lost_grace_time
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
        s = loop.point_camera.GetOutputPort("features").Eval(camera_context)
        visible = loop.point_camera.GetOutputPort("visible").Eval(camera_context) > 0.5
        step = loop.law.step(s, p_CP[:, 2], visible)
        error_norm, error_px = self.error_norms(step, s)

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
    return {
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
    }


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
