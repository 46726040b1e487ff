"""Running a sweep on Dask distributed: ``sweep(spec) -> pandas.DataFrame`` and its files.

The runs go to a ``LocalCluster`` of processes (one thread each, one per core by default) or
to an existing cluster (``scheduler``). Tasks carry a `Template` (scenario YAML text) and plain
numbers, never pydrake objects. The batch engine's runs go in chunks, a diagram's one run per
task. Each finished task's rows are appended to ``runs.csv`` at once, so an interrupted sweep
keeps them and ``resume`` skips them; a worker that dies loses no run (Dask reruns its tasks on
another). At the end ``runs.csv`` is rewritten in run order with ``summary.json``,
``sweep.yaml`` and the figures.
"""

from __future__ import annotations

import csv
import math
import os
import time
from datetime import datetime
from pathlib import Path

import pandas as pd

from diagrams.outputs.console import LOGGER
from diagrams.outputs.files import write_atomically
from diagrams.sweep.engines import METRICS, batch_task, diagram_task
from diagrams.sweep.spec import SweepPlan, SweepSpec, plan_sweep
from diagrams.sweep.summary import write_outputs

BATCH_CHUNK = 2000  # runs per batch task at most
# A local worker is one process on one thread: the CPU renderer (Mesa's llvmpipe), numba and
# BLAS would otherwise each start a thread per core in every worker, cores x workers threads
# on a large machine. On 2 workers here it costs nothing (8 rendered runs: 40.4 s with the
# renderer's own threads, 40.9 s without; benchmarks/bench_batch.py).
SINGLE_THREADED = {"LP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                   "OPENBLAS_NUM_THREADS": "1"}


def default_out_dir(spec: SweepSpec, root: str | Path = "results") -> Path:
    return Path(root) / f"sweep-{spec.name}-{datetime.now():%Y%m%d-%H%M%S}"


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def sweep(spec: SweepSpec, out_dir: str | Path | None = None, workers: int | None = None,
          scheduler: str | None = None, resume: bool = False, client=None,
          progress: bool = True) -> pd.DataFrame:
    """Runs the sweep ``spec`` and returns its table (one row per run). Writes ``runs.csv``,
    ``summary.json``, ``sweep.yaml`` and figures in ``out_dir`` (default
    ``results/sweep-<name>-<time>``). ``client``: a ``dask.distributed.Client`` to use as it is;
    else ``scheduler`` (an address) or a new LocalCluster of ``workers`` processes."""
    plan = plan_sweep(spec)
    out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
    out.mkdir(parents=True, exist_ok=True)
    write_atomically(out / "sweep.yaml", lambda f: f.write(spec.resolved_text().encode()))
    if not resume:
        (out / "runs.csv").unlink(missing_ok=True)
    finished = set(read_table(out / "runs.csv")["run"].astype(int))
    pending = [run for run in plan.runs if run.run not in finished]
    start = time.perf_counter()
    stats = {}
    if pending:
        with connect(client, scheduler, workers) as dask_client:
            stats = run_pending(dask_client, plan, pending, out / "runs.csv", progress)
    table = read_table(out / "runs.csv")
    write_atomically(out / "runs.csv", lambda f: f.write(table.to_csv(index=False).encode()))
    write_outputs(out, plan, table, {"wall_time_s": time.perf_counter() - start,
                                     "resumed_runs": len(finished), **stats})
    return table


class connect:
    """The client to use: ``client`` as it is, or a new one (to ``scheduler``, or to a new
    LocalCluster of ``workers`` single-threaded processes) closed on exit."""

    def __init__(self, client, scheduler: str | None, workers: int | None):
        self.client, self.scheduler, self.workers = client, scheduler, workers
        self.owned = []

    def __enter__(self):
        if self.client is not None:
            return self.client
        from dask.distributed import Client, LocalCluster
        if self.scheduler:
            client = Client(self.scheduler)
        else:
            cluster = LocalCluster(n_workers=self.workers or default_workers(),
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=":0", env=SINGLE_THREADED)
            self.owned.append(cluster)
            client = Client(cluster)
        LOGGER.info("Dask: %d workers, dashboard %s", len(client.scheduler_info()["workers"]),
                    client.dashboard_link)
        self.owned.insert(0, client)
        return client

    def __exit__(self, *exc):
        for owned in self.owned:
            owned.close()


def run_pending(client, plan: SweepPlan, pending, csv_path: Path, progress: bool) -> dict:
    """Submits the pending runs, appends each finished task's rows to ``csv_path``; returns
    the workers' peak memory."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    workers = max(1, len(client.scheduler_info()["workers"]))
    futures, by_template = [], {}
    for run in pending:
        by_template.setdefault(run.template, []).append(run)
    for index, runs in by_template.items():
        template = plan.templates[index]
        if plan.engines[index] == "batch":
            size = max(1, min(BATCH_CHUNK, math.ceil(len(runs) / (4 * workers))))
            for first in range(0, len(runs), size):
                chunk = [(run.run, run.values) for run in runs[first:first + size]]
                futures.append(client.submit(batch_task, template, chunk, pure=False))
        else:
            futures.extend(client.submit(diagram_task, template, run.run, run.values,
                                         pure=False) for run in runs)
    columns = {run.run: plan.columns(run) for run in pending}
    with tqdm(total=len(pending), unit="run", disable=not progress, desc=plan.spec.name) as bar:
        for future in as_completed(futures):
            result = future.result()
            rows = result if isinstance(result, list) else [result]
            append_rows(csv_path, [{**columns[row["run"]],
                                    **{name: row.get(name, "") for name in METRICS},
                                    "error": row.get("error", "")} for row in rows])
            bar.update(len(rows))
    return {"worker_peak_rss_mb": peak_memory_mb(client)}


def peak_memory_mb(client) -> dict:
    """Each worker's peak resident memory (MiB), by address."""
    def peak():
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    try:
        return {address: round(value, 1) for address, value in client.run(peak).items()}
    except Exception:  # noqa: BLE001 -- a cluster that refuses client.run costs only the stat
        return {}


def append_rows(path: Path, rows: list[dict]) -> None:
    """Appends ``rows`` (all with the same columns) to the CSV ``path``, with a header when it
    is new."""
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        if new:
            writer.writeheader()
        writer.writerows(rows)


def read_table(path: Path) -> pd.DataFrame:
    """The rows of runs.csv in run order, one per run (the last written wins)."""
    if not path.exists():
        return pd.DataFrame({"run": pd.Series(dtype=int)})
    table = pd.read_csv(path, keep_default_na=True)
    table = table.drop_duplicates("run", keep="last").sort_values("run").reset_index(drop=True)
    table["converged"] = table["converged"].astype(str).str.lower() == "true"
    table["error"] = table["error"].astype(object).fillna("").astype(str)
    return table
