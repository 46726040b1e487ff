"""Speed of the batch engine (ibvs.batch) and of sweeps on Dask. Prints JSON.

- batch_us_per_run_step: wall time per run-step (one sample of one run: projection, law, exact
  motion, the monitor's rules) for N runs of ViSP's 4-point tutorial geometry from random
  initial poses, to |e| < 1e-4, on all cores and on one; beside it diagram_us_per_sample, one
  sample of the same scenario's Drake diagram, measured in this process.
- lapack_us: why the engine has its own 6 x 6 kernels (ibvs.small_matrices): one call
  through numba of LAPACK's SVD (8 x 6) and symmetric eigenvalues (6 x 6), and numpy's
  batched SVD per matrix, each more than the engine's whole run-step.
- sweep_30000_runs_s: `sweep` of 10,000 random poses for each of current, desired and mean
  (30,000 runs to |e| < 1e-4) on a new 2-worker LocalCluster, start-up included.
- rendered_8_runs: a diagram-engine sweep of 8 rendered free-camera runs on 1 and on 2 workers,
  and the ratio of their wall times.
- worker_peak_rss_mb: each worker's peak resident memory in those sweeps.
"""

import json
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
from numba import njit

from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.sweep.engines import batch_run
from diagrams.sweep.execute import sweep
from diagrams.sweep.overrides import apply_values
from diagrams.sweep.spec import load_sweep
from ibvs.batch import simulate_batch

POSES = """
scenario: visp-4pts
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.25, -0.2, -1.1], max: [0.15, 0.2, -0.8]}
    rotation: !Rpy {deg: !UniformVector {min: [-10, -10, -60], max: [10, 10, 60]}}
  controller.tolerance: 1.0e-4
grid:
  controller.interaction: [current, desired, mean]
samples: SAMPLES
"""

RENDERED = """
scenario: example-7.2-rendered
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.03, 0.25, -0.3], max: [0.03, 0.3, -0.26]}
    rotation: !Rpy {deg: [45.0, 0.0, 0.0]}
  max_time: 15.0
samples: 8
engine: diagram
"""


def batch_runs(count: int):
    rng = np.random.default_rng(0)
    runs = []
    for _ in range(count):
        scenario = load_scenario("visp-4pts", overrides={"controller.tolerance": 1e-4})
        apply_values(scenario, {
            "camera_pose_initial.translation": [rng.uniform(-0.25, 0.15), rng.uniform(-0.2, 0.2),
                                                rng.uniform(-1.1, -0.8)]})
        runs.append(batch_run(scenario))
    return runs


def per_run_step_us(runs, threads=None) -> float:
    simulate_batch(runs[:4], threads)  # loads the compiled kernels
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        result = simulate_batch(runs, threads)
        best = min(best, time.perf_counter() - start)
    return best / result["samples"].sum() * 1e6


def diagram_us_per_sample() -> float:
    scenario = load_scenario("visp-4pts", overrides={"controller.tolerance": 1e-4})
    run(scenario)
    metrics = min((run(scenario).metrics for _ in range(3)), key=lambda m: m["wall_time_s"])
    return metrics["wall_time_s"] / (round(metrics["sim_time_s"] / 0.04) + 1) * 1e6


@njit(cache=True)
def _lapack_svd(A, count):
    total = 0.0
    for _ in range(count):
        total += np.linalg.svd(A, full_matrices=False)[1][5]
    return total


@njit(cache=True)
def _lapack_eigvalsh(G, count):
    total = 0.0
    for _ in range(count):
        total += np.linalg.eigvalsh(G)[0]
    return total


def lapack_us() -> dict:
    A = np.random.default_rng(1).normal(size=(8, 6))
    G = A.T @ A
    count = 20000
    _lapack_svd(A, 1), _lapack_eigvalsh(G, 1)
    stack = np.repeat(A[None], 2000, axis=0)
    return {
        "numba_svd_8x6": round(min(timeit.repeat(lambda: _lapack_svd(A, count), number=1,
                                                 repeat=3)) / count * 1e6, 3),
        "numba_eigvalsh_6x6": round(min(timeit.repeat(lambda: _lapack_eigvalsh(G, count),
                                                      number=1, repeat=3)) / count * 1e6, 3),
        "numpy_batched_svd_8x6": round(min(timeit.repeat(lambda: np.linalg.svd(
            stack, full_matrices=False), number=1, repeat=3)) / len(stack) * 1e6, 3),
    }


def timed_sweep(text: str, folder: Path, workers: int) -> tuple[float, dict]:
    path = folder / "sweep.yaml"
    path.write_text(text)
    start = time.perf_counter()
    sweep(load_sweep(path), folder / "out", workers=workers, progress=False)
    wall = time.perf_counter() - start
    summary = json.loads((folder / "out" / "summary.json").read_text())
    return wall, summary


def main():
    runs = batch_runs(2000)
    result = {
        "batch_us_per_run_step": {"N": len(runs), "all_cores": round(per_run_step_us(runs), 3),
                                  "one_thread": round(per_run_step_us(runs, 1), 3)},
        "diagram_us_per_sample": round(diagram_us_per_sample(), 1),
        "lapack_us": lapack_us(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp, "poses")
        folder.mkdir()
        wall, summary = timed_sweep(POSES.replace("SAMPLES", "10000"), folder, 2)
        result["sweep_30000_runs_s"] = {
            "wall_s": round(wall, 1),
            "convergence_rate": {g["group"]: g["convergence_rate"] for g in summary["groups"]},
            "worker_peak_rss_mb": summary.get("worker_peak_rss_mb")}
        rendered = {}
        for workers in (1, 2):
            folder = Path(tmp, f"rendered-{workers}")
            folder.mkdir()
            rendered[f"workers_{workers}_s"], summary = timed_sweep(RENDERED, folder, workers)
            rendered[f"workers_{workers}_peak_rss_mb"] = summary.get("worker_peak_rss_mb")
            rendered[f"workers_{workers}_converged"] = summary["overall"]["converged"]
        rendered["ratio_2_over_1"] = round(rendered["workers_2_s"] / rendered["workers_1_s"], 3)
        result["rendered_8_runs"] = rendered
    json.dump(result, sys.stdout, indent=2, default=float)
    print()


if __name__ == "__main__":
    main()
