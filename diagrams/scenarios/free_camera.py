"""The free-flying camera (chapter 7, section 7.2) as a scenario kind, ``free-camera``, and its
builder: KinematicCamera -> camera -> IbvsController -> back to the camera, with the synthetic
camera (exact projection) or a rendered camera and the feature extractor.

The textbook's examples are built-in scenario files of this kind (``example-7.1.yaml``,
``example-7.2.yaml``); the functions here give the initial poses their command-line options
set (``--angle-deg``, ``--distance``).
"""

import math
import time
from dataclasses import dataclass, field

from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from diagrams.scenarios.loop import build_diagram
from diagrams.scenarios.ibvs import IbvsScenario, ResolvedIbvs
from diagrams.scenarios.ibvs_loop import (IbvsLoop, add_camera, add_ibvs_controller,
                                          add_ibvs_logs, add_measurement, target_scene)
from diagrams.systems.kinematic_camera import KinematicCamera
from diagrams.systems.moving_target import CameraInTarget, TargetPose
from ibvs.validation import FieldError

KIND = "free-camera"


def continuous_law_simulator():
    """The integrator for a continuous-time law: 5th-order Runge-Kutta at accuracy 1e-10 (the
    textbook's examples are compared with their ODE to 1e-5); sampled laws have no continuous
    state and ignore it."""
    return SimulatorConfig(integration_scheme="runge_kutta5", max_step_size=0.05,
                           accuracy=1e-10)


@dataclass
class FreeCameraScenario(IbvsScenario):
    """A free-flying camera servoing on points fixed in the target frame T (= world), from
    ``camera_pose_initial`` (X_TC0)."""

    kind: str = KIND
    name: str = KIND
    simulator: SimulatorConfig = field(default_factory=continuous_law_simulator)
    camera_pose_initial: Transform = field(default_factory=lambda: Transform(RigidTransform(
        RotationMatrix.MakeZRotation(math.radians(45)), [0.1, 0.0, -1.0])))

    def resolve(self) -> "ResolvedFreeCamera":
        if self.controller.camera_mount is not None:
            raise FieldError("controller.camera_mount", "must not be set for the free camera "
                             "(it is the hand-eye transform an arm's controller believes)")
        if self.controller.robot is not None:
            raise FieldError("controller.robot", "must not be set for the free camera (it is "
                             "the arm model an arm's controller believes)")
        return ResolvedFreeCamera(**self.resolved_fields(),
                                  X_TC0=self.camera_pose_initial.GetDeterministicValue())


@dataclass(frozen=True, kw_only=True)
class ResolvedFreeCamera(ResolvedIbvs):
    """A free-camera scenario resolved: the IBVS one's, and where the camera starts."""

    X_TC0: RigidTransform


# Examples 7.1 to 7.3: points at (+-4, +-4, 8) in the final camera frame Cf, which sits at
# (0, 0, -8) in the target frame T.
X_T_CF = RigidTransform([0.0, 0.0, -8.0])


def example_7_1_pose(angle_deg: float) -> Transform:
    """Example 7.1 (7.3 for other angles): X_TC0 rotated by ``angle_deg`` about the optical
    axis from the final camera pose."""
    return Transform(X_T_CF @ RigidTransform(RotationMatrix.MakeZRotation(math.radians(angle_deg))))


def example_7_2_pose(D: float, scale: float = 1.0) -> Transform:
    """Example 7.2: X_TC0 rotated by pi/4 about x_c(tf) and offset by (0, D/sqrt2, D - D/sqrt2)
    from the final camera pose; the whole geometry scaled by ``scale`` (the rendered version)."""
    offset = [0.0, D / math.sqrt(2.0), D - D / math.sqrt(2.0)]
    X = X_T_CF @ RigidTransform(RotationMatrix.MakeXRotation(math.pi / 4), offset)
    return Transform(RigidTransform(X.rotation(), scale * X.translation()))


class FreeCameraLoop(IbvsLoop):
    """The built free-camera diagram; ``kinematic_camera`` is the camera body."""

    def __init__(self, kinematic_camera: KinematicCamera, **loop):
        super().__init__(**loop)
        self.kinematic_camera = kinematic_camera


def build_free_camera(scenario: FreeCameraScenario, hooks=()) -> FreeCameraLoop:
    """Builds the diagram of ``scenario`` (resolved here: bad input raises a FieldError), with
    what the `RunHook`s ``hooks`` add."""
    start = time.perf_counter()
    resolved = scenario.resolve()
    builder = DiagramBuilder()
    scene_graph = rendered = None
    if resolved.rendered:
        plant, scene_graph = target_scene(builder, resolved, RigidTransform())
        plant.Finalize()
    kinematic_camera = builder.AddNamedSystem("kinematic_camera", KinematicCamera(
        resolved.X_TC0, resolved.period, scene_graph))
    # The camera's pose in the target's frame: what it sees (and, rendered, where it renders
    # a scene that holds the target alone).
    seen_from, truth = kinematic_camera, {}
    if scenario.target_motion is not None:
        target = builder.AddNamedSystem("target_pose", TargetPose(scenario.target_motion))
        seen_from = builder.AddNamedSystem("camera_in_target", CameraInTarget(
            kinematic_camera.frame_id if resolved.rendered else None))
        builder.Connect(kinematic_camera.GetOutputPort("X_WC"),
                        seen_from.GetInputPort("X_WC"))
        builder.Connect(target.GetOutputPort("X_WT"), seen_from.GetInputPort("X_WT"))
        truth = {"target_pose": target.GetOutputPort("target_pose")}
    camera_pose = seen_from.GetOutputPort("X_TC" if truth else "X_WC")
    if resolved.rendered:
        builder.Connect(seen_from.GetOutputPort("geometry_pose"),
                        scene_graph.get_source_pose_port(kinematic_camera.source_id))
        rendered = add_camera(builder, scene_graph, resolved, kinematic_camera.frame_id)
    measurement = add_measurement(builder, resolved, camera_pose, RigidTransform(), rendered)
    controller = add_ibvs_controller(builder, resolved, measurement)
    twist = controller.GetOutputPort("camera_twist")  # commanded, and executed exactly
    builder.Connect(twist, kinematic_camera.GetInputPort("camera_twist"))
    if measurement.depth_estimator is not None:
        builder.Connect(twist, measurement.depth_estimator.GetInputPort("camera_twist"))
    logs = add_ibvs_logs(builder, resolved, controller, measurement, truth)
    diagram = build_diagram(builder, scenario.name,
                            scene_graph and scene_graph.get_query_output_port(),
                            measurement.extractor, hooks)
    return FreeCameraLoop(kinematic_camera, resolved=resolved, diagram=diagram,
                          build_time_s=time.perf_counter() - start, hooks=hooks,
                          controller=controller, measurement=measurement, logs=logs)
