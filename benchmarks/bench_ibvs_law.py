"""Speed of the IBVS law and of the sampled free-camera loop. Prints JSON.

- law_us: microseconds per `IbvsLaw.step` (current L, SVD pseudo-inverse) for 4, 16, 64 points.
- numpy_loop_us_per_sample: one sample of the plain numpy loop (projection, law, exact motion).
- diagram_us_per_sample: one controller sample of the Drake diagram (with its run monitor).
"""

import json
import timeit

import numpy as np

from diagrams.scenarios.free_camera import build_free_camera, run_free_camera
from diagrams.scenarios.free_camera_config import FreeCameraScenario
from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.sampled_loop import run_sampled_loop


def law_microseconds(num_points: int, repeats: int = 5000) -> float:
    rng = np.random.default_rng(0)
    s_desired = rng.uniform(-0.2, 0.2, 2 * num_points)
    law = IbvsLaw(IbvsSettings(), s_desired, np.ones(num_points))
    s, Z = s_desired + rng.normal(0, 0.01, 2 * num_points), np.full(num_points, 1.1)
    return min(timeit.repeat(lambda: law.step(s, Z), number=repeats, repeat=3)) / repeats * 1e6


def main():
    scenario = FreeCameraScenario()
    loop = build_free_camera(scenario)
    X_WC0 = scenario.camera_pose_initial.GetDeterministicValue()
    samples = 600
    loop_s = min(timeit.repeat(lambda: run_sampled_loop(
        loop.law, np.array(scenario.target_points), X_WC0.rotation().matrix(),
        X_WC0.translation(), 0.04, samples), number=1, repeat=5))
    metrics = min((run_free_camera(scenario).metrics for _ in range(3)),
                  key=lambda m: m["wall_time_s"])
    print(json.dumps({
        "law_us": {str(n): round(law_microseconds(n), 2) for n in (4, 16, 64)},
        "numpy_loop_us_per_sample": round(loop_s / samples * 1e6, 2),
        "diagram_us_per_sample": round(metrics["wall_time_s"] / (metrics["iterations"] + 1)
                                       * 1e6, 2),
        "diagram_samples": metrics["iterations"] + 1,
    }, indent=2))


if __name__ == "__main__":
    main()
