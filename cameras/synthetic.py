"""The synthetic camera: exact pinhole projection of target points (the textbook's camera model
of section 7.2), the fast stand-in for a rendered camera and the feature extractor."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from ibvs.camera import PinholeCamera


class PointProjection(LeafSystem):
    """Projects points fixed in the world into the camera at X_WC, all outputs in one vector.

    .. pydrake_system::

        name: PointProjection
        input_ports:
        - X_WC
        output_ports:
        - measurement

    ``measurement`` (4N) stacks the features s (2N), the depths Z (N) and the visible mask (N)
    of ``PinholeCamera.observe``.
    """

    def __init__(self, p_WP: np.ndarray, camera: PinholeCamera, bounded_image: bool):
        super().__init__()
        self.p_WP = np.asarray(p_WP, dtype=float).reshape(-1, 3)
        self.camera, self.bounded_image = camera, bounded_image
        self.pose_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("measurement", 4 * len(self.p_WP), self._calc,
                                     prerequisites_of_calc={self.pose_port.ticket()})

    def points_in_camera(self, X_WC: RigidTransform) -> np.ndarray:
        """p_CP (N, 3) of the target points seen from X_WC."""
        R_WC = X_WC.rotation().matrix()
        return (self.p_WP - X_WC.translation()) @ R_WC  # rows of R_CW (p_WP - p_WC)

    def measure(self, X_WC: RigidTransform):
        """(s, Z, visible, p_CP) seen from X_WC: what the outputs hold, for direct callers."""
        p_CP = self.points_in_camera(X_WC)
        return (*self.camera.observe(p_CP, self.bounded_image), p_CP)

    def _calc(self, context, output):
        s, Z, visible, _ = self.measure(self.pose_port.Eval(context))
        output.SetFromVector(np.concatenate([s, Z, visible]))


class SyntheticPointCamera(Diagram):
    """Exact pinhole projection of points fixed in the world, with the extractor's ports.

    .. pydrake_system::

        name: SyntheticPointCamera
        input_ports:
        - X_WC
        output_ports:
        - features
        - depths
        - visible

    - ``features`` (2N): normalized image points ``(X/Z, Y/Z)``; a point with Z <= 0 reports 0.
    - ``depths`` (N): Z of each point in the camera frame.
    - ``visible`` (N): 1 where the point is in front of the camera and, when ``bounded_image``,
      inside the image; else 0.

    One Python evaluation (``PointProjection``) feeds all three outputs through a
    ``Demultiplexer``.
    """

    def __init__(self, p_WP: np.ndarray, camera: PinholeCamera, bounded_image: bool = True):
        super().__init__()
        builder = DiagramBuilder()
        self.projection = builder.AddNamedSystem(
            "projection", PointProjection(p_WP, camera, bounded_image))
        n = len(self.projection.p_WP)
        split = builder.AddNamedSystem("split", Demultiplexer([2 * n, n, n]))
        builder.Connect(self.projection.get_output_port(), split.get_input_port())
        builder.ExportInput(self.projection.get_input_port(), "X_WC")
        for i, name in enumerate(("features", "depths", "visible")):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.BuildInto(self)
        self.camera = camera

    def measure(self, X_WC: RigidTransform):
        """(s, Z, visible, p_CP) seen from X_WC, computed as the outputs are."""
        return self.projection.measure(X_WC)
