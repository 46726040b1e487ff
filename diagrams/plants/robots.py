"""The manipulator plants: any arm Drake's parser reads (``RobotConfig``: a URDF, SDF or MJCF
file, with its packages, base and flange frames), and the two shipped in
``diagrams/plants/models`` (nothing is fetched at run time): the textbook's spherical RRP arm
and a 6-DOF (UR5-like) arm, the built-in robot (``package://ibvs/six_dof_arm.sdf``).

Each ``add_*`` function parses its model into a (not yet finalized) ``MultibodyPlant``, welds
the base to the world and returns an ``Arm`` naming the model instance and the frames a diagram
needs. Joint-limit checks live here too, so every scenario rejects a bad initial state the same
way.
"""


import contextlib
import importlib.metadata
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex

from diagrams.plants.meshes import package_path, readable_model
from ibvs.files import read_text_file
from ibvs.validation import FieldError

MODELS = Path(__file__).resolve().parent / "models"
SPHERICAL_ARM_SDF = MODELS / "spherical_arm.sdf"
SIX_DOF_ARM_SDF = MODELS / "six_dof_arm.sdf"
PACKAGE = "ibvs"  # package://ibvs/... names the shipped models
BUILTIN_ROBOT = f"package://{PACKAGE}/{SIX_DOF_ARM_SDF.name}"
MODEL_SUFFIXES = (".urdf", ".sdf", ".xml")  # .xml: MJCF
# Vendor models offline (Franka Panda, UR, xArm, ...): PyPI's example-robot-data, whose URDFs
# name their meshes package://example-robot-data/robots/...
VENDOR_PACKAGE = "example-robot-data"
DRAKE_ASSERTION = re.compile(r"Failure at \S+ in ")  # its source file, in Drake's build tree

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
    arm_joints: tuple[str, ...] = ()  # the joints the servo moves
    nominal: dict = field(default_factory=dict)  # joint -> position: an SRDF's named posture


@dataclass
class RobotConfig:
    """The `robot:` section of an arm scenario: which model, and how it stands in the world.

    ``model``: a file path or a `package://` URL of a URDF, SDF or MJCF (.xml) file;
    ``package_xml``: package.xml files to add to the package map; ``packages``: ``{name:
    folder}`` for packages without one. ``base_frame`` (empty: the model's root body) is welded
    to the world at ``base_pose`` (X_WB); ``flange_frame`` carries the camera. ``q0`` (rad for a
    revolute joint, m for a prismatic one; empty: the scenario's default posture) is the initial
    posture of every joint in the model's order. ``arm_joints``: the joints the servo moves
    (empty: every movable joint between the base and the flange); the others (a gripper's) are
    held where they start and are not logged. STL and DAE meshes are converted once
    (``diagrams.plants.meshes``); joints without an actuator get one with the model's effort
    limit."""

    model: str = BUILTIN_ROBOT
    package_xml: list[str] = field(default_factory=list)
    packages: dict[str, str] = field(default_factory=dict)
    base_frame: str = ""
    base_pose: Transform = field(default_factory=lambda: Transform(RigidTransform()))
    flange_frame: str = "flange"
    arm_joints: list[str] = field(default_factory=list)
    q0: list[float] = field(default_factory=list)

    @property
    def builtin(self) -> bool:
        return self.model == BUILTIN_ROBOT


def add_robot(plant: MultibodyPlant, robot: RobotConfig,
              X_FC: RigidTransform | None = None) -> Arm:
    """Adds the arm ``robot`` names and, when the camera mount ``X_FC`` is given, a frame
    ``camera`` fixed to its flange there. Every movable joint must be a revolute or prismatic
    joint between the base and the flange. Raises a FieldError naming the `robot.` field."""
    parser = Parser(plant)
    packages = parser.package_map()
    add_packages(packages, robot)
    path = model_file(robot.model, packages)
    read = readable_model(path, packages)
    with drake_errors("robot.model", path, read):
        return add_model(plant, parser, robot, path, read, X_FC)


@contextlib.contextmanager
def drake_errors(field: str, path, read=None):
    """Drake's error on the user's file ``path`` (a RuntimeError, or a C++ assertion, which
    pydrake raises as SystemExit) as a FieldError ``<field>: <path>: <Drake's message>`` on one
    line; ``read``: the copy of ``path`` that Drake read, named as ``path``."""
    try:
        yield
    except (RuntimeError, SystemExit) as error:
        message = DRAKE_ASSERTION.sub("Failure in ", " ".join(str(error).split()))
        if read is not None:
            message = message.replace(str(read), str(path))
        if not message.startswith(f"{path}:"):
            message = f"{path}: {message}"
        raise FieldError(field, message) from None


