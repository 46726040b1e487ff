"""Example 7.5: visual task-space control of the spherical arm with a camera in frame 3.

The camera looks along z3 from the tip r; a board carries the target dot t (and a smaller dot
beside it, which the extractor needs to tell its dots apart). The task is ``x = (u, v, Z)`` of
t: ``VisualTaskSpaceController`` (Theorem 7.3 with ``Jt = L J``) drives u, v to 0 and Z to
``Z_d``. One diagram:

    plant (arm + board) -> RgbdSensor on frame 3 (30 Hz, color + depth) -> FeatureExtractor
    -> (u, v, Z) of t, held -> VisualTaskSpaceController -> torques -> plant

``camera.kind: synthetic`` replaces the sensor and the extractor by the exact projection,
sampled at the same rate.

The book's two initial conditions (qdot(0) = 0): case 2 is q(0) = (pi/2, pi/4, 1), the arm
tilted down so that theta2 and d_qr move and theta1 stays; case 1 mirrors it,
q(0) = (pi/4, pi/2, 1), the arm horizontal but turned away so that theta1 and d_qr move and
theta2 stays at pi/2 (the book: "in contrast to case 1, theta1 remains at pi/2"). The target
lies where the book puts it, on the line of sight of the configuration (pi/2, pi/2, d_qr): in
both cases it starts about 57 degrees off the optical axis, so the camera has a wide field of
view (+-63 degrees).

Statuses: ``converged`` (|u|, |v| below ``tolerance`` and |Z - Z_d| below ``depth_tolerance``,
as measured), ``max_time``, ``features_lost`` (t unseen for ``lost_grace_time``),
``diverged`` (a non-finite state or torque).
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from cameras.config import RenderedCameraConfig
from cameras.rendering import add_rendered_camera, connect_to_extractor
from cameras.targets import TargetBoardConfig, add_target_board
from diagrams.scenarios.chapter6 import parse_numbers
from diagrams.run.ibvs_run import RunResult, advance_until_done
from diagrams.scenarios.ibvs import CAMERA_KINDS
from diagrams.outputs.plots import add_plots_option
from diagrams.plants.robots import add_spherical_arm, require_within_limits
from diagrams.cli.run_commands import number, print_progress, report_run
from ibvs.camera import PinholeCamera
from cameras.feature_extractor import ExtractorSettings, FeatureExtractor
from diagrams.systems.joint_control import PdGains
from ibvs.validation import require_choice, require_positive
from diagrams.systems.visual_task_control import VisualTaskSpaceController

NAME = "example-7.5"
CASES = {1: (math.pi / 4, math.pi / 2, 1.0), 2: (math.pi / 2, math.pi / 4, 1.0)}


@dataclass
class Example75Camera:
    """The camera in frame 3: a wide-angle pinhole (square pixels), sampled at ``rate_hz``."""

    kind: str = "rendered"
    width: int = 480
    height: int = 480
    focal_px: float = 120.0  # |u|, |v| up to 2 (63 degrees) stay in the image
    rate_hz: float = 30.0

    def model(self) -> PinholeCamera:
        return RenderedCameraConfig(width=self.width, height=self.height, fx=self.focal_px,
                                    fy=self.focal_px).pinhole("camera")


@dataclass
class Example75Scenario:
    """Example 7.5's set-up; lengths in m, angles in rad."""

    case: int = 2
    # p_Wt: the book's r_0,t = (d_pq, d_qr + f + D_p, d_op) with d_qr + f + D_p = 4 m.
    target_position: list[float] = field(default_factory=lambda: [0.1, 4.0, 0.1])
    depth_desired: float = 2.0  # Z_d: the arm ends at d_qr = 4 - Z_d = 2 m
    gains: list[float] = field(default_factory=lambda: [9.0, 6.0])  # g0, g1 (omega = 3 rad/s)
    camera: Example75Camera = field(default_factory=Example75Camera)
    dot_radius: float = 0.06  # the second dot's; t, the marker, is 1.5 times larger
    second_dot_offset: float = 0.3  # beside t, along x0
    tolerance: float = 1e-3  # on |u| and |v| (normalized image coordinates; 0.12 px)
    depth_tolerance: float = 1e-3  # on |Z - Z_d|, m
    max_time: float = 8.0
    lost_grace_time: float = 0.2
    plant_time_step: float = 1e-3
    record_period: float = 0.01

    def validate(self) -> None:
        if self.case not in CASES:
            raise ValueError(f"case must be 1 or 2 (got {self.case!r})")
        require_choice("camera.kind", self.camera.kind, CAMERA_KINDS)
        self.camera.model()
        require_positive("camera.rate_hz", self.camera.rate_hz)
        p = np.asarray(self.target_position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"target_position must be 3 finite numbers (got "
                             f"{self.target_position})")
        require_positive("depth_desired", self.depth_desired)
        if len(self.gains) != 2:
            raise ValueError(f"gains must be a pair g0, g1 (got {self.gains})")
        for name in ("dot_radius", "second_dot_offset", "tolerance", "depth_tolerance",
                     "max_time", "lost_grace_time", "plant_time_step", "record_period"):
            require_positive(name, getattr(self, name))

    @property
    def q0(self) -> np.ndarray:
        return np.array(CASES[self.case])

    @property
    def x_desired(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.depth_desired])

    def target_board(self) -> TargetBoardConfig:
        """t (dot 0, the marker) at the board's origin and a smaller dot beside it."""
        return TargetBoardConfig(points=[[0.0, 0.0, 0.0], [self.second_dot_offset, 0.0, 0.0]],
                                 dot_radius=self.dot_radius, board_margin=0.1)

    def X_WT(self) -> RigidTransform:
        """The board's pose: t at ``target_position``, its face towards -y0 (the arm), its x
        axis along x0."""
        return RigidTransform(RotationMatrix.MakeXRotation(-math.pi / 2), self.target_position)

    def desired_features(self) -> np.ndarray:
        """The image of both dots at the goal (t at the centre, the other dot beside it along
        y3 = x0): the extractor's reference for telling the dots apart."""
        return np.array([0.0, 0.0, 0.0, self.second_dot_offset / self.depth_desired])


