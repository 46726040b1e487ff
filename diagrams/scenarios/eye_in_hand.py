"""The project's main job as a scenario kind, ``eye-in-hand``: a camera on the flange of an arm
(the built-in 6-DOF arm or any robot) servoing on the dot board, or, ``camera_placement:
eye-to-hand``, a camera fixed in the world servoing the board on the flange; one Drake diagram
wired end to end:

    plant (arm + board) -> RgbdSensor on the flange -> FeatureExtractor -> IbvsController
    -> CameraTwistToJointTrajectory -> joint-space controller -> torques -> plant

With ``camera.kind: synthetic`` the exact projection replaces the sensor and the extractor.
Runs end as described in ``diagrams.run.monitor`` (plus ``joint_limit`` and ``singular``). The plant side is a
subdiagram, ``arm_and_board``, exporting the ports a user wires to: ``actuation``,
``state``, ``query_object`` and, with a rendered camera, ``color_image`` (and ``depth_image``).
"""

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Optional

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.systems.framework import DiagramBuilder

from cameras.config import CameraConfig
from cameras.targets import in_board_frame
from diagrams.plants.controller_model import (ControllerModel, controller_model,
                                              parser_warnings_said)
from diagrams.plants.posture import (PostureNotFound, add_sight_lines, solve_posture,
                                     visuals_as_obstacles)
from diagrams.plants.robots import (SIX_DOF_POSTURE, RobotConfig, add_robot, arm_actuators,
                                    arm_positions, joint_names, prismatic_positions,
                                    require_within_limits)
from diagrams.scenarios.loop import build_diagram
from diagrams.scenarios.ibvs import ControllerConfig, IbvsScenario, ResolvedIbvs
from diagrams.scenarios.ibvs_loop import (IbvsLoop, add_camera, add_ibvs_controller, add_target,
                                          add_ibvs_logs, add_measurement, target_scene)
from diagrams.scenarios.station_config import StationConfig
from diagrams.systems.camera_pose import CameraMotion, CameraPose
from diagrams.systems.driver import ButterworthSmoothing, DriverLimitMonitor, RuckigSmoothing
from diagrams.systems.joint_control import PdGains
from diagrams.systems.moving_target import CameraInTarget, TargetPose, add_moving_geometry
from diagrams.systems.joint_controllers import (JOINT_CONTROLLERS, DrakeComputedTorque,
                                                bandwidth_gains, make_joint_controller)
from diagrams.systems.occluder import Occluder
from diagrams.systems.twist_to_joints import CameraTwistToJointTrajectory, camera_jacobian
from ibvs.arm_control import ArmControl, Damping
from ibvs.driver_limits import QUANTITIES, DriverLimits, command_steps, violation_text
from ibvs.validation import (FieldError, fields_of, require_at_most, require_choice,
                             require_non_negative, require_positive, shown)

KIND = "eye-in-hand"
LOGGER = logging.getLogger("ibvs")
CAMERA_PLACEMENTS = ("eye-in-hand", "eye-to-hand")
# The statuses arm_control_status ends a run with.
ARM_CONTROL_STATUSES = ("singular", "joint_limit")
# Below this a run crawls (0.2 s simulated at 1e-7 took 235 s): a sanity limit, not physics.
MIN_PLANT_TIME_STEP = 1e-5
MAX_SMOOTHING_TIME = 10.0  # s: a sanity bound on the joint reference filter's time constant
RUCKIG_UNLIMITED = 1e6  # Ruckig's bound where none is given (a gripper's, a model's infinite)
# The share of the driver's limits Ruckig moves within, as libfranka's rate limiter keeps a
# margin below Franka's: at the limit itself, rounding would put a command beyond it.
RUCKIG_SHARE = 0.999
EYE_IN_HAND_CONTROLLERS = JOINT_CONTROLLERS + ("computed-torque-reference",)
# The main job's posture of the built-in arm (deg): the camera at the desired pose composed with
# a rotation of 60 degrees about the optical axis and an offset of (0.05, -0.02, -0.12) m (found
# once by inverse kinematics; tests/test_eye_in_hand.py checks it).
MAIN_JOB_Q0_DEG = (2.3771, -80.6158, 51.0024, -60.3866, -90.0, 152.3771)


@dataclass
class Occlusion:
    """Dot ``dot`` hidden from ``start`` to ``end`` (s): by a board-coloured patch before the
    rendered camera, or left out by the synthetic camera; none when ``dot`` is negative."""

    dot: int = -1
    start: float = 0.0
    end: float = 0.0


