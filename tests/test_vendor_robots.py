"""Vendor robots offline: the Panda, UR5 and xArm7 built-ins (example-robot-data's URDFs, their
meshes converted) servo on both cameras, and the camera pose over a run is the vendor's
published kinematics (Franka's for the Panda, Universal Robots' for the UR5)."""

import math
import re

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from diagrams.notebook import load_scenario, run_scenario

# Franka Emika's published (Craig, modified) DH parameters of the Panda, joint by joint
# (a [m], d [m], alpha [rad]), then the flange: 0.107 m along the last axis.
# Source: Franka Control Interface documentation, "Robot and interface specifications".
FRANKA_DH = ((0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
             (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
             (0.088, 0.0, math.pi / 2))
FLANGE_D = 0.107
# Universal Robots' published (standard) DH parameters of the UR5 (d [m], a [m], alpha [rad]).
# Source: Universal Robots, "DH parameters for calculations of kinematics and dynamics".
UR5_DH = ((0.089159, 0.0, math.pi / 2), (0.0, -0.425, 0.0), (0.0, -0.39225, 0.0),
          (0.10915, 0.0, math.pi / 2), (0.09465, 0.0, -math.pi / 2), (0.0823, 0.0, 0.0))
# The URDF's base_link, which the base pose places, is the DH base turned by pi about z (the
# ROS-Industrial convention: its `base` frame is the DH base).
X_BASELINK_DHBASE = RigidTransform(RotationMatrix.MakeZRotation(math.pi))
BUILTINS = {"panda": ("panda-eye-in-hand", 7), "ur5": ("ur5-eye-in-hand", 6),
            "xarm7": ("xarm7-eye-in-hand", 7)}


def franka_flange(q) -> RigidTransform:
    """X_BF by the published table: Rot_x(alpha) Trans_x(a) Rot_z(q_i) Trans_z(d) per joint."""
    X = RigidTransform()
    for (a, d, alpha), angle in zip(FRANKA_DH, q):
        X = X @ RigidTransform(RotationMatrix.MakeXRotation(alpha), [a, 0, 0]) @ RigidTransform(
            RotationMatrix.MakeZRotation(angle), [0, 0, d])
    return X @ RigidTransform([0, 0, FLANGE_D])


def ur5_flange(q) -> RigidTransform:
    """X_{DH base, tool0} by the table: Rot_z(q_i) Trans_z(d) Trans_x(a) Rot_x(alpha)."""
    X = RigidTransform()
    for (d, a, alpha), angle in zip(UR5_DH, q):
        X = X @ RigidTransform(RotationMatrix.MakeZRotation(angle), [0, 0, d]) @ RigidTransform(
            RotationMatrix.MakeXRotation(alpha), [a, 0, 0])
    return X


@pytest.fixture(scope="module")
def synthetic_runs():
    return {robot: run_scenario(name, {"camera.kind": "synthetic"})
            for robot, (name, _) in BUILTINS.items()}


@pytest.mark.slow
@pytest.mark.parametrize("robot", BUILTINS)
@pytest.mark.parametrize("camera", ["synthetic", "rendered"])
def test_a_vendor_builtin_converges(synthetic_runs, robot, camera):
    name, joints = BUILTINS[robot]
    result = synthetic_runs[robot] if camera == "synthetic" else run_scenario(name)
    assert result.metrics["status"] == "converged"
    assert result.metrics["final_error_px"] < 0.5
    assert result.series["q"].shape[1] == result.series["tau"].shape[1] == joints  # the arm's


@pytest.mark.slow
@pytest.mark.parametrize("robot, chain", [("panda", franka_flange),
                                          ("ur5", lambda q: X_BASELINK_DHBASE @ ur5_flange(q))])
def test_the_camera_pose_is_the_vendors_published_kinematics(synthetic_runs, robot, chain):
    series = synthetic_runs[robot].series
    scenario = load_scenario(BUILTINS[robot][0])
    X_WB = scenario.robot.base_pose.GetDeterministicValue()
    X_FC = scenario.camera_mount.GetDeterministicValue()
    for k in range(0, len(series["t"]), 5):
        X_WC = X_WB @ chain(series["q"][k]) @ X_FC
        np.testing.assert_allclose(series["camera_position"][k], X_WC.translation(), atol=1e-9)
        np.testing.assert_allclose(series["camera_rotation"][k], X_WC.rotation().matrix(),
                                   atol=1e-9)


def test_the_panda_loads_without_drakes_warnings(caplog, tmp_path, monkeypatch):
    """Its URDF's <safety_controller> tags (ROS's soft limits), which Drake ignores with a
    warning per joint, are left out of the converted copy; the user's file keeps them."""
    from diagrams.scenarios.eye_in_hand import build_eye_in_hand

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # converted anew
    with caplog.at_level("WARNING"):
        build_eye_in_hand(load_scenario("panda-eye-in-hand", {"camera.kind": "synthetic"}))
    assert not [record for record in caplog.records if record.name.startswith("drake")]
    copies = list((tmp_path / "ibvs" / "meshes" / "models").glob("panda-*.urdf"))
    assert len(copies) == 1 and "safety_controller" not in copies[0].read_text()


# The arms of example-robot-data and the frame a camera would go on (docs/robots.md's table).
VENDOR_ARMS = (("Franka Panda", "panda_description/urdf/panda.urdf", "panda_link8"),
               ("Universal Robots UR3", "ur_description/urdf/ur3_robot.urdf", "tool0"),
               ("Universal Robots UR5", "ur_description/urdf/ur5_robot.urdf", "tool0"),
               ("Universal Robots UR10", "ur_description/urdf/ur10_robot.urdf", "tool0"),
               ("UFACTORY xArm7", "xarm_description/urdf/xarm7.urdf", "link_eef"),
               ("Kinova Jaco 2 (6 DOF)", "kinova_description/robots/kinova.urdf",
                "j2s6s200_end_effector"),
               ("Unitree Z1", "z1_description/urdf/z1.urdf", "link06"),
               ("SO-ARM100", "so_arm_description/urdf/so100.urdf", "gripper"),
               ("SO-ARM101", "so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
               ("PAL Tiago (no hand)", "tiago_description/robots/tiago_no_hand.urdf",
                "arm_7_link"),
               ("PAL Talos, left arm", "talos_data/robots/talos_left_arm.urdf",
                "arm_left_7_link"))
TABLE_START, TABLE_END = "<!-- vendor arms: start -->", "<!-- vendor arms: end -->"


def vendor_arm_table() -> str:
    """Each arm tried as robot.model (offline, as here): loads, with its arm joints, or the
    one line it is refused with."""
    from diagrams.plants.robots import RobotConfig, add_robot
    from ibvs.validation import FieldError
    from pydrake.multibody.plant import MultibodyPlant
    rows = ["| arm | `robot.model` (`package://example-robot-data/robots/...`), "
            "`flange_frame` | here |", "|---|---|---|"]
    for name, path, flange in VENDOR_ARMS:
        plant = MultibodyPlant(0.0)
        try:
            arm = add_robot(plant, RobotConfig(
                model=f"package://example-robot-data/robots/{path}", flange_frame=flange))
            said = f"loads: {len(arm.arm_joints)} arm joints"
        except FieldError as error:
            drake = re.search(r":(\d+): error: (.*)", str(error))
            said = (f"refused by Drake's parser, line {drake[1]}: {drake[2]}" if drake
                    else f"refused: {error}")
        rows.append(f"| {name} | `{path}`, `{flange}` | {said} |")
    return "\n".join(rows) + "\n"


@pytest.mark.slow  # converts the meshes of eleven arms on a cold cache
def test_docs_robots_says_which_vendor_arms_load():
    from pathlib import Path
    text = (Path(__file__).parents[1] / "docs" / "robots.md").read_text()
    table = text.split(TABLE_START)[1].split(TABLE_END)[0].strip("\n") + "\n"
    assert table == vendor_arm_table(), "docs/robots.md's table is:\n" + vendor_arm_table()