def add_packages(packages, robot: RobotConfig) -> None:
    """Adds ours (``ibvs``, example-robot-data's) and the robot's packages to ``packages``,
    Drake's PackageMap; a package whose name is taken is a FieldError naming its field."""
    owners = {name: "Drake" for name in packages.GetPackageNames()}
    owners[PACKAGE] = "this project's models"
    packages.Add(PACKAGE, str(MODELS))
    vendor = vendor_models()
    if vendor is not None:
        owners[VENDOR_PACKAGE] = "the vendor models (example-robot-data)"
        packages.Add(VENDOR_PACKAGE, str(vendor))
    for index, xml in enumerate(robot.package_xml):
        field_name = f"robot.package_xml[{index}]"
        if not Path(xml).is_file():
            raise FieldError(field_name, f"is not a file (got {xml})")
        found = PackageMap.MakeEmpty()
        with drake_errors(field_name, xml):
            found.AddPackageXml(str(xml))
        add_package(packages, found, field_name, owners)
    for name, folder in robot.packages.items():
        field_name = f"robot.packages.{name}"
        if not Path(folder).is_dir():
            raise FieldError(field_name, f"is not a folder (got {folder})")
        found = PackageMap.MakeEmpty()
        found.Add(name, str(folder))
        add_package(packages, found, field_name, owners)


def add_package(packages, found, field_name: str, owners: dict) -> None:
    """Adds the package map ``found`` (the one package ``field_name`` gives) to ``packages``;
    ``owners``: who gave each name there (a field, Drake, this project)."""
    (name,) = found.GetPackageNames()
    try:
        packages.AddMap(found)  # refuses a name it holds for another folder
    except RuntimeError:
        raise FieldError(field_name, f"the package name {name!r} is taken by "
                         f"{owners.get(name, 'Drake')}: give the package another name "
                         f"(got {found.GetPath(name)})") from None
    owners[name] = field_name


def add_model(plant: MultibodyPlant, parser: Parser, robot: RobotConfig, path: Path,
              read: Path, X_FC: RigidTransform | None) -> Arm:
    """``add_robot``'s model: Drake parses the file ``read`` (``path``, its meshes made
    readable) and the arm is made of it."""
    instances = parser.AddModels(str(read))
    if len(instances) != 1:
        raise FieldError("robot.model", f"must hold one model (got {len(instances)})")
    (instance,) = instances
    X_WB = robot.base_pose.GetDeterministicValue()
    welded = unweld_from_world(plant, instance)  # a URDF's own "world" link and weld
    if welded is not None:
        frame, X_BF = welded
        if robot.base_frame and robot.base_frame != frame.body().name():
            raise FieldError("robot.base_frame", f"the model welds {frame.body().name()} to the "
                             f"world itself: leave base_frame empty (got {robot.base_frame})")
        base = frame.body().body_frame()
        plant.WeldFrames(plant.world_frame(), frame, X_WB @ X_BF)
    else:
        base = model_frame(plant, instance, robot.base_frame, "robot.base_frame") \
            if robot.base_frame else root_body(plant, instance).body_frame()
        attached = [plant.get_joint(j) for j in plant.GetJointIndices(instance)
                    if plant.get_joint(j).child_body().index() == base.body().index()]
        if attached:
            raise FieldError("robot.base_frame", f"must be on the model's root body, free in "
                             f"the file (got {base.name()}, moved by the joint "
                             f"{attached[0].name()})")
        plant.WeldFrames(plant.world_frame(), base, X_WB)
    flange = model_frame(plant, instance, robot.flange_frame, "robot.flange_frame")
    add_missing_actuators(plant, instance, path)
    joints = arm_joints(plant, instance, flange, robot.arm_joints)
    nominal = srdf_posture(path)
    if X_FC is None:
        return Arm(instance, base, flange, flange, joints, nominal)
    camera = plant.AddFrame(FixedOffsetFrame("camera", flange, X_FC, instance))
    return Arm(instance, base, flange, camera, joints, nominal)


