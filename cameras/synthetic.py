"""The synthetic camera: exact pinhole projection of target points (the textbook's camera model
of section 7.2), the fast stand-in for a rendered camera and the feature extractor."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer

from cameras.lens import check_distortion, read_through_lens, undistort_pixels
from ibvs.camera import PinholeCamera, observation_layout
from ibvs.layout import Layout


def measurement_layout(num_points: int) -> Layout:
    """What the synthetic camera's ``measurement`` stacks: the observation
    (``ibvs.camera.observation_layout``), then the camera pose (p_WC, R_WC row by row)."""
    return Layout(**observation_layout(num_points).sizes, camera_pose=12)


class PointProjection(LeafSystem):
    """Projects points fixed in the world into the camera at X_WC, all outputs in one vector.

    .. pydrake_system::

        name: PointProjection
        input_ports:
        - X_WC
        output_ports:
        - measurement

    ``measurement`` (``measurement_layout(N)``) stacks ``PinholeCamera.observe``: the
    features s (2N), the depths Z (N), the visible mask (N), the points in the camera frame
    p_CP (3N); then the camera pose as a vector (p_WC, then R_WC row by row). ``hidden`` = (point, start, end)
    makes that point not visible from ``start`` to ``end`` seconds (an occlusion). With a
    ``lens`` = (distortion, believed camera, believed distortion) the features are what a
    controller believing the latter reads of the image the lens gives (``read_through_lens``),
    and a point is visible where its distorted pixel is in the image.
    """

    def __init__(self, p_WP: np.ndarray, camera: PinholeCamera, bounded_image: bool,
                 hidden: tuple[int, float, float] | None = None, lens: tuple | None = None):
        super().__init__()
        self.p_WP = np.asarray(p_WP, dtype=float).reshape(-1, 3)
        self.camera, self.bounded_image, self.hidden = camera, bounded_image, hidden
        self.lens = lens
        # When the controller believes the truth, what it reads is the true lens's inverse.
        self._believes_truth = lens is not None and lens[1] == camera and tuple(
            check_distortion(lens[0])) == tuple(lens[2])
        self.pose_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        prerequisites = {self.pose_port.ticket()}
        if hidden is not None:
            prerequisites.add(self.time_ticket())
        self.layout = measurement_layout(len(self.p_WP))
        self.DeclareVectorOutputPort("measurement", self.layout.size, self._calc,
                                     prerequisites_of_calc=prerequisites)

    def _calc(self, context, output):
        X_WC = self.pose_port.Eval(context)
        R_WC, p_WC = X_WC.rotation().matrix(), X_WC.translation()
        measurement = np.concatenate((
            self.camera.observe(self.p_WP, R_WC, p_WC, self.bounded_image),
            p_WC, R_WC.reshape(-1)))
        observed = self.layout.split(measurement)  # views: changed in place
        if self.lens is not None:
            self._read_through_lens(observed)
        if self.hidden is not None:
            point, start, end = self.hidden
            if start <= context.get_time() < end:
                observed["visible"][point] = 0.0
        output.SetFromVector(measurement)

    def _read_through_lens(self, observed: dict) -> None:
        """``observed`` (its parts, changed in place) as read through the lens."""
        n = len(self.p_WP)
        in_front = observed["p_CP"][2::3] > 0
        ideal = observed["features"].reshape(n, 2)
        px, features = read_through_lens(ideal, self.camera, *self.lens)
        # Past the lens model's fold a point far outside lands back inside the image: the
        # lens does not see it there, so it is visible only where the true lens inverts.
        inverted = features if self._believes_truth else undistort_pixels(px, self.camera,
                                                                          self.lens[0])
        seen = np.linalg.norm(inverted - ideal, axis=1)
        visible = in_front & np.isfinite(features).all(axis=1) & (seen < 1e-6)
        if self.bounded_image:
            visible &= self.camera.in_image(px)
        observed["features"][:] = np.where(in_front[:, None] & np.isfinite(features),
                                           features, 0.0).reshape(-1)
        observed["visible"][:] = visible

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
        - p_CP
        - camera_pose
        - measurement

    - ``features`` (2N): normalized image points ``(X/Z, Y/Z)``; a point with Z <= 0 reports 0.
    - ``depths`` (N): Z of each point in the camera frame.
    - ``visible`` (N): 1 where the point is in front of the camera and, when ``bounded_image``,
      inside the image; else 0.
    - ``p_CP`` (3N): the points in the camera frame (the truth a run records).
    - ``camera_pose`` (12): X_WC as a vector, p_WC then R_WC row by row (for loggers).
    - ``measurement``: all of the above stacked in that order (one logger records them all).

    One Python evaluation (``PointProjection``) feeds every output through a ``Demultiplexer``.
    ``hidden`` = (point, start, end) hides that point from ``start`` to ``end`` seconds;
    ``lens`` is `PointProjection`'s (distortion and calibration error).
    """

    def __init__(self, p_WP: np.ndarray, camera: PinholeCamera, bounded_image: bool = True,
                 hidden: tuple[int, float, float] | None = None, lens: tuple | None = None):
        super().__init__()
        builder = DiagramBuilder()
        self.projection = builder.AddNamedSystem(
            "projection", PointProjection(p_WP, camera, bounded_image, hidden, lens))
        layout = self.projection.layout
        split = builder.AddNamedSystem("split", Demultiplexer(list(layout.sizes.values())))
        builder.Connect(self.projection.get_output_port(), split.get_input_port())
        builder.ExportInput(self.projection.get_input_port(), "X_WC")
        for i, name in enumerate(layout):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.ExportOutput(self.projection.get_output_port(), "measurement")
        builder.BuildInto(self)
        self.camera = camera

    def measurement_port(self):
        """Every output in one vector (for one logger instead of one per output)."""
        return self.GetOutputPort("measurement")
