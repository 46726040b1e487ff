"""Bring your own robot: a URDF the test writes itself (a gantry: three prismatic joints and a
three-revolute wrist, an STL mesh named by `package://`, no <transmission>, and a finger off
the arm, held and not logged) servos to convergence, the logged camera pose is base_pose . FK(q) . camera_mount at every sample, the
STL mesh is converted once into the cache, the same gantry in MJCF servos alike, and a bad
robot is one line naming the field."""

import hashlib
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from diagrams.cli.main import main
from diagrams.plants import meshes
from diagrams.plants.robots import RobotConfig, add_robot
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario

# (name, type, parent, child, axis, lower, upper, effort); the wrist's last joint turns the
# tool so that its z axis (the camera's optical axis) looks down.
JOINTS = (("slide_x", "prismatic", "base", "x", "1 0 0", -1.0, 0.0, 500),
          ("slide_y", "prismatic", "x", "y", "0 1 0", -0.5, 0.5, 500),
          ("lift", "prismatic", "y", "z", "0 0 1", 0.2, 1.2, 500),
          ("yaw", "revolute", "z", "yaw", "0 0 1", -3.1, 3.1, 50),
          ("pitch", "revolute", "yaw", "pitch", "0 1 0", -1.5, 1.5, 50),
          ("roll", "revolute", "pitch", "tool", "1 0 0", -3.1, 3.1, 50))
Q0 = [-0.45, -0.1, 0.8, 0.4, 0.1, -0.1]  # m, m, m, rad, rad, rad: the dots in view
BASE_POSE = {"translation": [-0.05, 0.0, 0.0]}


FINGER = ('<link name="finger"><inertial><mass value="0.1"/><inertia ixx="0.001" iyy="0.001" '
          'izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link><joint name="finger" '
          'type="prismatic"><parent link="tool"/><child link="finger"/><origin xyz="0.03 0 0"/>'
          '<axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>')


def gantry_urdf(folder, finger: bool = False, joints=JOINTS) -> str:
    """Writes the gantry's URDF (with a finger on its tool: a joint off the arm's chain; with
    ``joints``, other joints than its own) and its STL mesh in ``folder``; returns the URDF's
    path."""
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    trimesh.creation.box([0.06, 0.06, 0.06]).export(folder / "meshes" / "wrist.stl")

    def link(name):
        geometry = ('<mesh filename="package://gantry/meshes/wrist.stl"/>' if name == "tool"
                    else '<box size="0.04 0.04 0.04"/>')
        return (f'<link name="{name}"><inertial><mass value="1.0"/><inertia ixx="0.01" '
                f'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
                f"<visual><geometry>{geometry}</geometry></visual></link>")

    def joint(name, kind, parent, child, axis, lower, upper, effort):
        rpy = f"{math.pi} 0 0" if name == "roll" else "0 0 0"
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="0 0 0" rpy="{rpy}"/><axis xyz="{axis}"/>'
                f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="2"/></joint>')

    links = ["base"] + [j[3] for j in joints]
    text = "\n".join(['<?xml version="1.0"?>', '<robot name="gantry">', *map(link, links),
                      *(joint(*j) for j in joints), *([FINGER] if finger else []), "</robot>"])
    (folder / "gantry.urdf").write_text(text)
    return str(folder / "gantry.urdf")


def gantry_mjcf(folder) -> str:
    """Writes the same gantry in MJCF (MuJoCo's format: nested bodies, each with the joint that
    moves it, ranges in rad, no actuators) in ``folder``; returns its path."""
    inertial = '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
    kinds = {"prismatic": "slide", "revolute": "hinge"}
    body = f'<body name="base">{inertial}'
    for name, kind, _, child, axis, lower, upper, _ in JOINTS:
        turn = ' euler="3.141592653589793 0 0"' if name == "roll" else ""
        body += (f'<body name="{child}"{turn}><joint name="{name}" type="{kinds[kind]}" '
                 f'axis="{axis}" range="{lower} {upper}" limited="true"/>{inertial}')
    body += "</body>" * (len(JOINTS) + 1)
    (folder / "gantry.xml").write_text('<mujoco model="gantry"><compiler angle="radian"/>'
                                       f"<worldbody>{body}</worldbody></mujoco>")
    return str(folder / "gantry.xml")


