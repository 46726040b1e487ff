"""What calibration error does to each law: the built-in sweep ``calibration-to-servo`` (views
x image noise x calibration seed x law, each run believing the calibration
``controller.intrinsics.calibration`` makes), read into one row per views, noise and law: the
calibration's error against the truth beside the final pose error of the servo, and a figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from cameras.calibration import calibration_folder
from diagrams.outputs.files import write_json
from diagrams.outputs.plots import agg_figure
from diagrams.sweep.spec import SweepPlan

STUDY = "calibration-to-servo"
VIEWS = "controller.intrinsics.calibration.views"
NOISE = "controller.intrinsics.calibration.noise_stddev"
SEED = "controller.intrinsics.calibration.seed"
LAW = "controller.law"
LAW_COLORS = {"ibvs": "tab:blue", "pbvs": "tab:orange", "2.5d": "tab:green"}
FILES = ("calibration_to_servo.json", "calibration_to_servo.md", "calibration_to_servo.png")


def calibration_error(plan: SweepPlan, template: int) -> dict:
    """The calibration template ``template`` believes (from the cache): its RMS reprojection
    error, views used, and the errors of fx, fy (%), cx, cy (px) and k1 (%)."""
    scenario = plan.templates[template].load()
    folder = calibration_folder(scenario.camera, scenario.controller.intrinsics.calibration)
    report = json.loads((folder / "calibration.json").read_text())
    errors = report["estimate_vs_truth"]
    return {"rms_px": report["rms_reprojection_error_px"],
            "views_used": len(report["views_used"]),
            **{f"{name}_error_percent": errors[name]["error_percent"]
               for name in ("fx", "fy", "k1")},
            **{f"{name}_error_px": errors[name]["error_px"] for name in ("cx", "cy")}}


def run_table(plan: SweepPlan, table: pd.DataFrame) -> pd.DataFrame:
    """The sweep's table (a row per run done, its ``run`` the plan's index) with each run's
    calibration error beside it."""
    templates = [plan.runs[int(run)].template for run in table["run"]]
    errors = {t: calibration_error(plan, t) for t in set(templates)}
    calibration = pd.DataFrame([errors[t] for t in templates], index=table.index)
    return pd.concat([table, calibration], axis=1)


def summary_rows(runs: pd.DataFrame) -> list[dict]:
    """One row per views, noise and law, over the calibration seeds: runs and how many
    converged, the largest |fx| and |fy| error (%) and principal point error (px), the mean RMS
    reprojection error, and the final pose error of the servo (median and largest, mm and
    deg)."""
    rows = []
    for (views, noise, law), group in runs.groupby([VIEWS, NOISE, LAW], sort=False):
        position_mm = 1e3 * pd.to_numeric(group["final_position_error_m"])
        rotation = pd.to_numeric(group["final_rotation_error_deg"])
        rows.append({
            "views": int(views), "noise_stddev": float(noise), "law": law,
            "runs": len(group), "converged": int(group["converged"].astype(bool).sum()),
            "focal_error_percent_max": float(np.max(np.abs(
                group[["fx_error_percent", "fy_error_percent"]].to_numpy()))),
            "principal_point_error_px_max": float(np.max(np.hypot(
                group["cx_error_px"], group["cy_error_px"]))),
            "rms_reprojection_px_mean": float(group["rms_px"].mean()),
            "final_position_error_mm_median": float(position_mm.median()),
            "final_position_error_mm_max": float(position_mm.max()),
            "final_rotation_error_deg_max": float(rotation.max()),
        })
    return rows


COLUMNS = (("views", "views", "d"), ("noise_stddev", "noise", "g"), ("law", "law", "s"),
           ("converged", "converged", "d"), ("focal_error_percent_max", "max focal error (%)",
                                             ".3f"),
           ("principal_point_error_px_max", "max principal point error (px)", ".2f"),
           ("final_position_error_mm_median", "final position error, median (mm)", ".3f"),
           ("final_position_error_mm_max", "max (mm)", ".3f"),
           ("final_rotation_error_deg_max", "final rotation error, max (deg)", ".3f"))


def markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table (converged: of the runs)."""
    lines = ["| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
             "|" + "---|" * len(COLUMNS)]
    for row in rows:
        cells = [f"{row['converged']}/{row['runs']}" if name == "converged"
                 else format(row[name], spec) for name, _, spec in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def draw(runs: pd.DataFrame):
    """The final position error of each run against the number of views, one panel per law
    (one scale), by image noise (marker; medians joined); and the calibration's focal length
    error."""
    laws = list(dict.fromkeys(runs[LAW]))
    figure = agg_figure((4.0 * (len(laws) + 1), 3.8), dpi=100, layout="constrained")
    axes = figure.subplots(1, len(laws) + 1)
    noises = list(dict.fromkeys(runs[NOISE]))
    markers = dict(zip(noises, "os^vD"))
    views = sorted(set(runs[VIEWS]))
    for ax, law in zip(axes, laws):
        for noise, group in runs[runs[LAW] == law].groupby(NOISE, sort=False):
            error_mm = 1e3 * pd.to_numeric(group["final_position_error_m"])
            ax.scatter(group[VIEWS], error_mm, color=LAW_COLORS.get(law), marker=markers[noise],
                       s=14, alpha=0.5)
            medians = error_mm.groupby(group[VIEWS]).median()
            ax.plot(medians.index, medians.to_numpy(), color=LAW_COLORS.get(law),
                    marker=markers[noise], label=f"noise {noise:g}")
        ax.set_title(f"{law}: final position error")
        ax.set_ylabel("mm")
    for ax in axes[1:-1]:  # one scale for the laws: IBVS's error beside the others'
        ax.sharey(axes[0])
    calibrations = runs.drop_duplicates([VIEWS, NOISE, SEED])
    focal = axes[-1]
    for noise, group in calibrations.groupby(NOISE, sort=False):
        error = np.max(np.abs(group[["fx_error_percent", "fy_error_percent"]].to_numpy()), 1)
        focal.scatter(group[VIEWS], error, marker=markers[noise], color="k", s=16,
                      label=f"noise {noise:g}")
    focal.set_title("calibration: |focal length error|")
    focal.set_ylabel("%")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(views, [str(v) for v in views])
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_xlabel("calibration views")
        ax.legend(fontsize="small")
        ax.grid(True, which="both", alpha=0.3)
    figure.suptitle("What calibration error does to each law (each dot a calibration seed; "
                    "noise in grey levels)")
    return figure


def write_study(plan: SweepPlan, table: pd.DataFrame, out: Path) -> tuple[list[dict], list[Path]]:
    """FILES into ``out`` (the sweep's folder): the rows as JSON and Markdown, the figure."""
    runs = run_table(plan, table)
    rows = summary_rows(runs)
    paths = [out / name for name in FILES]
    write_json(paths[0], rows)
    paths[1].write_text(markdown(rows))
    draw(runs).savefig(paths[2])
    return rows, paths