@dataclass
class EyeInHandScenario(IbvsScenario):
    """An arm (``robot``: the built-in 6-DOF arm, or any model Drake reads) with a camera on
    its flange and the dot board in front of it."""

    kind: str = KIND
    name: str = KIND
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
    # `eye-in-hand`: the camera on the flange at camera_mount, the target in the world at
    # target_pose; `eye-to-hand`: the camera fixed in the world at camera_pose (X_WC), the
    # target on the flange at target_mount (X_FT). camera_pose_desired is the camera's pose in
    # the target's frame at the goal either way.
    camera_placement: str = "eye-in-hand"
    camera_pose: Transform = field(default_factory=lambda: Transform(RigidTransform(
        RotationMatrix.MakeXRotation(math.pi), [-0.45, -0.15, 0.8])))
    # X_FT: the board 1 cm out of the flange, its face towards where the flange points.
    target_mount: Transform = field(default_factory=lambda: Transform(RigidTransform(
        RotationMatrix.MakeXRotation(math.pi), [0.0, 0.0, 0.01])))
    robot: RobotConfig = field(default_factory=RobotConfig)
    # The initial posture, deg for a revolute joint and m for a prismatic one; empty: robot.q0,
    # else the posture that camera_pose_initial asks for, else the main job's posture on the
    # built-in arm (MAIN_JOB_Q0_DEG), else the model's SRDF posture (its first group_state),
    # else the middle of each joint's range.
    q0_deg: list[float] = field(default_factory=list)
    # X_TC0, the camera's pose in the target's frame at the start: the initial posture is then
    # found by Drake's InverseKinematics (diagrams.plants.posture; give it or a q0, not both).
    camera_pose_initial: Optional[Transform] = None
    # A narrower range of motion than the arm's, [lower, upper] per joint (deg); empty = the
    # arm's own limits. A limit that stops the motion ends the run `joint_limit`.
    joint_position_limits_deg: list[list[float]] = field(default_factory=list)
    # How the camera command becomes joint velocities (ibvs.arm_control.ArmControl): the
    # form, the solver, secondary tasks, singularity scaling, joint-limit margins, speed scale.
    arm_control: ArmControl = field(default_factory=ArmControl)
    # Older names of arm_control.form, .joint_limit_time and .damping.constant (None: not
    # given); either name works, not both.
    ibvs_form: Optional[str] = None
    joint_limit_time: Optional[float] = None
    resolved_rate_damping: Optional[float] = None
    # `computed-torque` runs Drake's InverseDynamicsController (C++, checked equal to the
    # book's law); `computed-torque-reference` runs our own implementation of Theorem 6.3.
    joint_controller: str = "computed-torque"
    # Natural frequency (rad/s) of each joint's error dynamics, critically damped.
    joint_bandwidth: float = 20.0
    smoothing_time: float = 0.05
    plant_time_step: float = 1e-3
    # What the arm's real driver accepts (ibvs.driver_limits.DriverLimits: a preset, franka,
    # or per-joint lists), checked at its rate; the first command beyond a limit ends the run
    # `driver_limit`. None: nothing checked.
    driver_limits: Optional[DriverLimits] = None
    occlusion: Occlusion = field(default_factory=Occlusion)
    # Where the world is: simulated in this diagram, or across Drake's LCM (docs/hardware.md).
    station: StationConfig = field(default_factory=StationConfig)
    max_time: float = 20.0

    def resolve(self) -> "ResolvedEyeInHand":
        fields = self.resolved_fields()
        require_choice("joint_controller", self.joint_controller, EYE_IN_HAND_CONTROLLERS)
        require_choice("camera_placement", self.camera_placement, CAMERA_PLACEMENTS)
        eye_to_hand = self.camera_placement == "eye-to-hand"
        if self.target_motion is not None and (eye_to_hand or self.occlusion.dot >= 0):
            raise FieldError("target_motion", "moves an arm's board eye-in-hand, without "
                             "occlusion, for now (got camera_placement "
                             f"{self.camera_placement}, occlusion.dot {self.occlusion.dot})")
        if eye_to_hand and self.occlusion.dot >= 0:
            raise FieldError("occlusion.dot", "must be negative (none) with camera_placement "
                             f"eye-to-hand (the board moves with the arm; got "
                             f"{self.occlusion.dot})")
        if eye_to_hand and self.controller.camera_mount is not None:
            raise FieldError("controller.camera_mount", "is a hand-eye error of a camera on "
                             "the flange: leave it empty with camera_placement eye-to-hand")
        if eye_to_hand and not (self.q0_deg or self.robot.q0 or self.camera_pose_initial):
            raise FieldError("robot.q0", "must be given with camera_placement eye-to-hand (a "
                             "posture that shows the target on the flange to the camera), or "
                             "camera_pose_initial to find one")
        require_positive("joint_bandwidth", self.joint_bandwidth)
        require_at_most("joint_bandwidth", self.joint_bandwidth, 1e4, " rad/s")
        arm_control = self.effective_arm_control()
        require_positive("smoothing_time", self.smoothing_time)
        require_at_most("smoothing_time", self.smoothing_time, MAX_SMOOTHING_TIME, " s")
        require_positive("plant_time_step", self.plant_time_step)
        if not MIN_PLANT_TIME_STEP <= self.plant_time_step <= self.controller.period:
            raise FieldError("plant_time_step", f"must be in [{MIN_PLANT_TIME_STEP:g}, "
                             f"controller.period] s (got {self.plant_time_step:g})")
        steps = self.controller.period / self.plant_time_step
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise FieldError("controller.period", f"must be a whole number of plant_time_step "
                             f"({self.plant_time_step:g} s; got {self.controller.period:g} s)")
        limits = np.asarray(self.joint_position_limits_deg, dtype=float)
        if limits.size and (limits.ndim != 2 or limits.shape[1] != 2
                            or np.any(limits[:, 0] >= limits[:, 1])):
            raise FieldError("joint_position_limits_deg", "must be empty or one pair [lower, "
                             "upper] per joint with lower < upper (got "
                             f"{shown(self.joint_position_limits_deg)})")
        if self.q0_deg and self.robot.q0:
            raise FieldError("q0_deg", f"give q0_deg or robot.q0, not both (got "
                             f"{shown(self.q0_deg)} and {shown(self.robot.q0)})")
        if self.camera_pose_initial is not None and (self.q0_deg or self.robot.q0):
            raise FieldError("camera_pose_initial", "give camera_pose_initial (a posture found "
                             "for it) or a posture (q0_deg, robot.q0), not both")
        occlusion = self.occlusion
        if occlusion.dot >= 0 and self.target != "dots":
            raise FieldError("occlusion.dot", f"must be negative (none) with target "
                             f"{self.target} (it hides a dot; got {occlusion.dot})")
        if occlusion.dot >= len(fields["target_points"]):
            raise FieldError("occlusion.dot", f"must be < {len(fields['target_points'])} (the "
                             f"number of dots) or negative for none (got {occlusion.dot})")
        require_non_negative("occlusion.start", occlusion.start)
        if occlusion.end < occlusion.start:
            raise FieldError("occlusion.end", f"must be >= occlusion.start "
                             f"(got {occlusion.end} < {occlusion.start})")
        self.station.check(self.controller.period)
        commands = self.station.status_period / self.plant_time_step
        if self.station.kind == "lcm" and (abs(commands - round(commands)) > 1e-9
                                           or round(commands) < 1):
            raise FieldError("station.status_period", f"must be a whole number of "
                             f"plant_time_step ({self.plant_time_step:g} s; got "
                             f"{self.station.status_period:g} s)")
        believed_mount = self.controller.camera_mount
        return ResolvedEyeInHand(
            **fields, X_WT=self.target_pose.GetDeterministicValue(), eye_to_hand=eye_to_hand,
            X_WC=self.camera_pose.GetDeterministicValue(),
            X_FT=self.target_mount.GetDeterministicValue(),
            X_FC=self.camera_mount.GetDeterministicValue(),
            X_FC_believed=None if believed_mount is None
            else believed_mount.GetDeterministicValue(),
            robot=self.robot, position_limits=np.radians(limits) if limits.size else None,
            arm_control=arm_control)

    def effective_arm_control(self) -> ArmControl:
        """``arm_control`` with the older top-level names folded in, checked."""
        control = self.arm_control
        for old, new, path in (("ibvs_form", "form", "form"),
                               ("joint_limit_time", "joint_limit_time", "joint_limit_time"),
                               ("resolved_rate_damping", "damping", "damping.constant")):
            value = getattr(self, old)
            if value is None:
                continue
            if old == "resolved_rate_damping":
                if control.damping.constant != Damping().constant:
                    raise FieldError(old, f"give {old} or arm_control.{path}, not both")
                control = replace(control, damping=replace(control.damping, constant=value))
                continue
            if getattr(control, new) != getattr(ArmControl(), new):
                raise FieldError(old, f"give {old} or arm_control.{path}, not both")
            control = replace(control, **{new: value})
        renames = {"form": "ibvs_form"} if self.ibvs_form is not None else {}
        if self.joint_limit_time is not None:
            renames["joint_limit_time"] = "joint_limit_time"
        with fields_of("arm_control", **renames):
            control.check()
        return control

    @property
    def q0(self) -> np.ndarray:
        """The built-in arm's initial posture (rad)."""
        return np.radians(np.asarray(self.q0_deg or MAIN_JOB_Q0_DEG, dtype=float))


