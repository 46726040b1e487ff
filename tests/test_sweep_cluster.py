"""A sweep on a cluster of its own processes (a `dask scheduler` and `dask worker`s on
127.0.0.1, started here, the workers in another folder with another HOME and cache): a lost
scheduler stops the sweep in one line keeping its rows, and --resume on a new scheduler
finishes it with the table of an uninterrupted run; a cluster whose every worker left is one
line, not a hang; a run that kills every worker that runs it is a row `error`; a worker of
another version is refused, naming it, unless --other-versions."""

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from diagrams.cli.main import main

DASK = str(Path(sys.executable).parent / "dask")
# Twelve free-camera runs of about half a second each (sampled at 500 Hz for 10 s).
SLOW_RUNS = """
scenario: free-camera
base: {camera: {kind: synthetic}, max_time: 10.0, controller: {period: 0.002, tolerance_px: 1.0e-9}}
grid:
  controller.gain: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4]
engine: ENGINE
"""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Cluster:
    """A scheduler on 127.0.0.1 and ``workers`` workers without a nanny, each a process of its
    own in ``home`` (their working folder, HOME and XDG_CACHE_HOME; ``preload``: a file each
    worker runs as it starts; ``hidden``: a folder they cannot see), stopped on exit."""

    def __init__(self, home: Path, workers: int = 1, preload: str | None = None,
                 hidden: Path | None = None):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        home.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(home / "cache")}
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": home,
                 "env": env}
        self.scheduler = subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", self.address.rsplit(":")[-1],
             "--dashboard-address", "127.0.0.1:0"], **quiet)
        self.quiet, self.hidden, self.workers = quiet, hidden, []
        for _ in range(workers):
            self.add_worker(preload)
        from dask.distributed import Client
        deadline = time.time() + 60
        with Client(self.address, timeout="30s") as client:
            while len(client.scheduler_info()["workers"]) < workers:
                assert time.time() < deadline, "the workers did not join"
                time.sleep(0.2)

    def add_worker(self, preload: str | None = None) -> None:
        """Starts a worker (it joins a moment later)."""
        # hidden: the workers run in a mount namespace where an empty folder covers it.
        unseeing = ["unshare", "-m", "sh", "-c", 'mount -t tmpfs tmpfs "$0" && exec "$@"',
                    str(self.hidden)] if self.hidden else []
        self.workers.append(subprocess.Popen(
            [*unseeing, DASK, "worker", self.address, "--nthreads", "1", "--no-nanny",
             "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0",
             *(["--preload", preload] if preload else [])], **self.quiet))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for process in [*self.workers, self.scheduler]:
            process.kill()
            process.wait()


def rows_written(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.is_file() else 0


def wait_for_rows(path: Path, count: int, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while rows_written(path) < count:
        assert time.time() < deadline, f"fewer than {count} rows in {timeout} s"
        time.sleep(0.1)


@pytest.mark.slow  # two clusters of processes, 12 s of runs
def test_a_lost_scheduler_keeps_its_rows_and_resume_on_a_new_one_finishes(tmp_path, capsys):
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_RUNS.replace("ENGINE", "diagram"))
    out = tmp_path / "out"
    with Cluster(tmp_path / "first") as cluster:
        killer = threading.Thread(target=lambda: (wait_for_rows(out / "runs.csv", 2),
                                                  cluster.scheduler.kill()))
        killer.start()
        status = main(["sweep", str(spec), "--scheduler", cluster.address, "--out", str(out),
                       "--quiet"])
        killer.join()
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith(f"ibvs-sim: error: lost the scheduler {cluster.address}: ")
    assert err.count("\n") == 1 and f"--resume --out {out}" in err, err
    kept = pd.read_csv(out / "runs.csv")
    assert 2 <= len(kept) < 12
    with Cluster(tmp_path / "second", workers=2) as cluster:
        assert main(["sweep", str(spec), "--scheduler", cluster.address, "--out", str(out),
                     "--resume", "--quiet"]) == 0
    table = pd.read_csv(out / "runs.csv")
    # The same table as the batch engine's (checked against the diagram's elsewhere).
    batch = tmp_path / "batch.yaml"
    batch.write_text(SLOW_RUNS.replace("ENGINE", "batch"))
    assert main(["sweep", str(batch), "--out", str(tmp_path / "whole"), "--workers", "1",
                 "--quiet"]) == 0
    whole = pd.read_csv(tmp_path / "whole" / "runs.csv")
    assert list(table["run"]) == list(range(12))
    assert list(table["status"]) == list(whole["status"])
    pd.testing.assert_series_equal(table["final_error_px"], whole["final_error_px"],
                                   rtol=1e-6)
    for _, row in kept.iterrows():  # what was written before the loss is kept as it was
        assert table.loc[row["run"], "final_error_px"] == pytest.approx(row["final_error_px"])


@pytest.mark.slow  # a cluster of processes
def test_a_cluster_whose_every_worker_left_is_one_line_not_a_hang(tmp_path, capsys,
                                                                 monkeypatch):
    from diagrams.sweep import execute
    monkeypatch.setattr(execute, "WORKERLESS_GRACE_S", 3.0)
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_RUNS.replace("ENGINE", "diagram"))
    out = tmp_path / "out"
    with Cluster(tmp_path / "home", workers=2) as cluster:
        killer = threading.Thread(target=lambda: (
            wait_for_rows(out / "runs.csv", 1),
            [worker.send_signal(signal.SIGKILL) for worker in cluster.workers]))
        killer.start()
        start = time.monotonic()
        status = main(["sweep", str(spec), "--scheduler", cluster.address, "--out", str(out),
                       "--quiet"])
        killer.join()
    err = capsys.readouterr().err
    assert status == 2 and time.monotonic() - start < 90
    assert err.startswith(f"ibvs-sim: error: the scheduler {cluster.address} has had no "
                          "worker for 3 s: ") and err.count("\n") == 1, err
    assert 1 <= len(pd.read_csv(out / "runs.csv")) < 12


