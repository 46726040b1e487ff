"""The controller's own model of the arm: a plant made from what it believes (``robot:``, or
``controller.robot``; the mount ``controller.camera_mount``), never the world's. Its kinematics
turn the camera command into joint velocities and measure the camera's motion; a run on a real
arm would build the same plant beside the driver."""

import contextlib
import logging
from dataclasses import replace
from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame

from diagrams.plants.robots import Arm, RobotConfig, add_robot, joint_names
from ibvs.validation import FieldError, fields_of


class ControllerModel(NamedTuple):
    """The controller's ``plant`` (continuous, no geometry), its ``arm`` (whose ``tool`` is the
    believed camera frame) and the frame the target is fixed in (None: the world)."""

    plant: MultibodyPlant
    arm: Arm
    reference_frame: object | None


@contextlib.contextmanager
def parser_warnings_said():
    """Drake's warnings on a model the world's plant has read already (said once, not twice)."""
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        drake_log.setLevel(level)


def controller_model(robot: RobotConfig, q0: np.ndarray | None = None,
                     world_joints: list[str] | None = None, *,
                     X_FC: RigidTransform | None = None, X_FT: RigidTransform | None = None,
                     X_WC: RigidTransform | None = None,
                     believed_robot: RobotConfig | None = None) -> ControllerModel:
    """The model of ``believed_robot`` (None: ``robot``) at the posture ``q0`` (None: the
    model's own), with the camera at ``X_FC`` on the flange (eye-in-hand) or, given ``X_FT``
    and ``X_WC``, the target on the flange and the camera fixed in the world (eye-to-hand). A
    believed robot must have the world's joints, ``world_joints`` (None: not known), in their
    order (a FieldError naming ``controller.robot`` otherwise)."""
    plant = MultibodyPlant(time_step=0.0)
    if believed_robot is None:
        with parser_warnings_said():
            arm = add_robot(plant, robot, X_FC)
    else:
        with fields_of("controller"):
            arm = add_robot(plant, believed_robot, X_FC)
    reference = None
    if X_FT is not None:
        reference = plant.AddFrame(FixedOffsetFrame("target", arm.flange, X_FT,
                                                    arm.model_instance))
        arm = replace(arm, tool=plant.AddFrame(FixedOffsetFrame(
            "camera", plant.world_frame(), X_WC)))
    plant.Finalize()
    if (believed_robot is not None and world_joints is not None
            and joint_names(plant) != world_joints):
        raise FieldError("controller.robot", f"must have robot's joints, in its order "
                         f"({', '.join(world_joints)}; got {', '.join(joint_names(plant))})")
    if q0 is not None:
        plant.SetDefaultPositions(arm.model_instance, q0)
    return ControllerModel(plant, arm, reference)