@dataclass(frozen=True, kw_only=True)
class ResolvedEyeInHand(ResolvedIbvs):
    """An eye-in-hand scenario resolved: the IBVS one's, and the arm's set-up."""

    X_WT: RigidTransform  # the target in the world (eye-in-hand)
    eye_to_hand: bool  # the camera fixed in the world, the target on the flange
    X_WC: RigidTransform  # the camera in the world (eye-to-hand)
    X_FT: RigidTransform  # the target on the flange (eye-to-hand)
    X_FC: RigidTransform  # the camera on the flange (eye-in-hand)
    X_FC_believed: Optional[RigidTransform]  # what the controller believes of it (None: X_FC)
    robot: RobotConfig  # the arm, its base and flange, q0 in SI units
    position_limits: Optional[np.ndarray]  # (n, 2) narrower joint limits (rad), or None
    arm_control: ArmControl  # with the older top-level names folded in


class EyeInHandLoop(IbvsLoop):
    """The built eye-in-hand diagram."""

    own_statuses = (*IbvsLoop.own_statuses, *ARM_CONTROL_STATUSES, "driver_limit")

    def __init__(self, plant, arm, reference_frame, resolved_rate, joint_controller, driver,
                 **loop):
        super().__init__(**loop)
        self.plant, self.arm, self.reference_frame = plant, arm, reference_frame
        self.resolved_rate = resolved_rate
        self.joint_controller = joint_controller
        self.driver = driver  # a DriverLimitMonitor, or None
        self.task_context = plant.CreateDefaultContext()
        self.arm_q, self.arm_tau = arm_positions(plant, arm), arm_actuators(plant, arm)
        self.limited_since = None

    def scene_points(self, root_context):
        """The target, the camera and (the camera on the arm) the arm's base."""
        if self.resolved.eye_to_hand:  # the scene is the target's frame: the base moves in it
            return super().scene_points(root_context)
        return np.vstack([super().scene_points(root_context),
                          self.scenario.robot.base_pose.GetDeterministicValue().translation()])

    def extra_status(self, root_context) -> tuple[bool, str | None]:
        torque = self.joint_controller.get_torque_output_port().Eval(
            self.joint_controller.GetMyContextFromRoot(root_context))
        diverged = not np.all(np.isfinite(torque))
        if self.driver is not None and self.driver.watch.violation is not None \
                and self.scenario.driver_limits.on_violation == "stop":
            return diverged, "driver_limit"
        return diverged, arm_control_status(self, root_context)

    def extra_series(self, arrays: dict) -> dict:
        """The arm joints' positions, velocities and torques (not a gripper's), and the smallest
        singular value of the task Jacobian L_hat J_c (rows of the points seen) at each
        record."""
        n = self.plant.num_positions()
        state = arrays.pop("state")
        q_all, v = state[:, :n], state[:, n:][:, self.arm_q]
        q = q_all[:, self.arm_q]
        task_sv = np.full(len(q), math.nan)
        for k in range(len(q)):
            self.plant.SetPositions(self.task_context, q_all[k])
            J_c = camera_jacobian(self.plant, self.task_context, self.arm.tool,
                                  self.reference_frame)[:, self.arm_q]
            rows = np.repeat(arrays["visible"][k], 2)
            L_hat = self.law.interaction_estimate(arrays["features"][k], arrays["depths"][k])
            if np.count_nonzero(rows) >= 6:
                task_sv[k] = np.linalg.svd(L_hat[rows] @ J_c, compute_uv=False)[-1]
        condition, speed_scale, _ = arrays.pop("arm_control").T
        limits = np.column_stack(joint_position_limits(self.resolved, self.plant))[self.arm_q]
        layer = self.resolved_rate
        bounds = np.column_stack((layer.q_lower, layer.q_upper))[self.arm_q]
        driver = {}
        if self.driver is not None:  # each record's largest since the last, and the limits
            watch = self.driver.watch
            for name in ("acceleration", "jerk"):
                driver[f"joint_{name}"] = watch.at(arrays["t"], name)
                driver[f"driver_{name}_limit"] = watch.limits.get(
                    name, np.full(len(self.driver.positions), np.nan))
        return {**driver, "q": q, "v": v, "tau": arrays.pop("torque")[:, self.arm_tau],
                "task_min_singular_value": task_sv, "condition_number": condition,
                "velocity_scale": speed_scale, "joint_limits": limits, "joint_bounds": bounds,
                "joint_is_prismatic": prismatic_positions(self.plant)[self.arm_q]}

    def extra_metrics(self, arrays: dict) -> dict:
        tau = arrays["tau"]
        limit = self.plant.GetEffortUpperLimits()[self.arm_tau]
        task_sv = arrays["task_min_singular_value"]
        lower, upper = arrays["joint_limits"].T
        margin = np.min(np.minimum(arrays["q"] - lower, upper - arrays["q"]), axis=0)
        prismatic = arrays["joint_is_prismatic"]
        condition = arrays["condition_number"]

        def smallest(values):
            values = values[np.isfinite(values)]
            return float(values.min()) if values.size else None

        return {
            **self.driver_metrics(),
            "min_joint_limit_margin_deg": smallest(np.degrees(margin[~prismatic])),
            "min_joint_limit_margin_m": smallest(margin[prismatic]),
            "max_condition_number": (float(np.nanmax(condition))
                                     if np.any(~np.isnan(condition)) else None),
            "min_velocity_scale": float(np.min(arrays["velocity_scale"])),
            "joint_controller": self.scenario.joint_controller,
            "q_final": arrays["q"][-1],
            "peak_torque": np.max(np.abs(tau), axis=0),
            "peak_torque_fraction_of_limit": float(np.max(np.abs(tau) / limit)),
            "task_min_singular_value": float(np.nanmin(task_sv)) if np.any(
                np.isfinite(task_sv)) else None,
        }


    def driver_metrics(self) -> dict:
        """What the driver saw: each quantity's largest magnitude per arm joint (commanded
        positions' differences at its rate; torques), the first violation, and the rate of
        the joint commands (the arm control's, every plant_time_step) against its own."""
        if self.driver is None:
            return {}
        watch = self.driver.watch
        metrics = {f"max_joint_{name}": watch.largest[name] for name in QUANTITIES}
        metrics.update({f"max_joint_{name}_overall": float(np.max(watch.largest[name]))
                        for name in QUANTITIES})
        metrics["driver_rate_hz"] = self.driver.rate_hz
        metrics["command_rate_hz"] = 1.0 / self.scenario.plant_time_step
        metrics["command_to_driver_rate"] = metrics["command_rate_hz"] / self.driver.rate_hz
        metrics["driver_limit_exceeded"] = (None if watch.violation is None
                                            else violation_text(watch.violation))
        metrics["driver_limit_violations"] = dict(watch.violations)
        metrics["command_steps_at_start"], metrics["command_steps_at_stop"] = command_steps(
            watch, 0.0, watch.last_t)
        return metrics


