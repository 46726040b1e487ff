"""Figures of a run, the chapter's kind, drawn with matplotlib's Agg backend (no display) and
written as PNG files from the run's time series (the `trajectory.npz` arrays) and metrics.

Each figure is drawn when the series hold the keys it needs, so one function serves the
free-flying camera and the arm runs (which add joint positions `q` and torques `tau`, (T, nq)):

| file | what | book |
|---|---|---|
| `image_trajectories.png` | feature paths, initial image (red), desired image (blue) | Figs 7.5, 7.8, 7.10 |
| `camera_coordinates.png` | X, Y, Z of each point in the camera frame against time | Figs 7.6, 7.9 |
| `min_singular_value.png` | smallest singular value of L_hat, log scale | Figs 7.18 to 7.21 |
| `error_norm.png` | norm of the image error, log scale | |
| `camera_twist.png` | camera twist: linear and angular velocity | |
| `depth_estimate.png` | each point's estimated depth against the true one | |
| `joint_positions.png`, `joint_torques.png` | one panel per joint | Fig 6.11 |
| `arm_control.png` | each joint against its limits and bounds, the condition number, the scale | |
| `driver.png` | the commands' joint acceleration and jerk against the driver's limits | |
| `tracking_error.png` | a chapter-6 tracking run's error per coordinate (joint or tip) and its norm | |
| `target_tracking.png` | a moving target's true pose and the image error it leaves | |

The textbook scenarios (unbounded image plane, f = 1) are drawn in focal-plane coordinates as
the book does; a bounded camera is drawn in pixels with the image border, v pointing down.
"""

from __future__ import annotations

import gc
import json
import math
import os
import signal
import threading
import time
import zipfile
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from matplotlib.ticker import FuncFormatter

from diagrams.outputs.files import METRICS_FILE, SERIES_FILE
from ibvs.validation import FieldError