class TargetPointMeasurement(LeafSystem):
    """The task measurement of one dot from the extractor's outputs.

    .. pydrake_system::

        name: TargetPointMeasurement
        input_ports:
        - features
        - depths
        - visible
        output_ports:
        - task_measurement

    ``task_measurement`` is ``(u, v, Z, visible)`` of dot ``index``.
    """

    def __init__(self, num_points: int, index: int = 0):
        super().__init__()
        self._index = index
        ports = [self.DeclareVectorInputPort(name, size) for name, size in
                 (("features", 2 * num_points), ("depths", num_points),
                  ("visible", num_points))]
        self.DeclareVectorOutputPort(
            "task_measurement", 4, lambda context, output: output.SetFromVector(
                self.select(*(port.Eval(context) for port in ports))),
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def select(self, features, depths, visible) -> np.ndarray:
        i = self._index
        return np.array([features[2 * i], features[2 * i + 1], depths[i], visible[i]])


class SyntheticTargetPoint(LeafSystem):
    """The exact ``(u, v, Z, visible)`` of a world point seen from a plant frame, sampled every
    ``period`` (the synthetic stand-in for the rendered camera and the extractor).

    .. pydrake_system::

        name: SyntheticTargetPoint
        input_ports:
        - estimated_state
        output_ports:
        - task_measurement

    ``visible`` is 1 when the point is in front of the camera and inside ``camera``'s image.
    """

    def __init__(self, plant, frame, p_WP, camera: PinholeCamera, period: float):
        super().__init__()
        self._plant, self._frame, self._camera = plant, frame, camera
        self._plant_context = plant.CreateDefaultContext()
        self._p_WP = np.asarray(p_WP, dtype=float)
        self._state_port = self.DeclareVectorInputPort("estimated_state",
                                                       plant.num_multibody_states())
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("task_measurement", state)

    def measure(self, x_plant) -> np.ndarray:
        self._plant.SetPositionsAndVelocities(self._plant_context, x_plant)
        X, Y, Z = exact_point_in_camera(self._plant, self._plant_context, self._frame,
                                        self._p_WP)
        if Z <= 0:
            return np.array([0.0, 0.0, Z, 0.0])
        u, v = X / Z, Y / Z
        seen = self._camera.in_image(self._camera.normalized_to_pixel(np.array([[u, v]])))[0]
        return np.array([u, v, Z, float(seen)])

    def _update(self, context, discrete_state):
        discrete_state.set_value(0, self.measure(self._state_port.Eval(context)))


def exact_point_in_camera(plant, plant_context, frame, p_WP) -> np.ndarray:
    """p_CP: the world point P in the camera frame C = ``frame``."""
    return frame.CalcPoseInWorld(plant_context).inverse() @ np.asarray(p_WP, dtype=float)


def exact_task_coordinates(plant, plant_context, frame, p_WP) -> np.ndarray:
    """The true ``(u, v, Z)`` of P (the task coordinates as a function of q)."""
    X, Y, Z = exact_point_in_camera(plant, plant_context, frame, p_WP)
    return np.array([X / Z, Y / Z, Z])


@dataclass
class Example75Loop:
    """The built diagram and the parts a run reads."""

    scenario: Example75Scenario
    diagram: object
    plant: object
    arm: object
    controller: VisualTaskSpaceController
    measurement: LeafSystem  # whose `task_measurement` the controller reads
    extractor: FeatureExtractor | None
    camera: PinholeCamera
    build_time_s: float


def build_example_7_5(scenario: Example75Scenario) -> Example75Loop:
    """Builds the closed loop of ``scenario`` (validated here: bad input raises ValueError)."""
    start = time.perf_counter()
    scenario.validate()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, scenario.plant_time_step)
    arm = add_spherical_arm(plant)
    board = scenario.target_board()
    add_target_board(plant, board, scenario.X_WT())
    plant.Finalize()
    hide_from_cameras(plant, scene_graph, arm.tool.body())
    require_within_limits(plant, "q0", scenario.q0, "position")
    g0, g1 = scenario.gains
    controller = builder.AddSystem(VisualTaskSpaceController(
        plant, arm.tool, scenario.x_desired, PdGains(g0, g1)))
    camera = scenario.camera.model()
    period = 1.0 / scenario.camera.rate_hz
    extractor = None
    if scenario.camera.kind == "rendered":
        config = RenderedCameraConfig(
            X_BC=Transform(arm.tool.GetFixedPoseInBodyFrame()), rate_hz=scenario.camera.rate_hz,
            depth=True).with_intrinsics(camera)
        rendered = add_rendered_camera(builder, scene_graph, config,
                                       plant.GetBodyFrameIdOrThrow(arm.tool.body().index()))
        extractor = builder.AddSystem(FeatureExtractor(
            rendered.camera, scenario.desired_features(), rendered.period,
            ExtractorSettings(depth_source="depth_image"), board.relative_dot_areas()))
        connect_to_extractor(builder, rendered, extractor)
        measurement = builder.AddSystem(TargetPointMeasurement(len(board.points)))
        for name in ("features", "depths", "visible"):
            builder.Connect(extractor.GetOutputPort(name), measurement.GetInputPort(name))
    else:
        measurement = builder.AddSystem(SyntheticTargetPoint(
            plant, arm.tool, scenario.target_position, camera, period))
        builder.Connect(plant.get_state_output_port(), measurement.get_input_port())
    builder.Connect(measurement.get_output_port(), controller.get_task_measurement_input_port())
    builder.Connect(plant.get_state_output_port(arm.model_instance),
                    controller.get_estimated_state_input_port())
    builder.Connect(controller.get_torque_output_port(),
                    plant.get_actuation_input_port(arm.model_instance))
    diagram = builder.Build()
    return Example75Loop(scenario, diagram, plant, arm, controller, measurement, extractor,
                         camera, time.perf_counter() - start)


