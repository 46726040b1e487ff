"""Figures of a run: written by `--plots`, redrawn identically by `ibvs-sim plot RUN_DIR`, the
joint figures when the series hold `q` and `tau`, and bad run folders as exit status 2."""

import numpy as np
import pytest
from matplotlib.image import imread

from diagrams.cli.main import main
from diagrams.outputs.plots import FIGURE_SIZE_PX, load_run, run_title, write_figures

CAMERA_FIGURES = {"image_trajectories.png", "camera_coordinates.png", "min_singular_value.png",
                  "error_norm.png", "camera_twist.png"}


def decoded(path) -> np.ndarray:
    """The PNG at ``path`` as an array, checked to be a non-blank image of the figure size."""
    image = imread(path)
    assert image.shape[:2] == (FIGURE_SIZE_PX[1], FIGURE_SIZE_PX[0]), path
    assert image.std() > 0.01, f"{path} is blank"
    return image


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Example 7.1 (about 14 s simulated, under a second of wall time) with its figures."""
    run_dir = tmp_path_factory.mktemp("run")
    assert main(["example-7.1", "--out", str(run_dir), "--plots", str(run_dir / "plots")]) == 0
    return run_dir


@pytest.mark.slow
def test_run_command_writes_every_camera_figure(run_dir):
    paths = sorted((run_dir / "plots").glob("*.png"))
    assert {path.name for path in paths} == CAMERA_FIGURES
    for path in paths:
        decoded(path)


@pytest.mark.slow
def test_plot_command_redraws_the_same_figures_from_the_saved_run(run_dir, capsys):
    assert main(["plot", str(run_dir)]) == 0
    redrawn = sorted((run_dir / "figures").glob("*.png"))
    assert {path.name for path in redrawn} == CAMERA_FIGURES
    for path in redrawn:
        assert np.array_equal(decoded(path), decoded(run_dir / "plots" / path.name)), path.name
    assert "image_trajectories.png" in capsys.readouterr().out


@pytest.mark.slow
def test_plot_command_out_option(run_dir, tmp_path):
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "elsewhere")]) == 0
    assert {p.name for p in (tmp_path / "elsewhere").glob("*.png")} == CAMERA_FIGURES


@pytest.mark.slow
def test_joint_figures_are_drawn_when_the_series_hold_q_and_tau(run_dir, tmp_path):
    series, metrics = load_run(run_dir)
    t = series["t"]
    series["q"] = np.column_stack([np.sin(k * t) for k in range(1, 7)])
    series["tau"] = np.cos(series["q"])
    names = {path.name for path in write_figures(series, metrics, tmp_path)}
    assert names == CAMERA_FIGURES | {"joint_positions.png", "joint_torques.png"}
    for name in ("joint_positions.png", "joint_torques.png"):
        decoded(tmp_path / name)


def break_metrics(run_dir):
    (run_dir / "metrics.json").write_text("{not json")


def drop_series(run_dir):
    (run_dir / "trajectory.npz").unlink()


def truncate_a_series(run_dir):
    with np.load(run_dir / "trajectory.npz") as data:
        series = dict(data)
    series["twist"] = series["twist"][:-1]
    np.savez(run_dir / "trajectory.npz", **series)


def corrupt_series(run_dir):
    (run_dir / "trajectory.npz").write_bytes(b"PK\x03\x04 not a zip")


def drop_a_point(run_dir):
    with np.load(run_dir / "trajectory.npz") as data:
        series = dict(data)
    series["features_px"] = series["features_px"][:, 1:]
    np.savez(run_dir / "trajectory.npz", **series)


BREAKAGES = {"malformed metrics.json": (break_metrics, "metrics.json: malformed JSON"),
             "one point fewer in one array": (drop_a_point, "different numbers of points"),
             "no trajectory.npz": (drop_series, "no trajectory.npz"),
             "a series of the wrong length": (truncate_a_series, "twist has shape"),
             "a corrupt trajectory.npz": (corrupt_series, "malformed time series")}


@pytest.mark.slow
@pytest.mark.parametrize("breakage", BREAKAGES, ids=list(BREAKAGES))
def test_bad_run_folder_is_one_line_and_status_2(run_dir, tmp_path, capsys, breakage):
    broken, message = BREAKAGES[breakage]
    copy = tmp_path / "run"
    copy.mkdir()
    for name in ("metrics.json", "trajectory.npz"):
        (copy / name).write_bytes((run_dir / name).read_bytes())
    broken(copy)
    assert main(["plot", str(copy)]) == 2
    error = capsys.readouterr().err
    assert message in error and len(error.strip().splitlines()) == 1
    assert not (copy / "figures").exists()


def test_missing_run_folder_is_status_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "no-such-run")]) == 2
    assert "no such run folder" in capsys.readouterr().err


@pytest.mark.slow
def test_titles_name_the_scenario_the_law_and_the_status(run_dir):
    _, metrics = load_run(run_dir)
    title = run_title(metrics)
    for part in ("example-7.1-rot45deg", "current", "continuous", "converged"):
        assert part in title
