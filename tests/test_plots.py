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


def arm_series(joints: int, samples: int = 120) -> dict:
    """An arm run's series, made up: every figure's keys, joint values of very different
    magnitudes (the widest tick labels a panel can get) and a narrow condition number."""
    t = np.linspace(0.0, 6.0, samples)
    decay = np.exp(-t)[:, None]
    corners = np.array([[200.0, 150.0], [440.0, 150.0], [440.0, 330.0], [200.0, 330.0]])
    features_px = corners + 60.0 * decay[..., None] * np.array([1.0, -0.5])
    q = np.column_stack([10.0 ** (j - 3) * np.sin((j + 1) * t) - 1.57 for j in range(joints)])
    return {
        "t": t, "features_px": features_px, "features": (features_px.reshape(samples, -1) - 320)
        / 600, "desired_features_px": corners, "desired_features": (corners.ravel() - 320) / 600,
        "visible": np.ones((samples, 4), bool), "image_size": np.array([640, 480]),
        "p_CP": np.stack([features_px[..., 0] / 1e3, features_px[..., 1] / 1e3,
                          0.5 + 0.1 * decay.repeat(4, 1)], axis=-1),
        "min_singular_value": 0.05 + 0.01 * decay[:, 0], "error_px_norm": 300 * decay[:, 0],
        "error_norm": 0.5 * decay[:, 0], "twist": np.column_stack([decay[:, 0] * k for k in
                                                                   range(1, 7)]),
        "q": q, "tau": 80.0 * np.cos(q), "joint_is_prismatic": np.zeros(joints, bool),
        "joint_limits": np.tile([-2.9, 2.9], (joints, 1)),
        "joint_bounds": np.tile([-2.8, 2.8], (joints, 1)),
        "condition_number": 12.0 + 6.0 * decay[:, 0], "velocity_scale": np.ones(samples),
        "depths": 0.55 + 0.1 * decay.repeat(4, 1), "depth_error": 0.1 * decay.repeat(4, 1),
        "tracking_error": 1e-3 * q}


@pytest.mark.parametrize("joints", [6, 7])
def test_every_figure_plots_its_series_and_fits_its_texts(joints):
    from diagrams.outputs.plots import draw_figures
    series = arm_series(joints)
    metrics = {"scenario": "made-up", "status": "converged",
               "controller": {"interaction": "current", "period": 0.04, "gain": 0.8}}
    figures = draw_figures(series, metrics)
    assert set(figures) == {"image_trajectories", "camera_coordinates", "min_singular_value",
                            "error_norm", "camera_twist", "joint_positions", "arm_control",
                            "joint_torques", "depth_estimate", "tracking_error"}
    # What is plotted is the series: each joint's panel, the error norm, the twist.
    for stem, key in (("joint_positions", "q"), ("joint_torques", "tau")):
        panels = [ax for ax in figures[stem].axes if ax.get_visible()]
        assert len(panels) == joints
        for j, ax in enumerate(panels):
            np.testing.assert_array_equal(ax.lines[0].get_ydata(), series[key][:, j])
    np.testing.assert_array_equal(figures["error_norm"].axes[0].lines[0].get_ydata(),
                                  series["error_px_norm"])
    linear, angular = figures["camera_twist"].axes
    for k in range(3):
        np.testing.assert_array_equal(linear.lines[k].get_ydata(), series["twist"][:, k])
        np.testing.assert_array_equal(angular.lines[k].get_ydata(), series["twist"][:, 3 + k])
    for k, line in enumerate(figures["image_trajectories"].axes[0].lines[:4]):
        np.testing.assert_array_equal(line.get_xydata(), series["features_px"][:, k])
    # A narrow log axis reads in plain numbers, not 5 x 10^-2.
    figure = figures["min_singular_value"]
    figure.canvas.draw()
    ticks = [label.get_text() for label in figure.axes[0].get_yticklabels(minor=True)
             + figure.axes[0].get_yticklabels() if label.get_text()]
    assert ticks and not any("10^" in tick or "times" in tick for tick in ticks), ticks
    assert figures["arm_control"].axes[joints].get_yscale() == "linear"  # 12 to 18: no decade
    # The fixed layout: each panel with all it draws (tick labels, labels, title, legend)
    # inside the figure and off every other panel, and the figure's title above them all.
    for stem, figure in figures.items():
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        inside = figure.bbox.padded(1)
        panels = [ax for ax in figure.axes if ax.get_visible()]
        drawn = [ax.get_tightbbox(renderer) for ax in panels]
        for ax, box in zip(panels, drawn):
            assert inside.containsx(box.x0) and inside.containsx(box.x1) and \
                inside.containsy(box.y0) and inside.containsy(box.y1), (stem, ax.get_title())
            for other in panels:
                assert other is ax or not box.overlaps(other.get_window_extent()), \
                    (stem, ax.get_title(), other.get_title())
        if figure._suptitle is not None:
            title = figure._suptitle.get_window_extent(renderer)
            assert inside.containsy(title.y1) and not any(title.overlaps(box) for box in drawn)


