"""A ChArUco calibration board: a chessboard with an ArUco marker in each white square, so
that each inner corner is known by its id and a view that shows part of the board still
calibrates (OpenCV's ``cv2.aruco.CharucoBoard``).

The board frame B is OpenCV's: its origin at the squares' top-left corner, x along the
``squares_x`` columns, y along the rows, the inner corners on z = 0 (``getChessboardCorners``).
Its face is z = 0, facing -z, as the plain chessboard's (`cameras.chessboard`): a texture
OpenCV draws (``generateImage``) on a quad (`cameras.textured_face`), the board's body behind.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from cameras.markers import DICTIONARY_NAMES
from cameras.textured_face import face_folder, printed_board_sdf
from ibvs.validation import FieldError

MIN_CORNERS = 6  # a view with fewer corners found is not used (a homography and some)
TEXELS_PER_SQUARE = 240  # so that squares and marker cells fall on whole texels
BOARD_THICKNESS = 0.003


@dataclass(frozen=True)
class CharucoBoard:
    """``squares_x`` x ``squares_y`` squares of ``square`` (m), ArUco markers of ``marker`` (m)
    from ``dictionary`` in the white ones, a ``margin`` (m) of white around."""

    squares_x: int = 7
    squares_y: int = 5
    square: float = 0.04
    marker: float = 0.03
    margin: float = 0.02
    dictionary: str = "DICT_4X4_50"

    def validate(self) -> None:
        if self.squares_x < 3 or self.squares_y < 3:
            raise FieldError("board", "a ChArUco board needs at least 3 x 3 squares (got "
                             f"{self.squares_x} x {self.squares_y})")
        if not 0 < self.marker < self.square:
            raise FieldError("board", f"the markers ({self.marker} m) must be smaller than "
                             f"the squares ({self.square} m)")
        if self.dictionary not in DICTIONARY_NAMES:
            raise FieldError("board", f"{self.dictionary} is not a cv2.aruco dictionary")
        cells = self.aruco_dictionary().markerSize + 2
        texels = TEXELS_PER_SQUARE * self.marker / self.square
        if abs(texels - round(texels)) > 1e-6 or round(texels) % cells:
            raise FieldError("board", "the markers' cells must fall on whole texels: "
                             f"{TEXELS_PER_SQUARE} texels per square times marker / square "
                             f"must be a multiple of {cells}")
        markers = (self.squares_x * self.squares_y) // 2
        if markers > len(self.aruco_dictionary().bytesList):
            raise FieldError("board", f"{self.dictionary} has fewer markers than the board's "
                             f"{markers}")

    def aruco_dictionary(self):
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def opencv_board(self):
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square,
                                      self.marker, self.aruco_dictionary())

    def describe(self) -> dict:
        """What calibration.json says of the board."""
        return {"kind": "charuco", **asdict(self)}

    def object_points(self) -> np.ndarray:
        """Every inner corner p_BP (N, 3), in the order of their ids."""
        return self.opencv_board().getChessboardCorners().astype(float)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The board's corners (lowest, highest x and y), its margin included (m)."""
        size = np.array([self.squares_x, self.squares_y]) * self.square
        return np.full(2, -self.margin), size + self.margin

    def sdf(self, model_name: str = "charuco") -> str:
        """The board as an SDF model with one free body ``board`` (frame B): the printed face
        (a textured quad) and a white box behind it."""
        self.validate()
        lo, hi = self.extent()
        ppm = TEXELS_PER_SQUARE / self.square
        width, height = np.rint((hi - lo) * ppm).astype(int)
        margin = int(round(self.margin * ppm))
        grey = self.opencv_board().generateImage((int(width), int(height)), marginSize=margin,
                                                 borderBits=1)
        key = {"code": hashlib.sha256(Path(__file__).read_bytes()).hexdigest(),
               "opencv": cv2.__version__, **asdict(self)}
        folder = face_folder("charuco_boards", key, cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB),
                             lo, hi)
        return printed_board_sdf(model_name, folder, lo, hi, BOARD_THICKNESS)

    def find_corners(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The inner corners OpenCV finds in the image ``rgb`` (rows, cols, 3) uint8, each by
        its id from the markers around it and refined to a tenth of a pixel by
        cv2.cornerSubPix: (p_BP (M, 3), pixels (M, 2)); None with fewer than MIN_CORNERS."""
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        board = self.opencv_board()
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
        if ids is None or len(ids) < MIN_CORNERS:
            return None
        corners = cv2.cornerSubPix(grey, corners.astype(np.float32), (5, 5), (-1, -1), (
            cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3))
        objects, pixels = board.matchImagePoints(corners, ids)
        return objects.reshape(-1, 3).astype(float), pixels.reshape(-1, 2)
