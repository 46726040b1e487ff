"""Configuration of the free-flying camera scenarios (chapter 7, section 7.2), and the built-in
named scenarios: `free-camera` (the default), the textbook's `example-7.1`, `example-7.2`, and
the rotations of `table-7-1`.

The shared fields are in ``diagrams.scenarios.ibvs``.
"""


import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from diagrams.scenarios.ibvs import CameraConfig, ControllerConfig, IbvsScenario

@dataclass
class FreeCameraScenario(IbvsScenario):
    """A free-flying camera servoing on points fixed in the target frame T (= world)."""

    name: str = "free-camera"
    camera_pose_initial: Transform = field(default_factory=lambda: _transform(
        [0.1, 0.0, -1.0], RotationMatrix.MakeZRotation(math.radians(45))))


def _transform(p, R: RotationMatrix) -> Transform:
    return Transform(RigidTransform(R, p))


def textbook_scenario(name: str, X_CfC0: RigidTransform, max_time: float = 100.0
                      ) -> FreeCameraScenario:
    """The geometry of Examples 7.1 to 7.3: points at (+-4, +-4, 8) in the final camera frame Cf,
    focal length 1 (normalized coordinates are image coordinates), an unbounded image, and the
    initial camera C0 at ``X_CfC0``. The target frame T is centred on the points with the final
    camera at (0, 0, -8)."""
    X_TCf = RigidTransform([0.0, 0.0, -8.0])
    return FreeCameraScenario(
        name=name,
        target_points=[[4.0, 4.0, 0.0], [4.0, -4.0, 0.0], [-4.0, -4.0, 0.0], [-4.0, 4.0, 0.0]],
        camera_pose_desired=Transform(X_TCf),
        camera_pose_initial=Transform(X_TCf @ X_CfC0),
        camera=CameraConfig(width=2001, height=2001, fx=1000.0, fy=1000.0, cx=1000.0,
                            cy=1000.0, bounded_image=False),
        controller=ControllerConfig(gain=1.0, period=0.0, tolerance=1e-6),
        max_time=max_time)


def example_7_1(angle: float = math.pi / 4) -> FreeCameraScenario:
    """Example 7.1 (and 7.3 for other angles): a rotation about the optical axis."""
    return textbook_scenario(f"example-7.1-rot{math.degrees(angle):g}deg",
                             RigidTransform(RotationMatrix.MakeZRotation(angle)))


def example_7_2(D: float = 8.0) -> FreeCameraScenario:
    """Example 7.2: rotated by pi/4 about x_c(tf) and offset by (0, D/sqrt2, D - D/sqrt2)."""
    offset = [0.0, D / math.sqrt(2.0), D - D / math.sqrt(2.0)]
    scenario = textbook_scenario(
        "example-7.2", RigidTransform(RotationMatrix.MakeXRotation(math.pi / 4), offset))
    return scenario


def example_7_2_rendered(D: float = 8.0, scale: float = 0.05) -> FreeCameraScenario:
    """Example 7.2's geometry (offset ``D``) scaled by ``scale`` (default: the 8 x 8 square at
    depth 8 becomes 0.4 m x 0.4 m at 0.4 m) for a real 640 x 480 camera with fx = fy = 300 px
    (the desired points at +-150 px), rendered, sampled at 25 Hz."""
    book = example_7_2(D)
    X_TC0 = book.camera_pose_initial.GetDeterministicValue()
    return FreeCameraScenario(
        name="example-7.2-rendered",
        target_points=(scale * np.asarray(book.target_points)).tolist(),
        camera_pose_desired=Transform(RigidTransform([0.0, 0.0, -8.0 * scale])),
        camera_pose_initial=Transform(RigidTransform(X_TC0.rotation(),
                                                     scale * X_TC0.translation())),
        camera=CameraConfig(kind="rendered", fx=300.0, fy=300.0),
        controller=ControllerConfig(gain=0.5, period=0.04, tolerance_px=0.5),
        max_time=60.0)


TABLE_7_1_ANGLES = (math.pi / 4, math.pi / 2, 3 * math.pi / 4, 7 * math.pi / 8,
                    99 * math.pi / 100)