def srdf_posture(model: Path) -> dict:
    """The first named posture (<group_state>) of the model's SRDF, found as MoveIt's packages
    keep it (`../srdf/<name>.srdf`, or beside the model): joint name -> position."""
    for srdf in (model.parent.parent / "srdf" / f"{model.stem}.srdf",
                 model.with_suffix(".srdf")):
        if srdf.is_file():
            state = re.search(r"<group_state\b.*?</group_state>",
                              read_text_file(srdf, "robot.model"), flags=re.S)
            if state:
                return {name: float(value) for name, value in re.findall(
                    r'<joint\s+name="([^"]+)"\s+value="([^"]+)"', state[0])}
    return {}


def arm_joints(plant: MultibodyPlant, instance, flange: Frame, names: list[str]) -> tuple:
    """The movable joints ``names`` (checked), or every movable joint between the base and the
    flange, in the model's order."""
    movable = [plant.get_joint(j) for j in plant.GetJointIndices(instance)
               if plant.get_joint(j).num_velocities() > 0]
    if names:
        known = [joint.name() for joint in movable]
        for index, name in enumerate(names):
            if name not in known:
                raise FieldError(f"robot.arm_joints[{index}]", f"is not a movable joint of the "
                                 f"model (its movable joints: {', '.join(known)}; got {name})")
        return tuple(joint.name() for joint in movable if joint.name() in names)
    inboard = {int(plant.get_joint(j).child_body().index()): plant.get_joint(j)
               for j in plant.GetJointIndices(instance)}
    chain, body = set(), flange.body()
    while int(body.index()) in inboard:  # up from the flange to the base
        joint = inboard[int(body.index())]
        chain.add(joint.name())
        body = joint.parent_body()
    return tuple(joint.name() for joint in movable if joint.name() in chain)


def arm_positions(plant: MultibodyPlant, arm: Arm) -> np.ndarray:
    """Which of the plant's positions (nq,) are the arm's joints' (a finalized plant)."""
    return np.array([name in arm.arm_joints for name in joint_names(plant)], dtype=bool)


def arm_actuators(plant: MultibodyPlant, arm: Arm) -> np.ndarray:
    """Which of the plant's actuators (its actuation's entries) drive the arm's joints."""
    return np.array([plant.get_joint_actuator(index).joint().name() in arm.arm_joints
                     for index in plant.GetJointActuatorIndices()], dtype=bool)


def vendor_models() -> Path | None:
    """The folder of example-robot-data's models, where that distribution is installed."""
    try:
        distribution = importlib.metadata.distribution(VENDOR_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return None
    folder = Path(distribution.locate_file(f"cmeel.prefix/share/{VENDOR_PACKAGE}"))
    return folder if folder.is_dir() else None


def model_file(model: str, packages) -> Path:
    """The file ``model`` names (a path, or `package://name/...`)."""
    if model.startswith("package://"):
        path = package_path(model, packages, "robot.model", "")
    else:
        path = Path(model).expanduser()
    if not path.is_file():
        raise FieldError("robot.model", f"is not a file (got {model})")
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise FieldError("robot.model", f"must be a URDF (.urdf), SDF (.sdf) or MJCF (.xml) "
                         f"file (got {model})")
    return path


def model_frame(plant: MultibodyPlant, instance, name: str, field_name: str) -> Frame:
    if plant.HasFrameNamed(name, instance):
        return plant.GetFrameByName(name, instance)
    names = sorted(plant.get_frame(index).name() for index in plant.GetFrameIndices(instance))
    raise FieldError(field_name, f"the model has no frame {name!r}; its frames: "
                     f"{', '.join(n for n in names if n)}")


def unweld_from_world(plant: MultibodyPlant, instance):
    """Where the model welds itself to the world (a URDF's `world` link): removes that weld
    and returns (the frame it held, its pose in the world), so that base_pose can place the
    model; None when the model is free. A movable joint to the world is refused."""
    world = plant.world_body().index()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)
              if plant.get_joint(j).parent_body().index() == world]
    if not joints:
        return None
    joint = joints[0]
    if len(joints) > 1 or joint.type_name() != "weld":
        raise FieldError("robot.model", f"must be free, or welded to the world once (got the "
                         f"{joint.type_name()} joint {joint.name()} to the world)")
    frame, X_WJ = joint.frame_on_child(), joint.frame_on_parent().GetFixedPoseInBodyFrame()
    if plant.num_constraints():  # Drake removes no joint of a plant with constraints
        raise FieldError("robot.model", f"welds itself to the world (the joint {joint.name()}) "
                         f"and couples joints ({plant.num_constraints()} <mimic> or equality "
                         "constraints): Drake cannot then move it to base_pose; leave the "
                         "world link and its joint out of the file (base_pose places it)")
    plant.RemoveJoint(joint)
    return frame, X_WJ