def arm_control_status(loop, root_context) -> str | None:
    """`singular` when the arm control halts at a singularity, `joint_limit` when a joint at
    its bound has kept the arm halted for ``arm_control.joint_limit_time``, else None; the
    ``loop`` (its ``resolved_rate``, ``resolved``) keeps ``limited_since``."""
    layer = loop.resolved_rate
    layer_context = layer.GetMyContextFromRoot(root_context)
    if layer.GetOutputPort("arm_control").Eval(layer_context)[2] > 0.5:
        return "singular"
    if layer.GetOutputPort("at_joint_limit").Eval(layer_context)[0] < 0.5:
        loop.limited_since = None
        return None
    t = root_context.get_time()
    loop.limited_since = t if loop.limited_since is None else loop.limited_since
    ended = t - loop.limited_since >= loop.resolved.arm_control.joint_limit_time
    return "joint_limit" if ended else None


def joint_position_limits(resolved: ResolvedEyeInHand, plant) -> tuple[np.ndarray, np.ndarray]:
    """The arm's joint limits, narrowed by ``joint_position_limits_deg``."""
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    if resolved.position_limits is None:
        return lower, upper
    limits = resolved.position_limits
    if len(limits) != len(lower):
        raise FieldError("joint_position_limits_deg", f"must have {len(lower)} pairs, one per "
                         f"joint (got {len(limits)})")
    return np.maximum(limits[:, 0], lower), np.minimum(limits[:, 1], upper)


