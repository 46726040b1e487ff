"""A free-flying camera body whose input is its twist (the moving camera of chapter 7, section
7.2)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (Box, Cylinder, FramePoseVector, GeometryFrame, GeometryInstance,
                              MakePhongIllustrationProperties)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import Quaternion
from pydrake.systems.framework import BasicVector, LeafSystem

from ibvs.rigid_motion import advance_pose


class KinematicCamera(LeafSystem):
    """Integrates the camera twist ``[v; w]`` (camera frame C, textbook order) into the pose
    X_WC of a camera body.

    .. pydrake_system::

        name: KinematicCamera
        input_ports:
        - camera_twist
        output_ports:
        - X_WC
        - geometry_pose

    ``sample_period > 0``: the twist is sampled and held, as a real controller's is, and the
    motion is the exact rigid motion ``X_WC(t) = X_WC(t_k) exp((t - t_k) twist_k)``. The state
    keeps (X_WC(t_k), t_k); X_WC depends directly on the input, so the twist must come from a
    system that holds it over the same period (a sampled IbvsController, or one evaluated on a
    rendered camera's extractor, which holds its results).

    ``sample_period == 0``: continuous-time kinematics, position and unit quaternion integrated
    by the simulator's integrator (``p' = R v``, ``q' = q (0, w) / 2``); X_WC is computed from the
    state alone.

    ``geometry_pose`` is the pose of the frame registered with ``scene_graph`` (when given) for
    mounting a rendered camera. The frame carries a small camera body (a box and a lens along
    +z) for visualizers such as Meshcat, illustration only, so no rendered camera sees it.
    """

    def __init__(self, X_WC0: RigidTransform, sample_period: float, scene_graph=None):
        super().__init__()
        self.sample_period = float(sample_period)
        self.twist_port = self.DeclareVectorInputPort("camera_twist", 6)
        p0 = X_WC0.translation()
        if self.sample_period > 0:
            R0 = X_WC0.rotation().matrix()
            # [p_WC(t_k), R_WC(t_k) row-major, t_k]
            self.DeclareDiscreteState(np.concatenate([p0, R0.reshape(-1), [0.0]]))
            self.DeclarePeriodicDiscreteUpdateEvent(self.sample_period, 0.0, self._advance)
            prerequisites = {self.xd_ticket(), self.time_ticket(), self.twist_port.ticket()}
        else:
            q0 = X_WC0.rotation().ToQuaternion().wxyz()
            self.DeclareContinuousState(BasicVector(np.concatenate([p0, q0])))
            prerequisites = {self.xc_ticket()}
        self.pose_port = self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
            prerequisites_of_calc=prerequisites)
        self.source_id = None
        if scene_graph is not None:
            self.source_id = scene_graph.RegisterSource("kinematic_camera")
            self.frame_id = scene_graph.RegisterFrame(
                self.source_id, GeometryFrame("camera_body"))
            for name, shape, z, rgba in (("body", Box(0.06, 0.04, 0.04), -0.02, [.2, .2, .2, 1]),
                                         ("lens", Cylinder(0.012, 0.02), 0.01, [0, 0, .6, 1])):
                geometry = GeometryInstance(RigidTransform([0.0, 0.0, z]), shape, name)
                geometry.set_illustration_properties(MakePhongIllustrationProperties(rgba))
                scene_graph.RegisterGeometry(self.source_id, self.frame_id, geometry)
            self.DeclareAbstractOutputPort(
                "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()),
                self._calc_geometry_pose, prerequisites_of_calc=prerequisites)

    def pose(self, context) -> RigidTransform:
        """X_WC at the context's time."""
        if self.sample_period > 0:
            x = context.get_discrete_state(0).value()
            R, p = x[3:12].reshape(3, 3), x[0:3]
            dt = context.get_time() - x[12]
            if dt > 0:
                R, p = advance_pose(R, p, self.twist_port.Eval(context), dt)
            return RigidTransform(RotationMatrix(R), p)
        x = context.get_continuous_state_vector().CopyToVector()
        q = x[3:7] / np.linalg.norm(x[3:7])
        return RigidTransform(Quaternion(q), x[0:3])

    def _calc_pose(self, context, output):
        output.set_value(self.pose(context))

    def _calc_geometry_pose(self, context, output):
        poses = FramePoseVector()
        poses.set_value(self.frame_id, self.pose(context))
        output.set_value(poses)

    def _advance(self, context, discrete_state):
        X = self.pose_port.Eval(context)  # computed once per sample, shared with its readers
        discrete_state.set_value(0, np.concatenate([
            X.translation(), X.rotation().matrix().reshape(-1), [context.get_time()]]))

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        q = x[3:7] / np.linalg.norm(x[3:7])
        twist = self.twist_port.Eval(context)
        R = Quaternion(q).rotation()
        w, qv = twist[3:6], q[1:4]
        q_dot = 0.5 * np.concatenate([[-qv @ w], q[0] * w + np.cross(qv, w)])
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([R @ twist[0:3], q_dot]))
