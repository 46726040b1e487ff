"""Running an IBVS diagram: the loop's common interface, the monitor that records a run and
decides how it ends, the run's metrics and time series, and the hooks that show a run (camera
video, Meshcat). One implementation serves the free-flying camera and the arms.

Statuses: ``converged`` (error norm below the tolerance), ``max_time``, ``diverged`` (a depth
beyond ``divergence_depth_factor`` times the largest desired depth, or a non-finite value),
``stalled`` (the error stopped changing without converging, e.g. at a degenerate equilibrium of
the law), ``features_lost`` (fewer than three points seen for ``lost_grace_time``), and what a
loop adds (``joint_limit`` for the arms).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from cameras.config import RenderedCameraConfig
from cameras.rendering import add_rendered_camera, connect_to_extractor
from cameras.targets import add_target_board
from diagrams.scenarios.ibvs import IbvsScenario
from cameras.synthetic import SyntheticPointCamera
from ibvs.camera import PinholeCamera
from cameras.feature_extractor import FeatureExtractor
from ibvs.ibvs_law import MIN_POINTS, IbvsLaw

CONTINUOUS_INTEGRATOR = "runge_kutta5"
CONTINUOUS_ACCURACY = 1e-10
CONTINUOUS_RECORD_PERIOD = 0.01


class RunHook:
    """What a run drives besides its records (a video of the camera, Meshcat): it adds its
    systems to the diagram before it is built, and sees the start and the end of the run.
    The base class does nothing."""

    def add_to_diagram(self, builder: DiagramBuilder, scene_graph,
                       extractor: FeatureExtractor | None) -> None:
        """Called by the builders just before ``builder.Build()``; ``scene_graph`` and
        ``extractor`` (the rendered camera's) are None when the diagram has none."""

    def start(self, loop: IbvsLoop, simulator: Simulator) -> None:
        """Before the simulator is initialized."""

    def finish(self, loop: IbvsLoop, root_context) -> dict:
        """After the run; returns metrics to add to the run's."""
        return {}


def build_diagram(builder: DiagramBuilder, scene_graph, extractor, hooks=()):
    """``builder.Build()`` once each hook has added its systems."""
    for hook in hooks:
        hook.add_to_diagram(builder, scene_graph, extractor)
    return builder.Build()


class IbvsLoop:
    """A built IBVS diagram and what a run reads from it. Subclasses say where the camera is
    and may add records, statuses and metrics."""

    def __init__(self, scenario: IbvsScenario, camera_model: PinholeCamera, law: IbvsLaw,
                 diagram, point_camera: SyntheticPointCamera,
                 extractor: FeatureExtractor | None, build_time_s: float, hooks=()):
        self.scenario = scenario
        self.camera_model = camera_model
        self.law = law
        self.diagram = diagram
        self.point_camera = point_camera  # exact projection: the truth, whatever the camera
        self.extractor = extractor  # the rendered camera's; None when synthetic
        self.build_time_s = build_time_s
        self.hooks = tuple(hooks)  # RunHooks, added to `diagram` by `build_diagram`

    def camera_pose(self, root_context) -> RigidTransform:
        """X_WC now."""
        raise NotImplementedError

    def measurement(self, root_context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, Z, visible) as the controller sees them: the synthetic camera's, or what the
        extractor found in the last rendered frame."""
        source = self.extractor or self.point_camera
        context = source.GetMyContextFromRoot(root_context)
        return tuple(source.GetOutputPort(name).Eval(context)
                     for name in ("features", "depths", "visible"))

    def extra_records(self, root_context) -> dict:
        """Truth the loop adds to each record (joint state, torques)."""
        return {}

    def measurement_records(self, truth: dict, s, Z, visible) -> dict:
        """What the loop derives from a record's truth and measurement together."""
        return {}

    def extra_status(self, root_context, t: float) -> str | None:
        return None

    def extra_metrics(self, root_context, series: dict) -> dict:
        return {}


def target_scene(builder, scenario: IbvsScenario, X_WT: RigidTransform, time_step: float = 0.0):
    """A plant and SceneGraph holding the scenario's target board at X_WT (not finalized)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    add_target_board(plant, scenario.target_board(), X_WT)
    return plant, scene_graph


def add_camera_and_extractor(builder, scene_graph, scenario: IbvsScenario,
                             camera_model: PinholeCamera, s_desired, parent_frame_id,
                             X_PC: RigidTransform = RigidTransform()) -> FeatureExtractor:
    """The rendered camera at X_PC on the SceneGraph frame ``parent_frame_id`` and the extractor
    reading its images at the controller's period."""
    settings = scenario.extractor
    config = RenderedCameraConfig(
        X_BC=Transform(X_PC), rate_hz=1.0 / scenario.controller.period,
        depth=settings.depth_source == "depth_image",
        noise_stddev=scenario.camera.noise_stddev,
        noise_seed=scenario.camera.noise_seed).with_intrinsics(camera_model)
    camera = add_rendered_camera(builder, scene_graph, config, parent_frame_id)
    extractor = builder.AddSystem(FeatureExtractor(
        camera.camera, s_desired, scenario.controller.period, settings,
        scenario.target_board().relative_dot_areas()))
    connect_to_extractor(builder, camera, extractor)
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
    """Records the run at each controller sample and decides when and how it ends.

    Each record pairs what the controller sees with the truth at the instant it was seen.
    With a rendered camera, the extractor's outputs at sample k are those of the frame taken
    at sample k - 1, so the truth is kept one sample and recorded with them (and nothing is
    recorded, nor judged, before the first frame)."""

    def __init__(self, loop: IbvsLoop):
        self.loop = loop
        self.scenario = loop.scenario
        self.lost_grace_time = loop.scenario.lost_grace_time
        self.depth_limit = self.scenario.divergence_depth_factor * float(np.max(loop.law.Z_desired))
        self.convergence = self.scenario.convergence(loop.camera_model, loop.law.s_desired)
        self.desired_px = self.convergence.desired_px
        self.records = {}
        self.status = "max_time"
        self.error = None  # what an exception raised during the run said
        self.iterations = None
        self.stall_reference = None
        self.lost_since = None
        self.last_record_time = -np.inf
        self.pending_truth = None
        self.max_depth = -np.inf
        self.min_sv = np.inf

    def record_due(self, t: float) -> bool:
        """The monitor acts at each controller sample (every step of a continuous-time law,
        recorded every CONTINUOUS_RECORD_PERIOD)."""
        period = self.scenario.controller.period
        if period > 0:
            return abs(t / period - round(t / period)) < 1e-6
        return t - self.last_record_time >= CONTINUOUS_RECORD_PERIOD - 1e-12

    def truth(self, root_context, t: float) -> dict:
        """Where the camera and the points are now, and what the loop adds (joints)."""
        loop = self.loop
        p_CP = loop.point_camera.points_in_camera(
            loop.point_camera.GetMyContextFromRoot(root_context))
        X_WC = loop.camera_pose(root_context)
        return {"t": t, "p_CP": p_CP, "camera_position": X_WC.translation(),
                "camera_rotation": X_WC.rotation().matrix(), **loop.extra_records(root_context)}

    def __call__(self, root_context) -> EventStatus:
        loop = self.loop
        t = root_context.get_time()
        if not self.record_due(t):
            return EventStatus.DidNothing()
        self.last_record_time = t
        truth = self.truth(root_context, t)
        if loop.extractor is not None:
            truth, self.pending_truth = self.pending_truth, truth
            if truth is None:  # no frame taken yet
                return EventStatus.DidNothing()
        s, Z, visible = loop.measurement(root_context)
        visible = visible > 0.5
        step = loop.law.step(s, Z, visible)
        error_norm, error_px = self.convergence.error_norms(s, step.error)
        records = {**truth, "features": s, "visible": visible, "twist": step.twist,
                   "error_norm": error_norm, "error_px_norm": error_px,
                   "min_singular_value": step.min_singular_value,
                   **loop.measurement_records(truth, s, Z, visible)}
        for name, value in records.items():
            self.records.setdefault(name, []).append(np.copy(value))
        p_CP = truth["p_CP"]
        self.max_depth = max(self.max_depth, float(np.max(p_CP[:, 2])))
        if np.isfinite(step.min_singular_value):
            self.min_sv = min(self.min_sv, step.min_singular_value)

        status = (self.classify(truth["t"], step, error_norm, error_px, p_CP, visible)
                  or loop.extra_status(root_context, t))
        if status is None:
            return EventStatus.DidNothing()
        self.status = status
        period = self.scenario.controller.period
        if status == "converged" and period > 0:
            self.iterations = int(round(truth["t"] / period))
        return EventStatus.ReachedTermination(loop.diagram, status)

    def classify(self, t, step, error_norm, error_px, p_CP, visible) -> str | None:
        """The status that ends the run at time ``t``, or None to go on."""
        if not (np.all(np.isfinite(p_CP)) and np.all(np.isfinite(step.twist))) \
                or np.max(p_CP[:, 2]) > self.depth_limit:
            return "diverged"
        if np.count_nonzero(visible) < MIN_POINTS:
            self.lost_since = t if self.lost_since is None else self.lost_since
            return "features_lost" if t - self.lost_since >= self.lost_grace_time else None
        self.lost_since = None
        if self.convergence.converged(error_norm, error_px, visible):
            return "converged"
        if self.stall_reference is None or error_norm != error_norm:
            self.stall_reference = (t, error_norm)
        elif t - self.stall_reference[0] >= self.scenario.stall_time:
            t_ref, e_ref = self.stall_reference
            if abs(error_norm - e_ref) <= self.scenario.stall_tolerance * max(e_ref, 1e-300):
                return "stalled"
            self.stall_reference = (t, error_norm)
        return None


def advance_until_done(simulator, monitor, max_time: float, progress=None) -> float:
    """Initializes and advances ``simulator`` until its monitor ends the run (its ``status``
    leaves `max_time`) or ``max_time``; ``progress(t, max_time)``, when given, is called about
    once per simulated second. Returns the wall time of the loop."""
    start = time.perf_counter()
    try:
        simulator.Initialize()
        t = 0.0
        while monitor.status == "max_time" and t < max_time:
            t = min(t + 1.0, max_time) if progress else max_time
            simulator.AdvanceTo(t)
            if progress:
                progress(simulator.get_context().get_time(), max_time)
    except Exception as error:  # noqa: BLE001 -- a run that fails still reports
        # A failure inside the simulation (e.g. a singular matrix in a controller) ends the run
        # with status `error`; its metrics and series are still written.
        monitor.status = "error"
        monitor.error = f"{type(error).__name__}: {' '.join(str(error).split())}"
    return time.perf_counter() - start


def run_loop(loop: IbvsLoop, progress=None) -> RunResult:
    """Runs a built loop until its status says it is over; ``progress(t, max_time)``, when
    given, is called about once per simulated second."""
    scenario = loop.scenario
    simulator = Simulator(loop.diagram)
    if scenario.controller.period == 0:
        integrator = ResetIntegratorFromFlags(simulator, CONTINUOUS_INTEGRATOR, 0.05)
        integrator.set_target_accuracy(CONTINUOUS_ACCURACY)
    monitor = RunMonitor(loop)
    simulator.set_monitor(monitor)
    for hook in loop.hooks:
        hook.start(loop, simulator)
    wall_time = advance_until_done(simulator, monitor, scenario.max_time, progress)
    arrays = series(loop, monitor)
    metrics = run_metrics(loop, monitor, simulator, wall_time, arrays)
    for hook in loop.hooks:
        metrics.update(hook.finish(loop, simulator.get_context()))
    return RunResult(metrics, arrays)


def run_metrics(loop: IbvsLoop, monitor: RunMonitor, simulator, wall_time: float,
                arrays: dict) -> dict:
    records = monitor.records
    final = {key: float(records[key][-1]) if records.get(key) else None
             for key in ("error_norm", "error_px_norm")}
    if monitor.error is None:
        X_WC = loop.camera_pose(simulator.get_context())
    else:  # evaluating the diagram again could fail again: the last record says where it was
        X_WC = (RigidTransform(RotationMatrix(records["camera_rotation"][-1]),
                               records["camera_position"][-1])
                if records else None)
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
        "final_error_norm": final["error_norm"],
        "final_error_px": final["error_px_norm"],
        "max_depth": monitor.max_depth,
        "min_singular_value": monitor.min_sv,
        "camera_pose_final": None if X_WC is None else {
            "translation": X_WC.translation(),
            "rpy_deg": np.degrees(X_WC.rotation().ToRollPitchYaw().vector()),
        },
        "controller": {"interaction": loop.scenario.controller.interaction,
                       "period": loop.scenario.controller.period,
                       "gain": loop.scenario.controller.gain},
        "camera_kind": loop.scenario.camera.kind,
    }
    if monitor.error is not None:
        metrics["error"] = monitor.error
    if records:
        metrics.update(loop.extra_metrics(simulator.get_context(), arrays))
    if loop.extractor is not None:
        metrics.update(loop.extractor.stats(
            loop.extractor.GetMyContextFromRoot(simulator.get_context())))
        metrics["detection_error_px"] = detection_error_px(loop.camera_model, arrays)
    return metrics