def initial_posture(resolved: ResolvedEyeInHand, plant, arm) -> tuple[str, np.ndarray]:
    """The initial joint positions in SI units, and the field they come from."""
    scenario = resolved.scenario
    if scenario.q0_deg:
        q0 = np.asarray(scenario.q0_deg, dtype=float)
        if q0.shape != (plant.num_positions(),):
            raise FieldError("q0_deg", f"must have {plant.num_positions()} entries, one per "
                             f"joint (got {q0.size})")
        return "q0_deg", np.where(prismatic_positions(plant), q0, np.radians(q0))
    if scenario.robot.q0:
        return "robot.q0", np.asarray(scenario.robot.q0, dtype=float)
    if scenario.camera_pose_initial is not None:
        return "camera_pose_initial", found_posture(resolved)
    return "robot.q0", nominal_posture(scenario, plant, arm)


def nominal_posture(scenario: EyeInHandScenario, plant, arm) -> np.ndarray:
    """The posture no field gives: the main job's on the built-in arm, else the model's SRDF
    posture, else the middle of each joint's range."""
    if scenario.robot.builtin:
        return np.radians(MAIN_JOB_Q0_DEG)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    middle = np.where(np.isfinite(lower) & np.isfinite(upper), (lower + upper) / 2, 0.0)
    posture = middle.copy()
    for k, name in enumerate(joint_names(plant)):
        named = arm.nominal.get(name)
        if named is not None and lower[k] <= named <= upper[k]:
            posture[k] = named
        elif named is not None:
            LOGGER.warning("the model's SRDF posture puts the joint %s at %.6g, outside its "
                           "limits [%.6g, %.6g]: the middle of its range instead", name, named,
                           lower[k], upper[k])
    return posture


def found_posture(resolved: ResolvedEyeInHand) -> np.ndarray:
    """The posture that puts the camera at ``camera_pose_initial`` in the target's frame
    (`diagrams.plants.posture.solve_posture`: the robot, as it is seen and as it collides,
    clear of itself and of the camera's lines of sight to the target's points; the board
    itself is not an obstacle), the arm's joints moved from the nominal posture, the others
    (a gripper's) drawn towards it."""
    scenario = resolved.scenario
    X_TC = scenario.camera_pose_initial.GetDeterministicValue()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    with parser_warnings_said():
        arm = add_robot(plant, resolved.robot, None if resolved.eye_to_hand else resolved.X_FC)
    if resolved.eye_to_hand:
        target = plant.AddFrame(FixedOffsetFrame("target", arm.flange, resolved.X_FT))
        camera = plant.AddFrame(FixedOffsetFrame("camera", plant.world_frame(),
                                                 resolved.X_WC))
    else:
        target = plant.AddFrame(FixedOffsetFrame("target", plant.world_frame(),
                                                 resolved.X_WT))
        camera = arm.tool
    sight_lines = add_sight_lines(plant, camera, (X_TC.inverse() @ resolved.target_points.T).T)
    visuals = visuals_as_obstacles(plant, scene_graph, arm.model_instance)
    plant.Finalize()
    diagram = builder.Build()
    try:
        return solve_posture(plant, scene_graph, diagram.CreateDefaultContext(), camera,
                             target, X_TC, arm_positions(plant, arm),
                             nominal_posture(scenario, plant, arm), frozenset(sight_lines),
                             frozenset(visuals))
    except PostureNotFound as error:
        raise FieldError("camera_pose_initial", f"no posture of the robot puts the camera "
                         f"there: {error}") from None