def hide_from_cameras(plant, scene_graph, body) -> None:
    """Removes the perception role of ``body``'s visuals: the camera at the tip r sits inside
    the sphere that draws the tip mass m3 (illustration keeps it)."""
    for geometry_id in plant.GetVisualGeometriesForBody(body):
        scene_graph.RemoveRole(plant.get_source_id(), geometry_id, Role.kPerception)


class Example75Monitor:
    """Records the run every ``record_period`` and decides when and how it ends."""

    def __init__(self, loop: Example75Loop):
        self.loop = loop
        self.scenario = loop.scenario
        self.task_context = loop.plant.CreateDefaultContext()
        self.records = {}
        self.status = "max_time"
        self.error = None  # what an exception raised during the run said (advance_until_done)
        self.last_record_time = -math.inf
        self.lost_since = None

    def __call__(self, root_context) -> EventStatus:
        t = root_context.get_time()
        if t - self.last_record_time < self.scenario.record_period - 1e-9:
            return EventStatus.DidNothing()
        self.last_record_time = t
        status = self.record(root_context, t)
        if status is None:
            return EventStatus.DidNothing()
        self.status = status
        return EventStatus.ReachedTermination(self.loop.diagram, status)

    def record(self, root_context, t: float) -> str | None:
        loop, scenario = self.loop, self.scenario
        plant_context = loop.plant.GetMyContextFromRoot(root_context)
        state = loop.plant.get_state_output_port(loop.arm.model_instance).Eval(plant_context)
        n = loop.plant.num_positions(loop.arm.model_instance)
        q, v = state[:n], state[n:]
        measured = loop.measurement.get_output_port().Eval(
            loop.measurement.GetMyContextFromRoot(root_context))
        visible = measured[3] > 0.5
        x = measured[:3] if visible else np.full(3, np.nan)  # nothing seen: no measurement
        tau = loop.controller.get_torque_output_port().Eval(
            loop.controller.GetMyContextFromRoot(root_context))
        x_true = exact_task_coordinates(loop.plant, plant_context, loop.arm.tool,
                                        scenario.target_position)
        min_sv = math.nan
        if visible:
            min_sv = float(np.linalg.svd(loop.controller.task_jacobian(q, x),
                                         compute_uv=False)[-1])
        records = {"t": t, "q": q, "v": v, "tau": tau, "x": x, "x_true": x_true,
                   "visible": [visible], "task_min_singular_value": min_sv}
        for name, value in records.items():
            self.records.setdefault(name, []).append(np.copy(value))
        return self.classify(t, state, tau, x, visible)

    def classify(self, t, state, tau, x, visible) -> str | None:
        scenario = self.scenario
        if not (np.all(np.isfinite(state)) and np.all(np.isfinite(tau))):
            return "diverged"
        if not visible:
            self.lost_since = t if self.lost_since is None else self.lost_since
            return "features_lost" if t - self.lost_since >= scenario.lost_grace_time else None
        self.lost_since = None
        error = np.abs(x - scenario.x_desired)
        if (error[0] < scenario.tolerance and error[1] < scenario.tolerance
                and error[2] < scenario.depth_tolerance):
            return "converged"
        return None


