"""What a camera's measurement system holds between frames: named vectors of discrete state,
set together in its periodic update, each published as an output port of the same name."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class HeldState:
    """Declares on ``system`` one discrete-state vector per entry of ``published`` (name ->
    initial value), each with a state output port of its name, and one per entry of
    ``private`` with none."""

    def __init__(self, system: LeafSystem, published: dict, private: dict | None = None):
        self._index = {}
        for name, value in {**published, **(private or {})}.items():
            self._index[name] = system.DeclareDiscreteState(np.asarray(value, dtype=float))
            if name in published:
                system.DeclareStateOutputPort(name, self._index[name])

    def value(self, context, name: str) -> np.ndarray:
        """The held vector ``name`` in ``context``."""
        return context.get_discrete_state(self._index[name]).value()

    def set(self, discrete_state, values: dict) -> None:
        """Sets the vectors named in ``values`` in the update's ``discrete_state``."""
        for name, value in values.items():
            discrete_state.get_mutable_vector(self._index[name]).SetFromVector(value)
