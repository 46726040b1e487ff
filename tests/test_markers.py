"""Fiducial-marker targets: the board and its texture, corners rendered by RgbdSensor +
RenderEngineVtk against the exact projection, ids to corners, the pose, lost markers, depth,
configuration."""

import math

import cv2
import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from conftest import ExtractorFrames
from cameras.config import CameraConfig
from cameras.feature_extractor import CORNER_REFINEMENTS, ExtractorSettings
from cameras.lens import distort_normalized, undistort_pixels
from cameras.marker_extractor import MarkerExtractor, MarkerStatus
from cameras.markers import (MarkerBoardConfig, MarkerConfig, add_marker_board,
                             board_mesh_folder, board_texture, corner_points)
from cameras.pose_estimation import estimate_pose
from cameras.rendering import add_rendered_camera, connect_to_extractor
from diagrams.scenarios.registry import load_scenario

RENDERED = CameraConfig(kind="rendered", fx=600.0, fy=600.0)  # 640 x 480
CAMERA = RENDERED.model()
PERIOD = 1.0 / 30.0
TAG = MarkerBoardConfig()  # one 0.1 m AprilTag 36h11, id 0, at T's origin
BOARD = MarkerBoardConfig(dictionary="DICT_4X4_50", markers=[
    MarkerConfig(id=7, size=0.06, position=[-0.06, -0.04]),
    MarkerConfig(id=3, size=0.05, position=[0.06, -0.04], yaw_deg=30.0),
    MarkerConfig(id=12, size=0.08, position=[0.0, 0.06], yaw_deg=-90.0)])
PAIR = MarkerBoardConfig(markers=[MarkerConfig(id=0, size=0.08, position=[-0.1, 0.0]),
                                  MarkerConfig(id=1, size=0.08, position=[0.1, 0.0])])


def orbit(distance, tilt_deg, roll_deg=0.0, offset=(0.0, 0.0)) -> RigidTransform:
    """X_TC: the camera ``distance`` from the board point ``offset``, tilted about T's x axis,
    looking at it, rolled about its optical axis."""
    R = RotationMatrix.MakeXRotation(np.radians(tilt_deg))
    X_TC = RigidTransform(R, R @ np.array([0.0, 0.0, -distance]))
    return RigidTransform([offset[0], offset[1], 0.0]) @ X_TC @ RigidTransform(
        RotationMatrix.MakeZRotation(np.radians(roll_deg)), [0.0, 0.0, 0.0])


def points_C(board, X_TC) -> np.ndarray:
    X_CT = X_TC.inverse()
    return np.array([X_CT @ p for p in corner_points(board)])


