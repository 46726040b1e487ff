"""The station's arm driver: what a real driver does with the position commands it receives,
so that the simulator refuses what the arm would. drake-iiwa-driver aborts on a command that
arrives within 0.25 s of its first status and clamps positions to the joint limits less 1°;
drake-franka-driver drops a command stamped more than ``--expire_sec`` (0.1 s) from its
host's wall clock. Before the first command, and whenever commands stop arriving, the driver
holds the last position it was given (at first, the measured one)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from drake import lcmt_iiwa_command, lcmt_panda_command
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

IIWA_START_GUARD_S = 0.25  # drake-iiwa-driver: no command this soon after its first status
IIWA_LIMIT_MARGIN = math.radians(1.0)  # it clamps commands to its joint limits less this
PANDA_EXPIRE_S = 0.1  # drake-franka-driver's --expire_sec default
COMMAND_TYPES = {"iiwa": lcmt_iiwa_command, "panda": lcmt_panda_command}


@dataclass
class DriverReport:
    """What the driver did with the commands: how many it ``accepted``, how many it dropped as
    ``expired`` (Panda: stamped too far from the wall clock) and the largest gap between a
    command's stamp and the wall clock (``max_stamp_offset_s``), and why it ``aborted``
    (None: it did not)."""

    accepted: int = 0
    expired: int = 0
    max_stamp_offset_s: float = 0.0
    aborted: str | None = None


class SimulatedArmDriver(LeafSystem):
    """The commands of one protocol (``iiwa`` or ``panda``) as the real driver takes them,
    checked every ``period`` s.

    .. pydrake_system::

        name: SimulatedArmDriver
        input_ports:
        - command
        - position_measured
        output_ports:
        - position_commanded
        - command_utime
        - command_received

    ``command``: the last ``lcmt_<protocol>_command`` (python message, from a subscriber);
    ``position_measured`` (n): the arm's joints, latched at the first update as the position
    held until a command is accepted. ``position_commanded`` (n): the last accepted command
    (iiwa: clamped to ``limits`` (lower, upper) less 1°), held; ``command_utime`` (1): the
    stamp (µs) of the last command judged, accepted or not; ``command_received`` (1): 1 once
    one has been accepted. ``report``:
    a `DriverReport`. ``start_guard_s``: the iiwa driver's (0 disables it, as in tests of the
    transport alone).
    """

    def __init__(self, protocol: str, num_joints: int, period: float, limits=None,
                 start_guard_s: float = IIWA_START_GUARD_S,
                 expire_s: float = PANDA_EXPIRE_S):
        super().__init__()
        self.protocol, self.n, self.period = protocol, num_joints, period
        self.start_guard_s = start_guard_s if protocol == "iiwa" else 0.0
        self.expire_s = expire_s
        self.bounds = None
        if limits is not None and protocol == "iiwa":
            lower, upper = (np.asarray(bound, dtype=float) for bound in limits)
            self.bounds = (lower + IIWA_LIMIT_MARGIN, upper - IIWA_LIMIT_MARGIN)
        self.report = DriverReport()
        self.command_port = self.DeclareAbstractInputPort(
            "command", AbstractValue.Make(COMMAND_TYPES[protocol]()))
        self.measured_port = self.DeclareVectorInputPort("position_measured", num_joints)
        # [commanded (n), the last judged message's utime, one accepted (0/1), latched (0/1),
        #  one judged (0/1)]
        self.state_index = self.DeclareDiscreteState(num_joints + 4)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("position_commanded", num_joints, self._commanded,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("command_utime", 1, lambda context, out: out.SetAtIndex(
            0, self._state(context)[num_joints]), prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("command_received", 1, lambda context, out: out.SetAtIndex(
            0, self._state(context)[num_joints + 1]), prerequisites_of_calc={self.xd_ticket()})

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self.state_index).value()

    def _commanded(self, context, out: BasicVector) -> None:
        x = self._state(context)
        out.SetFromVector(x[:self.n] if x[self.n + 2] > 0.5
                          else self.measured_port.Eval(context))

    def positions(self, message) -> np.ndarray:
        """The command's joint positions (empty: the default message, none received)."""
        count = message.num_joints if self.protocol == "iiwa" else message.num_joint_position
        return np.asarray(message.joint_position, dtype=float)[:count]

    def _update(self, context, discrete_state) -> None:
        x = self._state(context).copy()
        if x[self.n + 2] < 0.5:  # the first update: hold where the arm is
            x[:self.n], x[self.n + 2] = self.measured_port.Eval(context), 1.0
        message = self.command_port.Eval(context)
        q = self.positions(message)
        new = q.size > 0 and (x[self.n + 3] < 0.5 or message.utime != x[self.n])
        if new:  # each message is judged once
            x[self.n], x[self.n + 3] = message.utime, 1.0
        if new and self.report.aborted is None and self._accepts(context, message, q):
            if self.bounds is not None:
                q = np.clip(q, *self.bounds)
            x[:self.n], x[self.n + 1] = q, 1.0
            self.report.accepted += 1
        discrete_state.set_value(self.state_index, x)

    def _accepts(self, context, message, q: np.ndarray) -> bool:
        if q.size != self.n:
            self.report.aborted = f"a command for {q.size} joints (the arm has {self.n})"
            return False
        t = context.get_time()
        if t < self.start_guard_s:
            self.report.aborted = (f"a command {t:.3f} s after the first status (the iiwa "
                                   f"driver needs {self.start_guard_s:g} s)")
            return False
        if self.protocol == "panda":
            offset = abs(time.time() - message.utime * 1e-6)
            self.report.max_stamp_offset_s = max(self.report.max_stamp_offset_s, offset)
            if offset > self.expire_s:
                self.report.expired += 1
                return False
        return True
