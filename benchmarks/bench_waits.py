"""What a person waits for at the command line, each as the ratio it is. Prints JSON.

Every figure is the median wall time of whole `ibvs-sim` processes (``ROUNDS`` each, after one
warm-up), as a user starts them, in a temporary folder:

- help_s, version_s, print_scenario_s: `ibvs-sim --help`, `--version`,
  `ibvs-sim eye-in-hand --print-scenario`; each also over `python -c "import numpy"`
  (``*_over_numpy``).
- run_s, run_no_report_s: `ibvs-sim eye-in-hand --camera synthetic --max-time 0.5`, with its
  page and with `--no-report`; the run itself (its ``wall_time_s`` metric), and the page's
  share (``page_s``: the difference).
- report_s: `ibvs-sim report RUN_DIR` on that run, and report_main_job_s on the main job's
  folder (the synthetic camera's 200 samples: the same figures as the rendered one).
- cold_first_run_s: the first arm run with an empty numba cache, then the same once
  `python -m diagrams.precompile` (what `make` runs) has filled it (precompile_s), and warm;
  ``cold_over_warm`` and ``precompiled_over_warm``.
- first_sweep_s: on that precompiled cache, a batch sweep's first 8 runs on a new cluster of 2
  workers (`ibvs-sim sweep basin-rotation --limit 8 --workers 2`), its page included: the
  longest a fresh install waits for a sweep's first row.
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROUNDS = 5
COMMAND = [sys.executable, "-m", "diagrams.cli.main"]
RUN = ["eye-in-hand", "--camera", "synthetic", "--max-time", "0.5"]


def wall(argv, env=None, cwd=None) -> float:
    start = time.perf_counter()
    subprocess.run(argv, env=env, cwd=cwd, capture_output=True, check=False)
    return time.perf_counter() - start


def median_wall(argv, rounds=ROUNDS, **options) -> float:
    wall(argv, **options)
    return round(statistics.median(wall(argv, **options) for _ in range(rounds)), 3)


def main() -> dict:
    repository = Path(__file__).resolve().parents[1]
    folder = Path(tempfile.mkdtemp(prefix="bench-waits-"))
    options = {"cwd": repository}
    numpy = median_wall([sys.executable, "-c", "import numpy"], **options)
    result = {"numpy_import_s": numpy}
    for name, argv in (("help_s", ["--help"]), ("version_s", ["--version"]),
                       ("print_scenario_s", ["eye-in-hand", "--print-scenario"])):
        result[name] = median_wall(COMMAND + argv, **options)
        result[name.removesuffix("_s") + "_over_numpy"] = round(result[name] / numpy, 2)
    run_dir = folder / "run"
    result["run_s"] = median_wall(COMMAND + RUN + ["--out", str(run_dir), "--overwrite"],
                                  **options)
    result["run_no_report_s"] = median_wall(
        COMMAND + RUN + ["--out", str(folder / "bare"), "--overwrite", "--no-report"],
        **options)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    result["the_run_itself_s"] = round(metrics["wall_time_s"], 3)
    result["page_s"] = round(result["run_s"] - result["run_no_report_s"], 3)
    result["report_s"] = median_wall(COMMAND + ["report", str(run_dir)], **options)
    main_job = folder / "main-job"
    subprocess.run(COMMAND + ["eye-in-hand", "--camera", "synthetic", "--out", str(main_job),
                              "--no-report", "-q"], capture_output=True, **options)
    result["report_main_job_s"] = median_wall(COMMAND + ["report", str(main_job)], **options)
    cold = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "numba-cold")}
    arm = COMMAND + RUN + ["--no-report", "--out", str(folder / "arm"), "--overwrite", "-q"]
    result["cold_first_run_s"] = round(wall(arm, env=cold, **options), 3)
    precompiled = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "numba-precompiled")}
    result["precompile_s"] = round(wall([sys.executable, "-m", "diagrams.precompile"],
                                        env=precompiled, **options), 3)
    result["precompiled_first_run_s"] = round(wall(arm, env=precompiled, **options), 3)
    result["warm_run_s"] = median_wall(arm, env=precompiled, **options)
    sweep = COMMAND + ["sweep", "basin-rotation", "--limit", "8", "--workers", "2", "-q"]
    result["first_sweep_s"] = round(wall(sweep + ["--out", str(folder / "sweep")],
                                         env=precompiled, **options), 3)
    result["cold_over_warm"] = round(result["cold_first_run_s"] / result["warm_run_s"], 2)
    result["precompiled_over_warm"] = round(
        result["precompiled_first_run_s"] / result["warm_run_s"], 2)
    return result


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
