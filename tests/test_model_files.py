"""Models read as XML: a commented-out mesh is not a reference, any quoting is one, MJCF's
<compiler meshdir> and SDF's <mesh><uri> (only there: not a Gazebo material's script) are
followed, and in the cached copy every relative reference (meshes, textures, included files)
is made absolute; each model loads with every link's visual geometry."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from pydrake.geometry import Role, SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from diagrams.plants import meshes
from diagrams.plants.robots import RobotConfig, add_robot

INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A model folder with an STL and an OBJ mesh and a texture, and an empty mesh cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    (tmp_path / "model" / "meshes").mkdir(parents=True)
    box = trimesh.creation.box([0.05, 0.05, 0.05])
    box.export(tmp_path / "model" / "meshes" / "link.stl")
    box.export(tmp_path / "model" / "meshes" / "link.obj")
    (tmp_path / "model" / "textures").mkdir()
    cv2.imwrite(str(tmp_path / "model" / "textures" / "grain.png"),
                np.full((8, 8, 3), 128, np.uint8))
    return tmp_path / "model"


def urdf(visual: str, extra: str = "") -> str:
    return (f'<?xml version="1.0"?><robot name="arm"><link name="base">{INERTIAL}</link>'
            f'<link name="tip">{INERTIAL}<visual><geometry>{visual}</geometry>{extra}</visual>'
            '</link><joint name="j" type="revolute"><parent link="base"/><child link="tip"/>'
            '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            "</robot>")


def loaded(path: Path, packages=None):
    """(the plant with the model, the shapes of each body's visual geometries by body)."""
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    add_robot(plant, RobotConfig(model=str(path), packages=packages or {}, flange_frame="tip"))
    inspector = scene_graph.model_inspector()
    shapes = {}
    for body in ("base", "tip"):
        frame = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(body).index())
        shapes[body] = [inspector.GetShape(g) for g in
                        inspector.GetGeometries(frame, Role.kPerception)]
    return plant, shapes


def tip_mesh(path: Path) -> str:
    """The file name of the model's tip's visual mesh, as Drake reads it (it has one)."""
    _, shapes = loaded(path)
    (mesh,) = shapes["tip"]
    return mesh.source().path().name


def cached_copy() -> str:
    (copy,) = (meshes.cache_dir() / "models").iterdir()
    return copy.read_text()


def test_a_commented_out_mesh_is_not_a_reference(folder):
    path = folder / "arm.urdf"
    path.write_text(urdf('<!-- <mesh filename="package://gone/old.stl"/> -->'
                         '<mesh filename="meshes/link.stl"/>'))
    assert tip_mesh(path) == "link.obj"


def test_a_single_quoted_mesh_is_converted(folder):
    path = folder / "arm.urdf"
    path.write_text(urdf("<mesh filename='meshes/link.stl' scale='1 1 1'/>"))
    assert tip_mesh(path) == "link.obj"
    assert "'" + str(folder) not in cached_copy()  # written absolute, in its own quotes


def test_a_relative_texture_beside_a_converted_mesh_is_made_absolute(folder):
    path = folder / "arm.urdf"
    path.write_text(urdf('<mesh filename="meshes/link.stl"/>',
                         '<material name="wood"><texture filename="textures/grain.png"/>'
                         '</material>'))
    loaded(path)
    assert f'filename="{(folder / "textures" / "grain.png").resolve()}"' in cached_copy()


def mjcf(meshdir: str, mesh: str) -> str:
    return (f'<mujoco model="arm"><compiler angle="radian" meshdir="{meshdir}"/><asset>'
            f'<mesh name="link" file="{mesh}"/></asset><worldbody><body name="base">'
            '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/><body name="tip">'
            '<joint name="j" type="hinge" axis="0 0 1" range="-1 1" limited="true"/>'
            '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
            '<geom type="mesh" mesh="link"/></body></body></worldbody></mujoco>')


@pytest.mark.parametrize("mesh", ["link.obj", "link.stl"])
def test_mjcf_meshes_are_found_in_the_compilers_meshdir(folder, mesh):
    """The usual MJCF layout: meshes named relative to <compiler meshdir>; an OBJ needs no
    copy (Drake reads meshdir itself), an STL is converted."""
    path = folder / "arm.xml"
    path.write_text(mjcf("meshes", mesh))
    assert tip_mesh(path) == "link.obj"  # its one mesh