def run_example_7_5(scenario: Example75Scenario, progress=None) -> RunResult:
    """Builds and runs ``scenario``; ``progress(t, max_time)`` is called about once per
    simulated second when given."""
    loop = build_example_7_5(scenario)
    simulator = Simulator(loop.diagram)
    plant_context = loop.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    loop.plant.SetPositions(plant_context, loop.arm.model_instance, scenario.q0)
    monitor = Example75Monitor(loop)
    simulator.set_monitor(monitor)
    wall_time = advance_until_done(simulator, monitor, scenario.max_time, progress)
    context = simulator.get_context()
    if context.get_time() > monitor.last_record_time:
        monitor.record(context, context.get_time())  # the final state
    return RunResult(run_metrics(loop, monitor, context, wall_time), run_series(loop, monitor))


def run_series(loop: Example75Loop, monitor: Example75Monitor) -> dict:
    """The recorded time series, the image of t also in pixels (for `ibvs-sim plot`)."""
    arrays = {name: np.asarray(values) for name, values in monitor.records.items()}
    x = arrays["x"]
    arrays["x_desired"] = np.broadcast_to(loop.scenario.x_desired, x.shape).copy()
    arrays["features"] = x[:, :2]
    arrays["features_px"] = loop.camera.normalized_to_pixel(x[:, :2]).reshape(-1, 1, 2)
    arrays["desired_features"] = loop.scenario.x_desired[:2]
    arrays["desired_features_px"] = loop.camera.normalized_to_pixel(
        loop.scenario.x_desired[None, :2])
    arrays["image_size"] = np.array([loop.camera.width, loop.camera.height])
    arrays["camera_K"] = loop.camera.K
    return arrays


