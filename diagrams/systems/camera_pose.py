"""The pose of a plant frame as a system output."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem


class CameraPose(LeafSystem):
    """X_WC of a plant frame from the plant's state (for the synthetic camera).

    .. pydrake_system::

        name: CameraPose
        input_ports:
        - state
        output_ports:
        - X_WC
    """

    def __init__(self, plant, frame):
        super().__init__()
        self.plant, self.frame = plant, frame
        self.plant_context = plant.CreateDefaultContext()
        self.state_port = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()),
            lambda context, output: output.set_value(self.pose(self.state_port.Eval(context))),
            prerequisites_of_calc={self.state_port.ticket()})

    def pose(self, x: np.ndarray) -> RigidTransform:
        self.plant.SetPositionsAndVelocities(self.plant_context, x)
        return self.frame.CalcPoseInWorld(self.plant_context)
