"""Desired trajectories as systems."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from ibvs.validation import FieldError


class SinusoidTrajectory(LeafSystem):
    """``y(t) = offset + amplitude * sin(frequency * t)`` per entry, with its derivatives.

    .. pydrake_system::

        name: SinusoidTrajectory
        output_ports:
        - trajectory

    ``trajectory`` stacks (y, ydot, yddot). A zero amplitude gives a setpoint.
    """

    def __init__(self, offset, amplitude, frequency, size: int, name: str = "desired"):
        super().__init__()
        self.offset, self.amplitude, self.frequency = (
            _vector(f"{name}.{field_name}", value, size)
            for field_name, value in (("offset", offset), ("amplitude", amplitude),
                                      ("frequency", frequency)))
        self.DeclareVectorOutputPort("trajectory", 3 * size, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def evaluate(self, t: float) -> np.ndarray:
        """(y, ydot, yddot) at time ``t``, shape (3, size)."""
        a, w = self.amplitude, self.frequency
        return np.stack([self.offset + a * np.sin(w * t), a * w * np.cos(w * t),
                         -a * w * w * np.sin(w * t)])

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self.evaluate(context.get_time()).ravel())


def _vector(name: str, value, size: int) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.shape != (size,) or not np.all(np.isfinite(value)):
        raise FieldError(f"{name}", f"must be {size} finite numbers (got {value.tolist()})")
    return value