DPI = 100
FIGURE_SIZE_PX = (900, 600)  # width, height of every PNG
# Point colours avoid red and blue, which mark the initial and desired images; line styles
# keep coinciding curves (e.g. the equal depths of Example 7.1) apart.
POINT_COLORS = ("tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                "tab:cyan", "tab:gray")
POINT_LINESTYLES = ("-", "--", "-.", ":")
MAX_LEGEND_POINTS = 8
# Where every run figure's panels sit, in inches from the figure's edges (the two-line titles
# above, tick labels and axis labels at the left and below) and between panels as fractions
# of a panel: a fixed layout, drawn in one pass (matplotlib's constrained layout measured every
# text twice per figure and cost half of a page's time). A figure whose legend stands
# outside its panel widens its right margin (OUTSIDE_LEGEND_IN).
MARGINS_IN = {"left": 0.9, "right": 0.2, "bottom": 0.55, "top": 0.85}
PANEL_SPACING = {"wspace": 0.6, "hspace": 0.55}
OUTSIDE_LEGEND_IN = 1.55
PNG_COMPRESSION = 1  # zlib's fastest: the main job's 8 PNGs 8 % larger, encoded in half the time
HELPER_SLACK = 5.0  # a forked helper gets this many times the time its half took here, plus this in s
# A tracking run's arrays, joint (or coordinate) first, time last: load_run checks they match
# `time`.
TRACKING_SERIES = ("q", "v", "torque", "desired", "error", "error_rate")
# Arrays indexed by time first: load_run checks they match `t`.
TIME_SERIES = ("features", "features_px", "visible", "p_CP", "twist", "error_norm",
               "error_px_norm", "min_singular_value", "q", "tau")


# How many image points each array holds: load_run checks that they agree.
POINT_COUNTS = {"visible": lambda a: a.shape[1], "features_px": lambda a: a.shape[1],
                "p_CP": lambda a: a.shape[1], "features": lambda a: a.shape[1] // 2,
                "desired_features_px": lambda a: a.shape[0]}


# The types of the metrics a figure or a page reads, when present.
METRIC_TYPES = {"status": str, "scenario": str, "kind": str, "video": dict,
                "meshcat_html": str, "camera_kind": str, "iterations": (int, type(None)),
                "sim_time_s": (int, float), "final_error_px": (int, float, type(None)),
                "max_depth": (int, float, type(None))}
# The shape of one sample of a series, when it is fixed (N: the number of points).
SAMPLE_SHAPES = {"twist": (6,), "camera_position": (3,), "camera_rotation": (3, 3),
                 "p_CP": (None, 3), "features_px": (None, 2), "error_norm": (),
                 "error_px_norm": (), "min_singular_value": ()}


def load_run(run_dir) -> tuple[dict, dict]:
    """(series, metrics) of a finished run folder (`metrics.json`, `trajectory.npz`).

    A run folder is untrusted input: each file and field is checked, and anything malformed
    is a FieldError naming the file and the field."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FieldError(str(run_dir), "no such run folder")
    for name in (METRICS_FILE, SERIES_FILE):
        if not (run_dir / name).is_file():
            raise FieldError(str(run_dir), f"not a run folder (no {name})")
    metrics = read_json_file(run_dir / METRICS_FILE, dict)
    for key, kind in METRIC_TYPES.items():
        value = metrics.get(key)
        if key in metrics and (isinstance(value, bool) or not isinstance(value, kind)):
            wanted = {dict: "a mapping", str: "text"}.get(kind, "a number (or null)")
            raise FieldError(str(run_dir / METRICS_FILE), f"{key}: not {wanted} (got "
                             f"{json.dumps(value)[:40]})")
    if "video" in metrics and not isinstance(metrics["video"].get("file", ""), str):
        raise FieldError(str(run_dir / METRICS_FILE), "video.file: not a file name")
    path = run_dir / SERIES_FILE
    try:
        with np.load(path, allow_pickle=False) as data:
            series = {key: data[key] for key in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
        raise FieldError(str(path), f"malformed time series: {error}") from None
    for key, value in series.items():
        if not isinstance(value, np.ndarray):  # a member with no .npy header reads as bytes
            raise FieldError(str(path), f"member {key} is not an array (a damaged file)")
    tracking = "t" not in series and "time" in series  # joint first, against `time`
    time_key = "time" if tracking else "t"
    if time_key not in series or series[time_key].ndim != 1:
        raise FieldError(str(path), f"malformed time series: no 1-D time array {time_key}")
    count = len(series[time_key])
    for key in TRACKING_SERIES if tracking else TIME_SERIES:
        length = series[key].shape[-1 if tracking else 0] if key in series and series[
            key].ndim >= (2 if tracking else 1) else None
        if key in series and length != count:
            where = "last" if tracking else "first"
            raise FieldError(str(path), f"malformed time series: {key} has shape "
                             f"{series[key].shape}, expected {count} samples {where}")
    if tracking:
        return series, metrics
    for key, shape in SAMPLE_SHAPES.items():
        if key in series and (series[key].ndim != 1 + len(shape) or any(
                size is not None and size != actual
                for size, actual in zip(shape, series[key].shape[1:]))):
            wanted = ", ".join("N" if size is None else str(size) for size in shape)
            raise FieldError(str(path), f"{key}: has shape {series[key].shape}, expected "
                             f"({count}{', ' if shape else ''}{wanted})")
    counts = {key: number(series[key]) for key, number in POINT_COUNTS.items()
              if key in series and series[key].ndim >= 2}
    if len(set(counts.values())) > 1:
        raise FieldError(str(path), f"malformed time series: the arrays hold different "
                         f"numbers of points ({counts})")
    return series, metrics


def read_json_file(path: Path, kind: type):
    """The JSON value of the file ``path``, which must be a ``kind`` (dict or list); a
    FieldError naming the file otherwise."""
    try:
        value = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as error:
        raise FieldError(str(path), f"not UTF-8 text at byte {error.start}") from None
    except RecursionError:
        raise FieldError(str(path), "malformed JSON: nested too deeply") from None
    except (ValueError, OSError) as error:
        raise FieldError(str(path), f"malformed JSON: {error}") from None
    if not isinstance(value, kind):
        raise FieldError(str(path), f"malformed: not a JSON "
                         f"{'object' if kind is dict else 'array'}")
    return value


def agg_figure(figsize, **options) -> Figure:
    """A Figure on its own Agg canvas: no pyplot state, so safe in any worker or notebook
    (``options``: Figure's)."""
    figure = Figure(figsize=figsize, **options)
    FigureCanvasAgg(figure)
    return figure


def figure_stems(series: dict) -> list[str]:
    """The file stems of every figure the series allow. A run that recorded nothing (it failed
    at once) has none."""
    series = time_first(series)
    if len(series.get("t", ())) == 0:
        return []
    return [stem for stem, keys, _ in FIGURES if all(key in series for key in keys)]


def draw_figures(series: dict, metrics: dict, stems=None) -> dict[str, Figure]:
    """Every figure the series allow (of them, those of ``stems`` when given), by file stem."""
    figures = {}
    wanted = set(figure_stems(series) if stems is None else stems)
    series = time_first(series)
    # Titles at a fixed height: placing them clear of top tick labels (there are none) took a
    # third of the drawing.
    with matplotlib.rc_context({"axes.titley": 1.0}):
        for stem, keys, draw in FIGURES:
            if stem in wanted:
                figure = agg_figure((FIGURE_SIZE_PX[0] / DPI, FIGURE_SIZE_PX[1] / DPI), dpi=DPI)
                set_margins(figure)
                draw(figure, series, metrics)
                figures[stem] = figure
    return figures


def set_margins(figure, right_in: float = MARGINS_IN["right"]) -> None:
    """Places the figure's panels by MARGINS_IN (the right margin ``right_in``) and
    PANEL_SPACING."""
    width, height = figure.get_size_inches()
    figure.subplots_adjust(left=MARGINS_IN["left"] / width, right=1 - right_in / width,
                           bottom=MARGINS_IN["bottom"] / height,
                           top=1 - MARGINS_IN["top"] / height, **PANEL_SPACING)


def write_figures(series: dict, metrics: dict, out_dir) -> list[Path]:
    """Draws every figure the series allow into ``out_dir`` (created); returns the PNG paths.
    On a machine of several cores a forked process draws every other figure (drawing is most
    of a page's time); what it could not draw is drawn here."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stems = figure_stems(series)
    helper = forked(save_figures, series, metrics, stems[1::2], out_dir) if stems[1:] else None
    start = time.perf_counter()
    try:
        save_figures(series, metrics, stems if helper is None else stems[::2], out_dir)
        if helper is not None:
            # A fork of a process with threads (Drake's, BLAS's) may, rarely, hang: it is
            # then stopped and its figures drawn here.
            helper.join(timeout=HELPER_SLACK * (time.perf_counter() - start) + HELPER_SLACK)
            if helper.exitcode != 0:
                stop(helper)
                save_figures(series, metrics, stems[1::2], out_dir)
    except BaseException:  # a Ctrl-C: the helper, which ignores it, is stopped too
        if helper is not None:
            stop(helper)
        raise
    return [out_dir / f"{stem}.png" for stem in stems]


def stop(process) -> None:
    """``process`` killed and reaped (not left a zombie)."""
    process.kill()
    process.join()


def save_figures(series: dict, metrics: dict, stems, out_dir: Path) -> None:
    """Draws the figures ``stems`` into ``out_dir`` as PNG files."""
    for stem, figure in draw_figures(series, metrics, stems).items():
        figure.savefig(out_dir / f"{stem}.png", dpi=DPI,
                       pil_kwargs={"compress_level": PNG_COMPRESSION})


def forked(target, *args):
    """A started forked process running ``target(*args)`` (nothing pickled), or None where
    there is one core or no fork."""
    import multiprocessing
    if (os.cpu_count() or 1) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return None
    process = multiprocessing.get_context("fork").Process(target=without_ctrl_c,
                                                          args=(target, *args), daemon=True)
    # The child runs without the garbage collector: collecting its parent's objects
    # (pydrake's among them) crashed it once. It lives for a second. It is born ignoring
    # Ctrl-C (a terminal's goes to the whole process group), which its parent handles.
    collecting = gc.isenabled()
    gc.disable()
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
    try:
        process.start()
    except OSError:  # no memory or process left for it
        return None
    finally:
        if in_main:
            signal.signal(signal.SIGINT, previous)
        if collecting:
            gc.enable()
    return process


def without_ctrl_c(target, *args) -> None:
    """``target(*args)``, Ctrl-C ignored (a forked helper leaves it to its parent)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    target(*args)


def law_settings(metrics: dict) -> dict:
    """The IBVS law's settings in the metrics (interaction, period, gain), {} if none."""
    controller = metrics.get("controller")
    return controller if isinstance(controller, dict) else {}


def run_title(metrics: dict) -> str:
    """The scenario, the law's settings and the status, for figure titles."""
    title = str(metrics.get("scenario", "run"))
    law = law_settings(metrics)
    if {"interaction", "period", "gain"} <= law.keys():
        timing = f"period {law['period']:g} s" if law["period"] > 0 else "continuous"
        title += (f": {law['interaction']} $\\hat{{L}}$, {timing}, "
                  f"$\\lambda$ = {law['gain']:g}")
    if "status" in metrics:
        title += f" ({metrics['status']})"
    return title


def is_bounded(series: dict) -> bool:
    """Whether the image is a bounded sensor (drawn in pixels); only the textbook's is not."""
    return bool(series.get("bounded_image", True))


def finite(values) -> np.ndarray:
    """``values`` as floats with non-finite entries as NaN (gaps in the lines)."""
    values = np.asarray(values, dtype=float)
    return np.where(np.isfinite(values), values, np.nan)


def draw_style(metrics: dict) -> str:
    """A sampled law holds its command between samples: draw the command as steps."""
    return "steps-post" if (law_settings(metrics).get("period") or 0) > 0 else "default"


def point_style(i: int) -> dict:
    """Line colour, style and label of feature point ``i`` (the same in every figure)."""
    return {"color": POINT_COLORS[i % len(POINT_COLORS)],
            "linestyle": POINT_LINESTYLES[i % len(POINT_LINESTYLES)], "label": f"point {i + 1}"}


def point_legend(ax, num_points: int, **where) -> None:
    """A legend naming the points, left out when there are too many to read."""
    if num_points <= MAX_LEGEND_POINTS:
        ax.legend(fontsize="small", **where)


def draw_image_trajectories(figure, series, metrics) -> None:
    """Paths of the image points from the initial image (red) to the desired image (blue)."""
    bounded = is_bounded(series)
    if bounded:
        paths = finite(series["features_px"])
        desired = np.reshape(series["desired_features_px"], (-1, 2))
    else:
        paths = finite(series["features"]).reshape(len(series["t"]), -1, 2)
        desired = np.reshape(series["desired_features"], (-1, 2))
    if "visible" in series:
        paths[~np.asarray(series["visible"], bool)] = np.nan
    ax = figure.add_subplot()
    for i in range(paths.shape[1]):
        ax.plot(paths[:, i, 0], paths[:, i, 1], **point_style(i))
    # The initial image is the first one with every point seen (a rendered camera has seen
    # nothing yet at t = 0).
    complete = np.flatnonzero(np.all(np.isfinite(paths), axis=(1, 2)))
    initial = paths[complete[0]] if len(complete) else paths[0]
    # The images sit behind the paths (which end on the desired one), the desired one light
    # and wide, the initial one dashed, so where they coincide both show.
    behind = {"zorder": 0.5}
    ax.add_patch(Polygon(desired, closed=True, fill=False, edgecolor="blue", linewidth=3,
                         alpha=0.35, label="desired image", **behind))
    ax.add_patch(Polygon(initial, closed=True, fill=False, edgecolor="red", linewidth=1.5,
                         linestyle="--", label="initial image", **behind))
    ax.plot(*desired.T, "o", color="blue", markersize=7, markerfacecolor="none", **behind)
    ax.plot(*initial.T, "o", color="red", markersize=4, **behind)
    if bounded:
        if "image_size" in series:
            width, height = np.asarray(series["image_size"], float)
            ax.add_patch(Rectangle((-0.5, -0.5), width, height, fill=False, edgecolor="black",
                                   linestyle="--", label="image border"))
        ax.invert_yaxis()
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px, pointing down)")
    else:
        ax.set_xlabel("u = X/Z (focal plane, f = 1)")
        ax.set_ylabel("v = Y/Z (focal plane, f = 1)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    point_legend(ax, paths.shape[1], loc="upper left", bbox_to_anchor=(1.02, 1.0))
    set_margins(figure, right_in=OUTSIDE_LEGEND_IN)
    ax.set_title(f"Feature trajectories in the image plane\n{run_title(metrics)}")


def draw_camera_coordinates(figure, series, metrics) -> None:
    """X, Y, Z of each point in the camera frame against time, one panel per coordinate."""
    t, p_CP = series["t"], finite(series["p_CP"])
    axes = figure.subplots(3, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes, "XYZ")):
        for i in range(p_CP.shape[1]):
            ax.plot(t, p_CP[:, i, k], **point_style(i))
        ax.set_ylabel(f"{name} (m)")
        ax.grid(True, alpha=0.3)
    point_legend(axes[0], p_CP.shape[1], loc="best")
    axes[-1].set_xlabel("time t (s)")
    figure.suptitle(f"Camera coordinates of the feature points\n{run_title(metrics)}")


def log_panel(ax, t, values, label: str) -> None:
    """``values`` against time on a log scale (non-positive values are left out)."""
    values = finite(values)
    values[values <= 0] = np.nan
    ax.plot(t, values)
    log_axis(ax, values)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(label)
    ax.grid(True, which="both", alpha=0.3)


def log_axis(ax, values) -> None:
    """A log y axis for the positive finite ``values`` (none: left linear); when they span
    less than a decade its ticks read as plain numbers (0.05, not 5 x 10^-2)."""
    values = np.asarray(values, dtype=float)
    positive = values[np.isfinite(values) & (values > 0)]
    if positive.size == 0:
        return
    ax.set_yscale("log")
    if positive.max() < 10 * positive.min():
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)


