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

from cameras.synthetic import SyntheticPointCamera
from diagrams.run.loop import build_diagram
from diagrams.scenarios.ibvs import IbvsScenario
from diagrams.scenarios.ibvs_loop import (IbvsLoop, add_camera_and_extractor,
                                          add_ibvs_controller, add_ibvs_logs, add_measurement,
                                          target_scene)
from diagrams.systems.kinematic_camera import KinematicCamera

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

    def validate(self) -> None:
        super().validate()
        if self.controller.camera_mount is not None:
            raise ValueError("controller.camera_mount must not be set for the free camera (it "
                             "is the hand-eye transform an arm's controller believes)")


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
    """Builds the diagram of ``scenario`` (validated here: bad input raises ValueError), with
    what the `RunHook`s ``hooks`` add."""
    start = time.perf_counter()
    camera_model, s_desired, law = scenario.make_law()
    X_TC0 = scenario.camera_pose_initial.GetDeterministicValue()
    rendered = scenario.camera.kind == "rendered"

    builder = DiagramBuilder()
    scene_graph = None
    if rendered:
        plant, scene_graph = target_scene(builder, scenario, RigidTransform())
        plant.Finalize()
    kinematic_camera = builder.AddNamedSystem("kinematic_camera", KinematicCamera(
        X_TC0, scenario.controller.period, scene_graph))
    point_camera = builder.AddNamedSystem("synthetic_camera", SyntheticPointCamera(
        scenario.target_points, camera_model, scenario.camera.bounded_image,
        lens=None if rendered else scenario.synthetic_lens()))
    builder.Connect(kinematic_camera.GetOutputPort("X_WC"), point_camera.GetInputPort("X_WC"))
    extractor = None
    if rendered:
        builder.Connect(kinematic_camera.GetOutputPort("geometry_pose"),
                        scene_graph.get_source_pose_port(kinematic_camera.source_id))
        extractor = add_camera_and_extractor(builder, scene_graph, scenario, s_desired,
                                             kinematic_camera.frame_id)
    measurement = add_measurement(builder, scenario, point_camera, extractor,
                                  kinematic_camera.GetOutputPort("X_WC"), RigidTransform())
    controller = add_ibvs_controller(builder, scenario, law, measurement)
    twist = controller.GetOutputPort("camera_twist")  # commanded, and executed exactly
    builder.Connect(twist, kinematic_camera.GetInputPort("camera_twist"))
    if measurement.depth_estimator is not None:
        builder.Connect(twist, measurement.depth_estimator.GetInputPort("camera_twist"))
    logs = add_ibvs_logs(builder, scenario, point_camera, controller, measurement)
    diagram = build_diagram(builder, scenario.name,
                            scene_graph and scene_graph.get_query_output_port(), extractor, hooks)
    return FreeCameraLoop(kinematic_camera, scenario=scenario, diagram=diagram,
                          build_time_s=time.perf_counter() - start, hooks=hooks,
                          camera_model=camera_model, law=law, controller=controller,
                          point_camera=point_camera, extractor=extractor, logs=logs)