def posture_yaml(resolved: ResolvedEyeInHand) -> str:
    """The initial posture as ``robot.q0`` YAML (to keep in the scenario), with where it comes
    from and each arm joint's distance to its nearer limit (deg; m for a prismatic joint)."""
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, resolved.robot, resolved.X_FC)
    plant.Finalize()
    source, q0 = initial_posture(resolved, plant, arm)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    prismatic = prismatic_positions(plant)
    margins = np.minimum(q0 - lower, upper - q0)
    shown_margins = ", ".join(
        f"{name} {margin if is_prismatic else math.degrees(margin):.4g}"
        for name, margin, is_prismatic, moved in zip(joint_names(plant), margins, prismatic,
                                                     arm_positions(plant, arm)) if moved)
    how = {"camera_pose_initial": "found by Drake's InverseKinematics for camera_pose_initial",
           "q0_deg": "q0_deg", "robot.q0": "robot.q0 or the model's nominal posture"}[source]
    return (f"# the initial posture of {resolved.scenario.name}, {how}\n"
            f"# each arm joint's distance to its nearer limit (deg, or m): {shown_margins}\n"
            f"robot:\n  q0: [{', '.join(f'{value:.6g}' for value in q0)}]\n")


def add_arm_and_board(builder, resolved: ResolvedEyeInHand):
    """The plant side as one subdiagram, ``arm_and_board``: the arm with its camera frame, the
    board, SceneGraph, the rendered camera (when ``camera.kind`` is rendered) and the occluder.
    It exports ``actuation`` and ``state`` (the arm's), ``query_object`` (for visualizers) and,
    with a rendered camera, ``color_image`` (and ``depth_image``). Eye-to-hand: the board on
    the flange, the camera frame (``arm.tool``) fixed in the world. Returns (subdiagram, the
    world's plant, arm, the frame the target is fixed in (None: the world), the rendered camera
    or None); the controller builds a plant of its own (``controller_model``)."""
    scenario, X_WT = resolved.scenario, resolved.X_WT
    inner = DiagramBuilder()
    reference = None
    if resolved.eye_to_hand:
        plant, scene_graph = AddMultibodyPlantSceneGraph(inner, scenario.plant_time_step)
        arm = add_robot(plant, resolved.robot)
        add_target(plant, resolved, resolved.X_FT, parent=arm.flange)
        reference = plant.AddFrame(FixedOffsetFrame("target", arm.flange, resolved.X_FT,
                                                    arm.model_instance))
        arm = replace(arm, tool=plant.AddFrame(FixedOffsetFrame(
            "camera", plant.world_frame(), resolved.X_WC)))
    elif scenario.target_motion is not None:  # the board, a geometry of its own, moves
        plant, scene_graph = AddMultibodyPlantSceneGraph(inner, scenario.plant_time_step)
        arm = add_robot(plant, resolved.robot, resolved.X_FC)
        target = inner.AddNamedSystem("target_pose", TargetPose(
            scenario.target_motion, X_WT, *add_moving_geometry(scene_graph, *board_alone(
                resolved))))
        inner.Connect(target.GetOutputPort("geometry_pose"),
                      scene_graph.get_source_pose_port(target.source_id))
        for name in ("X_WT", "target_pose"):
            inner.ExportOutput(target.GetOutputPort(name), name)
    else:
        plant, scene_graph = target_scene(inner, resolved, X_WT, scenario.plant_time_step)
        arm = add_robot(plant, resolved.robot, resolved.X_FC)
    plant.Finalize()
    name, q0 = initial_posture(resolved, plant, arm)
    q0 = require_within_limits(plant, name, q0, "position")
    q_lower, q_upper = joint_position_limits(resolved, plant)
    if np.any(q0 < q_lower) or np.any(q0 > q_upper):
        raise FieldError(name, "must lie within joint_position_limits_deg "
                         f"(got {shown(scenario.q0_deg or scenario.robot.q0)})")
    plant.SetDefaultPositions(arm.model_instance, q0)
    inner.ExportInput(plant.get_actuation_input_port(arm.model_instance), "actuation")
    inner.ExportOutput(plant.get_state_output_port(arm.model_instance), "state")
    inner.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    camera = None
    if resolved.rendered:
        flange_id = plant.GetBodyFrameIdOrThrow(arm.tool.body().index())
        camera = add_camera(inner, scene_graph, resolved, flange_id,
                            arm.tool.GetFixedPoseInBodyFrame())
        inner.ExportOutput(camera.color_image, "color_image")
        if camera.depth_image is not None:
            inner.ExportOutput(camera.depth_image, "depth_image")
        occlusion = scenario.occlusion
        if occlusion.dot >= 0:
            board, X_TB = scenario.target_board, resolved.board_frame
            occluder = inner.AddNamedSystem("occluder", Occluder(
                scene_graph, X_WT @ X_TB,
                in_board_frame(resolved.target_points[occlusion.dot:occlusion.dot + 1],
                               X_TB)[0],
                board.dot_radii(resolved.num_points)[occlusion.dot], board.board_rgba,
                occlusion.start, occlusion.end))
            inner.Connect(occluder.get_output_port(),
                          scene_graph.get_source_pose_port(occluder.source_id))
    subdiagram = inner.Build()
    subdiagram.set_name("arm_and_board")
    builder.AddSystem(subdiagram)
    if camera is not None:
        camera = camera._replace(color_image=subdiagram.GetOutputPort("color_image"),
                                 depth_image=(subdiagram.GetOutputPort("depth_image")
                                              if camera.depth_image is not None else None))
    return subdiagram, plant, arm, reference, camera


