"""The synthetic camera: exact pinhole projection of target points (the textbook's camera model
of section 7.2), the fast stand-in for a rendered camera and the feature extractor."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from ibvs.camera import PinholeCamera


class SyntheticPointCamera(LeafSystem):
    """Exact pinhole projection of points fixed in the world (the textbook's camera model).

    .. pydrake_system::

        name: SyntheticPointCamera
        input_ports:
        - X_WC
        output_ports:
        - features
        - depths
        - visible
        - p_CP

    - ``features`` (2N): normalized image points ``(X/Z, Y/Z)``; a point with Z <= 0 reports 0.
    - ``depths`` (N): Z of each point in the camera frame.
    - ``visible`` (N): 1 where the point is in front of the camera and, when ``bounded_image``,
      inside the image; else 0.
    - ``p_CP`` (3N): the points in the camera frame.
    """

    def __init__(self, p_WP: np.ndarray, camera: PinholeCamera, bounded_image: bool = True):
        super().__init__()
        self.p_WP = np.asarray(p_WP, dtype=float).reshape(-1, 3)
        self.camera = camera
        self.bounded_image = bounded_image
        n = len(self.p_WP)
        self.pose_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform()))
        prerequisites = {self.pose_port.ticket()}
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features,
                                     prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort("depths", n, self._calc_depths,
                                     prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort("visible", n, self._calc_visible,
                                     prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort("p_CP", 3 * n, self._calc_p_CP,
                                     prerequisites_of_calc=prerequisites)

    def points_in_camera(self, context) -> np.ndarray:
        """p_CP (N, 3) of the target points."""
        X_CW = self.pose_port.Eval(context).inverse()
        return (X_CW.rotation().matrix() @ self.p_WP.T).T + X_CW.translation()

    def _calc_p_CP(self, context, output):
        output.SetFromVector(self.points_in_camera(context).reshape(-1))

    def _calc_depths(self, context, output):
        output.SetFromVector(self.points_in_camera(context)[:, 2])

    def _calc_features(self, context, output):
        output.SetFromVector(project_or_zero(self.points_in_camera(context)).reshape(-1))

    def _calc_visible(self, context, output):
        p_CP = self.points_in_camera(context)
        visible = p_CP[:, 2] > 0
        if self.bounded_image:
            visible &= self.camera.in_image(
                self.camera.normalized_to_pixel(project_or_zero(p_CP)))
        output.SetFromVector(visible.astype(float))


def project_or_zero(p_CP: np.ndarray) -> np.ndarray:
    """Normalized projection (N, 2) of camera-frame points; points with Z <= 0 give (0, 0)."""
    Z = p_CP[:, 2]
    in_front = Z > 0
    return np.where(in_front[:, None], p_CP[:, :2] / np.where(in_front, Z, 1.0)[:, None], 0.0)
