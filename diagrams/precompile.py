"""Compiles numba's kernels into its cache by running, briefly, what a first run runs: the main
job's arm and law (on the synthetic camera: the kernels are the rendered camera's too), the
Panda's (seven joints, the QP), the photometric law, the free camera on points, lines and
moments and the batch engine of the sweeps, in two processes at once (one per core).

`make` runs it once it has installed the project (``python -m diagrams.precompile``), so that a
user's first `ibvs-sim` loads its kernels from the cache instead of compiling them (about half
a minute). The cache is numba's own: ``NUMBA_CACHE_DIR`` when set, else beside the sources;
the Dask workers of a sweep on this machine read the same one.
"""

from __future__ import annotations

import multiprocessing
import sys
import time

# What each process runs: (engine, scenario, dotted overrides).
WORK = (
    (("diagram", "eye-in-hand", {"camera.kind": "synthetic", "max_time": 0.3}),
     ("diagram", "panda-eye-in-hand", {"camera.kind": "synthetic", "max_time": 0.1,
                                       "arm_control.solver": "qp"}),
     ("diagram", "panda-eye-in-hand", {"camera.kind": "synthetic", "max_time": 0.1,
                                       "arm_control.form": "direct"}),
     ("diagram", "visp-photometric", {"max_time": 0.1})),
    (("diagram", "free-camera", {"max_time": 0.3}),
     ("batch", "example-7.1", {"controller.period": 0.01, "max_time": 0.3}),
     ("diagram", "free-camera", {"features": "lines", "max_time": 0.1}),
     ("diagram", "free-camera", {"features": "moments", "moment_invariants": "pxpy",
                                 "max_time": 0.1, "target_points": [
         [-0.1, -0.05, 0.0], [0.1, -0.05, 0.0], [0.1, 0.05, 0.0], [-0.1, 0.05, 0.0]]})),
)


def run_briefly(work) -> str:
    """Runs each (engine, scenario, overrides) of ``work`` on its engine; returns what failed
    as text (an exception itself may not come back through the pool: it would hang)."""
    try:
        run_each(work)
    except Exception as error:  # noqa: BLE001 -- any failure is reported, as text
        return f"{type(error).__name__}: {error}"
    return ""


def run_each(work) -> None:
    """Runs each (engine, scenario, overrides) of ``work`` on its engine."""
    from diagrams.run.runner import run
    from diagrams.scenarios.registry import load_scenario
    from diagrams.sweep.engines import batch_run
    from ibvs.batch import simulate_batch
    for engine, name, overrides in work:
        scenario = load_scenario(name, overrides=overrides)
        if engine == "batch":
            simulate_batch([batch_run(scenario)])
        else:
            run(scenario)


def main() -> int:
    start = time.perf_counter()
    context = multiprocessing.get_context("spawn")  # pydrake's rule: never fork it
    with context.Pool(len(WORK)) as pool:
        failures = [failure for failure in pool.map(run_briefly, WORK) if failure]
    if failures:
        print(f"precompile: {'; '.join(failures)}", file=sys.stderr)
        return 1
    print(f"compiled numba's kernels into its cache in {time.perf_counter() - start:.0f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