def board_alone(resolved: ResolvedEyeInHand):
    """(plant, SceneGraph, posed plant context) of the scenario's board alone, at the origin:
    what `add_moving_geometry` copies into a scene where it moves."""
    builder = DiagramBuilder()
    plant, scene_graph = target_scene(builder, resolved, RigidTransform())
    plant.Finalize()
    diagram = builder.Build()
    return plant, scene_graph, plant.GetMyContextFromRoot(diagram.CreateDefaultContext())


def make_eye_in_hand_joint_controller(scenario: EyeInHandScenario, plant):
    """The joint-space controller of ``joint_controller``, tuned to ``joint_bandwidth`` at the
    built-in arm's working posture (another robot: its initial posture)."""
    name = scenario.joint_controller
    posture = SIX_DOF_POSTURE if scenario.robot.builtin else plant.GetDefaultPositions()
    if name == "computed-torque":
        return DrakeComputedTorque(plant, PdGains(*bandwidth_gains(
            plant, name, scenario.joint_bandwidth, posture)))
    name = "computed-torque" if name == "computed-torque-reference" else name
    return make_joint_controller(name, plant, bandwidth_gains(
        plant, name, scenario.joint_bandwidth, posture))


def believed_model(resolved: ResolvedEyeInHand, q0: np.ndarray | None = None,
                   world_joints: list[str] | None = None) -> ControllerModel:
    """The controller's plant: the arm it believes in (``controller.robot``, else ``robot``) at
    ``q0`` (None: the model's own posture), with the believed camera mount (or, eye-to-hand,
    the target on its flange and the camera in the world); ``world_joints``: the world's
    joints, which a believed robot must have (None: not known)."""
    believed = resolved.scenario.controller.robot
    if resolved.eye_to_hand:
        return controller_model(resolved.robot, q0, world_joints, X_FT=resolved.X_FT,
                                X_WC=resolved.X_WC, believed_robot=believed)
    X_FC = resolved.X_FC if resolved.X_FC_believed is None else resolved.X_FC_believed
    return controller_model(resolved.robot, q0, world_joints, X_FC=X_FC,
                            believed_robot=believed)


def make_smoothing(scenario: EyeInHandScenario, plant, arm_q: np.ndarray, limits: dict,
                   bounds):
    """The stage of ``arm_control.smoothing`` between the joint command and the driver (None
    for `none`); `ruckig` moves within a share (RUCKIG_SHARE) of the driver's ``limits``
    (velocity: the model's where the driver gives none), which it needs for the acceleration
    and the jerk, and within the arm control's position ``bounds``."""
    control, q0 = scenario.effective_arm_control(), plant.GetDefaultPositions()
    if control.smoothing == "butterworth":
        return ButterworthSmoothing(q0, scenario.plant_time_step,
                                    control.butterworth_coefficient)
    if control.smoothing != "ruckig":
        return None
    missing = [name for name in ("acceleration", "jerk") if name not in limits]
    if missing:
        raise FieldError("arm_control.smoothing", f"ruckig needs the driver's "
                         f"{' and '.join(missing)} limits: give driver_limits (a preset, or "
                         "acceleration and jerk)")
    speeds = {"velocity": plant.GetVelocityUpperLimits().copy(),
              "acceleration": np.full(len(q0), RUCKIG_UNLIMITED),
              "jerk": np.full(len(q0), RUCKIG_UNLIMITED)}
    for name, bound in speeds.items():
        if name in limits:
            bound[arm_q] = RUCKIG_SHARE * limits[name]
        bound[~np.isfinite(bound)] = RUCKIG_UNLIMITED
    return RuckigSmoothing(q0, scenario.plant_time_step, speeds["velocity"],
                           speeds["acceleration"], speeds["jerk"], scenario.smoothing_time,
                           bounds)


class ArmController(NamedTuple):
    """What `add_arm_controller` built: the IBVS ``controller``, the arm control
    (``resolved_rate``), the joint ``command`` port (desired [q; v] of the controller plant's
    joints, smoothed when asked) and the driver's resolved limits and rate (None: none
    given)."""

    controller: object
    resolved_rate: CameraTwistToJointTrajectory
    command: object
    driver_limits: dict
    driver_rate: float | None