@pytest.mark.slow  # a cluster of its own
def test_a_run_that_kills_every_worker_that_runs_it_is_a_row_error(tmp_path):
    """Dask marks a task bad once it has killed allowed-failures + 1 workers (here 1: a
    LocalCluster whose nanny restarts the worker killed while it runs); the sweep goes on
    and the task's run is a row `error` that says why; every run has one row, those the
    killed worker had finished too (Dask computes them again elsewhere)."""
    import dask
    from dask.distributed import Client, LocalCluster

    from diagrams.sweep.execute import sweep
    from diagrams.sweep.spec import load_sweep
    spec_file = tmp_path / "slow.yaml"
    spec_file.write_text(SLOW_RUNS.replace("ENGINE", "diagram"))
    out = tmp_path / "out"
    result = {}
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                         dashboard_address=None) as cluster, Client(cluster) as client:
        running = threading.Thread(target=lambda: result.update(table=sweep(
            load_sweep(spec_file), out, client=client, progress=False)))
        running.start()
        wait_for_rows(out / "runs.csv", 1)
        time.sleep(0.3)  # into the next run
        os.kill(next(iter(client.run(os.getpid).values())), signal.SIGKILL)
        running.join(timeout=300)
    table = result["table"]
    assert list(table["run"]) == list(range(12))
    # The run it was running, and the one Dask had queued on it (a worker takes a little
    # more than its threads).
    errors = table[table["status"] == "error"]
    assert len(errors) in (1, 2)
    assert set(errors["error"]) == {"RuntimeError: it killed every worker that ran it, 1 "
                                    "times (a crash or out of memory: the workers' logs say "
                                    "which)"}
    assert set(table["status"]) - {"error"} <= {"max_time", "converged"}
    assert table["final_error_px"][table["status"] != "error"].notna().all()


# A worker that says it runs another version of the project (its metadata read through
# importlib.metadata, as an older install's would be).
OTHER_VERSION = """
import importlib.metadata
importlib.metadata.version = lambda name: (
    "0.0.9" if name == "ibvs-drake" else importlib.metadata.distribution(name).version)
"""


