"""Planar target boards: high-contrast circular dots on a board, generated as SDF at build time.

The board lies in the plane of the dot centres ``points`` (the scenario's ``target_points``, in
the target frame T), so the synthetic and the rendered camera see the same geometry: the board
config holds the look, the scenario the points. Its frame B (``board_frame``) has that plane as
z = 0 and its front face towards -z of B, turned to the camera; for points on T's plane z = 0
seen from -z (the desired camera at X_TC* = (0, 0, -0.75) looking along +z), B is T. Dots that
are not on one plane cannot be drawn on a board. Dot 0 is the
*marker*: its radius is ``marker_radius_scale`` times the others',
which breaks the symmetry of a square so that the extractor can tell the dots apart under any
rotation about the optical axis.
"""


import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser

from cameras.textured_face import BOARD_INERTIAL, face_folder
from ibvs.validation import (FieldError, require_finite, require_non_negative, require_positive,
                             shown)

# The dot discs span z in [0, DOT_THICKNESS] (front face exactly on z = 0: thin, so no side wall
# to speak of shows) and the board's face is BOARD_GAP behind z = 0, so the dots win the depth
# test: 1 mm is some 5 steps of RenderEngineGl's depth buffer at 6 m with the near plane at 1 cm
# (at 0.1 mm the dots vanished into the board from 3 m with the far plane at 20 m). Around a
# disc, at any angle, what shows is the board's own face.
DOT_THICKNESS = 2e-5
BOARD_GAP = 1e-3


@dataclass
class TargetBoardConfig:
    """How a board of circular dots looks (its dot centres are the scenario's target points).
    Lengths in metres, colours RGBA in [0, 1]."""

    dot_radius: float = 0.015
    marker_radius_scale: float = 1.5  # dot 0's radius / dot_radius; 1 = all dots alike
    board_margin: float = 0.05  # board edge beyond the outermost dot's edge
    board_thickness: float = 0.005
    dot_rgba: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0])
    board_rgba: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0])

    def validate(self, points, dots: bool = True) -> None:
        """Checks the look and that the dots at ``points`` (p_BP, on the board's plane z = 0)
        do not overlap (``dots``; a polygon has none)."""
        p = board_points(points)
        require_positive(f"dot_radius", self.dot_radius)
        require_positive(f"marker_radius_scale", self.marker_radius_scale)
        require_non_negative(f"board_margin", self.board_margin)
        require_positive(f"board_thickness", self.board_thickness)
        for name in ("dot_rgba", "board_rgba"):
            rgba = getattr(self, name)
            if len(rgba) != 4 or not all(0 <= require_finite(f"{name}", c) <= 1
                                         for c in rgba):
                raise FieldError(f"{name}", f"must be 4 numbers in [0, 1] (got {shown(rgba)})")
        if not dots:
            return
        r = self.dot_radii(len(p))
        gaps = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1) - r[:, None] - r[None, :]
        np.fill_diagonal(gaps, np.inf)
        if np.any(gaps <= 0):
            raise FieldError(f"dot_radius", f"dots overlap (radius {self.dot_radius} m, "
                             f"marker scale {self.marker_radius_scale})")

    def dot_radii(self, num_dots: int) -> np.ndarray:
        """The radius of each of ``num_dots`` dots (N,), the marker first."""
        r = np.full(num_dots, float(self.dot_radius))
        r[0] *= self.marker_radius_scale
        return r

    def relative_dot_areas(self, num_dots: int) -> np.ndarray:
        """Each dot's area over the smallest dot's area (N,), for the extractor."""
        r = self.dot_radii(num_dots)
        return (r / r.min()) ** 2


# How far (relative to the points' spread) a dot may lie off the board's plane.
PLANE_TOLERANCE = 1e-9


class NotPlanar(ValueError):
    """Dots that no plane holds: a board cannot carry them."""


