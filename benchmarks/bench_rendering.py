"""Speed of the rendered camera and of the feature extractor, at 640x480 and 320x240. Prints JSON.

Per resolution (4 dots, camera 0.75 m from the board, tilted 20 degrees, rolled 30 degrees):

- render_color_ms: one RenderEngineVtk color frame (RgbdSensor output evaluated at a new
  time); gl_render_color_ms: the same frame by RenderEngineGl (``camera.renderer: gl``, on
  its X display; run last, since VTK draws through GLX once GL has run); gl_speedup: the
  ratio of the two.
- render_color_depth_ms: one color frame and one depth frame.
- extract_ms: the extractor's image work per tracked frame (gray, dots, tracking, depths, L),
  as its ``extract_time_s`` counter measures it; extract_update_ms: the whole periodic update
  call, Drake included.
- rendered_loop: the rendered free-camera loop (default scenario, converging below 0.5 px):
  its wall time over the time spent rendering (the overhead ratio) and its realtime factor.
- breakdown_ms: gray conversion, `detect_blobs`, `acquire` (the initial correspondence, first
  frame only) and `track` (every later frame) alone.
"""

import json
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from cameras.config import CameraConfig
from cameras.rendering import add_rendered_camera
from cameras.targets import TargetBoardConfig, add_target_board
from diagrams.run.runner import run
from diagrams.scenarios.free_camera import FreeCameraScenario
from cameras.dot_detection import acquire, detect_blobs, no_tracks, track
from cameras.feature_extractor import ExtractorSettings, FeatureExtractor, to_gray

TARGET = TargetBoardConfig()
POINTS = np.asarray(FreeCameraScenario().target_points)
FRAMES = 60


def camera_pose_in_target(tilt_deg=20.0, roll_deg=30.0) -> RigidTransform:
    R = RotationMatrix.MakeXRotation(np.radians(tilt_deg))
    return RigidTransform(R @ RotationMatrix.MakeZRotation(np.radians(roll_deg)),
                          R @ np.array([0.0, 0.0, -0.75]))


def per_call_ms(function, calls=FRAMES) -> float:
    function()  # warm up (the first render sets the renderer up)
    start = time.perf_counter()
    for _ in range(calls):
        function()
    return (time.perf_counter() - start) / calls * 1e3


def board_camera(width: int, height: int, renderer: str, depth: bool):
    """The board at the world origin seen by a camera of ``renderer`` mounted on the world
    frame at X_TC: the `RenderedCamera` and ``render(ports)``, which evaluates them at a new
    time (a new context state, so each evaluation renders)."""
    f = 600.0 * width / 640
    config = CameraConfig(kind="rendered", width=width, height=height, fx=f, fy=f,
                          cx=width / 2 - 0.5, cy=height / 2 - 0.5, renderer=renderer,
                          renderer_name=f"bench_{renderer}")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
    add_target_board(plant, TARGET, POINTS, RigidTransform())
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, config, scene_graph.world_frame_id(),
                                 camera_pose_in_target(), 1.0 / 30.0, depth=depth)
    context = builder.Build().CreateDefaultContext()
    sensor_context = camera.sensor.GetMyContextFromRoot(context)
    clock = iter(range(1, 10**9))

    def render(ports):
        context.SetTime(next(clock) * 1e-3)
        return [port.Eval(sensor_context) for port in ports]

    return camera, render


def bench(width: int, height: int) -> dict:
    camera, render = board_camera(width, height, "vtk", depth=True)
    color_ms = per_call_ms(lambda: render([camera.color_image]))
    color_depth_ms = per_call_ms(lambda: render([camera.color_image, camera.depth_image]))
    color, depth = render([camera.color_image, camera.depth_image])

    model = camera.camera
    s_desired = model.project_normalized(POINTS + [0.0, 0.0, 0.75]).reshape(-1)
    extractor = FeatureExtractor(model, s_desired, camera.period, ExtractorSettings(),
                                 TARGET.relative_dot_areas(len(POINTS)))
    ex_context = extractor.CreateDefaultContext()
    extractor.GetInputPort("color_image").FixValue(ex_context, color)
    extractor.GetInputPort("depth_image").FixValue(ex_context, depth)

    def update():
        ex_context.SetDiscreteState(extractor.EvalUniquePeriodicDiscreteUpdate(ex_context))

    update()  # the first frame acquires the dots
    first = extractor.stats(ex_context)
    update_ms = per_call_ms(update)
    stats = extractor.stats(ex_context)
    extract_s = stats["extract_time_s"] - first["extract_time_s"]
    frames = stats["frames_rendered"] - first["frames_rendered"]
    gray = to_gray(color.data)
    settings = ExtractorSettings()
    max_area = int(settings.max_area_fraction * width * height)
    blobs = detect_blobs(gray, settings.threshold, settings.min_area_px, max_area)
    reference = model.normalized_to_pixel(s_desired.reshape(-1, 2))
    tracks = track(blobs, no_tracks(reference), reference, TARGET.relative_dot_areas(len(POINTS)),
                   (width, height), settings.gate_px, settings.area_ratio)
    assert tracks.visible.all(), "the benchmark scene must show every dot"
    return {
        "render_color_ms": round(color_ms, 3),
        "render_color_depth_ms": round(color_depth_ms, 3),
        "extract_ms": round(extract_s / frames * 1e3, 3),
        "extract_update_ms": round(update_ms, 3),
        "breakdown_ms": {
            "gray": round(per_call_ms(lambda: to_gray(color.data), 500), 4),
            "detect_blobs": round(per_call_ms(lambda: detect_blobs(
                gray, settings.threshold, settings.min_area_px, max_area), 500), 4),
            "acquire": round(per_call_ms(lambda: acquire(
                blobs, reference, TARGET.relative_dot_areas(len(POINTS))), 500), 4),
            "track": round(per_call_ms(lambda: track(
                blobs, tracks, reference, TARGET.relative_dot_areas(len(POINTS)), (width, height),
                settings.gate_px, settings.area_ratio), 500), 4),
        },
    }


def rendered_loop(width: int, height: int) -> dict:
    scenario = FreeCameraScenario()
    scale = width / 640
    scenario.camera = CameraConfig(kind="rendered", width=width, height=height, fx=800 * scale,
                                   fy=800 * scale, cx=width / 2 - 0.5, cy=height / 2 - 0.5)
    scenario.controller.tolerance_px = 0.5
    metrics = run(scenario).metrics
    return {"status": metrics["status"], "frames": metrics["frames_rendered"],
            "overhead_ratio": round(metrics["wall_time_s"] / metrics["render_time_s"], 3),
            "realtime_factor": round(metrics["realtime_factor"], 2)}


def gl_frames(width: int, height: int, vtk_ms: float) -> dict:
    gl_camera, gl_render = board_camera(width, height, "gl", depth=False)
    gl_ms = per_call_ms(lambda: gl_render([gl_camera.color_image]))
    return {"gl_render_color_ms": round(gl_ms, 3), "gl_speedup": round(vtk_ms / gl_ms, 2)}


def main():
    results = {}
    for w, h in ((640, 480), (320, 240)):
        results[f"{w}x{h}"] = bench(w, h) | {"rendered_loop": rendered_loop(w, h)}
    for w, h in ((640, 480), (320, 240)):
        results[f"{w}x{h}"] |= gl_frames(w, h, results[f"{w}x{h}"]["render_color_ms"])
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
