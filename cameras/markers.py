"""Fiducial-marker targets: square ArUco / AprilTag markers printed on a board, generated as a
textured mesh at build time.

Like the dot board (`cameras.targets`), the board's front face is the plane z = 0 of the target
frame T and faces -z of T: a camera at X_TC = (0, 0, -0.75) looking along +z sees T's +x to its
right and T's +y down. A marker's image, as `cv2.aruco.generateImageMarker` draws it, is printed
upright there: its columns along the marker's +x, its rows along its +y, the marker frame being
T turned by ``yaw_deg`` about z. The features are the markers' corners, in one fixed order
(`corner_points`), which is the order `cv2.aruco.ArucoDetector.detectMarkers` returns them.

RenderEngineVtk textures a mesh through its OBJ material (``map_Kd``), so the board's printed
face is an OBJ quad whose PNG texture is drawn here (each texel shaded by the share of it the
black cells cover, so that edges keep their sub-texel place) and the board's body a box just
behind it, as the dot board's is. The files go in a folder named by a hash of what they show,
written once and shared by every process that builds the same board.
"""

import hashlib
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser

from cameras.textured_face import face_folder, printed_board_sdf
from ibvs.validation import FieldError, require_finite, require_positive, shown

DICTIONARY_NAMES = tuple(sorted(name for name in dir(cv2.aruco) if name.startswith("DICT_")))
MAX_TEXTURE_PX = 8192  # per side: within every OpenGL's texture limit
MIN_TEXELS_PER_CELL = 4  # so that the texture draws a cell's edges, not a blur
SUPERSAMPLING = 4  # samples per texel side for a marker turned off T's axes


@dataclass
class MarkerConfig:
    """One marker: its dictionary ``id``, ``size`` (m, the side of its black square, border
    included), ``position`` [x, y] (m) of its centre on the board plane of T, and ``yaw_deg``,
    its turn about T's z axis (from T's +x towards +y)."""

    id: int = 0
    size: float = 0.1
    position: list[float] = field(default_factory=lambda: [0.0, 0.0])
    yaw_deg: float = 0.0

    def cell(self, dictionary) -> float:
        """The side of one of the marker's cells (m): its bits plus a one-cell border."""
        return self.size / (dictionary.markerSize + 2)

    def corners(self) -> np.ndarray:
        """The marker's corners p_T (4, 3) in cv2.aruco's order: the top-left, top-right,
        bottom-right and bottom-left corners of its generated image."""
        h = 0.5 * self.size
        local = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        xy = local @ np.array([[c, s], [-s, c]]) + np.asarray(self.position, dtype=float)
        return np.column_stack([xy, np.zeros(4)])


