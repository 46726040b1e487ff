"""Realtime factor of each torque controller on each arm (no camera); prints JSON.

Spherical arm: Example 6.7's sinusoids (joint controllers) and Example 7.4 (task space), with
the book's (10, 10) gains ((4, 10) for passivity), on a 1 ms discrete plant and on the
continuous plant the examples use (but for the discontinuous sliding mode). 6-DOF arm:
``six_dof_tracking_run`` on a 1 ms plant.
Each run simulates ``DURATION`` seconds and logs at 200 Hz; wall time includes the logging.

Run: ``.venv/bin/python benchmarks/bench_joint_control.py``
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace

from diagrams.scenarios.chapter6 import (EXAMPLES, JOINT_CONTROLLERS, TASK_CONTROLLERS, simulate,
                               six_dof_tracking_run)
from diagrams.outputs.files import to_jsonable

DURATION = 5.0


def spherical_run(controller: str, time_step: float):
    example = "example-7.4" if controller in TASK_CONTROLLERS else "example-6.7"
    gains = (4.0, 10.0) if controller == "passivity" else (10.0, 10.0)
    return replace(EXAMPLES[example].run, controller=controller, gains=gains,
                   duration=DURATION, time_step=time_step)


def measure(run) -> dict:
    print(f"{run.arm} {run.controller} time step {run.time_step:g}", file=sys.stderr)
    metrics, _ = simulate(run)
    return {"arm": run.arm, "controller": run.controller, "time_step": run.time_step,
            "sim_time_s": run.duration, "wall_time_s": metrics["wall_time_s"],
            "realtime_factor": metrics["realtime_factor"],
            "final_error_norm": metrics["final_error_norm"]}


def main() -> None:
    controllers = JOINT_CONTROLLERS + TASK_CONTROLLERS
    runs = [spherical_run(c, 1e-3) for c in controllers]
    # The discontinuous sliding-mode law needs fixed steps (see diagrams.scenarios.chapter6.build).
    runs += [spherical_run(c, 0.0) for c in controllers if c != "sliding-mode"]
    runs += [six_dof_tracking_run(c, duration=DURATION) for c in JOINT_CONTROLLERS]
    print(json.dumps(to_jsonable({"benchmark": "joint_control", "results":
                                  [measure(run) for run in runs]}), indent=2))


if __name__ == "__main__":
    main()