def root_body(plant: MultibodyPlant, instance):
    """The model's body that no joint moves (its root)."""
    children = {int(plant.get_joint(j).child_body().index())
                for j in plant.GetJointIndices(instance)}
    roots = [plant.get_body(b) for b in plant.GetBodyIndices(instance) if int(b) not in children]
    if len(roots) != 1:
        raise FieldError("robot.base_frame", f"must be given: the model has {len(roots)} bodies "
                         f"that no joint moves ({', '.join(b.name() for b in roots)})")
    return roots[0]


def add_missing_actuators(plant: MultibodyPlant, instance, path: Path) -> None:
    """An actuator for each movable joint without one (a URDF joint without a
    <transmission>), with the effort limit the file gives it (none: unbounded); when some
    joints have one, every actuator is made again in the joints' order (the file's first,
    the added ones after, would make an actuation matrix that is not I), keeping its limit,
    gear ratio and rotor inertia."""
    existing = {int(plant.get_joint_actuator(a).joint().index()): plant.get_joint_actuator(a)
                for a in plant.GetJointActuatorIndices()  # (per instance: once finalized)
                if plant.get_joint_actuator(a).joint().model_instance() == instance}
    efforts = dict(re.findall(r'<joint\b[^>]*?\bname\s*=\s*"([^"]+)"(?:(?!</joint>).)*?'
                              r'<limit\b[^>]*?\beffort\s*=\s*"([^"]+)"',
                              read_text_file(path, "robot.model"), flags=re.S))
    movable = [plant.get_joint(index) for index in plant.GetJointIndices(instance)
               if plant.get_joint(index).num_velocities() > 0]
    for joint in movable:
        if int(joint.index()) not in existing and joint.type_name() not in ("revolute",
                                                                              "prismatic"):
            raise FieldError("robot.model", f"the joint {joint.name()} is a {joint.type_name()} "
                             "joint; an arm's movable joints must be revolute or prismatic")
    if all(int(joint.index()) in existing for joint in movable):
        return
    kept = {}
    for index, actuator in existing.items():
        kept[index] = (actuator.name(), actuator.effort_limit(), actuator.default_gear_ratio(),
                       actuator.default_rotor_inertia())
        plant.RemoveJointActuator(actuator)
    for joint in movable:
        name, effort, gear_ratio, rotor_inertia = kept.get(int(joint.index()), (
            joint.name(), float(efforts.get(joint.name(), "inf")) or np.inf, 1.0, 0.0))
        actuator = plant.AddJointActuator(name, joint, effort)
        actuator.set_default_gear_ratio(gear_ratio)
        actuator.set_default_rotor_inertia(rotor_inertia)


def add_spherical_arm(plant: MultibodyPlant, X_WBase: RigidTransform | None = None) -> Arm:
    """Adds the spherical RRP arm (``add_robot`` of its SDF); ``tool`` and ``flange`` are
    frame 3 (link3) at the tip r."""
    return add_robot(plant, RobotConfig(
        model=f"package://{PACKAGE}/{SPHERICAL_ARM_SDF.name}", flange_frame="link3",
        base_pose=Transform(X_WBase or RigidTransform())))


def add_six_dof_arm(plant: MultibodyPlant, X_FC: RigidTransform | None = None,
                    X_WBase: RigidTransform | None = None) -> Arm:
    """Adds the built-in 6-DOF arm (``add_robot`` of the default ``RobotConfig``) and, when the
    camera mount ``X_FC`` is given, a frame ``camera`` fixed to its flange F there."""
    return add_robot(plant, RobotConfig(base_pose=Transform(X_WBase or RigidTransform())), X_FC)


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
        raise FieldError(f"{name}[{i}]", f"must be within the {kind} limits of the joint "
                         f"{joint_names(plant)[i]}, [{lower[i]:g}, {upper[i]:g}] "
                         f"(got {value[i]:g})")
    return value


def joint_names(plant: MultibodyPlant) -> list[str]:
    """The name of the joint of each of the plant's positions (nq,)."""
    names = [""] * plant.num_positions()
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        for k in range(joint.num_positions()):
            names[joint.position_start() + k] = joint.name()
    return names


def prismatic_positions(plant: MultibodyPlant) -> np.ndarray:
    """Which of the plant's positions (nq,) a prismatic joint moves (the others turn: rad)."""
    prismatic = np.zeros(plant.num_positions(), dtype=bool)
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_positions() and joint.type_name() == "prismatic":
            prismatic[joint.position_start()] = True
    return prismatic
