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
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cameras.config import CameraConfig
from cameras.feature_extractor import ExtractorSettings, FeatureExtractor
from cameras.rendering import add_rendered_camera, connect_to_extractor
from cameras.targets import TargetBoardConfig, add_target_board
from diagrams.plants.robots import add_spherical_arm, require_within_limits
from diagrams.scenarios.loop import Loop, Observation, build_diagram
from diagrams.scenarios.base import Scenario
from diagrams.systems.joint_control import PdGains
from diagrams.systems.target_point import (SyntheticTargetPoint, TargetPointMeasurement,
                                           exact_point_in_camera)
from diagrams.systems.visual_task_control import VisualTaskSpaceController
from ibvs.camera import PinholeCamera
from ibvs.validation import FieldError, fields_of, require_positive, shown

KIND = "example-7.5"
CASES = {1: (math.pi / 4, math.pi / 2, 1.0), 2: (math.pi / 2, math.pi / 4, 1.0)}


@dataclass
class Example75Scenario(Scenario):
    """Example 7.5's set-up; lengths in m, angles in rad."""

    kind: str = KIND
    name: str = KIND
    max_time: float = 8.0
    case: int = 2
    # p_Wt: the book's r_0,t = (d_pq, d_qr + f + D_p, d_op) with d_qr + f + D_p = 4 m.
    target_position: list[float] = field(default_factory=lambda: [0.1, 4.0, 0.1])
    depth_desired: float = 2.0  # Z_d: the arm ends at d_qr = 4 - Z_d = 2 m
    gains: list[float] = field(default_factory=lambda: [9.0, 6.0])  # g0, g1 (omega = 3 rad/s)
    # A wide-angle pinhole: |u|, |v| up to 2 (63 degrees) stay in the image.
    camera: CameraConfig = field(default_factory=lambda: CameraConfig(
        kind="rendered", width=480, height=480, fx=120.0, fy=120.0, cx=239.5, cy=239.5))
    camera_rate_hz: float = 30.0
    # The second dot's radius; t, the marker, is marker_radius_scale times larger.
    target_board: TargetBoardConfig = field(default_factory=lambda: TargetBoardConfig(
        dot_radius=0.06, board_margin=0.1))
    second_dot_offset: float = 0.3  # beside t, along x0
    tolerance: float = 1e-3  # on |u| and |v| (normalized image coordinates; 0.12 px)
    depth_tolerance: float = 1e-3  # on |Z - Z_d|, m
    lost_grace_time: float = 0.2
    plant_time_step: float = 1e-3
    record_period: float = 0.01

    def validate(self) -> None:
        super().validate()
        if self.case not in CASES:
            raise FieldError("case", f"must be 1 or 2 (got {self.case!r})")
        with fields_of("camera"):
            self.camera.validate()
        require_positive("camera_rate_hz", self.camera_rate_hz)
        p = np.asarray(self.target_position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise FieldError("target_position", f"must be 3 finite numbers (got "
                             f"{shown(self.target_position)})")
        require_positive("depth_desired", self.depth_desired)
        if len(self.gains) != 2:
            raise FieldError("gains", f"must be a pair g0, g1 (got {shown(self.gains)})")
        for name in ("second_dot_offset", "tolerance", "depth_tolerance", "lost_grace_time",
                     "plant_time_step", "record_period"):
            require_positive(name, getattr(self, name))
        with fields_of("target_board"):
            self.target_board.validate(self.target_points())

    @property
    def q0(self) -> np.ndarray:
        return np.array(CASES[self.case])

    @property
    def x_desired(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.depth_desired])

    def target_points(self) -> list[list[float]]:
        """t (dot 0, the marker) at the board's origin and a smaller dot beside it."""
        return [[0.0, 0.0, 0.0], [self.second_dot_offset, 0.0, 0.0]]

    def X_WT(self) -> RigidTransform:
        """The board's pose: t at ``target_position``, its face towards -y0 (the arm), its x
        axis along x0."""
        return RigidTransform(RotationMatrix.MakeXRotation(-math.pi / 2), self.target_position)

    def desired_features(self) -> np.ndarray:
        """The image of both dots at the goal (t at the centre, the other dot beside it along
        y3 = x0): the extractor's reference for telling the dots apart."""
        return np.array([0.0, 0.0, 0.0, self.second_dot_offset / self.depth_desired])


