"""A patch that hides one target dot from the rendered camera for a while (an occlusion)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (Box, FramePoseVector, GeometryFrame, GeometryInstance,
                              MakePhongIllustrationProperties, PerceptionProperties, Rgba)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


class Occluder(LeafSystem):
    """A board-coloured patch, a geometry source of its own, that covers the dot at p_BP on the
    board at X_WB (``cameras.targets.board_frame``) during [start, end] and sits far away
    otherwise.

    .. pydrake_system::

        name: Occluder
        output_ports:
        - geometry_pose
    """

    FAR_AWAY = RigidTransform([0.0, 0.0, 100.0])

    def __init__(self, scene_graph, X_WB: RigidTransform, p_BP: np.ndarray, radius: float,
                 rgba, start: float, end: float):
        super().__init__()
        self.source_id = scene_graph.RegisterSource("occluder")
        self.frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame("occluder"))
        side = 3.0 * radius
        patch = GeometryInstance(RigidTransform(), Box(side, side, 1e-3), "occluder_patch")
        patch.set_illustration_properties(MakePhongIllustrationProperties(rgba))
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(*rgba))
        patch.set_perception_properties(perception)
        scene_graph.RegisterGeometry(self.source_id, self.frame_id, patch)
        # 5 mm in front of the board (its front faces -z of its frame B).
        self.X_W_cover = X_WB @ RigidTransform(np.asarray(p_BP, float) + [0.0, 0.0, -0.005])
        self.start, self.end = start, end
        self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc_pose,
            prerequisites_of_calc={self.time_ticket()})

    def _calc_pose(self, context, output):
        poses = FramePoseVector()
        covering = self.start <= context.get_time() < self.end
        poses.set_value(self.frame_id, self.X_W_cover if covering else self.FAR_AWAY)
        output.set_value(poses)
