"""Running a sweep on Dask distributed: ``sweep(spec) -> pandas.DataFrame`` and its folder.

The runs go to a ``LocalCluster`` of processes (one thread each, one per core by default) or
to an existing cluster (``scheduler``). Tasks carry a `Template` (scenario YAML text) and plain
numbers, never pydrake objects. The batch engine's runs go in chunks, a diagram's one run per
task. The folder is claimed first (``diagrams.sweep.folder``); each finished task's rows are
appended to ``runs.csv`` whole, so an interrupted sweep keeps them and ``resume`` skips exactly
the runs it has (by ``run_id``, what each runs); a worker that dies loses no run (Dask reruns
its tasks on another), a run that kills every worker that runs it is a row ``error``, and a
lost scheduler, or a cluster left without workers, stops the sweep with the rows it wrote
(`ClusterLost`). An existing cluster's workers must run this machine's versions. At the end
``runs.csv`` is rewritten in the sweep's order with ``summary.json``, ``sweep.yaml``, the
figures and the page.
"""

from __future__ import annotations

import asyncio
import ctypes
import io
import logging
import math
import os
import signal
import threading
import time
from concurrent.futures import CancelledError
from contextlib import contextmanager
from pathlib import Path

import dask
import pandas as pd
from distributed.diagnostics.plugin import WorkerPlugin

from diagrams.outputs.console import LOGGER, progress_bar
from diagrams.outputs.files import new_results_dir, write_atomically
from diagrams.outputs.keys import RUN_ROW
from diagrams.sweep.engines import batch_task, diagram_task, error_rows
from diagrams.sweep.folder import (ID_COLUMN, RUNS_FILE, SWEEP_FILE, append_rows, claim,
                                   differences, read_rows, run_id)
from diagrams.sweep.luggage import as_given, named_files, packed
from diagrams.sweep.spec import SweepPlan, SweepSpec, load_yaml, plan_sweep
from diagrams.sweep.summary import write_outputs
from diagrams.sweep.versions import package_versions, version_differences
from ibvs.validation import FieldError