@pytest.mark.slow  # a cluster of processes
def test_a_worker_of_another_version_is_refused_by_name_unless_asked(tmp_path, capsys):
    import importlib.metadata
    preload = tmp_path / "other_version.py"
    preload.write_text(OTHER_VERSION)
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_RUNS.replace("ENGINE", "batch").replace("10.0", "1.0"))
    ours = importlib.metadata.version("ibvs-drake")
    with Cluster(tmp_path / "home", preload=str(preload)) as cluster:
        assert main(["sweep", str(spec), "--scheduler", cluster.address,
                     "--out", str(tmp_path / "refused"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("ibvs-sim: error: --scheduler: the worker tcp://127.0.0.1:")
        assert f"runs ibvs-drake 0.0.9 (here {ours}): its runs' numbers may differ; " \
            "--other-versions to go on" in err and err.count("\n") == 1, err
        assert not (tmp_path / "refused" / "runs.csv").exists()
        assert main(["sweep", str(spec), "--scheduler", cluster.address, "--other-versions",
                     "--out", str(tmp_path / "went_on")]) == 0
        assert "ibvs-drake 0.0.9" in capsys.readouterr().err
    assert len(pd.read_csv(tmp_path / "went_on" / "runs.csv")) == 12


@pytest.mark.slow  # a cluster of processes
def test_a_worker_of_another_version_that_joins_later_refuses_each_run(tmp_path, capsys):
    """A worker that joins after the sweep has checked the cluster (a SLURM job that starts
    late) runs no run: each of its tasks is rows `error` naming the version."""
    import importlib.metadata
    preload = tmp_path / "other_version.py"
    preload.write_text(OTHER_VERSION)
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_RUNS.replace("ENGINE", "batch").replace("10.0", "1.0"))
    ours = importlib.metadata.version("ibvs-drake")
    with Cluster(tmp_path / "home", workers=0) as cluster:
        joining = threading.Timer(1.0, cluster.add_worker, [str(preload)])
        joining.start()
        status = main(["sweep", str(spec), "--scheduler", cluster.address,
                       "--out", str(tmp_path / "out"), "--quiet"])
        joining.join()
    table = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert status == 1 and len(table) == 12 and set(table["status"]) == {"error"}
    assert set(table["error"]) == {f"RuntimeError: this worker runs ibvs-drake 0.0.9 (here "
                                   f"{ours}): its runs' numbers may differ (--other-versions "
                                   "runs them anyway)"}


GANTRY_SWEEP = """
scenario: eye-in-hand
base:
  robot: {model: gantry/gantry.urdf, packages: {gantry: gantry}, flange_frame: tool,
          q0: Q0, base_pose: BASE_POSE}
  camera: {kind: synthetic}
grid:
  controller.gain: [0.5, 1.0]
"""


def mount_namespace_unavailable() -> str | None:
    """Why a worker cannot be kept from seeing a folder here (None: it can)."""
    if os.geteuid() != 0:
        return "hiding a folder from a worker (unshare -m, mount) needs root"
    made = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs tmpfs /mnt"],
                          capture_output=True, text=True)
    return None if made.returncode == 0 else f"unshare -m failed: {made.stderr.strip()}"


@pytest.mark.slow  # a cluster of processes, 2 arm runs there and 2 here
def test_a_worker_that_cannot_see_the_clients_folder_runs_the_users_robot(tmp_path,
                                                                          monkeypatch):
    """The gantry's URDF and STL mesh, named relative to the client's working folder, which
    the worker's mount namespace covers with an empty one: the files travel with the tasks,
    and the table is the one a local cluster gives."""
    reason = mount_namespace_unavailable()
    if reason is not None:
        pytest.skip(reason)
    from test_own_robot import BASE_POSE, Q0, gantry_urdf
    client = tmp_path / "client"
    gantry_urdf(client / "gantry")
    (client / "gantry.yaml").write_text(GANTRY_SWEEP.replace("Q0", str(Q0)).replace(
        "BASE_POSE", str(BASE_POSE).replace("'", "")))
    monkeypatch.chdir(client)
    with Cluster(tmp_path / "worker", hidden=client) as cluster:
        assert main(["sweep", "gantry.yaml", "--scheduler", cluster.address, "--out",
                     str(tmp_path / "there"), "--quiet"]) == 0
    assert main(["sweep", "gantry.yaml", "--workers", "1", "--out", str(tmp_path / "here"),
                 "--quiet"]) == 0
    there, here = (pd.read_csv(tmp_path / name / "runs.csv") for name in ("there", "here"))
    assert list(there["status"]) == list(here["status"]) == ["converged", "converged"], \
        there["error"].tolist()
    pd.testing.assert_series_equal(there["final_error_px"], here["final_error_px"])
    assert list(there["iterations"]) == list(here["iterations"])
    # What the worker read: its own copy, in its own cache.
    copies = list((tmp_path / "worker" / "cache" / "ibvs" / "luggage").rglob("wrist.stl"))
    assert len(copies) == 1


def test_the_slurm_recipe_submits_single_threaded_workers_of_this_python():
    """docs/sweeps.md's SLURMCluster, as written there (its scheduler on 127.0.0.1 here):
    the job script sbatch would receive starts one worker of one thread, with this Python,
    at the cluster's scheduler, and gives each library the one thread a local worker has."""
    import re

    import dask
    import dask_jobqueue  # noqa: F401 -- its settings' defaults, before they are changed

    from diagrams.sweep.execute import SINGLE_THREADED
    page = (Path(__file__).parent.parent / "docs" / "sweeps.md").read_text()
    (recipe,) = [block for block in re.findall(r"^```python\n(.*?)^```", page, re.M | re.S)
                 if "SLURMCluster(" in block]
    names = {}
    with dask.config.set({"jobqueue.slurm.scheduler-options": {
            "host": "127.0.0.1", "dashboard_address": "127.0.0.1:0"}}):
        exec(recipe, names)
    cluster = names["cluster"]
    try:
        script = cluster.job_script()
        address = cluster.scheduler_address
    finally:
        cluster.close()
    assert script.startswith("#!/usr/bin/env bash") and "#SBATCH --mem=4G" in script
    assert "#SBATCH -t 02:00:00" in script and "#SBATCH --cpus-per-task=1" in script
    (worker,) = [line for line in script.splitlines() if "dask_worker" in line]
    assert worker.startswith(f"{sys.executable} -m distributed.cli.dask_worker {address} ")
    assert " --nthreads 1 " in f"{worker} "
    exported = dict(item.split("=") for line in script.splitlines()
                    if line.startswith("export ") for item in line.split()[1:])
    assert exported == SINGLE_THREADED