def draw_min_singular_value(figure, series, metrics) -> None:
    """The smallest singular value of the interaction matrix L_hat used by the law."""
    ax = figure.add_subplot()
    log_panel(ax, series["t"], series["min_singular_value"],
              "smallest singular value of $\\hat{L}$")
    ax.set_title(f"Minimum singular value of the interaction matrix\n{run_title(metrics)}")


def draw_error_norm(figure, series, metrics) -> None:
    """The norm of the image error: in pixels for a bounded camera, else normalized."""
    ax = figure.add_subplot()
    if is_bounded(series) and "error_px_norm" in series:
        values, label = series["error_px_norm"], "$\\|e\\|$ (px)"
    else:
        values, label = series["error_norm"], "$\\|e\\|$ (normalized image coordinates)"
    log_panel(ax, series["t"], values, label)
    ax.set_title(f"Norm of the image error\n{run_title(metrics)}")


def draw_camera_twist(figure, series, metrics) -> None:
    """The camera twist [v; w] in the camera frame: linear and angular velocity panels."""
    t, twist, style = series["t"], finite(series["twist"]), draw_style(metrics)
    axes = figure.subplots(2, 1, sharex=True)
    for ax, offset, symbol, unit in ((axes[0], 0, "v", "m/s"), (axes[1], 3, "\\omega", "rad/s")):
        for k, axis in enumerate("xyz"):
            ax.plot(t, twist[:, offset + k], drawstyle=style, label=f"${symbol}_{axis}$")
        ax.set_ylabel(f"${symbol}$ ({unit})")
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    figure.suptitle(f"Camera twist (camera frame)\n{run_title(metrics)}")