class Example75Loop(Loop):
    """The built Example 7.5 diagram: recorded every ``record_period``."""

    def __init__(self, scenario: Example75Scenario, diagram, build_time_s: float, plant, arm,
                 controller: VisualTaskSpaceController, measurement: LeafSystem,
                 extractor: FeatureExtractor | None, camera: PinholeCamera):
        super().__init__(scenario, diagram, build_time_s)
        self.plant, self.arm = plant, arm
        self.controller, self.measurement = controller, measurement
        self.extractor, self.camera = extractor, camera
        self.record_period = scenario.record_period
        self.lost_grace_time = scenario.lost_grace_time

    def initialize(self, root_context) -> None:
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositions(plant_context, self.arm.model_instance, self.scenario.q0)

    def observe(self, root_context) -> Observation:
        scenario, plant = self.scenario, self.plant
        t = root_context.get_time()
        plant_context = plant.GetMyContextFromRoot(root_context)
        state = plant.get_state_output_port(self.arm.model_instance).Eval(plant_context)
        n = plant.num_positions(self.arm.model_instance)
        q, v = state[:n], state[n:]
        measured = self.measurement.get_output_port().Eval(
            self.measurement.GetMyContextFromRoot(root_context))
        visible = measured[3] > 0.5
        x = measured[:3] if visible else np.full(3, np.nan)  # nothing seen: no measurement
        tau = self.controller.get_torque_output_port().Eval(
            self.controller.GetMyContextFromRoot(root_context))
        x_true = exact_task_coordinates(plant, plant_context, self.arm.tool,
                                        scenario.target_position)
        min_sv = math.nan
        if visible:
            min_sv = float(np.linalg.svd(self.controller.task_jacobian(q, x),
                                         compute_uv=False)[-1])
        records = {"t": t, "q": q, "v": v, "tau": tau, "x": x, "x_true": x_true,
                   "visible": [visible], "task_min_singular_value": min_sv}
        error = np.abs(x - scenario.x_desired)
        converged = bool(visible and error[0] < scenario.tolerance
                         and error[1] < scenario.tolerance and error[2] < scenario.depth_tolerance)
        diverged = not (np.all(np.isfinite(state)) and np.all(np.isfinite(tau)))
        return Observation(t, records, diverged=diverged, seen=visible, converged=converged)

    def series(self, arrays: dict, root_context) -> dict:
        """The image of t also in pixels (for `ibvs-sim plot`)."""
        if not arrays:  # nothing recorded (the run failed at once)
            return {"t": np.zeros(0)}
        x = arrays["x"]
        x_desired = self.scenario.x_desired
        return {"x_desired": np.broadcast_to(x_desired, x.shape).copy(),
                "features": x[:, :2],
                "features_px": self.camera.normalized_to_pixel(x[:, :2]).reshape(-1, 1, 2),
                "desired_features": x_desired[:2],
                "desired_features_px": self.camera.normalized_to_pixel(x_desired[None, :2]),
                "image_size": np.array([self.camera.width, self.camera.height]),
                "camera_K": self.camera.K}

    def metrics(self, run, root_context, arrays: dict) -> dict:
        scenario = self.scenario
        if "x" not in arrays:  # nothing recorded (the run failed at once)
            return {"case": scenario.case, "camera_kind": scenario.camera.kind,
                    "final_error": None}
        seen = arrays["visible"][:, 0]
        error = np.abs(arrays["x"] - scenario.x_desired)
        true_error = np.abs(arrays["x_true"] - scenario.x_desired)
        tau = arrays["tau"]
        limit = self.plant.GetEffortUpperLimits()
        sv = arrays["task_min_singular_value"]
        metrics = {
            "case": scenario.case, "camera_kind": scenario.camera.kind,
            "time_to_converge_s": run.end_time if run.status == "converged" else None,
            "x_desired": scenario.x_desired, "target_position": scenario.target_position,
            "gains": {"g0": scenario.gains[0], "g1": scenario.gains[1]},
            # |u|, |v|, |Z - Z_d|: as measured, and of the true camera pose
            "final_error": error[-1], "final_error_true": true_error[-1],
            "peak_error": error[seen].max(axis=0) if seen.any() else None,
            "q_initial": scenario.q0, "q_final": arrays["q"][-1],
            "q_min": np.min(arrays["q"], axis=0), "q_max": np.max(arrays["q"], axis=0),
            "peak_torque": np.abs(tau).max(axis=0), "final_torque": tau[-1],
            "effort_limit": limit,
            "peak_torque_fraction_of_limit": float(np.max(np.abs(tau) / limit)),
            "min_singular_value": float(np.nanmin(sv)) if np.isfinite(sv).any() else None,
            "tolerance": scenario.tolerance, "depth_tolerance": scenario.depth_tolerance,
            "camera_rate_hz": scenario.camera_rate_hz,
        }
        if self.extractor is not None:
            metrics.update(self.extractor.stats(self.extractor.GetMyContextFromRoot(root_context)))
        return metrics