def board_frame(points, p_TC=None) -> RigidTransform:
    """X_TB: the frame of the board that carries dots at ``points`` (N, 3, in T). Its plane
    z = 0 holds the points and its front (facing -z of B) faces the camera at ``p_TC`` (default:
    on the -z side of T); its x axis is T's x projected on that plane (T's y when x is normal to
    it); its origin is T's origin projected on it. B is T for points on T's plane z = 0 seen from
    -z. Raises NotPlanar when the points are not on one plane."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or not np.all(np.isfinite(p)):
        raise FieldError("points", f"must be a list of finite [x, y, z] points (got {p.tolist()})")
    toward = np.array([0.0, 0.0, -1.0]) if p_TC is None else np.asarray(p_TC, float)
    centre = p.mean(axis=0)
    if np.all(p[:, 2] == 0.0) and toward[2] < 0:
        return RigidTransform()
    spread = max(float(np.max(np.linalg.norm(p - centre, axis=1))), 1e-300)
    _, sigma, Vt = np.linalg.svd(p - centre)
    normal = Vt[-1] if len(p) >= 3 else np.array([0.0, 0.0, 1.0])
    if abs(normal[2]) > 1.0 - 1e-12:
        normal = np.array([0.0, 0.0, 1.0])
    off_plane = float(np.max(np.abs((p - centre) @ normal)))
    if off_plane > PLANE_TOLERANCE * spread:
        raise NotPlanar(f"points are not on one plane: {off_plane:.3g} m off their best plane")
    if np.dot(toward - centre, normal) > 0:  # the front (-z of B) faces the camera
        normal = -normal
    x_axis = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = x_axis - np.dot(x_axis, normal) * normal
    x_axis /= np.linalg.norm(x_axis)
    R_TB = RotationMatrix(np.column_stack([x_axis, np.cross(normal, x_axis), normal]))
    return RigidTransform(R_TB, np.dot(centre, normal) * normal)


def in_board_frame(points, X_TB: RigidTransform) -> np.ndarray:
    """The dot centres p_TP (N, 3) in the board's frame: p_BP."""
    return X_TB.inverse().multiply(np.asarray(points, dtype=float).T).T


def board_points(points) -> np.ndarray:
    """The dot centres p_BP (N, 3) in the board's frame, checked to be finite and on its
    plane z = 0."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1:
        raise FieldError("points", f"must be a list of [x, y, z] points (got {p.tolist()})")
    if not np.all(np.isfinite(p)) or np.any(np.abs(p[:, 2]) > 1e-9):
        raise FieldError("points", f"must be finite and on the board plane z = 0 "
                         f"(got {p.tolist()})")
    return p


POLYGON_TEXELS_PER_M = 2000.0  # the printed polygon's texture: half a millimetre
POLYGON_SUPERSAMPLING = 8  # samples per texel side: each texel shaded by the share covered


def polygon_texture(config: TargetBoardConfig, p_BP: np.ndarray, lo, hi) -> np.ndarray:
    """The board's face over [lo, hi] (m, whole texels: `whole_texels`) as an RGB texture,
    the polygon of corners ``p_BP``
    filled in the dots' colour, each texel shaded by the share of it the polygon covers (so
    that its edges keep their sub-texel place), row 0 at y = lo."""
    n = POLYGON_SUPERSAMPLING
    cols, rows = np.rint((np.asarray(hi) - lo) * POLYGON_TEXELS_PER_M).astype(int)
    cover = np.zeros((rows * n, cols * n), np.uint8)
    shift = 8  # fillPoly's fractional bits; it puts integer coordinates at sample centres
    corners = ((p_BP[:, :2] - lo) * POLYGON_TEXELS_PER_M * n - 0.5) * (1 << shift)
    cv2.fillPoly(cover, [np.rint(corners).astype(np.int32)], 255, cv2.LINE_8, shift)
    share = cv2.resize(cover.astype(np.float32) / 255, (cols, rows),
                       interpolation=cv2.INTER_AREA)[:, :, None]
    board, dot = (np.asarray(c[:3], float) for c in (config.board_rgba, config.dot_rgba))
    return np.rint(255 * ((1 - share) * board + share * dot)).astype(np.uint8)


def whole_texels(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``hi`` grown so that [lo, hi] spans whole texels of the polygon's texture (a texture
    stretched over a face a fraction of a texel off would move the polygon's edges)."""
    return lo + np.ceil((hi - lo) * POLYGON_TEXELS_PER_M - 1e-9) / POLYGON_TEXELS_PER_M




