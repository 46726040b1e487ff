"""The scenario of ibvs_loop.py as a Drake diagram, wired by hand: a camera body that
integrates the twist, an exact pinhole camera, and the IBVS controller sampled every 0.04 s
(python examples/ibvs_diagram.py). `diagrams.run_scenario("visp-4pts")` builds this loop
(with its records and the rules that end a run) from diagrams/scenarios/builtin/visp-4pts.yaml.
"""
import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from cameras.synthetic import SyntheticPointCamera
from diagrams.systems.ibvs_controller import IbvsController
from diagrams.systems.kinematic_camera import KinematicCamera
from ibvs.camera import PinholeCamera
from ibvs.convergence import ConvergenceTest
from ibvs.ibvs_law import IbvsLaw, IbvsSettings

PERIOD = 0.04
p_TP = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])  # m
camera = PinholeCamera(width=640, height=480, fx=800, fy=800, cx=319.5, cy=239.5)
seen = camera.observe(p_TP, np.eye(3), np.array([0, 0, -0.75]))  # from the desired pose
s_desired, Z_desired = seen[:8], seen[8:12]
law = IbvsLaw(IbvsSettings(gain=0.5, interaction="current"), s_desired, Z_desired)
axis = np.array([-1.0, 1.0, -5.0]) / np.sqrt(27.0)
X_TC0 = RigidTransform(RotationMatrix(AngleAxis(np.radians(51.96152422706632), axis)),
                       [-0.2428447698970662, 0.0983553890621852, -0.9817599682081497])

builder = DiagramBuilder()
body = builder.AddNamedSystem("camera_body", KinematicCamera(X_TC0, PERIOD))
eye = builder.AddNamedSystem("camera", SyntheticPointCamera(p_TP, camera))
controller = builder.AddNamedSystem("controller", IbvsController(
    law, PERIOD, convergence=ConvergenceTest(camera, s_desired, tolerance=1e-12)))
builder.Connect(body.GetOutputPort("X_WC"), eye.GetInputPort("X_WC"))
for name in ("features", "depths", "visible"):
    builder.Connect(eye.GetOutputPort(name), controller.GetInputPort(name))
builder.Connect(controller.GetOutputPort("camera_twist"), body.GetInputPort("camera_twist"))
diagram = builder.Build()

simulator = Simulator(diagram)
context = controller.GetMyContextFromRoot(simulator.get_context())
for k in range(1, 10_000):
    simulator.AdvanceTo(k * PERIOD)  # the controller's update at k T is taken at the next step
    if controller.GetOutputPort("converged").Eval(context)[0] > 0.5:
        break
X_TC = body.GetOutputPort("X_WC").Eval(body.GetMyContextFromRoot(simulator.get_context()))
print(f"converged after {k - 1} iterations; camera at {np.round(X_TC.translation(), 6) + 0.0} m")