def exact_task_coordinates(plant, plant_context, frame, p_WP) -> np.ndarray:
    """The true ``(u, v, Z)`` of P (the task coordinates as a function of q)."""
    X, Y, Z = exact_point_in_camera(plant, plant_context, frame, p_WP)
    return np.array([X / Z, Y / Z, Z])


def hide_from_cameras(plant, scene_graph, body) -> None:
    """Removes the perception role of ``body``'s visuals: the camera at the tip r sits inside
    the sphere that draws the tip mass m3 (illustration keeps it)."""
    for geometry_id in plant.GetVisualGeometriesForBody(body):
        scene_graph.RemoveRole(plant.get_source_id(), geometry_id, Role.kPerception)


def build_example_7_5(scenario: Example75Scenario, hooks=()) -> Example75Loop:
    """Builds the closed loop of ``scenario`` (validated here: bad input raises ValueError)."""
    start = time.perf_counter()
    scenario.validate()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, scenario.plant_time_step)
    arm = add_spherical_arm(plant)
    points = scenario.target_points()
    add_target_board(plant, scenario.target_board, points, scenario.X_WT())
    plant.Finalize()
    hide_from_cameras(plant, scene_graph, arm.tool.body())
    require_within_limits(plant, "case", scenario.q0, "position")
    g0, g1 = scenario.gains
    controller = builder.AddNamedSystem("visual_task_controller", VisualTaskSpaceController(
        plant, arm.tool, scenario.x_desired, PdGains(g0, g1)))
    camera = scenario.camera.model()
    period = 1.0 / scenario.camera_rate_hz
    extractor = None
    if scenario.camera.kind == "rendered":
        rendered = add_rendered_camera(builder, scene_graph, scenario.camera,
                                       plant.GetBodyFrameIdOrThrow(arm.tool.body().index()),
                                       arm.tool.GetFixedPoseInBodyFrame(), period, depth=True)
        extractor = builder.AddNamedSystem("feature_extractor", FeatureExtractor(
            rendered.camera, scenario.desired_features(), rendered.period,
            ExtractorSettings(depth_source="depth_image"),
            scenario.target_board.relative_dot_areas(len(points))))
        connect_to_extractor(builder, rendered, extractor)
        measurement = builder.AddNamedSystem("target_point",
                                             TargetPointMeasurement(len(points)))
        for name in ("features", "depths", "visible"):
            builder.Connect(extractor.GetOutputPort(name), measurement.GetInputPort(name))
    else:
        measurement = builder.AddNamedSystem("target_point", SyntheticTargetPoint(
            plant, arm.tool, scenario.target_position, camera, period))
        builder.Connect(plant.get_state_output_port(), measurement.get_input_port())
    builder.Connect(measurement.get_output_port(), controller.get_task_measurement_input_port())
    builder.Connect(plant.get_state_output_port(arm.model_instance),
                    controller.get_estimated_state_input_port())
    builder.Connect(controller.get_torque_output_port(),
                    plant.get_actuation_input_port(arm.model_instance))
    diagram = build_diagram(builder, scenario.name, scene_graph.get_query_output_port(),
                            extractor, hooks)
    return Example75Loop(scenario, diagram, time.perf_counter() - start, plant, arm, controller,
                         measurement, extractor, camera)
