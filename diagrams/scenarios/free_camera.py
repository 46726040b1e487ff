"""The free-flying camera scenario as a Drake diagram: KinematicCamera -> camera -> IbvsController
-> back to the camera (chapter 7, section 7.2), with the synthetic camera (exact projection) or
a rendered camera and the feature extractor. Runs end as described in ``diagrams.run.ibvs_run``.
"""

from __future__ import annotations

import time

from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from diagrams.scenarios.free_camera_config import FreeCameraScenario
from diagrams.run.ibvs_run import (IbvsLoop, RunResult, add_camera_and_extractor, build_diagram,
                               run_loop, target_scene)
from cameras.synthetic import SyntheticPointCamera
from diagrams.systems.kinematic_camera import KinematicCamera
from diagrams.systems.ibvs_controller import IbvsController


class FreeCameraLoop(IbvsLoop):
    """The built free-camera diagram."""

    def __init__(self, kinematic_camera: KinematicCamera, controller: IbvsController, **loop):
        super().__init__(**loop)
        self.kinematic_camera = kinematic_camera
        self.controller = controller

    def camera_pose(self, root_context) -> RigidTransform:
        return self.kinematic_camera.pose(
            self.kinematic_camera.GetMyContextFromRoot(root_context))


def build_free_camera(scenario: FreeCameraScenario, hooks=()) -> FreeCameraLoop:
    """Builds the diagram of ``scenario`` (validated here: bad input raises ValueError), with
    what the `RunHook`s ``hooks`` add."""
    start = time.perf_counter()
    camera_model, s_desired, law = scenario.make_law()
    X_TC0 = scenario.camera_pose_initial.GetDeterministicValue()
    period = scenario.controller.period
    rendered = scenario.camera.kind == "rendered"

    builder = DiagramBuilder()
    scene_graph = None
    if rendered:
        plant, scene_graph = target_scene(builder, scenario, RigidTransform())
        plant.Finalize()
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
    controller = builder.AddSystem(IbvsController(
        law, 0.0 if rendered else period,
        convergence=scenario.convergence(camera_model, s_desired)))
    measured = extractor or point_camera
    for name in ("features", "depths", "visible"):
        builder.Connect(measured.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("camera_twist"),
                    kinematic_camera.GetInputPort("camera_twist"))
    diagram = build_diagram(builder, scene_graph, extractor, hooks)
    return FreeCameraLoop(kinematic_camera, controller, scenario=scenario,
                          camera_model=camera_model, law=law, diagram=diagram,
                          point_camera=point_camera, extractor=extractor,
                          build_time_s=time.perf_counter() - start, hooks=hooks)


def run_free_camera(scenario: FreeCameraScenario, progress=None, hooks=()) -> RunResult:
    """Builds and runs ``scenario`` with ``hooks``; returns its metrics and time series.
    ``progress(t, max_time)`` is called about once per simulated second when given."""
    return run_loop(build_free_camera(scenario, hooks), progress)