def run_metrics(loop: Example75Loop, monitor: Example75Monitor, context, wall_time) -> dict:
    scenario = loop.scenario
    records = monitor.records
    t = np.asarray(records["t"])
    seen = np.asarray(records["visible"])[:, 0]
    error = np.abs(np.asarray(records["x"]) - scenario.x_desired)
    true_error = np.abs(np.asarray(records["x_true"]) - scenario.x_desired)
    tau = np.asarray(records["tau"])
    limit = loop.plant.GetEffortUpperLimits()
    sv = np.asarray(records["task_min_singular_value"])
    sim_time = context.get_time()
    metrics = {
        "scenario": NAME, "case": scenario.case, "camera_kind": scenario.camera.kind,
        "status": monitor.status, "converged": monitor.status == "converged",
        "time_to_converge_s": sim_time if monitor.status == "converged" else None,
        "sim_time_s": sim_time, "wall_time_s": wall_time, "build_time_s": loop.build_time_s,
        "realtime_factor": sim_time / wall_time if wall_time > 0 else None,
        "x_desired": scenario.x_desired, "target_position": scenario.target_position,
        "gains": {"g0": scenario.gains[0], "g1": scenario.gains[1]},
        # |u|, |v|, |Z - Z_d|: as measured, and of the true camera pose
        "final_error": error[-1], "final_error_true": true_error[-1],
        "peak_error": error[seen].max(axis=0) if seen.any() else None,
        "q_initial": scenario.q0, "q_final": records["q"][-1],
        "q_min": np.min(records["q"], axis=0), "q_max": np.max(records["q"], axis=0),
        "peak_torque": np.abs(tau).max(axis=0), "final_torque": tau[-1],
        "effort_limit": limit,
        "peak_torque_fraction_of_limit": float(np.max(np.abs(tau) / limit)),
        "min_singular_value": float(np.nanmin(sv)) if np.isfinite(sv).any() else None,
        "tolerance": scenario.tolerance, "depth_tolerance": scenario.depth_tolerance,
        "camera_rate_hz": scenario.camera.rate_hz,
    }
    if monitor.error is not None:
        metrics["error"] = monitor.error
    if loop.extractor is not None:
        metrics.update(loop.extractor.stats(loop.extractor.GetMyContextFromRoot(context)))
    return metrics


def parse_gains(text: str) -> list[float]:
    """``"g0,g1"`` as two floats (each must be positive)."""
    gains = list(parse_numbers("gains", text, 2))
    for name, value in zip(("gains.g0", "gains.g1"), gains):
        require_positive(name, value)
    return gains


def add_commands(subparsers) -> None:
    title = "Example 7.5: visual task-space computed torque of the spherical arm (u, v, Z)"
    parser = subparsers.add_parser(NAME, help=title, description=title)
    defaults = Example75Scenario()
    parser.add_argument("--case", type=int, default=defaults.case,
                        help="initial condition: 1 = (pi/4, pi/2, 1), 2 = (pi/2, pi/4, 1) "
                        f"(default {defaults.case})")
    parser.add_argument("--camera", default=defaults.camera.kind,
                        help="rendered (RgbdSensor + extractor) or synthetic (exact "
                        f"projection) (default {defaults.camera.kind})")
    parser.add_argument("--gains", metavar="G0,G1", help="task-space gains (default "
                        + ",".join(f"{g:g}" for g in defaults.gains) + ")")
    parser.add_argument("--depth-desired", type=float, default=defaults.depth_desired,
                        help=f"Z_d in m (default {defaults.depth_desired:g})")
    parser.add_argument("--max-time", type=float, default=defaults.max_time,
                        help=f"simulated time limit in s (default {defaults.max_time:g})")
    parser.add_argument("--json", help="write the metrics here")
    parser.add_argument("--npz", help="write the time series here")
    parser.add_argument("--out", help="results folder (default: a new folder under results/ "
                        "when neither --json nor --npz is given)")
    add_plots_option(parser)
    parser.set_defaults(run=run_command)


def run_command(args) -> int:
    scenario = Example75Scenario(case=args.case, depth_desired=args.depth_desired,
                                 max_time=args.max_time,
                                 camera=Example75Camera(kind=args.camera))
    if args.gains is not None:
        scenario.gains = parse_gains(args.gains)
    scenario.validate()
    print(f"ibvs-sim: running {NAME} case {scenario.case} ({scenario.camera.kind} camera)")
    result = run_example_7_5(scenario, print_progress)
    return report_run(args, NAME, result, summary)


def summary(metrics: dict) -> str:
    u, v, dZ = metrics["final_error"]
    return (f"  status {metrics['status']} after {metrics['sim_time_s']:.2f} s simulated, "
            f"wall {metrics['wall_time_s']:.2f} s "
            f"({number(metrics['realtime_factor'], '.2f')}x realtime); "
            f"final |u| {u:.2g}, |v| {v:.2g}, |Z - Z_d| {dZ:.2g} m; peak torque "
            f"{np.array2string(metrics['peak_torque'], precision=1)}; min singular value "
            f"{number(metrics['min_singular_value'], '.3g')}"
            + (f"; {metrics['error']}" if "error" in metrics else ""))
