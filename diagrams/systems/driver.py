"""Between the arm control and the arm: a smoothing stage of the joint command, and the check
a real driver makes of what it is sent."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ibvs.driver_limits import LimitWatch


class ButterworthSmoothing(LeafSystem):
    """MoveIt Servo's default command filter (its ``LowPassFilter``, a first-order
    Butterworth) on the commanded joint positions, every ``period`` s:
    ``y_k = (x_k + x_{k-1} - (1 - c) y_{k-1}) / (1 + c)``, ``c`` = ``coefficient`` > 1, from
    rest at ``q0``; the velocity and acceleration commanded with it are y's backward
    differences. A weighted mean of the commands (every weight > 0 when c > 1), it never
    leaves the bounds they keep.

    .. pydrake_system::

        name: ButterworthSmoothing
        input_ports:
        - desired_trajectory
        output_ports:
        - smoothed_trajectory

    ``desired_trajectory`` and ``smoothed_trajectory``: [q; qdot; qddot] (3 nq).
    """

    def __init__(self, q0: np.ndarray, period: float, coefficient: float = 1.5):
        super().__init__()
        self.n, self.period, self.c = len(q0), float(period), float(coefficient)
        q0 = np.asarray(q0, dtype=float)
        self.command_port = self.DeclareVectorInputPort("desired_trajectory", 3 * self.n)
        # [x_{k-1}; y_{k-1}; ydot_{k-1}; yddot_{k-1}]
        state = self.DeclareDiscreteState(BasicVector(np.concatenate(
            [q0, q0, np.zeros(2 * self.n)])))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "smoothed_trajectory", 3 * self.n, lambda context, out: out.SetFromVector(
                context.get_discrete_state(0).value()[self.n:]),
            prerequisites_of_calc={self.discrete_state_ticket(state)})

    def _update(self, context, discrete_state) -> None:
        n, c, T = self.n, self.c, self.period
        x = self.command_port.Eval(context)[:n]
        x_last, y_last, ydot_last, _ = np.split(context.get_discrete_state(0).value(), 4)
        y = (x + x_last - (1 - c) * y_last) / (1 + c)
        ydot = (y - y_last) / T
        discrete_state.set_value(0, np.concatenate([x, y, ydot, (ydot - ydot_last) / T]))


class DriverLimitMonitor(LeafSystem):
    """A real arm's driver checking what it is sent, every 1 / ``rate_hz`` s
    (`ibvs.driver_limits.LimitWatch`): the commanded positions of the arm's joints
    (``positions``: their indices in q) and their torques (``torques``: indices in the
    actuation), against ``limits``. It reads them as the other periodic updates at the same
    instant do (the command one cycle old, as a driver receives it), and its state is the
    count of cycles checked; its record (the largest of each quantity, the first violation)
    is the run's, as the run monitor's is.

    .. pydrake_system::

        name: DriverLimitMonitor
        input_ports:
        - commanded_trajectory
        - torque
    """

    def __init__(self, limits: dict, rate_hz: float, nq: int, nu: int, positions, torques):
        super().__init__()
        self.positions, self.torques = np.asarray(positions), np.asarray(torques)
        self.rate_hz = float(rate_hz)
        self.watch = LimitWatch(limits, 1.0 / self.rate_hz, len(self.positions))
        self.command_port = self.DeclareVectorInputPort("commanded_trajectory", 3 * nq)
        self.torque_port = self.DeclareVectorInputPort("torque", nu)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate_hz, 0.0, self._check)

    def _check(self, context, discrete_state) -> None:
        q = self.command_port.Eval(context)[self.positions]
        self.watch.step(context.get_time(), q, self.torque_port.Eval(context)[self.torques])
        discrete_state.set_value(0, context.get_discrete_state(0).value() + 1)
