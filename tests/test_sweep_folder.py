"""A sweep's folder can be trusted: resume never mislabels a run, nothing is overwritten without
being asked, sizes that would eat the memory are refused, a damaged folder is one line naming
the file, and an interrupted sweep, resumed, gives the table of one that was not."""

import json
import logging
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from diagrams.cli.main import main
from diagrams.outputs.folder_lock import LOCK_FILE
from diagrams.sweep.execute import GATHER_WAIT_S, not_a_heartbeat_failure, sweep
from diagrams.sweep.spec import load_sweep

# 6 batch runs: two gains, three drawn poses.
SAMPLED = """
scenario: visp-4pts
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.3, -0.2, -1.1], max: [0.2, 0.2, -0.8]}
    rotation: !Rpy {deg: [0, 0, 20]}
  controller.tolerance: 1.0e-4
  max_time: 30.0
grid:
  controller.gain: [0.5, 1.0]
samples: 3
seed: 3
"""
TIMES = ("wall_time_s",)


def spec_of(tmp_path: Path, text: str, name: str = "s.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return load_sweep(path)


def same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Equal tables but for the wall times (which a run measures)."""
    pd.testing.assert_frame_equal(a.drop(columns=list(TIMES)), b.drop(columns=list(TIMES)))


def cli(*argv) -> tuple[int, str]:
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = main(list(argv))
    return status, err.getvalue()


@pytest.mark.slow
def test_raising_samples_then_resuming_runs_only_the_new_ones_in_order(tmp_path, client):
    out = tmp_path / "out"
    first = sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    more = sweep(spec_of(tmp_path, SAMPLED.replace("samples: 3", "samples: 5")), out,
                 resume=True, client=client, progress=False)
    assert list(more["run"]) == list(range(10)) and more["run_id"].is_unique
    kept = more.set_index("run_id").loc[first["run_id"]]
    np.testing.assert_array_equal(kept["wall_time_s"], first["wall_time_s"])  # not rerun
    fresh = sweep(spec_of(tmp_path, SAMPLED.replace("samples: 3", "samples: 5")),
                  tmp_path / "fresh", client=client, progress=False)
    same_table(more, fresh)


@pytest.mark.parametrize("edit, named", [
    (("max_time: 30.0", "max_time: 20.0"), "base.max_time: 30.0 -> 20.0"),
    (("grid:\n", "grid:\n  controller.interaction: [desired, mean]\n"),
     "grid.controller.interaction: added"),
    (("seed: 3", "seed: 4"), "seed: 3 -> 4"),
])
@pytest.mark.slow
def test_resuming_a_folder_of_another_sweep_is_refused_naming_what_differs(
        tmp_path, client, edit, named):
    out = tmp_path / "out"
    sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    rows = (out / "runs.csv").read_text()
    with pytest.raises(ValueError, match=f"^--resume: .* another sweep's .*{named}"):
        sweep(spec_of(tmp_path, SAMPLED.replace(*edit)), out, resume=True, client=client,
              progress=False)
    assert (out / "runs.csv").read_text() == rows  # untouched


@pytest.mark.slow
def test_a_grid_field_added_with_the_old_value_runs_only_the_new_runs(tmp_path, client):
    """A run is identified by what it runs: with `current` (the value the runs had) among
    the new grid field's values, those runs are kept, and labelled as the new sweep has it."""
    out = tmp_path / "out"
    first = sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    text = SAMPLED.replace("grid:\n", "grid:\n  controller.interaction: [current, mean]\n")
    more = sweep(spec_of(tmp_path, text), out, resume=True, client=client, progress=False)
    current = more[more["controller.interaction"] == "current"]
    assert len(more) == 12 and sorted(current["run_id"]) == sorted(first["run_id"])
    same_table(more, sweep(spec_of(tmp_path, text), tmp_path / "fresh", client=client,
                           progress=False))


@pytest.mark.slow
def test_a_cut_last_row_is_run_again_and_a_garbage_line_is_named(tmp_path, client):
    out = tmp_path / "out"
    whole = sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines[:-1]) + lines[-1][:25])  # killed mid-row
    again = sweep(spec_of(tmp_path, SAMPLED), out, resume=True, client=client, progress=False)
    same_table(again, whole)
    with (out / "runs.csv").open("a") as table:
        table.write("garbage\n")
    with pytest.raises(ValueError, match=r"runs\.csv: line 8: 1 fields where the header has"):
        sweep(spec_of(tmp_path, SAMPLED), out, resume=True, client=client, progress=False)


