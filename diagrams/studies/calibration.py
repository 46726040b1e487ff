"""`ibvs-sim calibrate-camera`'s calibration (`cameras.calibration.calibrate`) with its
figures: the reprojection error per view, and the image covered by the corners found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cameras.calibration import FILES as DATA_FILES, Board, calibrate
from cameras.chessboard import Chessboard
from cameras.config import CameraConfig
from diagrams.outputs.plots import DPI, FIGURE_SIZE_PX, agg_figure

FILES = DATA_FILES + ("reprojection_error.png", "coverage.png")


def calibrate_camera(config: CameraConfig, views: int, out: Path, seed: int = 0,
                     board: Board = Chessboard(), rendered=None) -> dict:
    """`calibrate`, and the figures: FILES into ``out``; returns the report. ``rendered()``,
    when given, is called after each view is rendered."""
    report, corners = calibrate(config, views, out, seed, board, rendered)
    camera = config.model()
    draw_figures(report, corners, report["views_used"], (camera.width, camera.height), out)
    return report


def draw_figures(report: dict, corners: list[np.ndarray], used: list[int], size, out: Path
                 ) -> None:
    """reprojection_error.png (per view) and coverage.png (every corner found, by view)."""
    figsize = (FIGURE_SIZE_PX[0] / DPI, FIGURE_SIZE_PX[1] / DPI)
    figure = agg_figure(figsize, dpi=DPI, layout="constrained")
    ax = figure.subplots()
    errors = [report["per_view_error_px"][str(i)] for i in used]
    ax.bar([str(i) for i in used], errors)
    ax.axhline(report["rms_reprojection_error_px"], color="k", lw=1, ls="--",
               label=f"RMS {report['rms_reprojection_error_px']:.3f} px")
    ax.set_xlabel("view")
    ax.set_ylabel("RMS reprojection error (px)")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    figure.suptitle(f"Reprojection error per view ({len(used)} of {report['views']} used)")
    figure.savefig(out / "reprojection_error.png", dpi=DPI)
    figure = agg_figure(figsize, dpi=DPI, layout="constrained")
    ax = figure.subplots()
    for i, points in zip(used, corners):
        ax.plot(points[:, 0], points[:, 1], ".", ms=3, label=f"view {i}")
    ax.set_xlim(0, size[0])
    ax.set_ylim(size[1], 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.grid(True, alpha=0.3)
    figure.suptitle("The image covered by the corners found")
    figure.savefig(out / "coverage.png", dpi=DPI)
