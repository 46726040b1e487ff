"""The target's pose X_CT for the pose-based laws: from the measured image points by
``cv2.solvePnP``, or the truth (``extractor.pose_source: truth``, the synthetic camera's
bypass). Either gives every point's depth too (``extractor.depth_source: pose``).

A pose is published as the 13 numbers of POSE_LAYOUT: ``[valid, p_CT (3), R_CT row by row (9)]``.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from ibvs.layout import Layout
from ibvs.validation import FieldError

POSE_SOURCES = ("pnp", "truth")
POSE_LAYOUT = Layout(valid=1, p_CT=3, R_CT=9)
POSE_SIZE = POSE_LAYOUT.size
MIN_PNP_POINTS = 4


def estimate_pose(p_TP: np.ndarray, xy: np.ndarray, visible: np.ndarray,
                  single_square: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """(R_CT, p_CT) from the normalized image points ``xy`` (N, 2) of the target points
    ``p_TP`` (N, 3) seen where ``visible``, by ``cv2.solvePnP``, refined by Levenberg-Marquardt
    on the reprojection error: SOLVEPNP_IPPE_SQUARE when ``single_square`` (the points seen
    are one square marker's corners in cv2.aruco's order), else SOLVEPNP_SQPNP. None with
    fewer than 4 points, when it fails, or for a pose with a point behind the camera."""
    seen = np.asarray(visible, dtype=bool) & np.all(np.isfinite(xy), axis=1)
    if np.count_nonzero(seen) < MIN_PNP_POINTS:
        return None
    objects = np.ascontiguousarray(p_TP[seen], dtype=np.float64)
    images = np.ascontiguousarray(xy[seen], dtype=np.float64)
    frame = None  # X_TQ of the square's own frame, in which IPPE wants its corners
    if single_square:
        if len(objects) != 4:
            return None
        frame = square_frame(objects)
        objects = (objects - frame[1]) @ frame[0]
    K, no_distortion = np.eye(3), np.zeros(5)
    try:
        ok, rvec, tvec = cv2.solvePnP(objects, images, K, no_distortion, flags=(
            cv2.SOLVEPNP_IPPE_SQUARE if single_square else cv2.SOLVEPNP_SQPNP))
        if ok:
            rvec, tvec = cv2.solvePnPRefineLM(objects, images, K, no_distortion, rvec, tvec)
    except cv2.error:
        return None
    if not ok or not np.all(np.isfinite(tvec)) or not np.all(np.isfinite(rvec)):
        return None
    R, p = cv2.Rodrigues(rvec)[0], tvec.reshape(3)
    if frame is not None:  # X_CT = X_CQ X_QT
        R_TQ, p_TQ = frame
        R, p = R @ R_TQ.T, p - R @ R_TQ.T @ p_TQ
    if not np.all((p_TP[seen] @ R.T + p)[:, 2] > 0):
        return None
    return R, p


def square_frame(p_T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_TQ, p_TQ): the frame Q of a square whose corners p_T (4, 3) are in cv2.aruco's
    order, in which they are IPPE's (-h, h), (h, h), (h, -h), (-h, -h): x along the top edge,
    y from the bottom edge to the top, z = x cross y, the origin at the centre."""
    x = p_T[1] - p_T[0]
    y = p_T[0] - p_T[3]
    side = np.linalg.norm(x)
    if not (side > 0 and abs(np.linalg.norm(y) - side) < 1e-9 * max(side, 1.0)
            and abs(x @ y) < 1e-9 * side * side):
        raise FieldError("single_square", f"the 4 points are not a square's corners in "
                         f"cv2.aruco's order (got {p_T.tolist()})")
    x, y = x / side, y / side
    return np.column_stack([x, y, np.cross(x, y)]), p_T.mean(axis=0)


def pose_vector(pose) -> np.ndarray:
    """A pose (R_CT, p_CT), or None, as the 13 numbers of a pose port."""
    if pose is None:
        return POSE_LAYOUT.stack()
    R, p = pose
    return POSE_LAYOUT.stack(valid=1.0, p_CT=p, R_CT=np.asarray(R).reshape(-1))


def pose_from_vector(x: np.ndarray):
    """(R_CT, p_CT) from the 13 numbers of a pose port, or None when it says it is not valid."""
    parts = POSE_LAYOUT.split(x)
    if not parts["valid"][0] > 0.5:
        return None
    return parts["R_CT"].reshape(3, 3), parts["p_CT"]


def point_depths(pose, p_TP: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Each point's depth Z from the pose; ``fallback`` where there is no pose."""
    if pose is None:
        return fallback
    R, p = pose
    return (p_TP @ R.T + p)[:, 2]


class PoseEstimation(LeafSystem):
    """X_CT and the points' depths from their measured image, by PnP (`estimate_pose`).

    .. pydrake_system::

        name: PoseEstimation
        input_ports:
        - features
        - visible
        output_ports:
        - target_pose
        - depths

    ``features`` (2N, normalized) and ``visible`` (N) of the target points ``p_TP`` (N, 3);
    ``target_pose`` (13) is not valid while fewer than 4 points are seen, and ``depths`` (N)
    then hold ``fallback_depth``. ``squares``: the points are square markers' corners, four
    by four (a marker board): when one marker alone is seen, IPPE's square solver runs.
    """

    def __init__(self, p_TP: np.ndarray, fallback_depth: float, squares: bool = False):
        super().__init__()
        self.p_TP = np.asarray(p_TP, dtype=float).reshape(-1, 3)
        self.squares = squares
        n = len(self.p_TP)
        self._fallback = np.full(n, float(fallback_depth))
        self._features = self.DeclareVectorInputPort("features", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._pose = self.DeclareVectorOutputPort(
            "target_pose", POSE_SIZE, self._calc_pose,
            prerequisites_of_calc={self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort(  # from the pose port, which is cached: one PnP
            "depths", n, lambda context, output: output.SetFromVector(point_depths(
                pose_from_vector(self._pose.Eval(context)), self.p_TP, self._fallback)),
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc_pose(self, context, output):
        xy = self._features.Eval(context).reshape(-1, 2)
        visible = self._visible.Eval(context) > 0.5
        one_square = self.squares and np.count_nonzero(visible.reshape(-1, 4).all(axis=1)) == 1 \
            and np.count_nonzero(visible) == 4
        output.SetFromVector(pose_vector(estimate_pose(self.p_TP, xy, visible, one_square)))


class TruePose(LeafSystem):
    """X_CT = X_WC^-1 X_WT from the camera's true pose, and the points' depths.

    .. pydrake_system::

        name: TruePose
        input_ports:
        - X_WC
        output_ports:
        - target_pose
        - depths
    """

    def __init__(self, X_WT: RigidTransform, p_TP: np.ndarray):
        super().__init__()
        self.X_WT, self.p_TP = X_WT, np.asarray(p_TP, dtype=float).reshape(-1, 3)
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        ticket = {self._X_WC.ticket()}
        self.DeclareVectorOutputPort(
            "target_pose", POSE_SIZE, lambda context, output: output.SetFromVector(
                pose_vector(self.pose(context))), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "depths", len(self.p_TP), lambda context, output: output.SetFromVector(
                point_depths(self.pose(context), self.p_TP, None)), prerequisites_of_calc=ticket)

    def pose(self, context) -> tuple[np.ndarray, np.ndarray]:
        X_CT = self._X_WC.Eval(context).InvertAndCompose(self.X_WT)
        return X_CT.rotation().matrix(), X_CT.translation()