@pytest.mark.slow
def test_an_occupied_folder_is_refused_unless_asked(tmp_path, client):
    out = tmp_path / "out"
    sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    assert (out / "basin.png").exists()
    (out / "notes.txt").write_text("the user's own")
    with pytest.raises(ValueError, match="^--out: .* already holds a sweep; give --resume"):
        sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False)
    gains_only = "scenario: visp-4pts\nbase: {max_time: 5.0}\ngrid: {controller.gain: [0.5, 1.0]}\n"
    sweep(spec_of(tmp_path, gains_only), out, overwrite=True, client=client, progress=False)
    assert len(pd.read_csv(out / "runs.csv")) == 2
    assert not (out / "basin.png").exists()  # the old sweep's: this one draws no basin
    assert (out / "notes.txt").read_text() == "the user's own"  # not ours: left alone
    run_folder = tmp_path / "run"
    run_folder.mkdir()
    (run_folder / "metrics.json").write_text("{}")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="holds a run .metrics.json., not a sweep"):
            sweep(spec_of(tmp_path, SAMPLED), run_folder, overwrite=overwrite, client=client,
                  progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "data.csv").write_text("x\n")
    with pytest.raises(ValueError, match=r"already holds 1 files \(data\.csv"):
        sweep(spec_of(tmp_path, SAMPLED), other, client=client, progress=False)


@pytest.mark.slow
def test_a_sweep_never_writes_over_its_input(tmp_path, client):
    out = tmp_path / "out"
    out.mkdir()
    text = "# my notes\n" + SAMPLED
    with pytest.raises(ValueError, match="would write over its input .*sweep.yaml"):
        sweep(spec_of(out, text, "sweep.yaml"), out, overwrite=True, client=client,
              progress=False)
    assert (out / "sweep.yaml").read_text() == text
    spec = spec_of(out, text, "mine.yaml")  # beside the outputs: kept
    sweep(spec, out, overwrite=True, client=client, progress=False)
    assert (out / "mine.yaml").read_text() == text and (out / "runs.csv").exists()


@pytest.mark.slow
def test_a_folder_being_written_is_locked(tmp_path, client):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).write_text(f"{os.uname().nodename} {os.getpid()}\n")  # alive
    with pytest.raises(ValueError, match=f"being written by another command .process "
                                         f"{os.getpid()}"):
        sweep(spec_of(tmp_path, SAMPLED), out, resume=False, overwrite=True, client=client,
              progress=False)
    (out / LOCK_FILE).write_text(f"{os.uname().nodename} 999999999\n")  # gone: taken over
    sweep(spec_of(tmp_path, SAMPLED), out, overwrite=True, client=client, progress=False)
    assert not (out / LOCK_FILE).exists()


