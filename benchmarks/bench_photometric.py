"""Speed of photometric servoing (``features: photometric``). Prints JSON.

- law_ms: milliseconds per `PhotometricLaw.step` on a 160 x 120 image (the main camera's
  640 x 480 downsampled 4 times, border 5: 16500 pixels) for each L estimate, with the
  pseudo-inverse and with the Levenberg-Marquardt-like law; and on ViSP's 320 x 240 case
  (border 10: 66000 pixels), current L.
- image_ms: the synthetic camera's exact 640 x 480 image of the textured plate, downsampled
  (`plane_image` + `downsampled`); and the rendered camera's frame made grey and downsampled
  (the extractor's work, the render not included).
- iteration_ms: a whole 160 x 120 iteration without Drake: the exact image, then the law.
- diagram_ms_per_sample: one controller sample of the built-in `visp-photometric` (synthetic;
  its 320 x 240 image downsampled twice, to 160 x 120), its monitor and loggers included (best
  of 3 runs).
"""

import json
import sys
import timeit

import numpy as np

from cameras.feature_extractor import to_gray
from cameras.photometric_camera import downsampled, plane_image
from cameras.textures import value_noise
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from ibvs.camera import PinholeCamera
from ibvs.ibvs_law import IbvsSettings
from ibvs.photometric import PhotometricLaw

PLATE = np.array([[-0.3, -0.225, 0], [0.3, -0.225, 0], [0.3, 0.225, 0], [-0.3, 0.225, 0]])
CAMERA = PinholeCamera(640, 480, 600.0, 600.0, 319.5, 239.5)


def best_ms(function, number: int = 20) -> float:
    function()
    return min(timeit.repeat(function, number=number, repeat=5)) / number * 1e3


def main():
    texture = value_noise().astype(float)
    desired = downsampled(plane_image(texture, PLATE + [0, 0, 0.45], CAMERA), 4)
    current = downsampled(plane_image(texture, PLATE + [0.01, -0.01, 0.5], CAMERA), 4)
    intrinsics = (150.0, 150.0, 79.5, 59.5)  # the downsampled camera (image_camera)
    law_ms = {}
    for name, interaction, mu in (("current", "current", 0.0), ("desired", "desired", 0.0),
                                  ("mean", "mean", 0.0), ("desired_lm", "desired", 0.01)):
        law = PhotometricLaw(IbvsSettings(gain=10.0, interaction=interaction), PLATE[:, :2]
                             .reshape(-1), np.full(4, 0.45), desired, intrinsics, 5, mu)
        law_ms[name] = round(best_ms(lambda: law.step(current.reshape(-1), np.ones(1))), 3)
    visp_camera = PinholeCamera(320, 240, 870.0, 870.0, 160.0, 120.0)
    visp_plate = PLATE * [1.0, 0.215 / 0.225, 1.0]
    visp_desired = plane_image(texture, visp_plate + [0, 0, 1.0], visp_camera)
    visp_current = plane_image(texture, visp_plate + [0.01, 0, 1.1], visp_camera)
    visp_law = PhotometricLaw(IbvsSettings(gain=30.0), visp_plate[:, :2].reshape(-1),
                              np.ones(4), visp_desired, (870.0, 870.0, 160.0, 120.0), 10)
    law_ms["visp_320x240_current"] = round(best_ms(
        lambda: visp_law.step(visp_current.reshape(-1), np.ones(1))), 3)
    frame = np.dstack([np.full((480, 640), 128, np.uint8)] * 3 + [np.full((480, 640), 255,
                                                                           np.uint8)])
    image_ms = {
        "synthetic_640x480_to_160x120": round(best_ms(
            lambda: downsampled(plane_image(texture, PLATE + [0.01, -0.01, 0.5], CAMERA), 4)),
            3),
        "rendered_frame_to_160x120": round(best_ms(
            lambda: downsampled(to_gray(frame).astype(float), 4)), 3)}
    law = PhotometricLaw(IbvsSettings(gain=10.0), PLATE[:, :2].reshape(-1), np.full(4, 0.45),
                         desired, intrinsics, 5)
    iteration_ms = round(best_ms(lambda: law.step(downsampled(plane_image(
        texture, PLATE + [0.01, -0.01, 0.5], CAMERA), 4).reshape(-1), np.ones(1))), 3)
    scenario = load_scenario("visp-photometric", overrides={"photometric.downsample": 2,
                                                            "photometric.border": 5})
    run(scenario)
    metrics = min((run(scenario).metrics for _ in range(3)), key=lambda m: m["wall_time_s"])
    samples = round(metrics["sim_time_s"] / scenario.controller.period) + 1
    json.dump({"law_ms": law_ms, "image_ms": image_ms, "iteration_160x120_ms": iteration_ms,
               "diagram_ms_per_sample": round(metrics["wall_time_s"] / samples * 1e3, 3),
               "diagram_iterations": metrics["iterations"]}, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
