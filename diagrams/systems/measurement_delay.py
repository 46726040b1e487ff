"""A camera's latency: the measurement reaches the controller whole frames after the image was
taken."""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, DiscreteTimeDelay, Multiplexer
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
    sampling adds the one frame. Until then it reads zeros, so nothing is seen.
    """

    def __init__(self, num_points: int, period: float, frames: int):
        super().__init__()
        if frames < 1:
            raise FieldError("camera.latency", f"must be at least one frame (got {frames})")
        sizes = [num_points * size for size in MEASUREMENT_SIZES.values()]
        builder = DiagramBuilder()
        stack = builder.AddNamedSystem("stack", Multiplexer(sizes))
        delay = builder.AddNamedSystem("delay", DiscreteTimeDelay(period, frames - 1,
                                                                  sum(sizes)))
        split = builder.AddNamedSystem("split", Demultiplexer(sizes))
        builder.Connect(stack.get_output_port(), delay.get_input_port())
        builder.Connect(delay.get_output_port(), split.get_input_port())
        for i, name in enumerate(MEASUREMENT_SIZES):
            builder.ExportInput(stack.get_input_port(i), name)
            builder.ExportOutput(split.get_output_port(i), name)
        builder.BuildInto(self)
