"""What a monocular camera costs and saves on the rendered eye-in-hand main job. Prints JSON.

- main_job: the default run (depth image) against `extractor.depth_source: estimated` (the
  observer, from a guess twice the true depth) and `constant`: wall time, the time spent
  rendering per frame (``render_time_s / frames_rendered``: the color image, plus the depth
  image when it is rendered), the extractor's image work per frame, iterations.
- estimator_us: one `DepthEstimation.update` of 4 points, per method.
- lens_ms: `ImageDistortion` of one 640 x 480 color frame (cv2.remap, precomputed maps), and
  building its maps.
"""

import json
import time

import numpy as np

from cameras.lens import ImageDistortion
from diagrams.scenarios.registry import load_scenario
from diagrams.run.runner import run
from ibvs.depth_estimation import DepthEstimation
from pydrake.systems.sensors import ImageRgba8U

CALLS = 2000


def main_job(depth_source: str) -> dict:
    overrides = {"extractor.depth_source": depth_source, "extractor.constant_depth": 1.14}
    start = time.perf_counter()
    metrics = run(load_scenario("eye-in-hand", overrides=overrides)).metrics
    frames = metrics["frames_rendered"]
    return {"status": metrics["status"], "iterations": metrics["iterations"],
            "wall_s": round(time.perf_counter() - start, 2),
            "render_ms_per_frame": round(1e3 * metrics["render_time_s"] / frames, 3),
            "extract_ms_per_frame": round(1e3 * metrics["extract_time_s"] / frames, 3),
            "depth_error_final": metrics.get("depth_error_final")}


def estimator_us(method: str) -> float:
    estimation = DepthEstimation(method, 4, 0.04, 1.0, 1e-3, 30.0)
    state = estimation.initial_state()
    s = np.array([0.1, 0.1, -0.1, 0.1, -0.1, -0.1, 0.1, -0.1])
    twist = np.array([0.05, -0.02, 0.03, 0.1, -0.05, 0.2])
    state, _ = estimation.update(state, s, np.ones(4), twist)
    start = time.perf_counter()
    for _ in range(CALLS):
        state, _ = estimation.update(state, s, np.ones(4), twist)
    return round((time.perf_counter() - start) / CALLS * 1e6, 1)


def lens_ms() -> dict:
    camera = load_scenario("eye-in-hand").camera.model()
    start = time.perf_counter()
    lens = ImageDistortion(camera, [-0.2, 0.0, 0.0, 0.0, 0.0], "color")
    build = time.perf_counter() - start
    context = lens.CreateDefaultContext()
    ideal = lens.ideal_camera  # what the renderer draws: wider than the image, for the lens
    image = ImageRgba8U(ideal.width, ideal.height)
    lens.get_input_port().FixValue(context, image)
    start = time.perf_counter()
    for _ in range(200):
        context.SetTime(context.get_time() + 1.0)  # a new time: the output is recomputed
        lens.get_input_port().FixValue(context, image)
        lens.get_output_port().Eval(context)
    return {"remap_ms": round((time.perf_counter() - start) / 200 * 1e3, 3),
            "build_maps_ms": round(build * 1e3, 1)}


if __name__ == "__main__":
    print(json.dumps({
        "main_job": {source: main_job(source)
                     for source in ("depth_image", "estimated", "constant")},
        "estimator_us": {method: estimator_us(method)
                         for method in ("least_squares", "observer")},
        "lens_ms": lens_ms(),
    }, indent=2))