def detection_error_px(camera: PinholeCamera, arrays: dict) -> float | None:
    """RMS distance between the extractor's centroids of the points it saw and the exact
    projection of the dot centres when each frame was taken (the records pair them)."""
    p_CP, visible = arrays["p_CP"], arrays["visible"].astype(bool)
    seen = visible & (p_CP[..., 2] > 0)
    if not np.any(seen):
        return None
    exact = camera.normalized_to_pixel(p_CP[seen][:, :2] / p_CP[seen][:, 2:])
    distances = np.linalg.norm(arrays["features_px"][seen] - exact, axis=1)
    return float(np.sqrt(np.mean(distances ** 2)))


def series(loop: IbvsLoop, monitor: RunMonitor) -> dict:
    """The recorded time series, with the image points also in pixels."""
    n = loop.law.num_points
    arrays = {"t": np.zeros(0), "p_CP": np.zeros((0, n, 3)), "features": np.zeros((0, 2 * n)),
              "visible": np.zeros((0, n), bool)}  # the shapes of a run that recorded nothing
    arrays.update({name: np.asarray(values) for name, values in monitor.records.items()})
    arrays["features_px"] = loop.camera_model.normalized_to_pixel(
        arrays["features"].reshape(-1, 2)).reshape(-1, n, 2)
    arrays["desired_features"] = loop.law.s_desired
    arrays["desired_features_px"] = monitor.desired_px
    camera = loop.camera_model
    arrays["camera_K"] = camera.K
    arrays["image_size"] = np.array([camera.width, camera.height])
    arrays["bounded_image"] = np.array(loop.scenario.camera.bounded_image)
    return arrays
