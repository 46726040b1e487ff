"""The project's main job: a camera on the flange of the 6-DOF arm servoing on the dot board, one
Drake diagram wired end to end (DESIGN.md, "Data flow of the main diagram"):

    plant (arm + board) -> RgbdSensor on the flange -> FeatureExtractor -> IbvsController
    -> CameraTwistToJointTrajectory -> joint-space controller -> torques -> plant

With ``camera.kind: synthetic`` the exact projection replaces the sensor and the extractor.
Runs end as described in ``diagrams.run.ibvs_run`` (plus ``joint_limit``).
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, FramePoseVector, GeometryFrame, GeometryInstance, \
    MakePhongIllustrationProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from diagrams.scenarios.chapter6 import JOINT_CONTROLLERS, make_controller, six_dof_tracking_run
from diagrams.run.ibvs_run import IbvsLoop, RunResult, add_camera_and_extractor, build_diagram, \
    run_loop, target_scene
from diagrams.scenarios.ibvs import CameraConfig, ControllerConfig, IbvsScenario
from cameras.synthetic import SyntheticPointCamera
from diagrams.plants.robots import add_six_dof_arm, require_within_limits
from diagrams.systems.ibvs_controller import IbvsController
from diagrams.systems.twist_to_joints import CameraTwistToJointTrajectory, camera_jacobian
from ibvs.validation import require_choice, require_non_negative, require_positive

IBVS_FORMS = ("twist", "direct")


@dataclass
class Occlusion:
    """A board-coloured patch that hides dot ``dot`` from ``start`` to ``end`` (s); none when
    ``dot`` is negative."""

    dot: int = -1
    start: float = 0.0
    end: float = 0.0


@dataclass
class EyeInHandScenario(IbvsScenario):
    """The 6-DOF arm with a camera on its flange and the dot board in front of it.

    The default initial configuration ``q0_deg`` puts the camera at the desired pose composed
    with a rotation of 60 degrees about the optical axis and an offset of (0.05, -0.02, -0.12) m
    (found once by inverse kinematics; ``tests/test_eye_in_hand.py`` checks it).
    """

    name: str = "eye-in-hand"
    # X_WT: the board lies on the floor in front of the arm, its front face up.
    target_pose: Transform = field(default_factory=lambda: Transform(RigidTransform(
        RotationMatrix.MakeXRotation(math.pi), [-0.55, -0.15, 0.0])))
    camera_pose_desired: Transform = field(
        default_factory=lambda: Transform(RigidTransform([0.0, 0.0, -0.45])))
    camera: CameraConfig = field(default_factory=lambda: CameraConfig(
        kind="rendered", fx=600.0, fy=600.0))
    controller: ControllerConfig = field(default_factory=lambda: ControllerConfig(
        gain=0.8, period=0.04, tolerance_px=0.5))
    # X_FC: the camera frame on the flange frame F (looking out of the flange).
    camera_mount: Transform = field(
        default_factory=lambda: Transform(RigidTransform([0.0, 0.0, 0.05])))
    q0_deg: list[float] = field(default_factory=lambda: [
        2.3771, -80.6158, 51.0024, -60.3866, -90.0, 152.3771])
    # A narrower range of motion than the arm's, [lower, upper] per joint (deg); empty = the
    # arm's own limits. A limit that stops the motion ends the run `joint_limit`.
    joint_position_limits_deg: list[list[float]] = field(default_factory=list)
    # `twist`: the camera twist of the IBVS law, mapped to the joints by a damped
    # pseudo-inverse of J_c; `direct`: ViSP's qdot = -lambda pinv(L_hat J_c) e.
    ibvs_form: str = "twist"
    joint_controller: str = "computed-torque"
    # `joint_limit` once a position limit has stopped the motion for this long (s).
    joint_limit_time: float = 1.0
    # Natural frequency (rad/s) of each joint's error dynamics, critically damped.
    joint_bandwidth: float = 20.0
    resolved_rate_damping: float = 0.01
    smoothing_time: float = 0.05
    plant_time_step: float = 1e-3
    occlusion: Occlusion = field(default_factory=Occlusion)
    max_time: float = 20.0

    def validate(self) -> None:
        super().validate()
        require_choice("joint_controller", self.joint_controller, JOINT_CONTROLLERS)
        require_choice("ibvs_form", self.ibvs_form, IBVS_FORMS)
        require_positive("joint_bandwidth", self.joint_bandwidth)
        require_non_negative("joint_limit_time", self.joint_limit_time)
        require_non_negative("resolved_rate_damping", self.resolved_rate_damping)
        require_positive("smoothing_time", self.smoothing_time)
        require_positive("plant_time_step", self.plant_time_step)
        steps = self.controller.period / self.plant_time_step
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"controller.period must be a whole number of plant_time_step "
                             f"({self.plant_time_step:g} s; got {self.controller.period:g} s)")
        limits = np.asarray(self.joint_position_limits_deg, dtype=float)
        if limits.size and (limits.shape != (len(self.q0_deg), 2)
                            or np.any(limits[:, 0] >= limits[:, 1])):
            raise ValueError(
                f"joint_position_limits_deg must be empty or {len(self.q0_deg)} pairs "
                f"[lower, upper] with lower < upper (got {self.joint_position_limits_deg})")
        if self.occlusion.dot >= len(self.target_points):
            raise ValueError(f"occlusion.dot must be < {len(self.target_points)} (the number of "
                             f"dots) or negative for none (got {self.occlusion.dot})")
        require_non_negative("occlusion.start", self.occlusion.start)
        if self.occlusion.end < self.occlusion.start:
            raise ValueError(f"occlusion.end must be >= occlusion.start "
                             f"(got {self.occlusion.end} < {self.occlusion.start})")

    @property
    def q0(self) -> np.ndarray:
        return np.radians(np.asarray(self.q0_deg, dtype=float))


class CameraPose(LeafSystem):
    """X_WC of a plant frame from the plant's state (for the synthetic camera).

    .. pydrake_system::

        name: CameraPose
        input_ports:
        - state
        output_ports:
        - X_WC
    """

    def __init__(self, plant, frame):
        super().__init__()
        self.plant, self.frame = plant, frame
        self.plant_context = plant.CreateDefaultContext()
        self.state_port = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, output: output.set_value(self.pose(self.state_port.Eval(context))),
            prerequisites_of_calc={self.state_port.ticket()})

    def pose(self, x: np.ndarray) -> RigidTransform:
        self.plant.SetPositionsAndVelocities(self.plant_context, x)
        return self.frame.CalcPoseInWorld(self.plant_context)


class Occluder(LeafSystem):
    """A board-coloured patch, a geometry source of its own, that covers one dot in front of
    the board during [start, end] and sits far away otherwise.

    .. pydrake_system::

        name: Occluder
        output_ports:
        - geometry_pose
    """

    FAR_AWAY = RigidTransform([0.0, 0.0, 100.0])

    def __init__(self, scene_graph, X_WT: RigidTransform, p_TP: np.ndarray, radius: float,
                 rgba, start: float, end: float):
        super().__init__()
        self.source_id = scene_graph.RegisterSource("occluder")
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame("occluder"))
        side = 3.0 * radius
        patch = GeometryInstance(RigidTransform(), Box(side, side, 1e-3), "occluder_patch")
        patch.set_illustration_properties(MakePhongIllustrationProperties(rgba))
        from pydrake.geometry import PerceptionProperties, Rgba
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(*rgba))
        patch.set_perception_properties(perception)
        scene_graph.RegisterGeometry(self.source_id, self.frame_id, patch)
        # 5 mm in front of the board (the front faces -z of T).
        self.X_W_cover = X_WT @ RigidTransform(np.asarray(p_TP, float) + [0.0, 0.0, -0.005])
        self.start, self.end = start, end
        self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc_pose,
            prerequisites_of_calc={self.time_ticket()})

    def _calc_pose(self, context, output):
        poses = FramePoseVector()
        covering = self.start <= context.get_time() < self.end
        poses.set_value(self.frame_id, self.X_W_cover if covering else self.FAR_AWAY)
        output.set_value(poses)


class EyeInHandLoop(IbvsLoop):
    """The built eye-in-hand diagram."""

    def __init__(self, plant, arm, camera_pose: CameraPose, resolved_rate, joint_controller,
                 **loop):
        super().__init__(**loop)
        self.plant, self.arm = plant, arm
        self.camera_pose_system = camera_pose
        self.resolved_rate = resolved_rate
        self.joint_controller = joint_controller
        self.task_context = plant.CreateDefaultContext()
        self.limited_since = None

    def state(self, root_context) -> np.ndarray:
        plant_context = self.plant.GetMyContextFromRoot(root_context)
        return self.plant.GetOutputPort("state").Eval(plant_context)

    def camera_pose(self, root_context) -> RigidTransform:
        return self.camera_pose_system.pose(self.state(root_context))

    def torque(self, root_context) -> np.ndarray:
        context = self.joint_controller.GetMyContextFromRoot(root_context)
        return self.joint_controller.get_torque_output_port().Eval(context)

    def at_joint_limit(self, root_context) -> bool:
        context = self.resolved_rate.GetMyContextFromRoot(root_context)
        return self.resolved_rate.GetOutputPort("at_joint_limit").Eval(context)[0] > 0.5

    def extra_records(self, root_context) -> dict:
        x = self.state(root_context)
        n = self.plant.num_positions()
        return {"q": x[:n], "v": x[n:], "tau": self.torque(root_context)}

    def measurement_records(self, truth: dict, s, Z, visible) -> dict:
        """The smallest singular value of the task Jacobian L_hat J_c (rows of the points
        seen) at the recorded configuration."""
        self.plant.SetPositions(self.task_context, truth["q"])
        J_c = camera_jacobian(self.plant, self.task_context, self.arm.tool)
        L_hat = self.law.interaction_estimate(s, Z)[np.repeat(visible, 2)]
        if len(L_hat) < 6:
            return {"task_min_singular_value": math.nan}
        return {"task_min_singular_value":
                float(np.linalg.svd(L_hat @ J_c, compute_uv=False)[-1])}

    def extra_status(self, root_context, t: float) -> str | None:
        if not np.all(np.isfinite(self.torque(root_context))):
            return "diverged"
        if not self.at_joint_limit(root_context):
            self.limited_since = None
            return None
        self.limited_since = t if self.limited_since is None else self.limited_since
        return "joint_limit" if t - self.limited_since >= self.scenario.joint_limit_time else None

    def extra_metrics(self, root_context, series: dict) -> dict:
        tau = series["tau"]
        limit = self.plant.GetEffortUpperLimits()
        task_sv = series["task_min_singular_value"]
        return {
            "joint_controller": self.scenario.joint_controller,
            "q_final": series["q"][-1],
            "peak_torque": np.max(np.abs(tau), axis=0),
            "peak_torque_fraction_of_limit": float(np.max(np.abs(tau) / limit)),
            "task_min_singular_value": float(np.nanmin(task_sv)) if np.any(
                np.isfinite(task_sv)) else None,
        }


def build_eye_in_hand(scenario: EyeInHandScenario, hooks=()) -> EyeInHandLoop:
    """Builds the diagram of ``scenario`` (validated here: bad input raises ValueError), with
    what the `RunHook`s ``hooks`` add."""
    start = time.perf_counter()
    camera_model, s_desired, law = scenario.make_law()
    X_WT = scenario.target_pose.GetDeterministicValue()
    rendered = scenario.camera.kind == "rendered"

    builder = DiagramBuilder()
    plant, scene_graph = target_scene(builder, scenario, X_WT, scenario.plant_time_step)
    arm = add_six_dof_arm(plant, scenario.camera_mount.GetDeterministicValue())
    plant.Finalize()
    if scenario.joint_position_limits_deg:
        limits = np.radians(np.asarray(scenario.joint_position_limits_deg, dtype=float))
        q_lower = np.maximum(limits[:, 0], plant.GetPositionLowerLimits())
        q_upper = np.minimum(limits[:, 1], plant.GetPositionUpperLimits())
    else:
        q_lower, q_upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q0 = require_within_limits(plant, "q0_deg", scenario.q0, "position")
    if np.any(q0 < q_lower) or np.any(q0 > q_upper):
        raise ValueError("q0_deg must lie within joint_position_limits_deg "
                         f"(got {scenario.q0_deg})")
    plant.SetDefaultPositions(arm.model_instance, q0)

    camera_pose = builder.AddSystem(CameraPose(plant, arm.tool))
    builder.Connect(plant.get_state_output_port(), camera_pose.get_input_port())
    p_WP = (X_WT.rotation().matrix() @ np.asarray(scenario.target_points, float).T).T \
        + X_WT.translation()
    point_camera = builder.AddSystem(SyntheticPointCamera(
        p_WP, camera_model, scenario.camera.bounded_image))
    builder.Connect(camera_pose.GetOutputPort("X_WC"), point_camera.GetInputPort("X_WC"))
    extractor = None
    if rendered:
        flange_body = arm.tool.body()
        extractor = add_camera_and_extractor(
            builder, scene_graph, scenario, camera_model, s_desired,
            plant.GetBodyFrameIdOrThrow(flange_body.index()),
            arm.tool.GetFixedPoseInBodyFrame())
        if scenario.occlusion.dot >= 0:
            board = scenario.target_board()
            occluder = builder.AddSystem(Occluder(
                scene_graph, X_WT, board.points_T[scenario.occlusion.dot],
                board.dot_radii()[scenario.occlusion.dot], board.board_rgba,
                scenario.occlusion.start, scenario.occlusion.end))
            builder.Connect(occluder.get_output_port(),
                            scene_graph.get_source_pose_port(occluder.source_id))
    # With a rendered camera the extractor samples and holds; the law is evaluated on its
    # outputs directly. The synthetic camera is sampled by the controller itself.
    direct = scenario.ibvs_form == "direct"
    controller = builder.AddSystem(IbvsController(
        law, 0.0 if rendered else scenario.controller.period,
        plant.num_positions() if direct else 0,
        scenario.convergence(camera_model, s_desired)))
    measured = extractor or point_camera
    for name in ("features", "depths", "visible"):
        builder.Connect(measured.GetOutputPort(name), controller.GetInputPort(name))
    resolved_rate = builder.AddSystem(CameraTwistToJointTrajectory(
        plant, arm.tool, q0, scenario.plant_time_step, scenario.resolved_rate_damping,
        scenario.smoothing_time, (q_lower, q_upper), scenario.controller.period,
        "joint_velocity" if direct else "camera_twist"))
    if direct:
        builder.Connect(resolved_rate.GetOutputPort("camera_jacobian"),
                        controller.GetInputPort("camera_jacobian"))
        builder.Connect(controller.GetOutputPort("joint_velocity"),
                        resolved_rate.get_input_port())
    else:
        builder.Connect(controller.GetOutputPort("camera_twist"),
                        resolved_rate.get_input_port())
    tracking = six_dof_tracking_run(scenario.joint_controller, omega=scenario.joint_bandwidth)
    joint_controller = builder.AddSystem(make_controller(tracking, plant, arm))
    builder.Connect(plant.get_state_output_port(arm.model_instance),
                    joint_controller.get_estimated_state_input_port())
    builder.Connect(resolved_rate.GetOutputPort("desired_trajectory"),
                    joint_controller.get_desired_input_port())
    builder.Connect(joint_controller.get_torque_output_port(),
                    plant.get_actuation_input_port(arm.model_instance))
    diagram = build_diagram(builder, scene_graph, extractor, hooks)
    return EyeInHandLoop(plant, arm, camera_pose, resolved_rate, joint_controller,
                         scenario=scenario, camera_model=camera_model, law=law,
                         diagram=diagram, point_camera=point_camera, extractor=extractor,
                         build_time_s=time.perf_counter() - start, hooks=hooks)


def run_eye_in_hand(scenario: EyeInHandScenario, progress=None, hooks=()) -> RunResult:
    """Builds and runs ``scenario`` with ``hooks``; returns its metrics and time series."""
    return run_loop(build_eye_in_hand(scenario, hooks), progress)
