"""The pose of a plant frame, and its motion over a period, as system outputs."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from ibvs.rigid_motion import log_body_twist


class CameraPose(LeafSystem):
    """X_WC of a plant frame from the plant's state (for the synthetic camera): its pose in
    the world, or in ``reference_frame`` (the frame the target is fixed in: for a camera fixed
    in the world, the target's frame on the arm, which the measurement then takes as its
    world).

    .. pydrake_system::

        name: CameraPose
        input_ports:
        - state
        output_ports:
        - X_WC
    """

    def __init__(self, plant, frame, reference_frame=None):
        super().__init__()
        self.plant, self.frame = plant, frame
        self.reference_frame = reference_frame or plant.world_frame()
        self.plant_context = plant.CreateDefaultContext()
        self.state_port = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, output: output.set_value(self.pose(self.state_port.Eval(context))),
            prerequisites_of_calc={self.state_port.ticket()})

    def pose(self, x: np.ndarray) -> RigidTransform:
        self.plant.SetPositionsAndVelocities(self.plant_context, x)
        return self.frame.CalcPose(self.plant_context, self.reference_frame)


class CameraMotion(LeafSystem):
    """The camera's mean body twist over the last ``period`` from the plant's measured state:
    the twist ``[v; w]`` (textbook order, camera frame) whose exact motion carries the camera
    from its pose at the last sample to its pose now (what a depth estimator needs of the
    motion between two frames).

    .. pydrake_system::

        name: CameraMotion
        input_ports:
        - state
        output_ports:
        - camera_twist

    ``frame`` is the camera frame the controller believes in (its hand-eye calibration); the
    pose at the last sample is kept in discrete state, updated every ``period``.
    """

    def __init__(self, plant, frame, period: float, reference_frame=None):
        super().__init__()
        self._pose = CameraPose(plant, frame, reference_frame)
        self.period = float(period)
        X0 = self._pose.pose(plant.GetPositionsAndVelocities(plant.CreateDefaultContext()))
        self.state_port = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self._last = self.DeclareDiscreteState(transform_numbers(X0))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        self.DeclareVectorOutputPort("camera_twist", 6, self._calc_twist,
                                     prerequisites_of_calc={self.state_port.ticket(),
                                                            self.xd_ticket()})

    def _calc_twist(self, context, output):
        last = context.get_discrete_state(self._last).value()
        X_WC0 = RigidTransform(RotationMatrix(last[3:].reshape(3, 3)), last[:3])
        X_C0C1 = X_WC0.InvertAndCompose(self._pose.pose(self.state_port.Eval(context)))
        output.SetFromVector(log_body_twist(X_C0C1.rotation().matrix(),
                                            X_C0C1.translation(), self.period))

    def _sample(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._last).SetFromVector(
            transform_numbers(self._pose.pose(self.state_port.Eval(context))))


def transform_numbers(X: RigidTransform) -> np.ndarray:
    """X as 12 numbers: the translation, then the rotation matrix row by row."""
    return np.concatenate([X.translation(), X.rotation().matrix().reshape(-1)])