@pytest.mark.parametrize("text, message", [
    (SAMPLED.replace("controller.gain: [0.5, 1.0]",
                     "controller.gain: [" + ", ".join(["1"] * 101) + "]\n  controller."
                     "tolerance: [" + ", ".join(["1e-4"] * 101) + "]"),
     r"^grid: the cases crossed with the grid make 10,201 scenarios, more than 10,000"),
    (SAMPLED.replace("samples: 3", "samples: 100000000"),
     r"^samples: the sweep makes 200,000,000 runs, more than 1,000,000"),
    (SAMPLED.replace("samples: 3\n", "samples: 3\nseed: 4\n"), r"^seed: is given twice"),
    (SAMPLED.replace("controller.gain: [0.5, 1.0]", "controller.gain: [0.5]\n  "
                     "controller.gain: [1.0]"), r"^controller.gain: is given twice"),
    (SAMPLED.replace("min: [-0.3, -0.2, -1.1]", "min: [.nan, -0.2, -1.1]"),
     r"^base.camera_pose_initial.translation: !UniformVector: min must be finite"),
    (SAMPLED.replace("!UniformVector", "!Poisson"),
     r"^base.camera_pose_initial.translation: unknown tag !Poisson \(allowed: !Uniform"),
])
def test_bad_sweep_files_are_refused_in_one_line(tmp_path, text, message, capsys):
    start = time.perf_counter()
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert pytest.approx(0, abs=5) == time.perf_counter() - start  # refused up front
    import re
    assert re.search(message, err.removeprefix("ibvs-sim: error: ")), err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_bad_sweep_options_are_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text(SAMPLED)
    (tmp_path / "a_file").write_text("")
    for argv, message in (
            (["--workers", "200"], "--workers: must be in [1, "),
            (["--out", str(tmp_path / "a_file")], "--out: " + str(tmp_path / "a_file")
             + " is a file; a sweep writes a folder"),
            (["--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "o")],
             "--scheduler: cannot reach tcp://127.0.0.1:1")):
        assert main(["sweep", str(path), *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err


def test_a_latency_longer_than_the_run_is_refused():
    from diagrams.scenarios.registry import load_scenario
    with pytest.raises(ValueError, match=r"^camera.latency: must be at most 1 s \(max_time\)"):
        load_scenario("visp-4pts", overrides={"camera.latency": 2.0, "max_time": 1.0})


@pytest.mark.slow
def test_a_report_shows_only_what_its_folder_holds(tmp_path, capsys):
    assert main(["free-camera", "--max-time", "0.2", "--out", str(tmp_path / "run"), "-q"]) == 1
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    metrics.update({"video": {"file": "/etc/hostname"}, "meshcat_html": "/etc/passwd"})
    (tmp_path / "run" / "metrics.json").write_text(json.dumps(metrics))
    assert main(["report", str(tmp_path / "run")]) == 0
    page = (tmp_path / "run" / "report.html").read_text()
    assert "<video" not in page and "<iframe" not in page and 'src="/etc' not in page
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "figures", "metrics.json", "report.html", "scenario.yaml", "trajectory.npz"]


def damage(folder: Path, case: str) -> str:
    """Damages a copy of a run or sweep folder; returns the file the error must name."""
    if case in ("video string", "status integer", "deeply nested", "not UTF-8"):
        path = folder / "metrics.json"
        metrics = json.loads(path.read_text())
        if case == "video string":
            metrics["video"] = "camera.mp4"
        elif case == "status integer":
            metrics["status"] = 3
        text = {"deeply nested": "[" * 100_000 + "]" * 100_000,
                "not UTF-8": '{"status": "\xff"}'}.get(case, json.dumps(metrics))
        path.write_bytes(text.encode("latin-1"))
        return "metrics.json"
    if case == "twist with 2 columns":
        series = dict(np.load(folder / "trajectory.npz"))
        series["twist"] = series["twist"][:, :2]
        np.savez(folder / "trajectory.npz", **series)
        return "trajectory.npz: twist"
    if case in ("summary a list", "summary cut"):
        path = folder / "summary.json"
        path.write_text("[1, 2]" if case == "summary a list" else path.read_text()[:40])
        return "summary.json"
    table = pd.read_csv(folder / "runs.csv")
    if case == "runs without status":
        table.drop(columns=["status"]).to_csv(folder / "runs.csv", index=False)
    else:
        (folder / "runs.csv").write_text("")
    return "runs.csv"


RUN_DAMAGE = ("video string", "status integer", "deeply nested", "not UTF-8",
              "twist with 2 columns")
SWEEP_DAMAGE = ("summary a list", "summary cut", "runs without status", "runs empty")


@pytest.mark.slow
def test_damaged_folders_are_one_line_naming_the_file(tmp_path, client, capsys):
    import shutil
    assert main(["free-camera", "--max-time", "0.2", "--out", str(tmp_path / "run"), "-q"]) == 1
    sweep(spec_of(tmp_path, SAMPLED), tmp_path / "sweep", client=client, progress=False)
    capsys.readouterr()
    for case in RUN_DAMAGE + SWEEP_DAMAGE:
        source = tmp_path / ("run" if case in RUN_DAMAGE else "sweep")
        folder = tmp_path / case.replace(" ", "_")
        shutil.copytree(source, folder)
        named = damage(folder, case)
        commands = (["report"], ["plot"]) if case in RUN_DAMAGE else (["report"],)
        for command in commands:
            assert main([*command, str(folder)]) == 2, case
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and f"{folder.name}/{named}" in err, (case, err)


# Interrupted, then resumed: the same table. 12 diagram runs of ViSP's tutorial on 2 workers.
INTERRUPTED = SAMPLED.replace("samples: 3", "samples: 6") + "engine: diagram\n"


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, client):
    folder = tmp_path_factory.mktemp("uninterrupted")
    return sweep(spec_of(folder, INTERRUPTED), folder / "out", client=client, progress=False)


def start_sweep(folder: Path, limit_bytes: int | None = None) -> subprocess.Popen:
    def limits():
        os.setsid()
        if limit_bytes is not None:  # a full disk: writing past this size fails
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.Popen(
        [str(Path(sys.executable).with_name("ibvs-sim")), "sweep", str(folder / "s.yaml"),
         "--out", str(folder / "out"), "--workers", "2", "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=limits)


@pytest.mark.slow
@pytest.mark.parametrize("way", ["sigint", "kill the sweep", "kill a worker", "full disk"])
@settings(max_examples=2, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(after=st.floats(2.0, 9.0), limit=st.integers(300, 1800))
def test_an_interrupted_sweep_resumed_gives_the_uninterrupted_table(
        tmp_path_factory, client, uninterrupted, way, after, limit):
    folder = tmp_path_factory.mktemp("interrupted")
    (folder / "s.yaml").write_text(INTERRUPTED)
    process = start_sweep(folder, limit if way == "full disk" else None)
    if way != "full disk":
        time.sleep(after)
        if way == "sigint":
            os.killpg(process.pid, signal.SIGINT)
        elif way == "kill the sweep":
            process.kill()
        else:
            workers = subprocess.run(["pgrep", "-P", str(process.pid)], capture_output=True,
                                     text=True).stdout.split()
            if workers:
                os.kill(int(workers[-1]), signal.SIGKILL)  # Dask reruns its tasks
    _, err = process.communicate(timeout=300)
    # A sweep killed (SIGKILL) says nothing; a worker it was starting then fails to read its
    # start-up from the dead parent and prints multiprocessing's traceback (EOFError), which
    # no code of the sweep's can prevent.
    assert way == "kill the sweep" or "Traceback" not in err, err
    if process.returncode != 0:  # resumed on the session's cluster: the folder's resume is
        # the same on any; a LocalCluster of its own (--workers, as the interrupted sweep has)
        # cost 5-10 s more each time
        status, message = cli("sweep", str(folder / "s.yaml"), "--out", str(folder / "out"),
                              "--scheduler", client.scheduler.address, "--resume", "-q")
        assert status == 0, message
    same_table(pd.read_csv(folder / "out" / "runs.csv").pipe(typed),
               uninterrupted.pipe(typed))


def test_a_workers_heartbeat_to_a_closed_scheduler_is_dropped_and_other_errors_are_kept(
        caplog):
    logger = logging.getLogger("ibvs-test-worker")
    logger.addFilter(not_a_heartbeat_failure)
    try:
        with caplog.at_level(logging.ERROR, logger=logger.name):
            for message in ("Failed to communicate with scheduler during heartbeat.",
                            "Compute Failed", "Unexpected exception during heartbeat."):
                try:
                    raise OSError("Stream is closed")
                except OSError:
                    logger.exception(message)
    finally:
        logger.removeFilter(not_a_heartbeat_failure)
    assert [record.getMessage() for record in caplog.records] == [
        "Compute Failed", "Unexpected exception during heartbeat."]


def typed(table: pd.DataFrame) -> pd.DataFrame:
    """A table as read back from runs.csv (the comparison's common ground)."""
    import io
    return pd.read_csv(io.StringIO(table.to_csv(index=False)))


@pytest.mark.slow
def test_a_sweep_in_parts_with_limit_gives_the_whole_sweeps_table(tmp_path, client):
    whole = sweep(spec_of(tmp_path, SAMPLED), tmp_path / "whole", client=client, progress=False)
    out = tmp_path / "parts"
    first = sweep(spec_of(tmp_path, SAMPLED), out, client=client, progress=False, limit=4)
    assert list(first["run"]) == [0, 1, 2, 3]
    assert json.loads((out / "summary.json").read_text())["resumed_runs"] == 0
    rest = sweep(spec_of(tmp_path, SAMPLED), out, resume=True, client=client, progress=False,
                 limit=100)
    same_table(rest, whole)
    assert json.loads((out / "summary.json").read_text())["resumed_runs"] == 4


@pytest.mark.slow  # two sweeps
def test_a_result_that_cannot_be_gathered_is_awaited_again(tmp_path, client, monkeypatch):
    """Gathering from a worker that died meanwhile has raised Dask's own errors (CI, once:
    an asyncio event 'bound to a different event loop'): the sweep waits for the result
    again, once the scheduler had the time to notice, and a result that never comes is its
    runs' error, not the sweep's end."""
    from distributed import Future

    result = Future.result
    calls = []  # (key, when)

    def once_lost(self, *args, **kwargs):
        calls.append((self.key, time.monotonic()))
        if len(calls) == 1:
            raise RuntimeError("<asyncio.locks.Event> is bound to a different event loop")
        return result(self, *args, **kwargs)
    monkeypatch.setattr(Future, "result", once_lost)
    table = sweep(spec_of(tmp_path, SAMPLED), tmp_path / "out", client=client, progress=False)
    assert len(table) == 6 and not table["error"].any()
    lost, at = calls[0]
    again = [when for key, when in calls[1:] if key == lost]
    assert len(again) == 1 and again[0] - at >= GATHER_WAIT_S

    monkeypatch.setattr(Future, "result", lambda self, *args, **kwargs: (_ for _ in ()).throw(
        RuntimeError("never gathered")))
    table = sweep(spec_of(tmp_path, SAMPLED), tmp_path / "again", client=client,
                  progress=False)
    assert len(table) == 6 and (table["error"] == "RuntimeError: never gathered").all()