@pytest.fixture
def robot(tmp_path, monkeypatch):
    """The gantry's `robot:` section, with an empty mesh cache of its own."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return {"model": gantry_urdf(tmp_path / "gantry"), "packages": {"gantry": str(
        tmp_path / "gantry")}, "flange_frame": "tool", "q0": Q0, "base_pose": BASE_POSE}


def scenario_of(robot: dict, camera: str):
    return load_scenario("eye-in-hand", scenario_text=yaml.safe_dump(
        {"robot": robot, "camera": {"kind": camera}}))


def camera_pose_by_kinematics(robot: dict, scenario, q) -> RigidTransform:
    """X_WC = base_pose . FK(q) . camera_mount, by a plant of its own."""
    plant = MultibodyPlant(0.0)
    config = scenario.robot
    arm = add_robot(plant, config)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return arm.flange.CalcPoseInWorld(context) @ scenario.camera_mount.GetDeterministicValue()


@pytest.mark.slow
@pytest.mark.parametrize("camera", ["synthetic", "rendered"])
def test_a_urdf_of_the_users_servos_to_convergence(robot, camera):
    scenario = scenario_of(robot, camera)
    result = run(scenario)
    assert result.metrics["status"] == "converged", result.metrics["status"]
    assert result.metrics["final_error_px"] < 0.5
    series = result.series
    assert series["q"].shape[1] == 6 and series["tau"].shape[1] == 6
    np.testing.assert_array_equal(series["joint_is_prismatic"], [1, 1, 1, 0, 0, 0])
    for k in range(0, len(series["t"]), 10):
        X_WC = camera_pose_by_kinematics(robot, scenario, series["q"][k])
        np.testing.assert_allclose(series["camera_position"][k], X_WC.translation(), atol=1e-9)
        np.testing.assert_allclose(series["camera_rotation"][k], X_WC.rotation().matrix(),
                                   atol=1e-9)


@pytest.mark.slow
def test_a_joint_off_the_arm_is_held_where_it_starts(robot, tmp_path):
    robot = {**robot, "model": gantry_urdf(tmp_path / "gantry", finger=True), "q0": Q0 + [0.02]}
    result = run(scenario_of(robot, "synthetic"))
    assert result.metrics["status"] == "converged"
    assert result.series["q"].shape[1] == result.series["tau"].shape[1] == 6  # not the finger


def test_arm_joints_are_the_chain_to_the_flange_or_the_ones_named(robot, tmp_path):
    model = gantry_urdf(tmp_path / "gantry", finger=True)
    config = RobotConfig(model=model, packages=robot["packages"], flange_frame="tool")
    assert add_robot(MultibodyPlant(0.0), config).arm_joints == tuple(j[0] for j in JOINTS)
    config.arm_joints = ["roll", "slide_x"]
    assert add_robot(MultibodyPlant(0.0), config).arm_joints == ("slide_x", "roll")
    config.arm_joints = ["elbow"]
    with pytest.raises(ValueError, match=r"robot.arm_joints\[0\]: is not a movable joint.*"
                                         r"slide_x, slide_y, lift, yaw, pitch, roll, finger"):
        add_robot(MultibodyPlant(0.0), config)


@pytest.mark.slow
def test_the_gantry_in_mjcf_servos_as_the_urdf_does(robot, tmp_path):
    urdf = run(scenario_of(robot, "synthetic"))
    mjcf = run(scenario_of({**robot, "model": gantry_mjcf(tmp_path)}, "synthetic"))
    assert mjcf.metrics["status"] == urdf.metrics["status"] == "converged"
    assert mjcf.metrics["iterations"] == urdf.metrics["iterations"]
    np.testing.assert_allclose(mjcf.metrics["q_final"], urdf.metrics["q_final"], atol=1e-9)


def test_the_gantry_stands_where_base_pose_puts_it(robot):
    scenario = scenario_of(robot, "synthetic")
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, scenario.robot)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q0)
    X_WF = arm.flange.CalcPoseInWorld(context)
    # The slides add to the base's place; yaw, pitch and roll (turned by pi) the tool's frame.
    np.testing.assert_allclose(X_WF.translation(), [-0.05 - 0.45, -0.1, 0.8], atol=1e-12)
    expected = RollPitchYaw(0, 0, Q0[3]).ToRotationMatrix() @ RollPitchYaw(
        0, Q0[4], 0).ToRotationMatrix() @ RollPitchYaw(math.pi + Q0[5], 0, 0).ToRotationMatrix()
    np.testing.assert_allclose(X_WF.rotation().matrix(), expected.matrix(), atol=1e-12)
    # No <transmission>: an actuator per joint, with the file's effort limits.
    np.testing.assert_array_equal(plant.GetEffortUpperLimits(), [500, 500, 500, 50, 50, 50])


def test_a_mesh_is_converted_once_and_again_when_it_changes(robot, monkeypatch):
    config = RobotConfig(model=robot["model"], packages=robot["packages"], flange_frame="tool")
    add_robot(MultibodyPlant(0.0), config)
    converted = sorted(path.name for path in meshes.cache_dir().iterdir())
    assert len(converted) == 2 and "models" in converted  # the mesh and the model's copy

    def refuse(*args, **kwargs):
        raise AssertionError("converted again")

    with monkeypatch.context() as patch:  # the fixture's own cache stays set
        patch.setattr(trimesh, "load", refuse)
        add_robot(MultibodyPlant(0.0), config)  # nothing converted: the cache has it
    stl = robot["packages"]["gantry"] + "/meshes/wrist.stl"
    trimesh.creation.box([0.08, 0.06, 0.06]).export(stl)
    add_robot(MultibodyPlant(0.0), config)
    assert len([p for p in meshes.cache_dir().iterdir() if p.name.startswith("wrist-")]) == 2


@pytest.mark.parametrize("change, message", [
    ({"model": "/no/such/robot.urdf"}, "robot.model: is not a file"),
    ({"model": "package://nope/robot.urdf"}, "robot.model: names the package 'nope'"),
    ({"packages": {}}, "robot.model: a mesh names the package 'gantry'.*robot.packages"),
    ({"flange_frame": "tol"}, "robot.flange_frame: the model has no frame 'tol'; its frames: "
                              ".*tool"),
    ({"base_frame": "z"}, "robot.base_frame: must be on the model's root body"),
    ({"q0": [0.0] * 3}, r"robot.q0: must have 6 entries"),
    ({"q0": [-0.45, -0.1, 0.0, 0, 0, 0]}, r"robot.q0\[2\]: must be within the position limits "
                                          r"of the joint lift"),
])
def test_a_bad_robot_is_one_line_naming_the_field(robot, change, message, capsys):
    status = main(["eye-in-hand", "--camera", "synthetic", "--max-time", "0.1", "--quiet",
                   "--scenario-text", yaml.safe_dump({"robot": {**robot, **change}})])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err


def bad_robot(robot: dict, capsys) -> tuple[int, str]:
    """(the exit status, stderr) of an eye-in-hand run of ``robot``."""
    status = main(["eye-in-hand", "--camera", "synthetic", "--max-time", "0.1", "--quiet",
                   "--scenario-text", yaml.safe_dump({"robot": robot})])
    return status, capsys.readouterr().err


@pytest.mark.parametrize("content", [
    b"not a mesh at all",
    trimesh.creation.box([0.06, 0.06, 0.06]).export(file_type="stl")[:300],  # cut short
])
def test_a_mesh_that_cannot_be_converted_is_named(robot, capsys, content):
    """A damaged binary STL is read as text that is not UTF-8, which trimesh decodes with
    charset-normalizer (a dependency: without it, a missing module)."""
    stl = Path(robot["packages"]["gantry"], "meshes", "wrist.stl")
    stl.write_bytes(content)
    assert bad_robot(robot, capsys) == (2, f"ibvs-sim: error: robot.model: the mesh "
                                           f"{stl.resolve()} cannot be converted to OBJ "
                                           "(ValueError: no triangles)\n")


def test_an_ascii_stl_named_in_latin_1_is_converted(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    text = trimesh.creation.box([0.1, 0.1, 0.1]).export(file_type="stl_ascii")
    (tmp_path / "teil.stl").write_bytes(text.replace("solid ", "solid Teil_\xfc ", 1)
                                        .encode("latin-1"))
    obj = meshes.converted_mesh(tmp_path / "teil.stl", "robot.model")
    assert obj.read_text().count("\nf ") == 12


def test_a_mesh_cache_that_cannot_be_written_names_xdg_cache_home(robot, tmp_path, capsys,
                                                                   monkeypatch):
    cache = tmp_path / "a-file"
    cache.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    folder = cache / "ibvs" / "meshes"
    digest = hashlib.sha256(Path(robot["packages"]["gantry"], "meshes", "wrist.stl")
                            .read_bytes()).hexdigest()[:16]
    assert bad_robot(robot, capsys) == (2, f"ibvs-sim: error: XDG_CACHE_HOME: cannot write "
                                           f"the cache {folder} (Not a directory: {folder}/"
                                           f".wrist-{digest}-{os.getpid()}); give a writable "
                                           f"folder (got {cache})\n")


DRAKE_LIMITS = "(lower_limits.array() <= upper_limits.array()).all()"


@pytest.mark.parametrize("edits, drake_says", [
    ([('lower="-1.0" upper="0.0"', 'lower="0.5" upper="-0.5"')],
     ": Failure in Joint(): condition '(pos_lower_limits.array() <= pos_upper_limits.array())"
     ".all()' failed."),
    ([('velocity="2"/>', 'velocity="2" drake:acceleration="-1"/>')],
     f": Failure in set_acceleration_limits(): condition '{DRAKE_LIMITS}' failed."),
    ([('effort="500"', 'effort="-5"')],
     ": JointActuator effort limit must be strictly positive (not -5)"),
    # Drake reads a copy (the STL mesh made OBJ, the safety controller left out): the message
    # names the user's file at its line.
    ([('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><safety_controller k_velocity="1"/>\n'),
      ('effort="50"', 'effort="x"')],
     ":{line}: error: Expected single value for attribute 'effort' got 'x'"),
])
def test_what_drake_refuses_in_the_model_is_one_line_naming_it(robot, capsys, edits,
                                                              drake_says):
    model = Path(robot["model"]).with_name("edited.urdf")
    text = Path(robot["model"]).read_text()
    for old, new in edits:
        text = text.replace(old, new, 1)
    model.write_text(text)
    line = next(n for n, row in enumerate(text.splitlines(), 1) if 'effort="x"' in row) \
        if 'effort="x"' in text else None
    assert bad_robot({**robot, "model": str(model)}, capsys) == (
        2, f"ibvs-sim: error: robot.model: {model}{drake_says.format(line=line)}\n")


@pytest.mark.parametrize("content, problem", [(bytes(range(256)), "a binary file, not text"),
                                              (b"<robot name='\xfb'/>",
                                               "not UTF-8 text at byte 13")])
def test_a_model_that_is_not_text_is_one_line_naming_it(robot, tmp_path, capsys, content,
                                                        problem):
    model = tmp_path / "robot.urdf"
    model.write_bytes(content)
    assert bad_robot({**robot, "model": str(model)}, capsys) == (
        2, f"ibvs-sim: error: robot.model: {problem} (got {model})\n")


TAKEN = "the package name {!r} is taken by {}: give the package another name (got {{{}}})"


@pytest.mark.parametrize("xml_name, folders, message", [
    ("drake", {}, "robot.package_xml[0]: " + TAKEN.format("drake", "Drake", "mine")),
    ("ibvs", {}, "robot.package_xml[0]: " + TAKEN.format("ibvs", "this project's models",
                                                          "mine")),
    ("example-robot-data", {}, "robot.package_xml[0]: " + TAKEN.format(
        "example-robot-data", "the vendor models (example-robot-data)", "mine")),
    ("mine", {"ibvs": "mine"}, "robot.packages.ibvs: " + TAKEN.format(
        "ibvs", "this project's models", "mine")),
    ("gantry", {}, "robot.packages.gantry: " + TAKEN.format("gantry", "robot.package_xml[0]",
                                                            "gantry")),
])
def test_a_package_named_as_a_known_one_is_one_line_naming_who_has_it(
        robot, tmp_path, capsys, xml_name, folders, message):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "package.xml").write_text(f'<?xml version="1.0"?><package format="2"><name>'
                                      f"{xml_name}</name></package>")
    packages = {**robot["packages"], **{name: str(tmp_path / f) for name, f in folders.items()}}
    status, err = bad_robot({**robot, "package_xml": [str(mine / "package.xml")],
                             "packages": packages}, capsys)
    expected = message.format(mine=mine, gantry=robot["packages"]["gantry"])
    assert (status, err) == (2, f"ibvs-sim: error: {expected}\n")


def test_without_q0_the_posture_is_the_srdfs_then_mid_range(robot, tmp_path):
    from diagrams.scenarios.eye_in_hand import initial_posture
    (tmp_path / "gantry" / "gantry.srdf").write_text(
        '<robot name="gantry"><group_state name="ready" group="arm">'
        '<joint name="lift" value="0.9"/><joint name="yaw" value="0.25"/></group_state></robot>')
    scenario = scenario_of({**robot, "q0": []}, "synthetic")
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, scenario.robot)
    plant.Finalize()
    field, q0 = initial_posture(scenario.resolve(), plant, arm)
    # slide_x, slide_y, pitch and roll: the middle of their ranges; lift and yaw: the SRDF's.
    assert field == "robot.q0"
    np.testing.assert_allclose(q0, [-0.5, 0.0, 0.9, 0.25, 0.0, 0.0])


def test_a_drake_model_this_machine_cannot_download_is_one_line(capsys):
    """Drake fetches its `drake_models` package from GitHub when first used; offline (as
    here) the run is refused naming robot.model and what works instead, not with the
    downloader's message."""
    status = main(["eye-in-hand", "--camera", "synthetic", "--scenario-text",
                   "robot: {model: 'package://drake_models/iiwa_description/urdf/"
                   "iiwa14_no_collision.urdf', flange_frame: iiwa_link_7}", "--max-time", "0.04",
                   "--no-report", "-q"])
    err = capsys.readouterr().err
    if status != 2:
        pytest.skip("this machine downloaded drake_models")
    assert err == ("ibvs-sim: error: robot.model: names the package 'drake_models', which "
                   "Drake downloads from the internet when first used, and this machine could "
                   "not download it: give a local copy under a name of your own "
                   "(robot.packages: {my_models: FOLDER}, the model as package://my_models/...)"
                   " or use a model of example-robot-data (got package://drake_models/"
                   "iiwa_description/urdf/iiwa14_no_collision.urdf)\n")


