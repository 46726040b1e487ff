"""Estimated depth in a Drake system: the state and ports a camera's measurement system adds to
estimate each point's depth from the motion of its features and of the camera
(``ibvs.depth_estimation``), and `SampledMeasurement`, the synthetic camera's measurement with
a depth estimated or held constant (what the rendered camera's extractor does for its image).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from cameras.held_state import HeldState
from ibvs.depth_estimation import DEPTH_STATUSES, DepthEstimation


class EstimatedDepths:
    """Declares on ``system`` the ``camera_twist`` input (6: the camera's body twist
    ``[v; w]`` over the last period, held), the estimator's discrete state and the
    ``depth_status`` output (one index into ``ibvs.depth_estimation.DEPTH_STATUSES``, the
    last frame's); ``update`` is called from the system's periodic update with the frame's
    features."""

    def __init__(self, system: LeafSystem, estimation: DepthEstimation):
        self.estimation = estimation
        self.twist = system.DeclareVectorInputPort("camera_twist", 6)
        self.state = system.DeclareDiscreteState(estimation.initial_state())
        self.status = system.DeclareDiscreteState([float(DEPTH_STATUSES.index("holding"))])
        system.DeclareStateOutputPort("depth_status", self.status)

    def update(self, context, discrete_state, s: np.ndarray, visible: np.ndarray
               ) -> np.ndarray:
        """Updates the estimate with a frame; returns every point's estimated depth."""
        state, status = self.estimation.update(
            context.get_discrete_state(self.state).value(), s, visible,
            self.twist.Eval(context))
        discrete_state.get_mutable_vector(self.state).SetFromVector(state)
        discrete_state.get_mutable_vector(self.status).SetFromVector(
            [float(DEPTH_STATUSES.index(status))])
        return self.estimation.depths(state)


class SampledMeasurement(LeafSystem):
    """Samples the synthetic camera's features every ``period`` seconds and holds them with
    depths estimated from the motion (``estimation`` given) or a constant one.

    .. pydrake_system::

        name: SampledMeasurement
        input_ports:
        - features
        - visible
        - camera_twist (estimated depth only)
        output_ports:
        - features
        - depths
        - visible
        - depth_status (estimated depth only)

    The outputs are those of the camera at the last sample (discrete state), so a controller
    reading them needs no sampler of its own, as with the rendered camera's extractor.
    """

    def __init__(self, num_points: int, period: float, constant_depth: float,
                 estimation: DepthEstimation | None = None):
        super().__init__()
        n = num_points
        self._features = self.DeclareVectorInputPort("features", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self._held = HeldState(self, {"features": np.zeros(2 * n),
                                      "depths": np.full(n, constant_depth),
                                      "visible": np.zeros(n)})
        self._estimated = None if estimation is None else EstimatedDepths(self, estimation)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        s, visible = self._features.Eval(context), self._visible.Eval(context)
        values = {"features": s, "visible": visible}
        if self._estimated is not None:
            values["depths"] = self._estimated.update(context, discrete_state, s, visible)
        self._held.set(discrete_state, values)
