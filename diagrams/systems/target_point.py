"""One image point as a task measurement ``(u, v, Z, visible)`` (Example 7.5): picked from an
extractor's outputs, or projected exactly (the synthetic stand-in)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from ibvs.camera import PinholeCamera


class TargetPointMeasurement(LeafSystem):
    """The task measurement of one dot from the extractor's outputs.

    .. pydrake_system::

        name: TargetPointMeasurement
        input_ports:
        - features
        - depths
        - visible
        output_ports:
        - task_measurement

    ``task_measurement`` is ``(u, v, Z, visible)`` of dot ``index``.
    """

    def __init__(self, num_points: int, index: int = 0):
        super().__init__()
        self._index = index
        ports = [self.DeclareVectorInputPort(name, size) for name, size in
                 (("features", 2 * num_points), ("depths", num_points),
                  ("visible", num_points))]
        self.DeclareVectorOutputPort(
            "task_measurement", 4, lambda context, output: output.SetFromVector(
                self.select(*(port.Eval(context) for port in ports))),
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def select(self, features, depths, visible) -> np.ndarray:
        i = self._index
        return np.array([features[2 * i], features[2 * i + 1], depths[i], visible[i]])


class SyntheticTargetPoint(LeafSystem):
    """The exact ``(u, v, Z, visible)`` of a world point seen from a plant frame, sampled every
    ``period`` (the synthetic stand-in for the rendered camera and the extractor).

    .. pydrake_system::

        name: SyntheticTargetPoint
        input_ports:
        - estimated_state
        output_ports:
        - task_measurement

    ``visible`` is 1 when the point is in front of the camera and inside ``camera``'s image.
    """

    def __init__(self, plant, frame, p_WP, camera: PinholeCamera, period: float):
        super().__init__()
        self._plant, self._frame, self._camera = plant, frame, camera
        self._plant_context = plant.CreateDefaultContext()
        self._p_WP = np.asarray(p_WP, dtype=float)
        self._state_port = self.DeclareVectorInputPort("estimated_state",
                                                       plant.num_multibody_states())
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("task_measurement", state)

    def measure(self, x_plant) -> np.ndarray:
        self._plant.SetPositionsAndVelocities(self._plant_context, x_plant)
        X, Y, Z = exact_point_in_camera(self._plant, self._plant_context, self._frame,
                                        self._p_WP)
        if Z <= 0:
            return np.array([0.0, 0.0, Z, 0.0])
        u, v = X / Z, Y / Z
        seen = self._camera.in_image(self._camera.normalized_to_pixel(np.array([[u, v]])))[0]
        return np.array([u, v, Z, float(seen)])

    def _update(self, context, discrete_state):
        discrete_state.set_value(0, self.measure(self._state_port.Eval(context)))


def exact_point_in_camera(plant, plant_context, frame, p_WP) -> np.ndarray:
    """p_CP: the world point P in the camera frame C = ``frame``."""
    return frame.CalcPoseInWorld(plant_context).inverse() @ np.asarray(p_WP, dtype=float)
