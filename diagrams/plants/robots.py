"""The manipulator plants: the textbook's spherical RRP arm and a 6-DOF (UR5) arm with a camera.

Both are SDF files shipped in ``diagrams/plants/models`` (nothing is fetched at run time). Each
``add_*`` function parses its model into a (not yet finalized) ``MultibodyPlant``, welds the base
to the world at ``X_WBase`` and returns an ``Arm`` naming the model instance and the frames a
diagram needs. Joint-limit checks live here too, so every scenario rejects a bad initial state
the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex
from ibvs.validation import FieldError

MODELS = Path(__file__).resolve().parent / "models"
SPHERICAL_ARM_SDF = MODELS / "spherical_arm.sdf"
SIX_DOF_ARM_SDF = MODELS / "six_dof_arm.sdf"

# The spherical arm's book parameters (Examples 6.6 to 6.10), as written in its SDF.
SPHERICAL_ARM_MASS = 10.0  # m1 = m2 = m3 [kg]
SPHERICAL_ARM_D_PQ = 0.1  # offset from the z0 axis to q [m]
SPHERICAL_ARM_Y_QC2 = 0.05  # from q to the centre of mass c2 of link 2, towards z0 [m]
SPHERICAL_ARM_D_OP = 0.1  # height of p above o [m]

# A working posture of the 6-DOF arm (rad): where bandwidth gains are tuned and the chapter-6
# tracking runs of the 6-DOF arm oscillate.
SIX_DOF_POSTURE = (0.3, -1.2, 1.4, -1.6, -1.5, 0.2)


@dataclass
class Arm:
    """A manipulator in a plant: its model instance and named frames.

    ``tool`` is the frame a task or camera is attached to: the book's frame 3 at the tip r
    (spherical arm) or the camera frame C (6-DOF arm; its flange when it carries no camera). ``flange`` is the 6-DOF arm's flange F
    (the spherical arm's tip frame, there).
    """

    model_instance: ModelInstanceIndex
    base: Frame
    flange: Frame
    tool: Frame


def _add_model(plant: MultibodyPlant, sdf: Path, X_WBase: RigidTransform):
    (instance,) = Parser(plant).AddModels(str(sdf))
    base = plant.GetFrameByName("base", instance)
    plant.WeldFrames(plant.world_frame(), base, X_WBase)
    return instance, base


def add_spherical_arm(plant: MultibodyPlant, X_WBase: RigidTransform | None = None) -> Arm:
    """Adds the spherical RRP arm; ``tool`` and ``flange`` are frame 3 (link3) at the tip r."""
    instance, base = _add_model(plant, SPHERICAL_ARM_SDF, X_WBase or RigidTransform())
    tip = plant.GetFrameByName("link3", instance)
    return Arm(instance, base, tip, tip)


def add_six_dof_arm(plant: MultibodyPlant, X_FC: RigidTransform | None = None,
                    X_WBase: RigidTransform | None = None) -> Arm:
    """Adds the 6-DOF arm and, when the camera mount ``X_FC`` is given, a frame ``camera``
    fixed to its flange F there."""
    instance, base = _add_model(plant, SIX_DOF_ARM_SDF, X_WBase or RigidTransform())
    flange = plant.GetFrameByName("flange", instance)
    if X_FC is None:
        return Arm(instance, base, flange, flange)
    camera = plant.AddFrame(FixedOffsetFrame("camera", flange, X_FC, instance))
    return Arm(instance, base, flange, camera)


def require_within_limits(plant: MultibodyPlant, name: str, value, kind: str) -> np.ndarray:
    """Returns ``value`` as an array if it has the plant's size and lies within its limits.

    ``kind`` is ``position`` (q against the joint limits) or ``velocity`` (v against the speed
    limits); the ValueError names ``name``, the entry and the allowed range.
    """
    limits = {
        "position": (plant.num_positions(), plant.GetPositionLowerLimits,
                     plant.GetPositionUpperLimits),
        "velocity": (plant.num_velocities(), plant.GetVelocityLowerLimits,
                     plant.GetVelocityUpperLimits),
    }
    size, get_lower, get_upper = limits[kind]
    value = np.asarray(value, dtype=float)
    if value.shape != (size,):
        raise FieldError(f"{name}", f"must have {size} entries (got shape {value.shape})")
    lower, upper = get_lower(), get_upper()
    outside = np.flatnonzero(~((value >= lower) & (value <= upper)))
    if outside.size:
        i = outside[0]
        raise FieldError(f"{name}[{i}]", f"must be within the {kind} limits [{lower[i]:g}, "
                         f"{upper[i]:g}] (got {value[i]:g})")
    return value


def prismatic_positions(plant: MultibodyPlant) -> np.ndarray:
    """Which of the plant's positions (nq,) a prismatic joint moves (the others turn: rad)."""
    prismatic = np.zeros(plant.num_positions(), dtype=bool)
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_positions() and joint.type_name() == "prismatic":
            prismatic[joint.position_start()] = True
    return prismatic
