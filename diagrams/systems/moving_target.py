"""A target that moves (``ibvs.target_motion``): the camera's pose in the moving target's frame,
which is what the camera sees (and, for a free camera, renders)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from ibvs.target_motion import TargetMotion


class MovingTarget(LeafSystem):
    """X_TC(t) = X_WT(t)^-1 X_WC for a target that starts at ``X_WT0`` and moves by
    ``motion``.

    .. pydrake_system::

        name: MovingTarget
        input_ports:
        - X_WC
        output_ports:
        - X_TC
        - target_pose
        - geometry_pose (with a frame)

    ``target_pose`` (12): X_WT(t) as [p_WT; R_WT row by row], the truth a run records.
    ``geometry_pose``, when ``frame`` = (the camera frame's id, its source's) is given, poses
    that frame at X_TC: a scene that holds only the target, at the origin, renders from there
    what the camera sees of the moving target (a free camera's)."""

    def __init__(self, motion: TargetMotion, frame_id=None,
                 X_WT0: RigidTransform = RigidTransform()):
        super().__init__()
        self.motion, self.frame_id, self.X_WT0 = motion, frame_id, X_WT0
        self.camera_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform()))
        prerequisites = {self.time_ticket(), self.camera_port.ticket()}
        self.DeclareAbstractOutputPort("X_TC", lambda: AbstractValue.Make(RigidTransform()),
                                       lambda context, out: out.set_value(self.X_TC(context)),
                                       prerequisites_of_calc=prerequisites)
        self.DeclareVectorOutputPort("target_pose", 12, self._calc_target_pose,
                                     prerequisites_of_calc={self.time_ticket()})
        if frame_id is not None:
            self.DeclareAbstractOutputPort(
                "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()),
                self._calc_geometry_pose, prerequisites_of_calc=prerequisites)

    def X_WT(self, context) -> RigidTransform:
        R, p = self.motion.pose(context.get_time())
        return RigidTransform(RotationMatrix(R) @ self.X_WT0.rotation(),
                              self.X_WT0.translation() + p)

    def X_TC(self, context) -> RigidTransform:
        return self.X_WT(context).InvertAndCompose(self.camera_port.Eval(context))

    def _calc_target_pose(self, context, output) -> None:
        X_WT = self.X_WT(context)
        output.SetFromVector(np.concatenate([X_WT.translation(),
                                             X_WT.rotation().matrix().reshape(-1)]))

    def _calc_geometry_pose(self, context, output) -> None:
        poses = FramePoseVector()
        poses.set_value(self.frame_id, self.X_TC(context))
        output.set_value(poses)
