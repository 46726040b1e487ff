"""Speed of the main job (eye-in-hand, rendered camera) and of the Panda built-in (its meshes
in the scene). Prints JSON.

For each scenario and resolution: the realtime factor, the overhead ratio (wall time / time spent
rendering), the work outside rendering per simulated second, ms per render and per extraction,
and the wall time of the same run with the synthetic camera (everything but the images: plant,
controllers, IBVS, monitor); the same with our own computed torque (`computed-torque-reference`,
a Python callback at every 1 ms plant step) in place of Drake's C++ InverseDynamicsController.
Also the peak resident memory of the process.
"""

import json
import resource
import sys

from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario

RESOLUTIONS = {"640x480": {},
               "320x240": {"camera.width": 320, "camera.height": 240, "camera.fx": 300.0,
                           "camera.fy": 300.0, "camera.cx": 159.5, "camera.cy": 119.5}}


SCENARIOS = ("eye-in-hand", "panda-eye-in-hand")


def measure(scenario: str, camera: dict) -> dict:
    metrics = run(load_scenario(scenario, overrides=camera)).metrics
    synthetic = {name: run(load_scenario(scenario, overrides={
        **camera, "camera.kind": "synthetic", "joint_controller": controller})).metrics
        for name, controller in (("drake", "computed-torque"),
                                 ("reference", "computed-torque-reference"))}
    frames = metrics["frames_rendered"]
    outside = metrics["wall_time_s"] - metrics["render_time_s"]
    return {
        "status": metrics["status"],
        "sim_time_s": metrics["sim_time_s"],
        "wall_time_s": round(metrics["wall_time_s"], 3),
        "realtime_factor": round(metrics["realtime_factor"], 3),
        "overhead_ratio": round(metrics["wall_time_s"] / metrics["render_time_s"], 3),
        "outside_rendering_s_per_simulated_s": round(outside / metrics["sim_time_s"], 4),
        "render_ms_per_frame": round(metrics["render_time_s"] / frames * 1e3, 2),
        "extract_ms_per_frame": round(metrics["extract_time_s"] / frames * 1e3, 3),
        "synthetic_wall_s_per_simulated_s": {
            name: round(m["wall_time_s"] / m["sim_time_s"], 4) for name, m in synthetic.items()},
    }


def main():
    results = {scenario: {name: measure(scenario, camera) for name, camera in RESOLUTIONS.items()}
               for scenario in SCENARIOS}
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    results["peak_memory_mib"] = round(kib / 1024, 1)
    json.dump(results, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
