"""Speed of the main job (eye-in-hand, rendered camera). Prints JSON.

For each resolution: the realtime factor, the overhead ratio (wall time / time spent
rendering), ms per render and per extraction, and the wall time of the same run with the
synthetic camera (everything but the images: plant, controllers, IBVS, monitor). Also the peak
resident memory of the process.
"""

import json
import resource
import sys

from diagrams.scenarios.eye_in_hand import EyeInHandScenario, run_eye_in_hand
from diagrams.scenarios.ibvs import CameraConfig

RESOLUTIONS = {"640x480": CameraConfig(kind="rendered", fx=600.0, fy=600.0),
               "320x240": CameraConfig(kind="rendered", width=320, height=240, fx=300.0,
                                       fy=300.0, cx=159.5, cy=119.5)}


def measure(camera: CameraConfig) -> dict:
    metrics = run_eye_in_hand(EyeInHandScenario(camera=camera)).metrics
    synthetic = EyeInHandScenario(camera=CameraConfig(**{**camera.__dict__, "kind": "synthetic"}))
    synthetic_metrics = run_eye_in_hand(synthetic).metrics
    frames = metrics["frames_rendered"]
    return {
        "status": metrics["status"],
        "sim_time_s": metrics["sim_time_s"],
        "wall_time_s": round(metrics["wall_time_s"], 3),
        "realtime_factor": round(metrics["realtime_factor"], 3),
        "overhead_ratio": round(metrics["wall_time_s"] / metrics["render_time_s"], 3),
        "render_ms_per_frame": round(metrics["render_time_s"] / frames * 1e3, 2),
        "extract_ms_per_frame": round(metrics["extract_time_s"] / frames * 1e3, 3),
        "synthetic_wall_time_s": round(synthetic_metrics["wall_time_s"], 3),
        "synthetic_realtime_factor": round(synthetic_metrics["realtime_factor"], 3),
    }


def main():
    results = {name: measure(camera) for name, camera in RESOLUTIONS.items()}
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    results["peak_memory_mib"] = round(kib / 1024, 1)
    json.dump(results, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
