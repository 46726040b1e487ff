"""A camera's latency: the measurement reaches the controller whole frames after the image was
taken."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantVectorSource, Demultiplexer,
                                        DiscreteTimeDelay, Multiplexer)

from ibvs.validation import FieldError

MEASUREMENT_SIZES = {"features": 2, "depths": 1, "visible": 1}  # per point


class MeasurementDelay(Diagram):
    """Delays a camera's measurement by ``frames`` periods of ``period`` seconds.

    .. pydrake_system::

        name: MeasurementDelay
        input_ports:
        - features
        - depths
        - visible
        output_ports:
        - features
        - depths
        - visible

    A controller that would have read frame k reads frame k - ``frames``, whether its input
    was held by its source (an extractor) or sampled by the controller itself: Drake's
    ``DiscreteTimeDelay`` of ``frames - 1`` steps samples the input at each period, and
    sampling adds the one frame. Until the first frame arrives ``visible`` is -1 (nothing
    measured yet, which is not a point lost): a channel of ones travels with the measurement,
    its delayed value is 0 until then, and ``visible`` comes out as visible + that - 1.
    """

    def __init__(self, num_points: int, period: float, frames: int):
        super().__init__()
        if frames < 1:
            raise FieldError("frames", f"must be at least one (got {frames})")
        n = num_points
        sizes = [n * size for size in MEASUREMENT_SIZES.values()] + [n]  # and "measured"
        builder = DiagramBuilder()
        stack = builder.AddNamedSystem("stack", Multiplexer(sizes))
        delay = builder.AddNamedSystem("delay", DiscreteTimeDelay(period, frames - 1,
                                                                  sum(sizes)))
        split = builder.AddNamedSystem("split", Demultiplexer(sizes))
        builder.Connect(stack.get_output_port(), delay.get_input_port())
        builder.Connect(delay.get_output_port(), split.get_input_port())
        measured = builder.AddNamedSystem("measured", ConstantVectorSource(np.ones(n)))
        builder.Connect(measured.get_output_port(), stack.get_input_port(3))
        minus_one = builder.AddNamedSystem("minus_one", ConstantVectorSource(-np.ones(n)))
        visible = builder.AddNamedSystem("visible", Adder(3, n))
        builder.Connect(split.get_output_port(2), visible.get_input_port(0))
        builder.Connect(split.get_output_port(3), visible.get_input_port(1))
        builder.Connect(minus_one.get_output_port(), visible.get_input_port(2))
        for i, name in enumerate(MEASUREMENT_SIZES):
            builder.ExportInput(stack.get_input_port(i), name)
            builder.ExportOutput(visible.get_output_port() if name == "visible"
                                 else split.get_output_port(i), name)
        builder.BuildInto(self)