def sdf(material: str) -> str:
    def link(name, visual=""):
        return f'<link name="{name}"><inertial><mass>1</mass></inertial>{visual}</link>'
    visual = (f'<visual name="v"><geometry><mesh><uri>meshes/link.stl</uri></mesh></geometry>'
              f'{material}</visual>')
    return ('<?xml version="1.0"?><sdf version="1.9"><model name="arm">'
            f'{link("base")}{link("tip", visual)}<joint name="j" type="revolute">'
            '<parent>base</parent><child>tip</child><axis><xyz>0 0 1</xyz><limit>'
            '<lower>-1</lower><upper>1</upper></limit></axis></joint></model></sdf>')


def test_an_sdf_gazebo_material_script_is_not_a_mesh(folder):
    path = folder / "arm.sdf"
    path.write_text(sdf('<material><script><uri>file://media/materials/scripts/gazebo.material'
                        '</uri><name>Gazebo/Grey</name></script></material>'))
    assert tip_mesh(path) == "link.obj"
    assert "file://media/materials/scripts/gazebo.material" in cached_copy()


def test_a_material_defined_again_in_another_colour_keeps_its_first(folder, caplog):
    """Drake refuses a material name defined twice with two colours (example-robot-data's
    Kinova); the copy keeps the first definition, says so with the user's file and line, and
    keeps every line where it was (Drake's line numbers stay the user's)."""
    text = urdf('<mesh filename="meshes/link.stl"/>',
                '<material name="paint"><color rgba="1 0 0 1"/></material>')
    text = text.replace('<link name="base">', '<link name="base"><visual><geometry><box size='
                        '"0.1 0.1 0.1"/></geometry><material name="paint">\n<color rgba="0 0 1 '
                        '1"/>\n</material></visual>', 1)
    path = folder / "arm.urdf"
    path.write_text(text)
    with caplog.at_level("WARNING", logger="ibvs"):
        _, shapes = loaded(path)
    assert len(shapes["tip"]) == 1 and len(shapes["base"]) == 1
    assert caplog.messages == [f"{path}:3: the material 'paint' is defined again with another "
                               "look (color rgba=1 0 0 1): the copy Drake reads keeps its "
                               "first definition, line 1"]
    assert cached_copy().count("\n") == text.count("\n")


def test_a_fixed_joint_that_mimics_loses_its_mimic(folder, caplog):
    """Drake refuses a 0-DOF joint that mimics (example-robot-data's Talos arm)."""
    text = urdf('<mesh filename="meshes/link.stl"/>').replace("</robot>", (
        f'<link name="pad">{INERTIAL}</link><joint name="pad_joint" type="fixed"><parent '
        'link="tip"/><child link="pad"/><mimic joint="j" multiplier="1"/></joint></robot>'))
    path = folder / "arm.urdf"
    path.write_text(text)
    with caplog.at_level("WARNING", logger="ibvs"):
        plant, _ = loaded(path)
    assert plant.HasBodyNamed("pad")
    assert caplog.messages == [f"{path}:1: the fixed joint 'pad_joint' mimics 'j', which a "
                               "joint that cannot move cannot do: the copy Drake reads leaves "
                               "the <mimic> out"]


def test_a_model_welded_to_the_world_with_a_mimic_is_one_line(folder, capsys):
    """Drake removes no joint of a plant with constraints, and a <mimic> is one: the weld that
    base_pose replaces cannot be taken out, which is said naming robot.model, not as Drake's
    RemoveJoint message."""
    from diagrams.cli.main import main
    text = urdf('<mesh filename="meshes/link.stl"/>').replace("</robot>", (
        f'<link name="world"/><joint name="to_world" type="fixed"><parent link="world"/>'
        f'<child link="base"/></joint><link name="finger">{INERTIAL}</link>'
        '<joint name="finger_joint" type="prismatic"><parent link="tip"/><child link="finger"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/>'
        '<mimic joint="j" multiplier="0.01"/></joint></robot>'))
    path = folder / "arm.urdf"
    path.write_text(text)
    assert main(["eye-in-hand", "--camera", "synthetic", "--scenario-text",
                 f"robot: {{model: '{path}', flange_frame: tip}}", "--print-posture"]) == 2
    assert capsys.readouterr().err == (
        "ibvs-sim: error: robot.model: welds itself to the world (the joint to_world) and "
        "couples joints (1 <mimic> or equality constraints): Drake cannot then move it to "
        "base_pose; leave the world link and its joint out of the file (base_pose places it)\n")
