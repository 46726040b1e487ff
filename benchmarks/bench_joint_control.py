"""Realtime factor of each torque controller on each arm (no camera); prints JSON.

Spherical arm: Example 6.7's sinusoids (joint controllers) and Example 7.4 (task space), with
the book's (10, 10) gains ((4, 10) for passivity), on a 1 ms discrete plant and on the
continuous plant the examples use (but for the discontinuous sliding mode). 6-DOF arm:
the built-in `six-dof-tracking` (bandwidth gains) on a 1 ms plant.
Each run simulates ``DURATION`` seconds and logs at 200 Hz; wall time includes the logging.

Run: ``.venv/bin/python benchmarks/bench_joint_control.py``
"""

from __future__ import annotations

import json
import sys

from diagrams.outputs.files import to_jsonable
from diagrams.run.runner import run
from diagrams.scenarios.joint_tracking import TASK_CONTROLLERS
from diagrams.scenarios.registry import load_scenario
from diagrams.systems.joint_controllers import JOINT_CONTROLLERS

DURATION = 5.0


def spherical_run(controller: str, time_step: float):
    example = "example-7.4" if controller in TASK_CONTROLLERS else "example-6.7"
    gains = [4.0, 10.0] if controller == "passivity" else [10.0, 10.0]
    return load_scenario(example, overrides={"controller": controller, "gains": gains,
                                             "max_time": DURATION, "time_step": time_step})


def six_dof_run(controller: str):
    return load_scenario("six-dof-tracking", overrides={"controller": controller,
                                                        "max_time": DURATION})


def measure(scenario) -> dict:
    print(f"{scenario.arm} {scenario.controller} time step {scenario.time_step:g}",
          file=sys.stderr)
    metrics = run(scenario).metrics
    return {"arm": scenario.arm, "controller": scenario.controller,
            "time_step": scenario.time_step, "sim_time_s": scenario.max_time,
            "wall_time_s": metrics["wall_time_s"], "realtime_factor": metrics["realtime_factor"],
            "final_error_norm": metrics["final_error_norm"]}


def main() -> None:
    controllers = JOINT_CONTROLLERS + TASK_CONTROLLERS
    runs = [spherical_run(c, 1e-3) for c in controllers]
    # The discontinuous sliding-mode law needs fixed steps (see the joint-tracking kind).
    runs += [spherical_run(c, 0.0) for c in controllers if c != "sliding-mode"]
    runs += [six_dof_run(c) for c in JOINT_CONTROLLERS]
    print(json.dumps(to_jsonable({"benchmark": "joint_control", "results":
                                  [measure(scenario) for scenario in runs]}), indent=2))


if __name__ == "__main__":
    main()
