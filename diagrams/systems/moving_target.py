"""A target that moves (``ibvs.target_motion``): where it is (`TargetPose`, which also poses its
geometry in a scene), and the camera's pose in its frame, which is what the camera sees
(`CameraInTarget`, which also poses a free camera that renders a scene holding the target
alone, at the origin)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector, GeometryFrame, GeometryInstance, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from ibvs.target_motion import TargetMotion


class TargetPose(LeafSystem):
    """X_WT(t) of a target that starts at ``X_WT0`` and moves by ``motion``.

    .. pydrake_system::

        name: TargetPose
        output_ports:
        - X_WT
        - target_pose
        - geometry_pose (with a frame)

    ``target_pose`` (12): X_WT as [p_WT; R_WT row by row], the truth a run records.
    ``geometry_pose``, when ``frame_id`` (a SceneGraph frame of this system's ``source_id``)
    is given, poses that frame at X_WT: the target's geometry (`add_moving_geometry`)."""

    def __init__(self, motion: TargetMotion, X_WT0: RigidTransform = RigidTransform(),
                 source_id=None, frame_id=None):
        super().__init__()
        self.motion, self.X_WT0 = motion, X_WT0
        self.source_id = source_id
        now = {self.time_ticket()}
        declare_pose_ports(self, "X_WT", self.X_WT, frame_id, now)
        self.DeclareVectorOutputPort("target_pose", 12, self._calc_target_pose,
                                     prerequisites_of_calc=now)

    def X_WT(self, context) -> RigidTransform:
        R, p = self.motion.pose(context.get_time())
        return RigidTransform(RotationMatrix(R) @ self.X_WT0.rotation(),
                              self.X_WT0.translation() + p)

    def _calc_target_pose(self, context, output) -> None:
        X_WT = self.X_WT(context)
        output.SetFromVector(np.concatenate([X_WT.translation(),
                                             X_WT.rotation().matrix().reshape(-1)]))


class CameraInTarget(LeafSystem):
    """X_TC = X_WT^-1 X_WC.

    .. pydrake_system::

        name: CameraInTarget
        input_ports:
        - X_WC
        - X_WT
        output_ports:
        - X_TC
        - geometry_pose (with a frame)

    ``geometry_pose``, when ``frame_id`` (the camera's SceneGraph frame) is given, poses that
    frame at X_TC: a scene that holds the target alone, at the origin, renders from there what
    the camera sees of the moving target (a free camera's)."""

    def __init__(self, frame_id=None):
        super().__init__()
        self.camera_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform()))
        self.target_port = self.DeclareAbstractInputPort(
            "X_WT", AbstractValue.Make(RigidTransform()))
        declare_pose_ports(self, "X_TC", self.X_TC, frame_id,
                           {self.camera_port.ticket(), self.target_port.ticket()})

    def X_TC(self, context) -> RigidTransform:
        return self.target_port.Eval(context).InvertAndCompose(self.camera_port.Eval(context))


def declare_pose_ports(system, name: str, pose, frame_id, prerequisites) -> None:
    """On ``system``: the output ``name``, ``pose(context)`` (a RigidTransform), and, with a
    SceneGraph ``frame_id``, ``geometry_pose``, that frame posed there."""
    system.DeclareAbstractOutputPort(name, lambda: AbstractValue.Make(RigidTransform()),
                                     lambda context, out: out.set_value(pose(context)),
                                     prerequisites_of_calc=prerequisites)
    if frame_id is None:
        return

    def calc_geometry_pose(context, output) -> None:
        poses = FramePoseVector()
        poses.set_value(frame_id, pose(context))
        output.set_value(poses)

    system.DeclareAbstractOutputPort("geometry_pose",
                                     lambda: AbstractValue.Make(FramePoseVector()),
                                     calc_geometry_pose, prerequisites_of_calc=prerequisites)


def add_moving_geometry(scene_graph, source_plant, source_scene_graph, source_context):
    """Registers, in ``scene_graph``, a source and a frame (the target's, T) holding a copy of
    every visual geometry of ``source_plant`` (a plant of the target alone, at the origin, in
    ``source_scene_graph``; its posed ``source_context``), with its look; (source id, frame
    id), for a `TargetPose` to move."""
    source_id = scene_graph.RegisterSource("moving_target")
    frame_id = scene_graph.RegisterFrame(source_id, GeometryFrame("target"))
    inspector = source_scene_graph.model_inspector()
    for index in range(source_plant.num_bodies()):
        body = source_plant.get_body(BodyIndex(index))
        X_TB = body.EvalPoseInWorld(source_context)
        for geometry in source_plant.GetVisualGeometriesForBody(body):
            copy = GeometryInstance(X_TB @ inspector.GetPoseInFrame(geometry),
                                    inspector.GetShape(geometry), inspector.GetName(geometry))
            for role, setter in ((Role.kIllustration, copy.set_illustration_properties),
                                 (Role.kPerception, copy.set_perception_properties)):
                properties = inspector.GetProperties(geometry, role)
                if properties is not None:
                    setter(properties)
            scene_graph.RegisterGeometry(source_id, frame_id, copy)
    return source_id, frame_id
