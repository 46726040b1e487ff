"""Planar target boards: high-contrast circular dots on a board, generated as SDF at build time.

The board's front face is the plane z = 0 of the target frame T and faces -z of T (the desired
camera sits at X_TC* = (0, 0, -0.75) looking along +z). The dot centres ``points`` (in T, on
z = 0) are the scenario's ``target_points``, so the synthetic and the rendered camera see the
same geometry: the board config holds the look, the scenario the points. Dot 0 is the
*marker*: its radius is ``marker_radius_scale`` times the others',
which breaks the symmetry of a square so that the extractor can tell the dots apart under any
rotation about the optical axis.
"""


from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser

from ibvs.validation import require_finite, require_non_negative, require_positive

# The dot discs span z in [0, DOT_THICKNESS] (front face exactly on z = 0) and the board starts
# BOARD_RECESS behind them, so the dots win the depth test with no visible side wall to speak of.
DOT_THICKNESS = 2e-4
BOARD_RECESS = 1e-4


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

    def validate(self, points, prefix: str = "target_board") -> None:
        """Checks the look and that the dots at ``points`` (N, 3) lie on the board plane z = 0
        without overlapping."""
        p = board_points(points)
        require_positive(f"{prefix}.dot_radius", self.dot_radius)
        require_positive(f"{prefix}.marker_radius_scale", self.marker_radius_scale)
        require_non_negative(f"{prefix}.board_margin", self.board_margin)
        require_positive(f"{prefix}.board_thickness", self.board_thickness)
        for name in ("dot_rgba", "board_rgba"):
            rgba = getattr(self, name)
            if len(rgba) != 4 or not all(0 <= require_finite(f"{prefix}.{name}", c) <= 1
                                         for c in rgba):
                raise ValueError(f"{prefix}.{name} must be 4 numbers in [0, 1] (got {rgba})")
        r = self.dot_radii(len(p))
        gaps = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1) - r[:, None] - r[None, :]
        np.fill_diagonal(gaps, np.inf)
        if np.any(gaps <= 0):
            raise ValueError(f"{prefix}.dot_radius: dots overlap (radius {self.dot_radius} m, "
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


def board_points(points) -> np.ndarray:
    """The dot centres p_TP (N, 3), checked to be finite and on the board plane z = 0."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1:
        raise ValueError(f"target_points must be a list of [x, y, z] points (got {p.tolist()})")
    if not np.all(np.isfinite(p)) or np.any(np.abs(p[:, 2]) > 1e-12):
        raise ValueError(f"target_points must be finite and on the board plane z = 0 "
                         f"(got {p.tolist()})")
    return p


def target_board_sdf(config: TargetBoardConfig, points, model_name: str = "target_board") -> str:
    """The board with dots at ``points`` as an SDF model string: one body `board` (frame T),
    visuals only."""
    config.validate(points)
    p = board_points(points)
    r = config.dot_radii(len(p))
    lo = (p[:, :2] - r[:, None]).min(axis=0) - config.board_margin
    hi = (p[:, :2] + r[:, None]).max(axis=0) + config.board_margin
    size = hi - lo
    centre = 0.5 * (lo + hi)
    z_board = BOARD_RECESS + 0.5 * config.board_thickness

    def rgba(c):
        return " ".join(f"{x:g}" for x in c)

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
    <link name="board">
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
                     model_name: str = "target_board"):
    """Adds the board with dots at ``points`` to an unfinalized MultibodyPlant, its frame T
    welded to the world at X_WT. Returns the model instance."""
    (model,) = Parser(plant).AddModelsFromString(target_board_sdf(config, points, model_name),
                                                 "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("board", model), X_WT)
    return model
