"""A calibration chessboard: its corners in its own frame, its look as an SDF model (black
squares on a white board, boxes the renderer draws with exact edges), and its corners found
in an image by OpenCV.

The board frame B has its inner corners on z = 0, corner (i, j) at (j square, i square):
``columns`` corners along x, ``rows`` along y, in OpenCV's order (row by row). One dimension
even and the other odd makes the pattern's order unambiguous (OpenCV's advice).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ibvs.validation import FieldError

SQUARE_THICKNESS = 1e-4  # the black squares stand this far out of the white board (m)
BOARD_THICKNESS = 0.003


@dataclass(frozen=True)
class Chessboard:
    """``columns`` x ``rows`` inner corners, ``square`` (m) apart, a ``margin`` (m) of white
    around the outer squares."""

    columns: int = 9
    rows: int = 6
    square: float = 0.025
    margin: float = 0.025

    def validate(self) -> None:
        if self.columns < 3 or self.rows < 3 or (self.columns + self.rows) % 2 == 0:
            raise FieldError("board", "a chessboard needs at least 3 x 3 inner corners, one "
                             f"count even and one odd (got {self.columns} x {self.rows})")

    def object_points(self) -> np.ndarray:
        """The inner corners p_BP (columns rows, 3), row by row (OpenCV's order)."""
        j, i = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        return np.column_stack([j.ravel(), i.ravel(), np.zeros(j.size)]) * self.square

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The board's corners (lowest, highest x and y), its margin included (m)."""
        lo = np.array([-self.square - self.margin] * 2)
        hi = np.array([self.columns, self.rows]) * self.square + self.margin
        return lo, hi

    def sdf(self, model_name: str = "chessboard") -> str:
        """The board as an SDF model with one free body ``board`` (frame B): a white box whose
        face is z = 0, facing -z, and (columns + 1) x (rows + 1) squares on it, the one at the
        origin's lower left black."""
        self.validate()
        lo, hi = self.extent()
        centre, size = (lo + hi) / 2, hi - lo
        squares = []
        for a in range(self.columns + 1):
            for b in range(self.rows + 1):
                if (a + b) % 2:
                    continue
                x, y = (a - 0.5) * self.square, (b - 0.5) * self.square
                squares.append(f"""
      <visual name="square_{a}_{b}">
        <pose>{x:.9g} {y:.9g} {-SQUARE_THICKNESS / 2:.9g} 0 0 0</pose>
        <geometry><box><size>{self.square:.9g} {self.square:.9g} {SQUARE_THICKNESS:g}</size>
        </box></geometry><material><diffuse>0 0 0 1</diffuse></material>
      </visual>""")
        return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{model_name}">
    <link name="board">
      <inertial><mass>0.1</mass>
        <inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz></inertia></inertial>
      <visual name="board">
        <pose>{centre[0]:.9g} {centre[1]:.9g} {BOARD_THICKNESS / 2:.9g} 0 0 0</pose>
        <geometry><box><size>{size[0]:.9g} {size[1]:.9g} {BOARD_THICKNESS:g}</size></box>
        </geometry><material><diffuse>1 1 1 1</diffuse></material>
      </visual>{"".join(squares)}
    </link>
  </model>
</sdf>
"""

    def describe(self) -> dict:
        """What calibration.json says of the board."""
        return {"kind": "chessboard", "columns": self.columns, "rows": self.rows,
                "square_m": self.square}

    def find_corners(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The inner corners in the image ``rgb`` (rows, cols, 3) uint8, refined to a tenth
        of a pixel by cv2.cornerSubPix: (p_BP (N, 3), pixels (N, 2)), ``object_points`` and
        where each is seen; None where the whole pattern is not found."""
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        found, corners = cv2.findChessboardCorners(
            grey, (self.columns, self.rows),
            cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            return None
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), (
            cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3))
        corners = corners.reshape(-1, 2)
        # OpenCV may list the corners from either end of the pattern: start at object point 0.
        if self._reversed(grey, corners):
            corners = corners[::-1].copy()
        return self.object_points(), corners

    def _reversed(self, grey: np.ndarray, corners: np.ndarray) -> bool:
        """Whether OpenCV listed the corners from the far end: the square diagonally outside
        the first corner is black at object point 0 (square (0, 0)) and white at the far end's
        (square (columns, rows), as one count is even and the other odd)."""
        outside = corners[0] - 0.5 * (corners[1] - corners[0]) - 0.5 * (
            corners[self.columns] - corners[0])
        u, v = np.clip(np.rint(outside).astype(int), 0, [grey.shape[1] - 1, grey.shape[0] - 1])
        return grey[v, u] > 127