PITCH_TRANSMISSION = ('<transmission name="pitch_drive"><type>transmission_interface/'
                      'SimpleTransmission</type><joint name="pitch"><hardwareInterface>'
                      'hardware_interface/EffortJointInterface</hardwareInterface></joint>'
                      '<actuator name="pitch_motor"><mechanicalReduction>1</mechanicalReduction>'
                      '</actuator></transmission>')


def test_a_transmission_on_some_joints_only_keeps_the_actuators_in_joint_order(robot,
                                                                                tmp_path):
    """The gantry with a <transmission> on its fifth joint alone: Drake makes that actuator
    first, ours come after; they are made again in the joints' order (the actuation matrix
    is I, the file's actuator keeps its name), and computed-torque runs the arm as without
    the transmission."""
    path = Path(gantry_urdf(tmp_path / "gantry"))
    path.write_text(path.read_text().replace("</robot>", PITCH_TRANSMISSION + "</robot>"))
    scenario = scenario_of({**robot, "model": str(path)}, "synthetic")
    plant = MultibodyPlant(0.0)
    add_robot(plant, scenario.robot)
    plant.Finalize()
    np.testing.assert_array_equal(plant.MakeActuationMatrix(), np.eye(6))
    assert plant.GetActuatorNames(add_model_instance_prefix=False)[4] == "pitch_motor"
    metrics = run(scenario).metrics
    plain = run(scenario_of(robot, "synthetic")).metrics
    assert metrics["joint_controller"] == "computed-torque" and metrics["status"] == "converged"
    assert metrics["iterations"] == plain["iterations"]  # a reduction of 1: the same arm
