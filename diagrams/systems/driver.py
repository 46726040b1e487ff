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


class RuckigSmoothing(LeafSystem):
    """Ruckig's jerk-limited motion (its community version, velocity interface; its
    intermediate waypoints, which that version computes on a cloud service, are never used):
    every ``period`` s, from the stage's own [q; qdot; qddot] (at rest at ``q0``) towards the
    arm control's velocity plus the gap to its position closed over ``closing_time`` s, within
    ``max_velocity``, ``max_acceleration`` and ``max_jerk`` (nq each), and no faster towards a
    bound of ``bounds`` (lower, upper) than it can stop before it (Ruckig's community version
    keeps no position limits); the first step of Ruckig's trajectory is the command. It ends
    where the arm control's command ends, so that command's halts are its own; a step Ruckig
    refuses keeps the last command.

    .. pydrake_system::

        name: RuckigSmoothing
        input_ports:
        - desired_trajectory
        output_ports:
        - smoothed_trajectory
    """

    def __init__(self, q0: np.ndarray, period: float, max_velocity, max_acceleration,
                 max_jerk, closing_time: float, bounds):
        super().__init__()
        self.n = n = len(q0)
        self.period, self.closing_time = float(period), float(closing_time)
        self.lower, self.upper = (np.asarray(bound, dtype=float) for bound in bounds)
        self.v_max, self.a_max = np.asarray(max_velocity), np.asarray(max_acceleration)
        self.j_max = np.asarray(max_jerk, dtype=float)
        self.command_port = self.DeclareVectorInputPort("desired_trajectory", 3 * n)
        state = self.DeclareDiscreteState(BasicVector(np.concatenate(
            [np.asarray(q0, dtype=float), np.zeros(2 * n)])))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "smoothed_trajectory", 3 * n, lambda context, out: out.SetFromVector(
                context.get_discrete_state(0).value()),
            prerequisites_of_calc={self.discrete_state_ticket(state)})

    def _update(self, context, discrete_state) -> None:
        # Ruckig's objects live for one step: kept, nanobind calls them leaked at exit.
        from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig
        q, qdot, qddot = np.split(context.get_discrete_state(0).value(), 3)
        q_d, qdot_d, _ = np.split(self.command_port.Eval(context), 3)
        given, out = InputParameter(self.n), OutputParameter(self.n)
        given.control_interface = ControlInterface.Velocity
        given.max_velocity, given.max_acceleration = list(self.v_max), list(self.a_max)
        given.max_jerk = list(self.j_max)
        given.current_position, given.current_velocity = list(q), list(qdot)
        given.current_acceleration = list(qddot)
        target = qdot_d + (q_d - q) / self.closing_time
        up, down = (stopping_speed(np.maximum(gap, 0.0), self.a_max, self.j_max)
                    for gap in (self.upper - q, q - self.lower))
        given.target_velocity = list(np.clip(target, -np.minimum(self.v_max, down),
                                             np.minimum(self.v_max, up)))
        given.target_acceleration = [0.0] * self.n
        if Ruckig(self.n, self.period).update(given, out) in (Result.Working,
                                                               Result.Finished):
            discrete_state.set_value(0, np.concatenate(
                [out.new_position, out.new_velocity, out.new_acceleration]))


def stopping_speed(distance: np.ndarray, a: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The speed from which a joint stops within ``distance`` at acceleration ``a`` reached
    at jerk ``j``: v with v^2 / (2 a) + v a / (2 j) = distance."""
    return (-a * a / j + np.sqrt((a * a / j) ** 2 + 8 * a * distance)) / 2


class DriverLimitMonitor(LeafSystem):
    """A real arm's driver checking what it is sent, every 1 / ``rate_hz`` s
    (`ibvs.driver_limits.LimitWatch`): the commanded positions of the arm's joints
    (``positions``: their indices in q) and their torques (``torques``: indices in the
    actuation), against ``limits``, with the largest acceleration and jerk in each
    ``record_period`` (the run's records). It reads them as the other periodic updates at the same
    instant do (the command one cycle old, as a driver receives it), and its state is the
    count of cycles checked; its record (the largest of each quantity, the first violation)
    is the run's, as the run monitor's is.

    .. pydrake_system::

        name: DriverLimitMonitor
        input_ports:
        - commanded_trajectory
        - torque
    """

    def __init__(self, limits: dict, rate_hz: float, nq: int, nu: int, positions, torques,
                 record_period: float = 0.0):
        super().__init__()
        self.positions, self.torques = np.asarray(positions), np.asarray(torques)
        self.rate_hz = float(rate_hz)
        self.watch = LimitWatch(limits, 1.0 / self.rate_hz, len(self.positions),
                                record_period)
        self.command_port = self.DeclareVectorInputPort("commanded_trajectory", 3 * nq)
        self.torque_port = self.DeclareVectorInputPort("torque", nu)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate_hz, 0.0, self._check)

    def _check(self, context, discrete_state) -> None:
        q = self.command_port.Eval(context)[self.positions]
        self.watch.step(context.get_time(), q, self.torque_port.Eval(context)[self.torques])
        discrete_state.set_value(0, context.get_discrete_state(0).value() + 1)
