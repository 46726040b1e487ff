"""The classic comparison of IBVS, PBVS and 2 1/2-D servoing (Chaumette, "Potential problems
of stability and convergence in image-based and position-based visual servoing", 1998), on the
free camera and Example 7.1's target: rotations of 90 and 170 degrees about the optical axis,
where IBVS retreats, and a large combined motion, where PBVS's straight path takes the target
out of the image. 2 1/2-D keeps both.

The runs are the built-in sweep ``compare-laws`` (its cases crossed with the laws), run as a
study (``diagrams.studies``); this module reads them: a row per run, and the figures. IBVS on
other features of the same target (its lines, its image) joins them as a method of its own,
named by its family.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from diagrams.outputs.files import write_json
from diagrams.outputs.plots import agg_figure, log_axis
from diagrams.studies import run_study, study_spec
from diagrams.sweep.spec import load_sweep, plan_sweep
from ibvs.ibvs_law import LAWS
from ibvs.validation import require_choice

STUDY = "compare-laws"
# The feature families the comparison's target (Example 7.1's square) can be servoed on by
# IBVS besides its points, with the settings each needs there (moments refuse a square: it
# has no orientation). The image is downsampled to 200 x 200 and servoed to 1 grey level.
FEATURES = {"lines": {}, "photometric": {"photometric.downsample": [8],
                                         "controller.tolerance": [1.0]}}
LAW_COLORS = {"ibvs": "tab:blue", "pbvs": "tab:orange", "2.5d": "tab:green",
              "lines": "tab:red", "photometric": "tab:purple"}


def case_names() -> list[str]:
    """The comparison's cases, by name, as the sweep file gives them."""
    return [case["name"] for case in load_sweep(STUDY).cases]


def comparison_scenario(case: str, law: str):
    """The scenario of one run of the comparison: ``case`` (a name) under ``law``."""
    plan = plan_sweep(study_spec(STUDY, grid={"controller.law": [law]}, cases=[case]))
    return plan.templates[0].load()


def compare_laws(cases=None, laws=LAWS, features=()) -> dict:
    """Every case (by name; default all) under every law, and under IBVS on each feature
    family of ``features`` (`FEATURES`): {(case, law or family): RunResult}."""
    cases = None if cases is None else list(cases)
    results = {}
    if laws:
        runs = run_study(study_spec(STUDY, grid={"controller.law": list(laws)}, cases=cases))
        results.update({(run.case, run.grid["controller.law"]): run.result for run in runs})
    for family in features:
        require_choice("features", family, tuple(FEATURES))
        grid = {"controller.law": ["ibvs"], "features": [family], **FEATURES[family]}
        results.update({(run.case, family): run.result
                        for run in run_study(study_spec(STUDY, grid=grid, cases=cases))})
    return results