@dataclass
class MarkerBoardConfig:
    """A board of square fiducial markers from one of cv2.aruco's predefined dictionaries
    (YAML-loadable). Lengths in metres, the colour RGBA in [0, 1].

    ``margin``: the board's edge beyond the outermost marker corner, white (the board colour):
    the quiet zone the detector needs, at least one cell of the largest marker.
    ``texture_px_per_m``: the resolution of the printed face's texture. RenderEngineVtk
    samples textures bilinearly without mipmaps, so a texture finer than the image aliases
    (its edges land on whole pixels) while a coarser one only blurs them, which the corner
    refinement does not mind: with a 600 px focal length, 0.25 m to 2 m away, 1000 px/m gave
    corners within 0.002 to 0.09 px RMS, 500 px/m within 0.003 to 0.04, 4000 px/m within
    0.006 to 0.19. A texel of 1 mm still draws a 5 cm AprilTag's cells 6 texels wide.
    """

    dictionary: str = "DICT_APRILTAG_36h11"
    markers: list[MarkerConfig] = field(default_factory=lambda: [MarkerConfig()])
    margin: float = 0.02
    board_rgba: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0])
    board_thickness: float = 0.005
    texture_px_per_m: float = 1000.0

    def validate(self) -> None:
        """Checks the dictionary, every marker (id, size, place, no overlap, quiet zone) and the
        board's look; each error names its field."""
        if self.dictionary not in DICTIONARY_NAMES:
            raise FieldError(f"dictionary", f"must be a cv2.aruco predefined dictionary, "
                             f"e.g. DICT_4X4_50, DICT_6X6_250, DICT_ARUCO_ORIGINAL, "
                             f"DICT_APRILTAG_36h11 (one of {len(DICTIONARY_NAMES)}; got "
                             f"{self.dictionary!r})")
        dictionary = self.aruco_dictionary()
        count = len(dictionary.bytesList)
        if not self.markers:
            raise FieldError(f"markers", f"must hold at least one marker")
        first_of = {}
        for k, marker in enumerate(self.markers):
            name = f"markers[{k}]"
            if int(marker.id) != marker.id or not 0 <= marker.id < count:
                raise FieldError(f"{name}.id", f"must be an integer in [0, {count - 1}] for "
                                 f"{self.dictionary} (got {marker.id})")
            if marker.id in first_of:
                raise FieldError(f"{name}.id", f"id {marker.id} is also markers"
                                 f"[{first_of[marker.id]}]'s (ids must be distinct)")
            first_of[marker.id] = k
            require_positive(f"{name}.size", marker.size)
            if len(marker.position) != 2:
                raise FieldError(f"{name}.position", f"must be [x, y] (got {shown(marker.position)})")
            for value in marker.position:
                require_finite(f"{name}.position", value)
            require_finite(f"{name}.yaw_deg", marker.yaw_deg)
        for j, b in enumerate(self.markers):
            for i, a in enumerate(self.markers[:j]):
                quiet = max(a.cell(dictionary), b.cell(dictionary))
                if _squares_overlap(a, b, quiet):
                    raise FieldError(f"markers[{j}].position", f"markers[{i}] and "
                                     f"markers[{j}] overlap, or are closer than the {quiet:g} m "
                                     f"quiet zone (one cell) the detector needs between them")
        quiet = max(m.cell(dictionary) for m in self.markers)
        if not require_finite(f"margin", self.margin) >= quiet:
            raise FieldError(f"margin", f"must be >= {quiet:g} m, one cell of the largest "
                             f"marker (the quiet zone the detector needs) (got {self.margin})")
        if len(self.board_rgba) != 4 or not all(
                0 <= require_finite(f"board_rgba", c) <= 1 for c in self.board_rgba):
            raise FieldError(f"board_rgba", f"must be 4 numbers in [0, 1] "
                             f"(got {shown(self.board_rgba)})")
        require_positive(f"board_thickness", self.board_thickness)
        ppm = require_positive(f"texture_px_per_m", self.texture_px_per_m)
        smallest = min(m.cell(dictionary) for m in self.markers)
        if smallest * ppm < MIN_TEXELS_PER_CELL:
            raise FieldError(f"texture_px_per_m", f"must be >= "
                             f"{MIN_TEXELS_PER_CELL / smallest:g}, {MIN_TEXELS_PER_CELL} texels "
                             f"per cell of the smallest marker (got {self.texture_px_per_m})")
        lo, hi = self._extent()
        largest = math.ceil(float(np.max(hi - lo)) * ppm)
        if largest > MAX_TEXTURE_PX:
            raise FieldError(f"texture_px_per_m", f"the board's texture would be "
                             f"{largest} px wide, more than {MAX_TEXTURE_PX} (got "
                             f"{self.texture_px_per_m})")

    def aruco_dictionary(self):
        """The cv2.aruco dictionary named by ``dictionary``."""
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def ordered_markers(self) -> list[MarkerConfig]:
        """The markers by ascending id: the order of `corner_points`."""
        return sorted(self.markers, key=lambda m: m.id)

    def texture_shape(self) -> tuple[int, int]:
        """The texture's (rows, columns): the board's extent in whole texels."""
        lo, hi = self._extent()
        cols, rows = np.ceil((hi - lo) * self.texture_px_per_m - 1e-9).astype(int)
        return int(rows), int(cols)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The board face's corners [x, y] (m) in T, lowest then highest: the markers' corners
        plus the margin, grown to whole texels about its centre."""
        lo, hi = self._extent()
        rows, cols = self.texture_shape()
        grow = 0.5 * (np.array([cols, rows]) / self.texture_px_per_m - (hi - lo))
        return lo - grow, hi + grow

    def _extent(self) -> tuple[np.ndarray, np.ndarray]:
        xy = np.vstack([m.corners()[:, :2] for m in self.markers])
        return xy.min(axis=0) - self.margin, xy.max(axis=0) + self.margin


def _squares_overlap(a: MarkerConfig, b: MarkerConfig, gap: float) -> bool:
    """Whether marker ``a``'s square grown by ``gap`` on every side and ``b``'s square intersect
    (separating axes: the edge directions of both squares)."""
    def square(m, grow):
        c = np.asarray(m.position, dtype=float)
        return c + (m.corners()[:, :2] - c) * (m.size + 2 * grow) / m.size

    pa, pb = square(a, gap), square(b, 0.0)
    for p in (pa, pb):
        for axis in (p[1] - p[0], p[3] - p[0]):
            sa, sb = pa @ axis, pb @ axis
            if sa.max() <= sb.min() or sb.max() <= sa.min():
                return False
    return True


def corner_points(board: MarkerBoardConfig) -> np.ndarray:
    """Every marker corner p_T (4M, 3), on z = 0: the markers by ascending id, each marker's
    four corners in cv2.aruco's order (top-left, top-right, bottom-right, bottom-left of its
    generated image)."""
    return np.vstack([m.corners() for m in board.ordered_markers()])


def board_texture(board: MarkerBoardConfig) -> np.ndarray:
    """The printed face as an RGB image (rows, cols, 3) uint8: row 0 along T's lowest y,
    column 0 along its lowest x, one texel 1 / ``texture_px_per_m`` m; the markers' cells
    from `cv2.aruco.generateImageMarker` on the board colour, each texel shaded by the share
    of it that black cells cover."""
    board.validate()
    dictionary = board.aruco_dictionary()
    cells = dictionary.markerSize + 2
    shape = board.texture_shape()
    lo, _ = board.extent()
    black = np.zeros(shape)
    for marker in board.markers:
        dark = cv2.aruco.generateImageMarker(dictionary, marker.id, cells, borderBits=1) == 0
        turns = marker.yaw_deg / 90.0
        if abs(turns - round(turns)) < 1e-9:  # cells along T's axes: exact shares
            black += _aligned_cover(np.rot90(dark, -round(turns)), marker, lo,
                                    board.texture_px_per_m, shape)
        else:
            black += _sampled_cover(dark, marker, lo, board.texture_px_per_m, shape)
    rgb = np.asarray(board.board_rgba[:3]) * 255.0
    return np.rint((1.0 - np.clip(black, 0.0, 1.0))[:, :, None] * rgb).astype(np.uint8)


def _aligned_cover(dark: np.ndarray, marker: MarkerConfig, lo: np.ndarray, ppm: float,
                   shape: tuple[int, int]) -> np.ndarray:
    """The share of each texel (rows, cols) covered by the marker's ``dark`` cells, laid out
    along T's axes (row i at the i-th lowest y): the product of the overlaps along x and y."""
    cell_edges = np.linspace(-0.5, 0.5, len(dark) + 1) * marker.size

    def overlaps(n, axis):  # (texels, cells): the share of each texel's side in each cell
        texel = lo[axis] + np.arange(n + 1) / ppm
        cell = marker.position[axis] + cell_edges
        return np.clip(np.minimum(texel[1:, None], cell[None, 1:])
                       - np.maximum(texel[:-1, None], cell[None, :-1]), 0.0, None) * ppm

    return overlaps(shape[0], 1) @ dark.astype(float) @ overlaps(shape[1], 0).T


