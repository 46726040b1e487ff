"""The rendered camera: sub-pixel agreement with the camera model, the half-pixel correction,
the GL engine's checks (in a process of their own) and the fallback from GL to VTK,
depth, mounting on a registered frame and on a plant body, image noise, configuration."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import FramePoseVector, GeometryFrame
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from cameras import display, rendering
from cameras.config import CameraConfig, to_camera_info
from cameras.rendering import (CENTROID_OFFSET_PX, ColorImageNoise, add_rendered_camera,
                               connect_to_extractor, render_camera_info)
from cameras.targets import TargetBoardConfig, add_target_board
from ibvs.camera import PinholeCamera
from cameras.dot_detection import detect_blobs
from cameras.feature_extractor import ExtractorSettings, ExtractorStatus, FeatureExtractor, to_gray
from diagrams.scenarios.registry import load_scenario

TARGET = TargetBoardConfig()
POINTS = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
RENDERED = CameraConfig(kind="rendered", fx=600.0, fy=600.0)  # 640 x 480
PERIOD = 1.0 / 30.0
X_WT = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.4, -0.3, 0.2])
X_TC_DESIRED = RigidTransform([0.0, 0.0, -0.75])


class CameraPoseSource(LeafSystem):
    """A geometry source with one frame whose pose X_WC is a parameter: what the free camera's
    kinematic body does, without the dynamics."""

    def __init__(self, scene_graph):
        super().__init__()
        self.source_id = scene_graph.RegisterSource("camera_pose")
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame("camera_body"))
        self.DeclareAbstractParameter(AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort("geometry_pose",
                                       lambda: AbstractValue.Make(FramePoseVector()), self._calc,
                                       {self.all_parameters_ticket()})

    def _calc(self, context, output):
        poses = FramePoseVector()
        poses.set_value(self.frame_id, context.get_abstract_parameter(0).get_value())
        output.set_value(poses)


class Scene:
    """Target board at X_WT, camera on a registered frame, extractor reading color and depth."""

    def __init__(self, config: CameraConfig, depth: bool = True):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
        add_target_board(plant, TARGET, POINTS, X_WT)
        plant.Finalize()
        self.source = builder.AddSystem(CameraPoseSource(scene_graph))
        builder.Connect(self.source.get_output_port(),
                        scene_graph.get_source_pose_port(self.source.source_id))
        self.camera = add_rendered_camera(builder, scene_graph, config, self.source.frame_id,
                                          RigidTransform(), PERIOD, depth)
        self.model = self.camera.camera
        s_desired = self.model.project_normalized(self.points_C(X_TC_DESIRED)).reshape(-1)
        self.extractor = builder.AddSystem(FeatureExtractor(
            self.model, s_desired, self.camera.period, ExtractorSettings(),
            TARGET.relative_dot_areas(len(POINTS))))
        connect_to_extractor(builder, self.camera, self.extractor)
        self.diagram = builder.Build()

    @staticmethod
    def points_C(X_TC):
        return np.array([X_TC.inverse() @ p for p in POINTS])

    def context_at(self, X_TC):
        """A fresh root context with the camera at X_TC."""
        context = self.diagram.CreateDefaultContext()
        self.source.GetMyMutableContextFromRoot(context).get_mutable_abstract_parameter(
            0).set_value(X_WT @ X_TC)
        return context

    def extract(self, X_TC):
        """Renders one frame at X_TC and runs the extractor on it; its context."""
        context = self.extractor.GetMyMutableContextFromRoot(self.context_at(X_TC))
        context.SetDiscreteState(self.extractor.EvalUniquePeriodicDiscreteUpdate(context))
        return context

    def color(self, X_TC):
        port = self.camera.color_image
        return port.Eval(port.get_system().GetMyContextFromRoot(self.context_at(X_TC)))


@pytest.fixture(scope="module")
def scene():
    return Scene(RENDERED)


def orbit(tilt_deg, roll_deg=0.0, offset=(0.0, 0.0)):
    """The camera on a sphere of radius 0.75 m around T's origin, tilted about T's x axis,
    looking at the point ``offset`` of the board, rolled about its optical axis."""
    R = RotationMatrix.MakeXRotation(np.radians(tilt_deg))
    X_TC = RigidTransform(R, R @ np.array([0.0, 0.0, -0.75]))
    return RigidTransform([offset[0], offset[1], 0.0]) @ X_TC @ RigidTransform(
        RotationMatrix.MakeZRotation(np.radians(roll_deg)), [0.0, 0.0, 0.0])


def centroid_errors(scene, X_TC):
    context = scene.extract(X_TC)
    status = ExtractorStatus(int(scene.extractor.GetOutputPort("status").Eval(context)[0]))
    px = scene.extractor.GetOutputPort("features_px").Eval(context).reshape(-1, 2)
    return status, px - scene.model.project(scene.points_C(X_TC)), context


def rms(errors):
    return float(np.sqrt(np.mean(np.sum(errors ** 2, axis=1))))


def test_fronto_parallel_centroids_within_a_tenth_of_a_pixel(scene):
    status, errors, _ = centroid_errors(scene, orbit(0.0, roll_deg=7.0, offset=(0.013, -0.021)))
    assert status == ExtractorStatus.OK
    assert rms(errors) < 0.1, errors


def test_tilted_45_degrees_centroids_within_0_3_pixel(scene):
    status, errors, _ = centroid_errors(scene, orbit(45.0, roll_deg=-20.0))
    assert status == ExtractorStatus.OK
    assert rms(errors) < 0.3, errors


def test_the_vtk_half_pixel_offset_is_still_what_we_correct_for(scene):
    """Against the projection through the K that RenderEngineVtk was given, the rendered
    centroids sit at CENTROID_OFFSET_PX (GL's: tests/gl_engine_checks.py). If Drake fixes the
    half pixel, this fails."""
    assert_centroid_offset(scene)


def assert_centroid_offset(scene):
    X_TC = orbit(0.0, offset=(0.01, 0.02))
    blobs = detect_blobs(to_gray(scene.color(X_TC).data), 100, 12, 10000)
    render_K = PinholeCamera.from_camera_info(render_camera_info(scene.model))
    exact = render_K.project(scene.points_C(X_TC))
    nearest = np.argmin(np.linalg.norm(blobs.centroids[:, None] - exact[None], axis=2), axis=0)
    offset = (blobs.centroids[nearest] - exact).mean(axis=0)
    np.testing.assert_allclose(offset, CENTROID_OFFSET_PX, atol=0.05)


@pytest.mark.parametrize("subset", ["not slow", pytest.param("slow", marks=pytest.mark.slow)])
def test_the_gl_engine_checks_pass_in_a_process_of_their_own(subset):
    """tests/gl_engine_checks.py in a pytest of its own: a process that makes a GL engine
    draws VTK through GLX (`make_render_engine`), which this process's VTK tests must not."""
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-m", subset, str(Path(__file__).with_name("gl_engine_checks.py"))],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]


def test_gl_where_it_cannot_run_falls_back_to_vtk_saying_so(monkeypatch, caplog):
    """No X display and no Xvfb: the engine is VTK, and one warning names the field."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(display.shutil, "which", lambda name: None)
    rendering.gl_problem.cache_clear()
    try:
        builder = DiagramBuilder()
        _, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        scene_graph.AddRenderer("fallback", rendering.make_render_engine("gl"))
        scene_graph.AddRenderer("again", rendering.make_render_engine("gl"))
    finally:
        rendering.gl_problem.cache_clear()
    assert scene_graph.GetRendererTypeName("fallback").endswith("RenderEngineVtk")
    warnings = [r.getMessage() for r in caplog.records if "camera.renderer" in r.getMessage()]
    assert len(warnings) == 1 and "xvfb" in warnings[0] and "vtk" in warnings[0], warnings


def test_correspondence_survives_a_170_degree_roll(scene):
    status, errors, _ = centroid_errors(scene, orbit(0.0, roll_deg=170.0))
    assert status == ExtractorStatus.OK
    assert np.abs(errors).max() < 0.3  # each dot is matched to its own target point


def test_a_dot_out_of_the_image_at_acquisition(scene):
    X_TC = orbit(0.0, offset=(-0.35, 0.0))  # dots 1 and 2 (x = +0.1) are off the right edge
    status, errors, context = centroid_errors(scene, X_TC)
    assert status == ExtractorStatus.OUT_OF_VIEW
    visible = scene.extractor.GetOutputPort("visible").Eval(context)
    assert visible.tolist() == [1.0, 0.0, 0.0, 1.0]
    assert rms(errors[[0, 3]]) < 0.1


def test_looking_away_from_the_board(scene):
    X_TC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, -0.75])
    context = scene.extract(X_TC)
    status = scene.extractor.GetOutputPort("status").Eval(context)[0]
    assert ExtractorStatus(int(status)) == ExtractorStatus.NO_FEATURES
    assert scene.extractor.GetOutputPort("visible").Eval(context).tolist() == [0.0] * 4


def test_depths_from_the_depth_image(scene):
    X_TC = orbit(30.0)
    _, _, context = centroid_errors(scene, X_TC)
    Z = scene.extractor.GetOutputPort("depths").Eval(context)
    np.testing.assert_allclose(Z, scene.points_C(X_TC)[:, 2], atol=2e-3)


def test_a_short_run_renders_at_the_camera_rate(scene):
    simulator = Simulator(scene.diagram, scene.context_at(X_TC_DESIRED))
    simulator.AdvanceTo(0.11)
    context = scene.extractor.GetMyContextFromRoot(simulator.get_context())
    stats = scene.extractor.stats(context)
    assert stats["frames_rendered"] == 4  # t = 0, 1/30, 2/30, 3/30
    assert stats["render_time_s"] > 0 and stats["extract_time_s"] > 0


def test_noisy_rendering_keeps_centroids_within_a_fifth_of_a_pixel():
    noisy = Scene(CameraConfig(kind="rendered", fx=600.0, fy=600.0, noise_stddev=8.0,
                               noise_seed=1))
    X_TC = orbit(0.0, roll_deg=7.0)
    board = noisy.color(X_TC).data[230:250, 300:340, :3].astype(float)
    assert np.std(board) > 3.0  # the noise is there (halved by clipping at white)
    status, errors, _ = centroid_errors(noisy, X_TC)
    assert status == ExtractorStatus.OK
    assert rms(errors) < 0.2


def test_camera_on_a_plant_body_from_yaml():
    config = yaml_load_typed(schema=CameraConfig, data="""
        kind: rendered
        width: 320
        height: 240
        fov_y_deg: 40.0
        """)
    X_BC = yaml_load_typed(schema=Transform, data="""
        {translation: [0.0, 0.0, 0.05], rotation: !Rpy {deg: [0.0, 0.0, 90.0]}}
        """).GetDeterministicValue()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
    add_target_board(plant, TARGET, POINTS, X_WT)
    mount = plant.AddRigidBody("mount", plant.AddModelInstance("mount"),
                               SpatialInertia.SolidSphereWithMass(0.1, 0.01))
    X_TC = orbit(10.0, offset=(0.02, 0.0))
    X_WB = X_WT @ X_TC @ X_BC.inverse()
    plant.WeldFrames(plant.world_frame(), mount.body_frame(), X_WB)
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, config,
                                 plant.GetBodyFrameIdOrThrow(mount.index()), X_BC, PERIOD, False)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    image = camera.color_image.Eval(camera.sensor.GetMyContextFromRoot(context))
    assert (image.width(), image.height()) == (320, 240)
    blobs = detect_blobs(to_gray(image.data), 100, 4, 5000)
    exact = camera.camera.project(Scene.points_C(X_TC))
    assert len(blobs.areas) == 4
    nearest = np.min(np.linalg.norm(blobs.centroids[:, None] - exact[None], axis=2), axis=0)
    assert np.sqrt(np.mean(nearest ** 2)) < 0.15


def test_connecting_a_mismatched_extractor_fails_at_build_time():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, RENDERED, scene_graph.world_frame_id(),
                                 RigidTransform(), PERIOD, False)
    s_desired = camera.camera.project_normalized(POINTS + [0.0, 0.0, 0.75])
    wants_depth = builder.AddSystem(FeatureExtractor(camera.camera, s_desired, camera.period))
    with pytest.raises(ValueError, match="^depth: the rendered camera must render a depth image"):
        connect_to_extractor(builder, camera, wants_depth)
    other = PinholeCamera(640, 480, 500.0, 500.0, 319.5, 239.5)
    with pytest.raises(ValueError, match="differs"):
        connect_to_extractor(builder, camera, builder.AddSystem(
            FeatureExtractor(other, s_desired, camera.period)))


def test_the_sensor_uses_the_corrected_intrinsics(scene):
    info = scene.camera.sensor.default_color_render_camera().core().intrinsics()
    expected = render_camera_info(scene.model)
    assert (info.center_x(), info.center_y()) == (expected.center_x(), expected.center_y())
    assert (info.focal_x(), info.focal_y()) == (scene.model.fx, scene.model.fy)


def test_camera_info_round_trip():
    camera = PinholeCamera(320, 240, 410.0, 400.0, 150.25, 130.5)
    assert PinholeCamera.from_camera_info(to_camera_info(camera)) == camera
    config = CameraConfig(kind="rendered", width=320, height=240, fx=410.0, fy=400.0,
                          cx=150.25, cy=130.5)
    assert config.model() == camera
    with pytest.raises(ValueError, match="^skew: "):
        to_camera_info(PinholeCamera(320, 240, 410.0, 400.0, 150.0, 130.0, skew=1.0))


def test_fov_gives_square_pixels_and_centred_principal_point():
    camera = CameraConfig(width=640, height=480, fov_y_deg=90.0).model()
    assert camera.fx == camera.fy == pytest.approx(240.0)
    assert (camera.cx, camera.cy) == (319.5, 239.5)


@pytest.mark.parametrize("field, value", [
    ("fx", 0.0), ("fy", -1.0), ("cx", 700.0), ("cy", -3.0), ("fov_y_deg", 180.0),
    ("clipping_near", 0.0), ("clipping_far", 0.001), ("depth_min", 0.001),
    ("depth_max", 20.0), ("noise_stddev", -1.0), ("width", 0), ("skew", 1.0),
    ("kind", "fisheye"), ("renderer", "opengl")])
def test_bad_configuration_names_the_field(field, value):
    config = CameraConfig(**{"kind": "rendered", field: value})
    with pytest.raises(ValueError, match=f"^{field}: "):
        add_rendered_camera(DiagramBuilder(), None, config, None, RigidTransform(), PERIOD,
                            False)
    with pytest.raises(ValueError, match=f"^camera.{field}: "):
        load_scenario("free-camera", overrides={"camera.kind": "rendered", f"camera.{field}":
                                                value})


def test_image_noise_is_gaussian_and_reproducible():
    noise = ColorImageNoise(64, 48, stddev=8.0, seed=3, rate_hz=10.0)
    clean = ImageRgba8U(64, 48)
    clean.mutable_data[:] = 128
    context = noise.CreateDefaultContext()
    noise.get_input_port().FixValue(context, clean)

    def frame(t):
        context.SetTime(t)
        return noise.get_output_port().Eval(context).data.astype(float).copy()

    first, again, later = frame(0.1), frame(0.1), frame(0.2)
    np.testing.assert_array_equal(first, again)
    assert np.any(first != later)
    assert np.std(first[:, :, :3] - 128) == pytest.approx(8.0, rel=0.1)
    assert np.all(first[:, :, 3] == 128)  # alpha is left alone


@pytest.mark.slow
def test_gl_on_a_machine_without_xvfb_runs_the_main_job_with_vtk_and_one_warning(tmp_path):
    """No DISPLAY and no Xvfb on the PATH, GL asked for: the run renders with VTK through EGL
    (in a process where GL never ran) and says why once."""
    bin_dir = Path(sys.executable).parent
    environment = {key: value for key, value in os.environ.items() if key != "DISPLAY"}
    done = subprocess.run(
        [str(bin_dir / "ibvs-sim"), "eye-in-hand", "--scenario-text", "{camera: {renderer: gl}}",
         "--max-time", "0.2", "--no-report", "--out", str(tmp_path / "run")],
        env=environment | {"PATH": str(bin_dir)}, capture_output=True,
        text=True, timeout=300)
    assert done.returncode == 1, done.stderr  # stopped at its --max-time
    warnings = [line for line in done.stderr.splitlines() if "camera.renderer" in line]
    assert len(warnings) == 1 and "rendering with vtk" in warnings[0], done.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "max_time" and metrics["frames_rendered"] >= 5
