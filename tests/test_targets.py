"""The target board model: geometry in T, loading into plants, configuration."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from cameras.targets import (BOARD_GAP, DOT_THICKNESS, TargetBoardConfig, add_target_board,
                             target_board_sdf)
from diagrams.scenarios.free_camera import FreeCameraScenario
from diagrams.scenarios.registry import load_scenario

SQUARE = FreeCameraScenario().target_points  # the free camera's dots

X_WT = RigidTransform(RollPitchYaw(0.3, 0.2, -0.1), [1.0, 0.5, 0.3])

ARM_URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="link1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.3"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit effort="10" lower="-3" upper="3" velocity="5"/></joint>
</robot>
"""


def build(config=TargetBoardConfig(), points=SQUARE, with_arm=False):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
    if with_arm:
        (arm,) = Parser(plant).AddModelsFromString(ARM_URDF, "urdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm))
    model = add_target_board(plant, config, points, X_WT)
    plant.Finalize()
    diagram = builder.Build()
    return plant, scene_graph, model, diagram


def perception_shapes_in_T(plant, scene_graph, diagram, model):
    """{name: (shape, X_TG)} of the board's perception geometries."""
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    body = plant.GetBodyByName("board", model)
    X_WT_actual = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), body)
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    shapes = {}
    for g in inspector.GetGeometries(frame_id, Role.kPerception):
        name = inspector.GetName(g).split("::")[-1]
        shapes[name] = (inspector.GetShape(g), inspector.GetPoseInFrame(g))
    return shapes, X_WT_actual


def test_board_geometry_in_the_target_frame():
    config = TargetBoardConfig()
    plant, scene_graph, model, diagram = build(config)
    shapes, X_WT_actual = perception_shapes_in_T(plant, scene_graph, diagram, model)
    assert X_WT_actual.IsNearlyEqualTo(X_WT, 1e-12)
    assert sorted(shapes) == ["board", "dot_0", "dot_1", "dot_2", "dot_3"]
    for i, (p_TP, radius) in enumerate(zip(SQUARE, config.dot_radii(len(SQUARE)))):
        shape, X_TG = shapes[f"dot_{i}"]
        assert shape.radius() == pytest.approx(radius)
        front_face = X_TG.translation() - [0.0, 0.0, shape.length() / 2]
        np.testing.assert_allclose(front_face, p_TP, atol=1e-12)  # the dot centre, on z = 0
    box, X_TB = shapes["board"]
    assert X_TB.translation()[2] - box.height() / 2 == pytest.approx(BOARD_GAP)  # behind
    assert DOT_THICKNESS < BOARD_GAP  # thin discs before the board: around them, its face


def test_loads_next_to_a_robot_arm():
    plant, scene_graph, model, diagram = build(with_arm=True)
    assert plant.num_positions() == 1  # the board is welded, the arm's joint is free
    shapes, X_WT_actual = perception_shapes_in_T(plant, scene_graph, diagram, model)
    assert X_WT_actual.IsNearlyEqualTo(X_WT, 1e-12)
    assert len(shapes) == 5


def test_marker_dot_is_larger():
    config = TargetBoardConfig(dot_radius=0.01, marker_radius_scale=2.0)
    np.testing.assert_allclose(config.dot_radii(4), [0.02, 0.01, 0.01, 0.01])
    np.testing.assert_allclose(config.relative_dot_areas(4), [4.0, 1.0, 1.0, 1.0])


def test_custom_board_from_yaml():
    config = yaml_load_typed(schema=TargetBoardConfig, data="""
        dot_radius: 0.01
        dot_rgba: [0.1, 0.1, 0.1, 1.0]
        """)
    points = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0], [0.05, 0.2, 0]]
    assert "dot_4" in target_board_sdf(config, points)
    plant, scene_graph, model, diagram = build(config, points)
    shapes, _ = perception_shapes_in_T(plant, scene_graph, diagram, model)
    assert len(shapes) == 6


@pytest.mark.parametrize("field, value", [
    ("dot_radius", 0.0), ("dot_radius", 0.2), ("marker_radius_scale", -1.0),
    ("board_thickness", 0.0), ("board_margin", -0.1), ("dot_rgba", [0.0, 0.0, 2.0, 1.0]),
    ("board_rgba", [1.0, 1.0])])
def test_bad_board_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}: "):
        target_board_sdf(TargetBoardConfig(**{field: value}), SQUARE)
    with pytest.raises(ValueError, match=f"^target_board.{field}: "):
        load_scenario("free-camera", overrides={"camera.kind": "rendered",
                                                f"target_board.{field}": value})


@pytest.mark.parametrize("points", [[[0.0, 0.0, 0.01]], [[0.0, 0.0]]])
def test_bad_dots_name_the_points(points):
    with pytest.raises(ValueError, match="^points: must be"):
        target_board_sdf(TargetBoardConfig(), points)