def draw_depth_estimate(figure, series, metrics) -> None:
    """Each point's estimated depth against its true depth, and the relative error (a
    monocular camera's depth, estimated or assumed constant)."""
    t, style = series["t"], draw_style(metrics)
    true, estimated = series["p_CP"][..., 2], finite(series["depths"])
    axes = figure.subplots(2, 1, sharex=True)
    for i in range(true.shape[1]):
        colour = point_style(i)["color"]
        axes[0].plot(t, true[:, i], color=colour, label=f"point {i + 1}, true")
        axes[0].plot(t, estimated[:, i], color=colour, linestyle="--", drawstyle=style,
                     label=f"point {i + 1}, estimated")
    axes[0].set_ylabel("depth Z (m)")
    point_legend(axes[0], 2 * true.shape[1], loc="best", ncols=2)
    axes[0].grid(True, alpha=0.3)
    for i in range(true.shape[1]):
        axes[1].plot(t, 100 * series["depth_error"][:, i], drawstyle=style, **point_style(i))
    axes[1].set_ylabel("estimated / true - 1 (%)")
    axes[1].set_xlabel("time t (s)")
    axes[1].grid(True, alpha=0.3)
    figure.suptitle(f"Estimated and true depth\n{run_title(metrics)}")


def joint_panels(figure, series, metrics, key: str, symbol: str, units: tuple[str, str],
                 what: str, desired: str | None = None) -> None:
    """One panel per joint of ``series[key]`` (T, nq) against time (the book's Fig 6.11), with
    ``series[desired]`` dashed when given; ``units`` are (revolute, prismatic), chosen by the
    series ``joint_is_prismatic`` (both, where a run did not record it)."""
    t, values = series["t"], finite(series[key]).reshape(len(series["t"]), -1)
    count = values.shape[1]
    prismatic = series.get("joint_is_prismatic")
    columns = min(count, 3)
    axes = figure.subplots(-(-count // columns), columns, sharex=True, squeeze=False).ravel()
    for j, ax in enumerate(axes):
        if j >= count:
            ax.set_visible(False)
            continue
        ax.plot(t, values[:, j], label="run")
        if desired is not None:
            ax.plot(t, finite(series[desired])[:, j], "k--", lw=1, label="desired")
            if j == 0:
                ax.legend(fontsize="small")
        unit = (" or ".join(units) if prismatic is None or len(prismatic) != count
                else units[int(bool(prismatic[j]))])
        ax.set_title(f"({chr(ord('a') + j)}) joint {j + 1}", fontsize="medium")
        ax.set_ylabel(f"${symbol}_{{{j + 1}}}$ ({unit})")
        ax.set_xlabel("time t (s)")
        ax.grid(True, alpha=0.3)
    figure.suptitle(f"{what}\n{run_title(metrics)}")


def draw_joint_positions(figure, series, metrics) -> None:
    joint_panels(figure, series, metrics, "q", "q", ("rad", "m"), "Joint positions",
                 "q_d" if "q_d" in series else None)


def draw_joint_torques(figure, series, metrics) -> None:
    joint_panels(figure, series, metrics, "tau", "\\tau", ("N m", "N"), "Joint torques and forces")


def draw_arm_control(figure, series, metrics) -> None:
    """Each arm joint against its limits (beyond them dark) and the margins inside them
    (light), then the camera Jacobian's condition number and the speed scale applied."""
    t, q = series["t"], finite(series["q"])
    limits, bounds = np.asarray(series["joint_limits"]), np.asarray(series["joint_bounds"])
    prismatic = np.asarray(series["joint_is_prismatic"], dtype=bool)
    count = q.shape[1]
    columns = min(count, 3)
    rows = -(-count // columns) + 1
    grid = figure.add_gridspec(rows, columns)
    for j in range(count):
        ax = figure.add_subplot(grid[j // columns, j % columns])
        scale = 1.0 if prismatic[j] else 180.0 / math.pi
        values = q[:, j] * scale
        ax.plot(t, values, label="q")
        low, high = np.nanmin(values), np.nanmax(values)
        for limit, bound, side in zip(limits[j] * scale, bounds[j] * scale, (-1, 1)):
            if np.isfinite(limit):
                ax.axhspan(limit, limit + side * 1e6, color="0.55", alpha=0.5, lw=0)
                ax.axhspan(bound, limit, color="tab:orange", alpha=0.3, lw=0)
        # The motion, and the bounds and limits within one range of motion of it.
        span = max(high - low, 1e-3)
        shown = [low - 0.2 * span, high + 0.2 * span] + [
            v for v in (*limits[j] * scale, *bounds[j] * scale)
            if np.isfinite(v) and low - span <= v <= high + span]
        ax.set_ylim(min(shown), max(shown))
        ax.set_title(f"({chr(ord('a') + j)}) joint {j + 1}", fontsize="medium")
        ax.set_ylabel(f"$q_{{{j + 1}}}$ ({'m' if prismatic[j] else 'deg'})")
        ax.grid(True, alpha=0.3)
    condition_ax = figure.add_subplot(grid[rows - 1, :max(columns - 1, 1)])
    condition = finite(series["condition_number"])
    condition_ax.plot(t, condition)
    seen = condition[np.isfinite(condition)]
    if seen.size and seen.max() > 10 * seen.min():
        log_axis(condition_ax, condition)  # a singularity approached: decades
    condition_ax.set_ylabel(r"$\kappa(J_c)$")
    condition_ax.set_xlabel("time t (s)")
    condition_ax.grid(True, which="both", alpha=0.3)
    if columns > 1:
        scale_ax = figure.add_subplot(grid[rows - 1, columns - 1])
        scale_ax.plot(t, finite(series["velocity_scale"]), drawstyle=draw_style(metrics))
        scale_ax.set_ylim(-0.05, 1.05)
        scale_ax.set_ylabel("speed scale")
        scale_ax.set_xlabel("time t (s)")
        scale_ax.grid(True, alpha=0.3)
    figure.suptitle(f"Joints against their limits (grey) and margins (orange)\n"
                    f"{run_title(metrics)}")


def draw_driver(figure, series, metrics) -> None:
    """The commands as the driver saw them: each joint's largest acceleration and jerk since
    the previous record, as a fraction of its limit (1: the driver aborts) where there is one,
    else in their units."""
    t = series["t"]
    for row, (name, unit) in enumerate((("acceleration", "rad/s$^2$"),
                                        ("jerk", "rad/s$^3$"))):
        ax = figure.add_subplot(2, 1, row + 1)
        values = finite(series[f"joint_{name}"])
        limit = np.asarray(series[f"driver_{name}_limit"], dtype=float)
        checked = bool(np.all(np.isfinite(limit)))
        for j in range(values.shape[1]):
            ax.plot(t, values[:, j] / limit[j] if checked else values[:, j],
                    label=f"joint {j + 1}", lw=1)
        if checked:
            ax.axhline(1.0, color="tab:red", lw=1.5, ls="--", label="limit")
        ax.set_ylabel(f"{name} / limit" if checked else f"{name} ({unit})")
        ax.set_title(f"({chr(ord('a') + row)}) largest |{name}| per record", fontsize="medium")
        ax.grid(True, alpha=0.3)
        if row == 0:
            ax.legend(fontsize="x-small", ncol=4)
    ax.set_xlabel("time t (s)")
    figure.suptitle(f"The commands as the driver checked them\n{run_title(metrics)}")


def draw_tracking_error(figure, series, metrics) -> None:
    """The tracking error of each coordinate against time (joint, or the tip's for a task-space
    controller), log scale of its norm beside it."""
    t, error = series["t"], finite(series["tracking_error"])
    ax, norm_ax = figure.subplots(1, 2)
    for j in range(error.shape[1]):
        ax.plot(t, error[:, j], label=f"$e_{{{j + 1}}}$")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("joint error (rad; m if prismatic)" if "q_d" in series else "tip error (m)")
    ax.legend(fontsize="small")
    ax.grid(True, alpha=0.3)
    log_panel(norm_ax, t, np.linalg.norm(error, axis=1), r"$\|e\|$")
    figure.suptitle(f"Tracking error\n{run_title(metrics)}")


def draw_target_tracking(figure, series, metrics) -> None:
    """A moving target tracked: each point's image error |s - s*| (px) against time, the
    settling time after which the metrics measure it, and where the target went."""
    t = series["t"]
    error = np.linalg.norm(series["features_px"] - series["desired_features_px"][None], axis=2)
    error = np.where(series["visible"], error, np.nan)
    ax, where = figure.subplots(2, 1)
    for i in range(error.shape[1]):
        ax.plot(t, error[:, i], lw=1, **point_style(i))
    settling = metrics.get("tracking_settling_time")
    if settling is not None:
        ax.axvline(settling, color="tab:gray", ls=":", lw=1.5, label="settling time")
        ax.legend(fontsize="small")
    rms = metrics.get("tracking_error_rms_px")
    ax.set_title("(a) each point's |s - s*|" + ("" if rms is None else
                                                f": RMS {rms:.3g} px once settled"),
                 fontsize="medium")
    ax.set_ylabel("image error (px)")
    ax.grid(True, alpha=0.3)
    position = series["target_pose"][:, :3]
    for k, axis in enumerate("xyz"):
        where.plot(t, position[:, k], label=f"${axis}$")
    where.set_title("(b) the target's position in the world", fontsize="medium")
    where.set_ylabel("position (m)")
    where.set_xlabel("time t (s)")
    where.legend(fontsize="small", ncol=3)
    where.grid(True, alpha=0.3)
    figure.suptitle(f"Tracking a moving target\n{run_title(metrics)}")


# (file stem, series keys it needs, drawing function), in the order they are written.
FIGURES = (
    ("image_trajectories", ("features", "features_px", "desired_features",
                            "desired_features_px"), draw_image_trajectories),
    ("camera_coordinates", ("p_CP",), draw_camera_coordinates),
    ("min_singular_value", ("min_singular_value",), draw_min_singular_value),
    ("error_norm", ("error_norm",), draw_error_norm),
    ("camera_twist", ("twist",), draw_camera_twist),
    ("depth_estimate", ("depth_error",), draw_depth_estimate),
    ("joint_positions", ("q",), draw_joint_positions),
    ("arm_control", ("q", "joint_limits", "joint_bounds", "condition_number",
                     "velocity_scale"), draw_arm_control),
    ("driver", ("joint_acceleration", "joint_jerk", "driver_acceleration_limit",
                "driver_jerk_limit"), draw_driver),
    ("tracking_error", ("tracking_error",), draw_tracking_error),
    ("target_tracking", ("target_pose", "features_px", "desired_features_px", "visible"),
     draw_target_tracking),
    ("joint_torques", ("tau",), draw_joint_torques),
)


def time_first(series: dict) -> dict:
    """A tracking run's series (recorded joint first, against ``time``) as the figures read
    them: against ``t``, time first, with the desired joint positions ``q_d`` and the
    ``tracking_error``; any other run's as they are."""
    if "t" in series or "time" not in series:
        return series
    size = series["error"].shape[0]
    view = {"t": series["time"], "q": series["q"].T, "tau": series["torque"].T,
            "tracking_error": series["error"].T}
    if size == series["q"].shape[0]:  # a joint-space trajectory: q_d is its first third
        view["q_d"] = series["desired"][:size].T
    if "joint_is_prismatic" in series:
        view["joint_is_prismatic"] = series["joint_is_prismatic"]
    return view