def target_board_sdf(config: TargetBoardConfig, points, model_name: str = "target_board",
                     polygon: bool = False) -> str:
    """The board with dots at ``points`` (p_BP, on the plane z = 0 of the board's frame B), or
    with the filled polygon whose corners they are (``polygon``, printed as a texture), as an
    SDF model string: one body `board` (frame B), visuals only."""
    p = board_points(points)
    config.validate(p, dots=not polygon)
    r = np.zeros(len(p)) if polygon else config.dot_radii(len(p))
    lo = (p[:, :2] - r[:, None]).min(axis=0) - config.board_margin
    hi = (p[:, :2] + r[:, None]).max(axis=0) + config.board_margin
    if polygon:
        hi = whole_texels(lo, hi)
    size = hi - lo
    centre = 0.5 * (lo + hi)
    z_board = BOARD_GAP + 0.5 * config.board_thickness

    def rgba(c):
        return " ".join(f"{x:g}" for x in c)

    if polygon:
        folder = face_folder("polygon_boards", {"code": hashlib.sha256(
            Path(__file__).read_bytes()).hexdigest(), "points": p.tolist(), "look": asdict(
                config)}, polygon_texture(config, p, lo, hi), lo, hi)
        dots = f"""
      <visual name="polygon">
        <geometry><mesh><uri>{(folder / "face.obj").as_uri()}</uri></mesh></geometry>
      </visual>"""
    else:
        dots = "".join(f"""
      <visual name="dot_{i}">
        <pose>{x:.9g} {y:.9g} {0.5 * DOT_THICKNESS:.9g} 0 0 0</pose>
        <geometry><cylinder><radius>{ri:.9g}</radius><length>{DOT_THICKNESS:g}</length>
        </cylinder></geometry>
        <material><diffuse>{rgba(config.dot_rgba)}</diffuse></material>
      </visual>""" for i, ((x, y, _), ri) in enumerate(zip(p, r)))
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{model_name}">
    <link name="board">{BOARD_INERTIAL}
      <visual name="board">
        <pose>{centre[0]:.9g} {centre[1]:.9g} {z_board:.9g} 0 0 0</pose>
        <geometry><box><size>{size[0]:.9g} {size[1]:.9g} {config.board_thickness:g}</size>
        </box></geometry>
        <material><diffuse>{rgba(config.board_rgba)}</diffuse></material>
      </visual>{dots}
    </link>
  </model>
</sdf>
"""


def add_target_board(plant, config: TargetBoardConfig, points, X_WT: RigidTransform,
                     X_TB: RigidTransform = RigidTransform(), model_name: str = "target_board",
                     parent=None, polygon: bool = False):
    """Adds the board with dots at ``points`` (p_TP; or the filled polygon of those corners,
    ``polygon``) to an unfinalized MultibodyPlant, its frame B (X_TB: ``board_frame``; T
    itself for points on T's plane z = 0) welded at X_WT X_TB to the world, or to the plant
    frame ``parent`` (then X_WT is the target's pose in it). Returns the model instance."""
    p_BP = in_board_frame(points, X_TB)
    (model,) = Parser(plant).AddModelsFromString(
        target_board_sdf(config, p_BP, model_name, polygon), "sdf")
    plant.WeldFrames(parent or plant.world_frame(), plant.GetFrameByName("board", model),
                     X_WT @ X_TB)
    return model