def reports_ctrl_c_ignored():
    import signal
    import sys
    sys.exit(0 if signal.getsignal(signal.SIGINT) is signal.SIG_IGN else 3)


def test_a_ctrl_c_leaves_the_forked_helper_quiet_and_stops_it(tmp_path, monkeypatch):
    """A terminal's Ctrl-C reaches the whole process group: the helper, born ignoring it,
    prints no traceback of its own, and the parent, interrupted, stops it (CI saw
    `Process ForkProcess-1: Traceback` after a Ctrl-C while a page was drawn)."""
    import multiprocessing
    import signal

    from diagrams.outputs import plots
    monkeypatch.setattr(plots.os, "cpu_count", lambda: 2)
    helper = plots.forked(reports_ctrl_c_ignored)
    helper.join(timeout=30)
    assert helper.exitcode == 0
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN  # the parent's is restored
    series = {key: value for key, value in arm_series(6, samples=30).items() if key in
              ("t", "min_singular_value", "error_norm", "error_px_norm", "twist")}

    def interrupted(*args):
        raise KeyboardInterrupt
    monkeypatch.setattr(plots, "save_figures", interrupted)
    with pytest.raises(KeyboardInterrupt):
        plots.write_figures(series, {"scenario": "made-up"}, tmp_path / "out")
    assert multiprocessing.active_children() == []


def test_a_forked_helper_draws_the_same_figures_and_a_hung_one_is_stopped(tmp_path,
                                                                        monkeypatch):
    import multiprocessing
    import time

    from diagrams.outputs import plots
    series = {key: value for key, value in arm_series(6, samples=30).items() if key in
              ("t", "min_singular_value", "error_norm", "error_px_norm", "twist")}
    metrics = {"scenario": "made-up", "status": "converged"}
    monkeypatch.setattr(plots.os, "cpu_count", lambda: 2)
    forked = plots.write_figures(series, metrics, tmp_path / "forked")
    monkeypatch.setattr(plots, "forked", lambda *args: None)
    alone = plots.write_figures(series, metrics, tmp_path / "alone")
    assert [path.name for path in forked] == [path.name for path in alone]
    assert len(forked) == 3
    for mine, its in zip(forked, alone):
        assert np.array_equal(decoded(mine), decoded(its)), mine.name
    # A helper that never ends is stopped after its slack, and its figures are drawn here.
    hung = []

    def never_ending(*args):
        hung.append(multiprocessing.get_context("fork").Process(target=time.sleep,
                                                                args=(600,)))
        hung[-1].start()
        return hung[-1]
    monkeypatch.setattr(plots, "forked", never_ending)
    monkeypatch.setattr(plots, "HELPER_SLACK", 0.1)
    drawn = plots.write_figures(series, metrics, tmp_path / "hung")
    assert not hung[0].is_alive()
    for mine, its in zip(drawn, alone):
        assert np.array_equal(decoded(mine), decoded(its)), mine.name