def out_of_view(series: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per record: whether a target point was out of the image (or behind the camera), and
    whether the image of the target's centroid (2 1/2-D's reference point) was."""
    size = series["image_size"]
    p_CP, px = series["p_CP"], series["features_px"]
    points_out = (np.any((px < -0.5) | (px > size - 0.5), axis=2) | (p_CP[..., 2] <= 0)).any(1)
    centroid = p_CP.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        reference = centroid[:, :2] / centroid[:, 2:] @ series["camera_K"][:2, :2].T \
            + series["camera_K"][:2, 2]
    reference_out = np.any((reference < -0.5) | (reference > size - 0.5), axis=1) \
        | (centroid[:, 2] <= 0)
    return points_out, reference_out


def line_deviation(series: dict, goal: np.ndarray) -> float:
    """The camera centre's largest distance from the straight segment from its start to
    ``goal`` (m); from the start itself when it starts at the goal (a pure rotation)."""
    path = series["camera_position"]
    segment = goal - path[0]
    length2 = float(segment @ segment)
    along = np.clip((path - path[0]) @ segment / length2, 0.0, 1.0) if length2 > 0 \
        else np.zeros(len(path))
    return float(np.linalg.norm(path - path[0] - along[:, None] * segment, axis=1).max())


def summary_rows(results: dict) -> list[dict]:
    """One row per run: its status and iterations, the retreat (max depth over the initial
    one), the camera path's deviation from the straight line, and whether the target (and the
    reference point) stayed in view."""
    rows = []
    for (case, law), result in results.items():
        series, metrics = result.series, result.metrics
        if len(series.get("t", ())) == 0:  # it failed before its first record
            rows.append({"case": case, "law": law, "status": metrics["status"],
                         "iterations": None, "initial_depth": None, "max_depth": None,
                         "retreat": None, "line_deviation_m": None,
                         "target_stayed_in_view": None, "reference_stayed_in_view": None})
            continue
        goal = result.scenario.camera_pose_desired.GetDeterministicValue().translation()
        points_out, reference_out = out_of_view(series)
        initial_depth = float(series["p_CP"][0, :, 2].max())
        rows.append({
            "case": case, "law": law, "status": metrics["status"],
            "iterations": metrics["iterations"], "initial_depth": initial_depth,
            "max_depth": metrics["max_depth"],
            "retreat": metrics["max_depth"] / initial_depth,
            "line_deviation_m": line_deviation(series, goal),
            "target_stayed_in_view": not bool(points_out.any()),
            "reference_stayed_in_view": not bool(reference_out.any()),
        })
    return rows


def figure(width: float, height: float) -> Figure:
    return agg_figure((width, height), dpi=100, layout="constrained")


def draw_comparison(results: dict) -> dict[str, Figure]:
    """The comparison's figures by file stem: the camera's 3-D paths, the image trajectories
    with the image border, and the max depth per case and law."""
    cases = list(dict.fromkeys(case for case, _ in results))
    laws = list(dict.fromkeys(law for _, law in results))
    figures = {}

    paths = figure(4.2 * len(cases), 4.2)
    for i, case in enumerate(cases):
        ax = paths.add_subplot(1, len(cases), i + 1, projection="3d")
        for law in laws:
            p = results[case, law].series["camera_position"]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=LAW_COLORS[law], label=law)
        ax.scatter(*p[-1], color="black", s=12)
        everything = np.vstack([results[case, law].series["camera_position"] for law in laws])
        middle = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
        half = max(0.5, 0.5 * float(np.ptp(everything, axis=0).max()))  # one scale, >= 1 m
        for axis, centre in zip("xyz", middle):
            getattr(ax, f"set_{axis}lim")(centre - half, centre + half)
        ax.set_title(case)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.legend(fontsize="small")
    paths.suptitle("Camera paths in the target frame (goal: the black dot)")
    figures["camera_paths"] = paths

    images = figure(3.2 * len(laws), 3.2 * len(cases))
    axes = images.subplots(len(cases), len(laws), squeeze=False)
    for i, case in enumerate(cases):
        for j, law in enumerate(laws):
            ax, series = axes[i, j], results[case, law].series
            size = series["image_size"]
            ax.add_patch(Rectangle((-0.5, -0.5), size[0], size[1], fill=False, color="gray"))
            for k in range(series["features_px"].shape[1]):
                ax.plot(*series["features_px"][:, k].T, color=LAW_COLORS[law], lw=1)
            ax.plot(*series["desired_features_px"].T, "k+", ms=8)
            ax.plot(*series["features_px"][0].T, "o", color="gray", ms=3)
            ax.set_xlim(-0.6 * size[0], 1.6 * size[0])
            ax.set_ylim(1.6 * size[1], -0.6 * size[1])
            ax.set_aspect("equal")
            ax.set_title(f"{case}, {law}", fontsize="small")
            if i == len(cases) - 1:
                ax.set_xlabel("u (px)")
            if j == 0:
                ax.set_ylabel("v (px, down)")
    images.suptitle("Image trajectories (grey box: the image; +: desired; o: start)")
    figures["image_trajectories"] = images

    depth = figure(1.6 * len(cases) * len(laws) / 2 + 2, 3.2)
    ax = depth.add_subplot()
    width = 0.8 / len(laws)
    for j, law in enumerate(laws):
        values = [results[case, law].metrics["max_depth"] for case in cases]
        ax.bar(np.arange(len(cases)) + j * width, values, width, color=LAW_COLORS[law],
               label=law)
    ax.set_xticks(np.arange(len(cases)) + width * (len(laws) - 1) / 2, cases)
    log_axis(ax, [results[case, law].metrics["max_depth"] for case in cases for law in laws])
    ax.set_ylabel("max depth of a point (m)")
    ax.legend()
    ax.set_title("The retreat: the largest depth of a target point during the run")
    figures["max_depth"] = depth
    return figures


def write_comparison(results: dict, out_dir) -> list[Path]:
    """``comparison.json`` (the rows) and the figures (PNG) in ``out_dir`` (created)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [write_json(out_dir / "comparison.json", summary_rows(results))]
    for stem, fig in draw_comparison(results).items():
        paths.append(out_dir / f"{stem}.png")
        fig.savefig(paths[-1])
    return paths