def add_arm_controller(builder, resolved: ResolvedEyeInHand, model: ControllerModel,
                       measurement, state_port) -> ArmController:
    """The controller's side of an arm loop, on its own ``model``: the camera's motion
    measured from the arm's ``state_port`` ([q; v] of the model's joints; for an estimated
    depth), the IBVS law reading ``measurement``, the arm control and the smoothing stage."""
    scenario = resolved.scenario
    if measurement.depth_estimator is not None:  # the camera's motion, measured
        motion = builder.AddNamedSystem("camera_motion", CameraMotion(
            model.plant, model.arm.tool, resolved.period, model.reference_frame))
        builder.Connect(state_port, motion.get_input_port())
        builder.Connect(motion.get_output_port(),
                        measurement.depth_estimator.GetInputPort("camera_twist"))
    arm_control = resolved.arm_control
    direct = arm_control.form == "direct"
    controller = add_ibvs_controller(builder, resolved, measurement,
                                     model.plant.num_positions() if direct else 0)
    resolved_rate = builder.AddNamedSystem("resolved_rate", CameraTwistToJointTrajectory(
        model.plant, model.arm.tool, model.plant.GetDefaultPositions(),
        scenario.plant_time_step, arm_control, scenario.smoothing_time,
        joint_position_limits(resolved, model.plant), resolved.period, model.reference_frame,
        held=~arm_positions(model.plant, model.arm)))
    if resolved_rate.gradient_port is not None:
        builder.Connect(controller.GetOutputPort("task_gradient"), resolved_rate.gradient_port)
    if direct:
        builder.Connect(resolved_rate.GetOutputPort("camera_jacobian"),
                        controller.GetInputPort("camera_jacobian"))
        builder.Connect(controller.GetOutputPort("joint_velocity"),
                        resolved_rate.command_port)
    else:
        builder.Connect(controller.GetOutputPort("camera_twist"),
                        resolved_rate.command_port)
    command = resolved_rate.GetOutputPort("desired_trajectory")
    arm_q = np.flatnonzero(arm_positions(model.plant, model.arm))
    limits, rate = {}, None
    if scenario.driver_limits is not None:
        with fields_of("driver_limits"):
            limits, rate = scenario.driver_limits.resolved(len(arm_q))
    smoothing = make_smoothing(scenario, model.plant, arm_q, limits,
                               (resolved_rate.q_lower, resolved_rate.q_upper))
    if smoothing is not None:
        builder.AddNamedSystem("command_smoothing", smoothing)
        builder.Connect(command, smoothing.command_port)
        command = smoothing.GetOutputPort("smoothed_trajectory")
    return ArmController(controller, resolved_rate, command, limits, rate)


def build_eye_in_hand(scenario: EyeInHandScenario, hooks=()) -> EyeInHandLoop:
    """Builds the diagram of ``scenario`` (resolved here: bad input raises a FieldError), with
    what the `RunHook`s ``hooks`` add."""
    start = time.perf_counter()
    resolved = scenario.resolve()
    builder = DiagramBuilder()
    arm_and_board, plant, arm, reference, rendered = add_arm_and_board(builder, resolved)
    model = believed_model(resolved, plant.GetDefaultPositions(arm.model_instance),
                           joint_names(plant))
    camera_pose = builder.AddNamedSystem("camera_pose", CameraPose(plant, arm.tool, reference))
    builder.Connect(arm_and_board.GetOutputPort("state"), camera_pose.get_input_port())
    occlusion = scenario.occlusion
    hidden = ((occlusion.dot, occlusion.start, occlusion.end)
              if occlusion.dot >= 0 and rendered is None else None)  # rendered: the Occluder
    # Eye-to-hand, the measurement's world is the target's frame, where the target stands still.
    X_WT = RigidTransform() if resolved.eye_to_hand else resolved.X_WT
    X_WC, truth = camera_pose.GetOutputPort("X_WC"), {}
    if scenario.target_motion is not None:  # the measurement's world: the moving target's
        seen = builder.AddNamedSystem("camera_in_target", CameraInTarget())
        builder.Connect(X_WC, seen.GetInputPort("X_WC"))
        builder.Connect(arm_and_board.GetOutputPort("X_WT"), seen.GetInputPort("X_WT"))
        X_WC, X_WT = seen.GetOutputPort("X_TC"), RigidTransform()
        truth = {"target_pose": arm_and_board.GetOutputPort("target_pose")}
    measurement = add_measurement(builder, resolved, X_WC, X_WT, rendered, hidden)
    arm_controller = add_arm_controller(builder, resolved, model, measurement,
                                        arm_and_board.GetOutputPort("state"))
    controller, resolved_rate = arm_controller.controller, arm_controller.resolved_rate
    command, rate = arm_controller.command, arm_controller.driver_rate
    joint_controller = builder.AddNamedSystem(
        "joint_controller", make_eye_in_hand_joint_controller(scenario, plant))
    builder.Connect(arm_and_board.GetOutputPort("state"),
                    joint_controller.get_estimated_state_input_port())
    builder.Connect(command, joint_controller.get_desired_input_port())
    arm_q = np.flatnonzero(arm_positions(plant, arm))
    driver = None
    if rate is not None:
        driver = builder.AddNamedSystem("driver", DriverLimitMonitor(
            arm_controller.driver_limits, rate, plant.num_positions(), plant.num_actuators(),
            arm_q, arm_actuators(plant, arm), resolved.period))
        builder.Connect(command, driver.command_port)
        builder.Connect(joint_controller.get_torque_output_port(), driver.torque_port)
    builder.Connect(joint_controller.get_torque_output_port(),
                    arm_and_board.GetInputPort("actuation"))
    logs = add_ibvs_logs(builder, resolved, controller, measurement, {
        "state": arm_and_board.GetOutputPort("state"),
        "torque": joint_controller.get_torque_output_port(),
        "arm_control": resolved_rate.GetOutputPort("arm_control"), **truth},
        discrete_plant=True)
    diagram = build_diagram(builder, scenario.name, arm_and_board.GetOutputPort("query_object"),
                            measurement.extractor, hooks)
    return EyeInHandLoop(plant, arm, reference, resolved_rate, joint_controller, driver,
                         resolved=resolved, diagram=diagram,
                         build_time_s=time.perf_counter() - start, hooks=hooks,
                         controller=controller, measurement=measurement, logs=logs)