BATCH_CHUNK = 2000  # runs per batch task at most
# A local worker is one process on one thread: the CPU renderer (Mesa's llvmpipe), numba and
# BLAS would otherwise each start a thread per core in every worker, cores x workers threads
# on a large machine. On 2 workers here it costs nothing (8 rendered runs: 40.4 s with the
# renderer's own threads, 40.9 s without; benchmarks/bench_batch.py).
SINGLE_THREADED = {"LP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                   "OPENBLAS_NUM_THREADS": "1"}
# Local workers per core at most: more only queue for the cores (and 200 of them on 2 cores
# took minutes to start).
MAX_WORKERS_PER_CORE = 4


def default_out_dir(spec: SweepSpec, root: str | Path = "results") -> Path:
    """A new folder `results/sweep-<name>-<time>`, which `results/latest` then names."""
    return new_results_dir(f"sweep-{spec.name}", root)


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def check_workers(workers: int | None) -> None:
    """A local cluster's worker count: at least 1, at most MAX_WORKERS_PER_CORE per core."""
    limit = MAX_WORKERS_PER_CORE * default_workers()
    if workers is not None and not 1 <= workers <= limit:
        raise FieldError("--workers", f"must be in [1, {limit}] ({MAX_WORKERS_PER_CORE} per "
                         f"core on this machine's {default_workers()}; got {workers})")


def sweep(spec: SweepSpec, out_dir: str | Path | None = None, workers: int | None = None,
          scheduler: str | None = None, resume: bool = False, client=None,
          progress: bool = True, overwrite: bool = False, limit: int | None = None,
          other_versions: bool = False) -> pd.DataFrame:
    """Runs the sweep ``spec`` and returns its table (one row per run, in the sweep's order).
    Writes ``runs.csv``, ``summary.json``, ``sweep.yaml``, figures and ``report.html`` in
    ``out_dir`` (default ``results/sweep-<name>-<time>``), which must be new or empty, or a
    sweep's folder to ``resume`` (the runs it has are skipped) or to ``overwrite``.
    ``client``: a ``dask.distributed.Client`` to use as it is; else ``scheduler`` (an address)
    or a new LocalCluster of ``workers`` processes. ``limit``: run at most that many of the runs
    the folder does not hold yet, in the sweep's order (a trial, or a sweep in parts). The
    workers of a ``scheduler`` must run this one's versions of VERSIONED (else a FieldError
    naming them) unless ``other_versions``."""
    check_workers(workers)
    with Interrupts() as interrupts:
        plan = plan_sweep(spec, progress)
        interrupts.check()
        out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
        with claim(out, spec.input_files(), resume, overwrite):
            return run_in_folder(plan, out, resume, lambda: connect(
                client, scheduler, workers, other_versions), progress, interrupts, limit,
                None if other_versions else package_versions())


def run_in_folder(plan: SweepPlan, out: Path, resume: bool, connection, progress: bool,
                  interrupts: Interrupts, limit: int | None = None,
                  versions: dict | None = None) -> pd.DataFrame:
    """The sweep ``plan`` in its claimed folder ``out``; each task refuses to run on a worker
    whose packages differ from ``versions`` (None: any)."""
    spec, csv_path = plan.spec, out / RUNS_FILE
    ids = [run_id(plan.templates[run.template].text, run.values) for run in plan.runs]
    columns = list(plan.columns(plan.runs[0])) + list(RUN_ROW) + ["error", ID_COLUMN]
    found_columns, done = read_rows(csv_path) if resume else ([], {})
    foreign = set(done) - set(ids)
    if foreign:
        raise FieldError("--resume", f"{out} holds {len(foreign)} runs this sweep does not "
                         f"make: it is another sweep's ({folder_difference(out, spec)}); give "
                         "another folder, or --overwrite to replace it")
    if done and found_columns != columns:  # the same runs, in another version's columns
        rewrite(csv_path, columns, list(done.values()))
    if not (out / SWEEP_FILE).resolve() in {path.resolve() for path in spec.input_files()}:
        write_atomically(out / SWEEP_FILE, lambda f: f.write(spec.resolved_text().encode()))
    pending = [(run, identity) for run, identity in zip(plan.runs, ids)
               if identity not in done][:limit]
    resumed = len(done)
    start = time.perf_counter()
    stats, interrupted, lost = {}, False, None
    if pending:
        with connection() as dask_client:
            try:
                interrupts.check()
                stats = run_pending(dask_client, plan, pending, csv_path, columns, progress,
                                    interrupts, versions)
            except KeyboardInterrupt:
                interrupted = True
            except ClusterLost as error:
                lost = error
    _, done = read_rows(csv_path)
    rows = []
    for run, identity in zip(plan.runs, ids):
        if identity in done:  # labelled and numbered as this sweep has it
            rows.append({**done[identity], **plan.columns(run), ID_COLUMN: identity})
    table = rewrite(csv_path, columns, rows)
    write_outputs(out, plan, table, {"wall_time_s": time.perf_counter() - start,
                                     "resumed_runs": resumed, **stats})
    if interrupted:
        raise KeyboardInterrupt
    if lost is not None:
        raise ClusterLost(f"{lost}: {len(table)} of {len(plan.runs)} runs are written in "
                          f"{csv_path}; --resume --out {out} with a --scheduler that has "
                          "workers finishes the sweep")
    return table


def folder_difference(out: Path, spec: SweepSpec) -> str:
    """What differs between the folder's sweep file and ``spec``, in a few words."""
    try:
        old = load_yaml((out / SWEEP_FILE).read_text(), str(out / SWEEP_FILE))
    except (OSError, ValueError):
        return f"its {SWEEP_FILE} cannot be read"
    found = differences(old, load_yaml(spec.resolved_text(), "sweep"))
    if not found:
        return "its runs were made by another version of the same file"
    return "; ".join(found[:4]) + (f"; and {len(found) - 4} more" if len(found) > 4 else "")


def rewrite(path: Path, columns: list[str], rows: list[dict]) -> pd.DataFrame:
    """The table of ``rows`` (each a mapping of column to text) written whole over ``path``,
    and returned as a DataFrame."""
    text = io.StringIO()
    pd.DataFrame(rows, columns=columns).to_csv(text, index=False)
    table = table_of(text.getvalue())
    write_atomically(path, lambda f: f.write(table.to_csv(index=False).encode()))
    return table


def table_of(text: str) -> pd.DataFrame:
    """runs.csv's text as the DataFrame a sweep returns."""
    table = pd.read_csv(io.StringIO(text), keep_default_na=True)
    table["converged"] = table["converged"].astype(str).str.lower() == "true"
    table["error"] = table["error"].astype(object).fillna("").astype(str)
    return table


@contextmanager
def connect(client, scheduler: str | None, workers: int | None, other_versions: bool = False):
    """The client to use: ``client`` as it is, or a new one (to ``scheduler``, or to a new
    LocalCluster of ``workers`` single-threaded, quiet workers) closed on exit; the workers of
    a given client or scheduler have their versions checked unless ``other_versions``."""
    if client is not None:
        check_versions(client, other_versions)
        yield client
        return
    from dask.distributed import Client, LocalCluster
    owned = []
    try:
        if scheduler:
            try:
                owned.append(Client(scheduler, timeout="10s"))
            except (OSError, TimeoutError) as error:
                raise FieldError("--scheduler", f"cannot reach {scheduler} ({error})") from None
            check_versions(owned[0], other_versions)
        else:
            with sigint_ignored():
                cluster = LocalCluster(n_workers=workers or default_workers(),
                                       threads_per_worker=1, processes=True,
                                       dashboard_address=":0", env=SINGLE_THREADED)
            owned.append(cluster)
            owned.insert(0, Client(cluster))
            owned[0].register_plugin(LocalWorker())
        unlog_lost_connections()
        LOGGER.info("Dask: %d workers, dashboard %s",
                    len(owned[0].scheduler_info()["workers"]), owned[0].dashboard_link)
        yield owned[0]
    finally:
        with quiet_shutdown():
            for thing in owned:
                thing.close()


def check_versions(client, other_versions: bool) -> None:
    """Raises a FieldError naming the first worker of ``client`` whose VERSIONED packages
    differ from this process's, and how; with ``other_versions``, logs it instead."""
    ours = package_versions()
    try:
        theirs = client.run(package_versions)
    except Exception as error:  # noqa: BLE001 -- a worker without the project, say
        raise FieldError("--scheduler", f"its workers cannot run the project's code "
                         f"({type(error).__name__}: {error})") from None
    for worker, versions in sorted(theirs.items()):
        differing = version_differences(versions, ours)
        if not differing:
            continue
        message = (f"the worker {worker} runs {', '.join(differing)}: its runs' numbers "
                   "may differ")
        if not other_versions:
            raise FieldError("--scheduler", f"{message}; --other-versions to go on")
        LOGGER.warning("ibvs-sim: %s (going on: --other-versions)", message)


@contextmanager
def sigint_ignored():
    """SIGINT ignored while the cluster starts its workers (in the main thread): a process
    started then keeps it ignored, so Ctrl-C stops the sweep here, quietly, and not with a
    traceback in each worker. (A Ctrl-C in those seconds is lost: press it again.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class Interrupts:
    """Ctrl-C during a sweep, taken at its own points (after planning, between finished
    tasks) rather than wherever the main thread is: numba loading a compiled function runs
    Python in a ctypes callback, where an interrupt is printed and lost."""

    def __init__(self):
        self.pending = False
        self.previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self.note)
        return self

    def note(self, signum, frame):
        self.pending = True

    def check(self) -> None:
        if self.pending:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


@contextmanager
def quiet_shutdown():
    """Closing a cluster after Ctrl-C or a killed worker: Dask's and tornado's complaints about
    the streams it closes are not the user's concern."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


class LocalWorker(WorkerPlugin):
    """A Dask worker plugin for the sweep's own workers: each ends when the sweep's process
    does (Linux's parent-death signal), so a sweep killed with ``kill -9`` leaves no worker
    computing for nobody and complaining when it finds its scheduler gone; it leaves Ctrl-C to
    the sweep; tasks that the sweep drops when it is interrupted are not warnings; and a
    heartbeat that finds the scheduler closed (a worker restarted after a kill still beating
    while the sweep closes its cluster) is not a traceback: the sweep's own process reports a
    scheduler it loses. Every other worker error is logged as Dask logs it."""

    name = "ibvs-local-worker"

    def setup(self, worker):
        logging.getLogger("distributed.worker.state_machine").setLevel(logging.ERROR)
        logging.getLogger("distributed.worker").addFilter(not_a_heartbeat_failure)
        if threading.current_thread() is threading.main_thread():  # a worker started again
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            PR_SET_PDEATHSIG = 1
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
        except (OSError, AttributeError):  # not Linux: a worker then ends on its own timeout
            pass


def unlog_lost_connections() -> None:
    """The Dask client's complaints on losing its scheduler (the reconnection it tries, with
    tracebacks, some from its event loop's thread after the client closed) left out of
    the log's handlers from now on: a sweep says it in one line."""
    for name in ("", "distributed", "distributed.client"):  # "": where they propagate
        for handler in logging.getLogger(name).handlers:
            if not_a_lost_connection not in handler.filters:
                handler.addFilter(not_a_lost_connection)


def not_a_lost_connection(record: logging.LogRecord) -> bool:
    """False for a record of the Dask client's lost connection to its scheduler: its
    reconnection's failure, and the cancelled tasks it logs as it closes."""
    if record.name != "distributed.client":
        return True
    # distributed.utils.log_errors logs the exception itself as the message.
    error = record.msg if isinstance(record.msg, BaseException) else (
        record.exc_info[1] if record.exc_info else None)
    return not (isinstance(error, (CancelledError, asyncio.CancelledError))
                or record.getMessage().startswith("Failed to reconnect"))


def not_a_heartbeat_failure(record: logging.LogRecord) -> bool:
    """False for distributed.worker's "Failed to communicate with scheduler during heartbeat"
    (an OSError reaching the scheduler), True for every other record."""
    return not record.getMessage().startswith("Failed to communicate with scheduler")


class ClusterLost(RuntimeError):
    """The scheduler, or every worker, is gone: the sweep stops with the rows it wrote."""


def run_pending(client, plan: SweepPlan, pending, csv_path: Path, columns: list[str],
                progress: bool, interrupts: Interrupts, versions: dict | None = None) -> dict:
    """Submits the pending runs, appends each finished task's rows to ``csv_path`` (checking
    for Ctrl-C between them); returns the workers' peak memory. A task that killed every
    worker that ran it is a row ``error`` for each of its runs, and so is one whose result
    could not be gathered GATHER_TRIES times; a lost scheduler, or no worker for
    WORKERLESS_GRACE_S, raises ClusterLost."""
    from dask.distributed import KilledWorker, wait

    workers = max(1, len(client.scheduler_info()["workers"]))
    runs_of, by_template, luggage_of = {}, {}, {}
    for run, identity in pending:
        by_template.setdefault(run.template, []).append((run, identity))
    for index, runs in by_template.items():
        template = plan.templates[index]
        if plan.engines[index] == "batch":
            size = max(1, min(BATCH_CHUNK, math.ceil(len(runs) / (4 * workers))))
            for first in range(0, len(runs), size):
                chunk = [(run.run, run.values) for run, _ in runs[first:first + size]]
                runs_of[client.submit(batch_task, template, chunk, versions=versions,
                                      pure=False)] = [
                    number for number, _ in chunk]
        else:
            luggage = carried(client, template, luggage_of)
            runs_of.update({client.submit(diagram_task, template, run.run, run.values,
                                          luggage, versions, pure=False): [run.run]
                            for run, _ in runs})
    identity_of = {run.run: (plan.columns(run), identity) for run, identity in pending}
    workerless = Workerless(client)
    failed = {}  # future -> how many times gathering its result raised
    again_at = {}  # future -> when to gather its result again (time.monotonic())
    with progress_bar(len(pending), "run", plan.spec.name, enabled=progress) as bar:
        waiting = set(runs_of)
        while waiting or again_at:
            now = time.monotonic()
            for future in [future for future, at in again_at.items() if at <= now]:
                del again_at[future]
                waiting.add(future)
            finished = ()
            if not waiting:  # only results to gather again, later
                time.sleep(min(0.25, min(again_at.values()) - now))
            else:
                try:
                    finished, waiting = wait(waiting, timeout=0.25,
                                             return_when="FIRST_COMPLETED")
                except TimeoutError:  # none finished meanwhile: the elapsed time still ticks
                    bar.refresh()
                except CancelledError:
                    raise ClusterLost(f"lost the scheduler {client.scheduler.address}") \
                        from None
            for future in finished:
                try:
                    result = future.result()
                except KilledWorker:
                    result = error_rows(runs_of[future], RuntimeError(
                        "it killed every worker that ran it, "
                        f"{dask.config.get('distributed.scheduler.allowed-failures') + 1} "
                        "times (a crash or out of memory: the workers' logs say which)"))
                except CancelledError:
                    raise ClusterLost(f"lost the scheduler {client.scheduler.address}") \
                        from None
                except Exception as error:  # noqa: BLE001 -- not the task's: it returns rows
                    # Gathering from a worker that died meanwhile (Dask reschedules the key)
                    # has raised Dask's own errors: the result is awaited again, once the
                    # scheduler has had the time to notice.
                    failed[future] = failed.get(future, 0) + 1
                    if failed[future] < GATHER_TRIES:
                        again_at[future] = time.monotonic() + GATHER_WAIT_S * failed[future]
                        continue
                    result = error_rows(runs_of[future], error)
                rows = result if isinstance(result, list) else [result]
                append_rows(csv_path, columns, [{
                    **identity_of[row["run"]][0],
                    **{name: row.get(name, "") for name in RUN_ROW},
                    "error": row.get("error", ""), ID_COLUMN: identity_of[row["run"]][1]}
                    for row in rows])
                bar.update(len(rows))
                future.release()  # written: a worker lost later need not compute it again
            interrupts.check()
            workerless.check()
    return {"worker_peak_rss_mb": peak_memory_mb(client)}


def carried(client, template, known: dict):
    """The files ``template``'s runs read (`diagrams.sweep.luggage.packed`) as a task's
    result on ``client``'s cluster, or None; packed once for the templates that name the same
    files (``known``: their names -> the task). A task's, not scattered data: the scheduler
    holds it in its graph and computes it again when the worker that held it is lost."""
    scenario = template.load()
    names = named_files(scenario)
    if names not in known:
        luggage = packed(scenario)
        known[names] = None if luggage is None else client.submit(
            as_given, luggage, key=f"luggage-{luggage.digest}")
    return known[names]


GATHER_TRIES = 3  # a task's result that cannot be gathered this often is its runs' error
GATHER_WAIT_S = 1.0  # before its second try; twice that before its third
WORKERLESS_GRACE_S = 30.0  # a restarted worker is back within seconds; a job's may take longer


class Workerless:
    """Whether a cluster has had no worker for WORKERLESS_GRACE_S (its tasks would then wait
    for ever); the client's view of the scheduler, refreshed every few seconds."""

    def __init__(self, client):
        self.client, self.since = client, None

    def check(self) -> None:
        """Raises ClusterLost when there has been no worker for the grace time."""
        if self.client.scheduler_info().get("workers"):
            self.since = None
            return
        now = time.monotonic()
        self.since = self.since or now
        if now - self.since >= WORKERLESS_GRACE_S:
            raise ClusterLost(f"the scheduler {self.client.scheduler.address} has had no "
                              f"worker for {WORKERLESS_GRACE_S:g} s")


def peak_memory_mb(client) -> dict:
    """Each worker's peak resident memory (MiB), by address."""
    def peak():
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    try:
        return {address: round(value, 1) for address, value in client.run(peak).items()}
    except Exception:  # noqa: BLE001 -- a cluster that refuses client.run costs only the stat
        return {}