def render(board, X_TC, config=RENDERED, depth=False) -> dict:
    """The rendered camera's images of ``board`` seen from X_TC: {input port name: image}.
    The camera is fixed in the world and the board welded at X_WT = X_CT."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_marker_board(plant, board, X_TC.inverse())
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, config, scene_graph.world_frame_id(),
                                 RigidTransform(), PERIOD, depth)
    context = builder.Build().CreateDefaultContext()
    ports = {"color_image": camera.color_image, "depth_image": camera.depth_image}
    return {name: port.Eval(port.get_system().GetMyContextFromRoot(context))
            for name, port in ports.items() if port is not None}


class Frames(ExtractorFrames):
    """A MarkerExtractor; ``frame(images)`` runs one periodic update."""

    def __init__(self, board, settings=None, camera=CAMERA, distortion=()):
        super().__init__(MarkerExtractor(camera, board, PERIOD, settings,
                                         distortion=distortion))
        self.points = corner_points(board)

    @property
    def pose(self):
        """The board's pose by PnP on the corners seen (IPPE's square solver for one)."""
        visible = self.out("visible") > 0.5
        one_square = np.count_nonzero(visible) == 4
        return estimate_pose(self.points, self.out("features").reshape(-1, 2), visible,
                             one_square)

    @property
    def X_CT(self):
        R, p = self.pose
        return RigidTransform(RotationMatrix(R), p)


def rms(errors) -> float:
    return float(np.sqrt(np.mean(np.sum(np.asarray(errors) ** 2, axis=1))))


def pose_errors(X_measured, X_true) -> tuple[float, float]:
    """(position error in m, rotation error in degrees)."""
    dR = X_measured.rotation().multiply(X_true.rotation().inverse()).ToAngleAxis().angle()
    return (float(np.linalg.norm(X_measured.translation() - X_true.translation())),
            math.degrees(dR))


def blank(level=255) -> ImageRgba8U:
    image = ImageRgba8U(CAMERA.width, CAMERA.height)
    image.mutable_data[:] = level
    return image


FRONTO = orbit(0.5, 0.0, roll_deg=7.0, offset=(0.013, -0.021))
TILTED = orbit(0.5, 45.0, roll_deg=-20.0, offset=(0.004, 0.009))


@pytest.mark.parametrize("name, X_TC, bound", [("fronto-parallel", FRONTO, 0.3),
                                               ("tilted 45 deg", TILTED, 0.5)])
def test_rendered_corners_match_the_projection(name, X_TC, bound):
    run = Frames(TAG).frame(render(TAG, X_TC))
    assert run.status == MarkerStatus.OK
    error = rms(run.px - CAMERA.project(points_C(TAG, X_TC)))
    print(f"\n{name}: corner RMS {error:.4f} px")
    assert error < bound
    np.testing.assert_allclose(run.out("features"),
                               CAMERA.pixel_to_normalized(run.px).reshape(-1), atol=1e-12)


def test_edge_refinement_beats_the_cv2_refinements():
    """The measurement behind the default: every refinement on the same two frames."""
    frames = [(render(TAG, X_TC), CAMERA.project(points_C(TAG, X_TC)))
              for X_TC in (FRONTO, TILTED)]
    errors = {}
    for refinement in CORNER_REFINEMENTS:
        run = Frames(TAG, ExtractorSettings(corner_refinement=refinement, depth_source="constant"))
        errors[refinement] = [rms(run.frame(images).px - exact) for images, exact in frames]
        assert run.status == MarkerStatus.OK, refinement
    print("\ncorner RMS px (fronto-parallel, 45 deg):",
          {name: [round(e, 3) for e in pair] for name, pair in errors.items()})
    best_cv2 = min(min(pair) for name, pair in errors.items() if name != "edges")
    assert max(errors["edges"]) < 0.05 and 3 * max(errors["edges"]) < best_cv2
    assert max(errors["apriltag"]) < 0.2  # with AprilTag's half-pixel convention undone


def test_ids_map_to_their_corners_and_the_pose_is_accurate():
    X_TC = orbit(0.5, 20.0, roll_deg=15.0, offset=(0.01, 0.0))
    run = Frames(BOARD).frame(render(BOARD, X_TC))
    assert run.status == MarkerStatus.OK
    assert run.out("visible").tolist() == [1.0] * 12
    np.testing.assert_allclose(run.px, CAMERA.project(points_C(BOARD, X_TC)), atol=0.1)
    position, angle = pose_errors(run.X_CT, X_TC.inverse())
    print(f"\n3 markers: pose error {1e3 * position:.3f} mm, {angle:.4f} deg")
    assert position < 1e-3 and angle < 0.1


def test_a_marker_half_out_of_the_image_loses_only_its_corners():
    X_TC = orbit(0.5, 0.0, offset=(-0.2, 0.0))  # marker 1's centre on the image's right edge
    run = Frames(PAIR)
    before = run.out("features").copy()
    run.frame(render(PAIR, X_TC))
    assert run.status == MarkerStatus.PARTIAL
    assert run.out("visible").tolist() == [1.0] * 4 + [0.0] * 4
    exact = CAMERA.project(points_C(PAIR, X_TC))
    assert rms(run.px[:4] - exact[:4]) < 0.1
    np.testing.assert_array_equal(run.out("features")[8:], before[8:])  # held
    position, angle = pose_errors(run.X_CT, X_TC.inverse())  # from one square, off-centre
    assert position < 1e-3 and angle < 0.2


def test_an_occluded_marker_loses_only_its_corners():
    images = render(PAIR, orbit(0.6, 0.0, roll_deg=10.0))
    image = images["color_image"]
    image.mutable_data[200:280, 160:230, :3] = 90  # a gray object over half of marker 0
    run = Frames(PAIR).frame(images)
    assert run.status == MarkerStatus.PARTIAL
    assert run.out("visible").tolist() == [0.0] * 4 + [1.0] * 4


def test_a_blank_image_then_the_board_again():
    run = Frames(TAG)
    assert run.status == MarkerStatus.NO_IMAGE
    images = render(TAG, FRONTO)
    run.frame(images)
    seen = run.out("features").copy()
    run.frame({"color_image": blank()})
    assert run.status == MarkerStatus.LOST
    assert run.out("visible").tolist() == [0.0] * 4 and run.pose is None
    np.testing.assert_array_equal(run.out("features"), seen)  # held
    run.frame(images)
    assert run.status == MarkerStatus.OK and run.pose is not None


def test_garbage_images_never_raise():
    rng = np.random.default_rng(1)
    run = Frames(BOARD, ExtractorSettings(depth_source="depth_image"))
    depth = ImageDepth32F(CAMERA.width, CAMERA.height)
    for level in (0, 128):
        run.frame({"color_image": blank(level), "depth_image": depth})
        assert run.status == MarkerStatus.LOST
    for _ in range(3):
        noise = ImageRgba8U(CAMERA.width, CAMERA.height)
        noise.mutable_data[:] = rng.integers(0, 256, noise.data.shape, dtype=np.uint8)
        depth.mutable_data[:] = rng.choice([np.nan, np.inf, -1.0, 0.7], depth.data.shape)
        run.frame({"color_image": noise, "depth_image": depth})
        assert run.status in set(MarkerStatus)
        assert np.all(np.isfinite(run.out("features"))) and np.all(run.out("depths") > 0)


def test_depth_from_the_depth_image_and_constant():
    X_TC = orbit(0.6, 30.0, roll_deg=-40.0)
    images = render(BOARD, X_TC, depth=True)
    Z = points_C(BOARD, X_TC)[:, 2]
    plane = Frames(BOARD, ExtractorSettings(depth_source="depth_image")).frame(images)
    np.testing.assert_allclose(plane.out("depths"), Z, atol=2e-3)
    constant = Frames(BOARD, ExtractorSettings(depth_source="constant",
                                                     constant_depth=0.6))
    constant.frame({"color_image": images["color_image"]})
    np.testing.assert_allclose(constant.out("depths"), 0.6)


def test_corners_through_a_distorting_lens():
    """The sides are fitted as straight lines where they are straight: undistorted."""
    lens = [-0.25, 0.08, 0.001, -0.001]
    config = CameraConfig(kind="rendered", fx=600.0, fy=600.0, distortion=lens)
    X_TC = orbit(0.45, 10.0, roll_deg=25.0, offset=(0.15, 0.09))  # the tag near a corner
    run = Frames(TAG, distortion=lens).frame(render(TAG, X_TC, config))
    assert run.status == MarkerStatus.OK
    xy = points_C(TAG, X_TC)[:, :2] / points_C(TAG, X_TC)[:, 2:]
    error_px = CAMERA.fx * rms(run.out("features").reshape(-1, 2) - xy)
    print(f"\nthrough the lens: corner RMS {error_px:.4f} px (in the undistorted image)")
    assert error_px < 0.1
    assert rms(run.px - CAMERA.normalized_to_pixel(distort_normalized(xy, lens))) < 0.1


def test_a_run_renders_once_per_frame_through_connect_to_extractor():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_marker_board(plant, BOARD, orbit(0.5, 10.0).inverse())
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, RENDERED, scene_graph.world_frame_id(),
                                 RigidTransform(), PERIOD, depth=False)
    extractor = builder.AddSystem(MarkerExtractor(camera.camera, BOARD, camera.period))
    connect_to_extractor(builder, camera, extractor)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.11)
    context = extractor.GetMyContextFromRoot(simulator.get_context())
    stats = extractor.stats(context)
    assert stats["frames_rendered"] == 4  # t = 0, 1/30, 2/30, 3/30
    assert extractor.GetOutputPort("status").Eval(context)[0] == MarkerStatus.OK
    print(f"\n3 markers: {1e3 * stats['extract_time_s'] / 4:.1f} ms per frame to detect, "
          f"refine and solve the pose; {1e3 * stats['render_time_s'] / 4:.1f} ms to render")


def test_estimate_pose_from_exact_pixels_with_a_lens():
    lens = [-0.2, 0.05, 0.0, 0.0, 0.0]
    X_CT = orbit(0.7, 35.0, roll_deg=70.0, offset=(0.05, -0.02)).inverse()
    yawed = MarkerBoardConfig(dictionary=BOARD.dictionary, markers=[BOARD.markers[1]])
    for board, single in ((yawed, True), (BOARD, False)):
        p_T = corner_points(board)
        p_C = np.array([X_CT @ p for p in p_T])
        px = CAMERA.normalized_to_pixel(distort_normalized(p_C[:, :2] / p_C[:, 2:], lens))
        xy = undistort_pixels(px, CAMERA, lens)
        R, p = estimate_pose(p_T, xy, np.ones(len(p_T), bool), single)
        np.testing.assert_allclose(R, X_CT.rotation().matrix(), atol=1e-9)
        np.testing.assert_allclose(p, X_CT.translation(), atol=1e-9)
    dots = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
    P = np.array([X_CT @ p for p in dots])
    xy = P[:, :2] / P[:, 2:]
    R, p = estimate_pose(dots, xy, [True] * 4, single_square=True)
    np.testing.assert_allclose(p, X_CT.translation(), atol=1e-9)
    assert estimate_pose(dots, xy, [True, True, True, False]) is None


def test_corner_points_follow_ids_and_cv2_order():
    p = corner_points(BOARD)
    assert p.shape == (12, 3) and np.all(p[:, 2] == 0)
    h, c, s = 0.025, math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(p[0], [0.06 + c * -h - s * -h, -0.04 + s * -h + c * -h, 0.0])
    np.testing.assert_allclose(p[4:8, :2], [[-0.09, -0.07], [-0.03, -0.07], [-0.03, -0.01],
                                            [-0.09, -0.01]])  # id 7: second, upright


def test_the_texture_prints_each_marker_upright_and_is_cached():
    board = MarkerBoardConfig(markers=[MarkerConfig(id=5, size=0.08, position=[0.01, 0.0])],
                              texture_px_per_m=1000.0)
    texture = board_texture(board)
    (x0, y0), (x1, y1) = board.extent()
    assert texture.shape == (round((y1 - y0) * 1000), round((x1 - x0) * 1000), 3)
    col, row = np.rint((np.array([0.01 - 0.04, -0.04]) - [x0, y0]) * 1000).astype(int)
    printed = texture[row:row + 80, col:col + 80, 0]
    dictionary = board.aruco_dictionary()
    expected = cv2.aruco.generateImageMarker(dictionary, 5, 8, borderBits=1)
    np.testing.assert_array_equal(printed[5::10, 5::10], expected)  # each cell's centre
    folder = board_mesh_folder(board)
    assert {f.name for f in folder.iterdir()} == {"face.obj", "face.mtl", "face.png"}
    assert board_mesh_folder(board) == folder
    assert board_mesh_folder(MarkerBoardConfig()) != folder


def test_board_from_yaml():
    board = yaml_load_typed(schema=MarkerBoardConfig, data="""
        dictionary: DICT_6X6_250
        markers:
        - {id: 17, size: 0.05, position: [0.0, 0.0]}
        - {id: 4, size: 0.05, position: [0.08, 0.0], yaw_deg: 90.0}
        margin: 0.01
        """)
    board.validate()
    assert [m.id for m in board.ordered_markers()] == [4, 17]
    assert corner_points(board).shape == (8, 3)


@pytest.mark.parametrize("change, field", [
    (dict(dictionary="DICT_9X9_50"), "dictionary"),
    (dict(markers=[]), "markers"),
    (dict(markers=[MarkerConfig(id=50)]), r"markers\[0\].id"),
    (dict(markers=[MarkerConfig(id=1, position=[-0.2, 0.0]), MarkerConfig(id=1)]),
     r"markers\[1\].id"),
    (dict(markers=[MarkerConfig(size=0.0)]), r"markers\[0\].size"),
    (dict(markers=[MarkerConfig(position=[0.0])]), r"markers\[0\].position"),
    (dict(markers=[MarkerConfig(yaw_deg=math.inf)]), r"markers\[0\].yaw_deg"),
    (dict(markers=[MarkerConfig(id=0), MarkerConfig(id=1, position=[0.105, 0.0])]),
     r"markers\[1\].position"),
    (dict(margin=0.01), "margin"),
    (dict(board_rgba=[1.0, 1.0, 1.0]), "board_rgba"),
    (dict(board_thickness=0.0), "board_thickness"),
    (dict(texture_px_per_m=100.0), "texture_px_per_m"),
    (dict(texture_px_per_m=1e5), "texture_px_per_m")])
def test_bad_board_names_the_field(change, field):
    with pytest.raises(ValueError, match=f"^{field}: "):
        MarkerBoardConfig(**{"dictionary": "DICT_4X4_50", **change}).validate()


def test_a_scenario_names_the_marker_field_under_marker_board():
    with pytest.raises(ValueError, match=r"^marker_board\.markers\[0\]\.size: must be > 0"):
        load_scenario("eye-in-hand-apriltag",
                      overrides={"marker_board.markers": [{"id": 0, "size": 0}]})


def test_an_unknown_dictionary_lists_some_allowed_names():
    with pytest.raises(ValueError, match="DICT_4X4_50, DICT_6X6_250"):
        MarkerBoardConfig(dictionary="apriltag").validate()


@pytest.mark.parametrize("field, value", [("corner_refinement", "harris"),
                                          ("depth_source", "input"),
                                          ("constant_depth", 0.0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}: "):
        MarkerExtractor(CAMERA, TAG, PERIOD, ExtractorSettings(**{field: value}))
    with pytest.raises(ValueError, match="^period: "):
        MarkerExtractor(CAMERA, TAG, 0.0)