def _sampled_cover(dark: np.ndarray, marker: MarkerConfig, lo: np.ndarray, ppm: float,
                   shape: tuple[int, int]) -> np.ndarray:
    """The share of each texel covered by the marker's ``dark`` cells, turned by its yaw,
    from SUPERSAMPLING x SUPERSAMPLING samples per texel (a slanted edge's errors average out
    along it)."""
    cells, n = len(dark), SUPERSAMPLING
    rows, cols = shape
    black = np.zeros(shape)
    centre = np.asarray(marker.position, dtype=float)
    c, s = math.cos(math.radians(marker.yaw_deg)), math.sin(math.radians(marker.yaw_deg))
    corners = marker.corners()[:, :2]
    c0, r0 = np.maximum(np.floor((corners.min(axis=0) - lo) * ppm).astype(int), 0)
    c1, r1 = np.minimum(np.ceil((corners.max(axis=0) - lo) * ppm).astype(int), [cols, rows])
    offsets = (np.arange(n) + 0.5) / n
    x = lo[0] + (np.arange(c0, c1)[:, None] + offsets[None, :]).ravel() / ppm - centre[0]
    for r in range(r0, r1):  # a row of texels at a time
        X, Y = np.meshgrid(x, lo[1] + (r + offsets) / ppm - centre[1])
        u = (c * X + s * Y) / marker.size + 0.5  # the marker's own frame, in [0, 1)
        v = (-s * X + c * Y) / marker.size + 0.5
        inside = (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        cell = dark[np.clip((v * cells).astype(int), 0, cells - 1),
                    np.clip((u * cells).astype(int), 0, cells - 1)]
        black[r, c0:c1] = (inside & cell).reshape(n, c1 - c0, n).mean(axis=(0, 2))
    return black


def board_mesh_folder(board: MarkerBoardConfig) -> Path:
    """The folder of the board's printed face (`cameras.textured_face.face_folder`), named by
    a hash of the board's look and of the code that draws it."""
    board.validate()
    key = {"code": hashlib.sha256(Path(__file__).read_bytes()).hexdigest(),
           "opencv": cv2.__version__, **asdict(board)}
    lo, hi = board.extent()
    return face_folder("marker_boards", key, board_texture(board), lo, hi, board.board_rgba[3])


def marker_board_sdf(board: MarkerBoardConfig, model_name: str = "marker_board") -> str:
    """The board as an SDF model string: one body `board` (frame T), visuals only: the printed
    face (a textured quad on z = 0) and the board's body behind it."""
    lo, hi = board.extent()
    return printed_board_sdf(model_name, board_mesh_folder(board), lo, hi,
                             board.board_thickness, board.board_rgba)


def add_marker_board(plant, board: MarkerBoardConfig, X_WT: RigidTransform,
                     model_name: str = "marker_board", parent=None):
    """Adds the board to an unfinalized MultibodyPlant, its frame T welded at X_WT to the
    world, or to the plant frame ``parent`` (then X_WT is T's pose in it); its visuals have
    the illustration and perception roles. Returns the model instance."""
    (model,) = Parser(plant).AddModelsFromString(marker_board_sdf(board, model_name), "sdf")
    plant.WeldFrames(parent or plant.world_frame(), plant.GetFrameByName("board", model), X_WT)
    return model
