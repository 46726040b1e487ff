"""An N-joint arm over Drake's LCM messages, as its real drivers speak them: the station's
side (the simulated arm publishing its status, taking commands) and the controller's side
(what runs beside a real arm), for the ``iiwa`` protocol (``lcmt_iiwa_status`` /
``lcmt_iiwa_command``, drake-iiwa-driver) and the ``panda`` one (``lcmt_panda_status`` /
``lcmt_panda_command`` in position mode, drake-franka-driver run with
``--control_mode=position``).

A message published at t reaches the subscribers of the same diagram at the simulator's next
step after t (the ``LcmInterfaceSystem`` polls the bus as each step begins); across
processes, whenever the receiver next polls."""

from __future__ import annotations

import time
from typing import Callable, NamedTuple

from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.manipulation import (IiwaCommandSender, IiwaControlMode, IiwaStatusReceiver,
                                  IiwaStatusSender, PandaStatusReceiver, PandaStatusSender)
from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Demultiplexer, PassThrough

from diagrams.systems.simulated_driver import (COMMAND_TYPES, IIWA_START_GUARD_S,
                                               SimulatedArmDriver)
from ibvs.validation import require_choice

PROTOCOLS = ("iiwa", "panda")
DEFAULT_CHANNELS = {"iiwa": ("IIWA_STATUS", "IIWA_COMMAND"),  # (status, command)
                    "panda": ("PANDA_STATUS", "PANDA_COMMAND")}


class MessageStamp(LeafSystem):
    """The stamp of the message an ``LcmSubscriberSystem`` (python serializer) holds.

    .. pydrake_system::

        name: MessageStamp
        input_ports:
        - message
        output_ports:
        - utime
        - received

    ``utime`` (1): the message's ``utime(message)``, in microseconds, as its sender stamped
    it (0 before any message). ``received`` (1): 1 once a message has arrived, else 0 (the
    subscriber holds a default message until then, whose ``size(message)`` is 0).
    """

    def __init__(self, message_type, utime: Callable = lambda message: message.utime,
                 size: Callable = lambda message: message.num_joints):
        super().__init__()
        self.utime, self.size = utime, size
        self.message_port = self.DeclareAbstractInputPort(
            "message", AbstractValue.Make(message_type()))
        self.DeclareVectorOutputPort("utime", 1, lambda context, out: out.SetAtIndex(
            0, float(self.utime(self.message_port.Eval(context)))))
        self.DeclareVectorOutputPort("received", 1, lambda context, out: out.SetAtIndex(
            0, float(self.size(self.message_port.Eval(context)) > 0)))


class PandaPositionCommandSender(LeafSystem):
    """``lcmt_panda_command`` messages in position mode stamped with the host's wall clock
    (microseconds since the epoch) when they are computed: drake-franka-driver drops a
    command more than its ``--expire_sec`` (0.1 s by default) from its own clock, so the
    simulated time Drake's ``PandaCommandSender`` stamps would never do.

    .. pydrake_system::

        name: PandaPositionCommandSender
        input_ports:
        - position
        output_ports:
        - lcmt_panda_command

    ``position`` (n): the commanded joint positions. The output is the python message (to a
    publisher with the python serializer).
    """

    def __init__(self, num_joints: int):
        super().__init__()
        self.position_port = self.DeclareVectorInputPort("position", num_joints)
        self.DeclareAbstractOutputPort(
            "lcmt_panda_command", lambda: AbstractValue.Make(lcmt_panda_command()), self._calc,
            prerequisites_of_calc={self.time_ticket(), self.position_port.ticket()})

    def _calc(self, context, out) -> None:
        q = self.position_port.Eval(context)
        message = lcmt_panda_command()
        message.utime = time.time_ns() // 1000
        message.num_joint_position, message.joint_position = len(q), list(q)
        message.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION
        out.set_value(message)


class StationArmLcm(NamedTuple):
    """The station's side. ``state`` (2n): the arm's measured [q; v]; ``torque`` (n): its
    measured joint torques (sent as both commanded and measured torque).
    ``position_commanded``, ``command_utime``, ``command_received``: the `SimulatedArmDriver`'s
    outputs (the commands as the real driver takes them); ``driver``: that driver (its
    ``report``)."""

    state: InputPort
    torque: InputPort
    position_commanded: OutputPort
    command_utime: OutputPort
    command_received: OutputPort
    driver: SimulatedArmDriver


class ControllerArmLcm(NamedTuple):
    """The controller's side. ``position`` (n): the command, published every period.
    ``position_measured``, ``velocity_estimated`` (n each): the last status's, zero until one
    arrives; ``status_utime`` (1), ``status_received`` (1): that status's `MessageStamp`
    (a real driver stamps its wall clock; our station, its simulated time)."""

    position: InputPort
    position_measured: OutputPort
    velocity_estimated: OutputPort
    status_utime: OutputPort
    status_received: OutputPort


def add_station_arm_lcm(builder: DiagramBuilder, lcm, protocol: str, num_joints: int,
                        status_channel: str | None = None, command_channel: str | None = None,
                        status_period: float = 0.005, driver_period: float | None = None,
                        limits=None, start_guard_s: float = IIWA_START_GUARD_S
                        ) -> StationArmLcm:
    """Adds to ``builder`` the station's side of an arm of ``num_joints`` joints speaking
    ``protocol`` on ``lcm`` (a ``DrakeLcm`` or an ``LcmInterfaceSystem``): its status
    published every ``status_period`` s on ``status_channel``, its commands received on
    ``command_channel`` (the protocol's `DEFAULT_CHANNELS` when None) by a
    `SimulatedArmDriver` checking them every ``driver_period`` s (None: ``status_period``),
    with the joint ``limits`` and ``start_guard_s``. The status's utime is the simulated
    time."""
    require_choice("station.protocol", protocol, PROTOCOLS)
    n = num_joints
    status_channel = status_channel or DEFAULT_CHANNELS[protocol][0]
    command_channel = command_channel or DEFAULT_CHANNELS[protocol][1]
    if protocol == "iiwa":
        sender = builder.AddSystem(IiwaStatusSender(n))
        status_type, velocity_input = lcmt_iiwa_status, "velocity_estimated"
    else:
        sender = builder.AddSystem(PandaStatusSender(n))
        status_type, velocity_input = lcmt_panda_status, "velocity_measured"
    subscriber = builder.AddSystem(LcmSubscriberSystem.Make(
        command_channel, COMMAND_TYPES[protocol], lcm))
    driver = builder.AddNamedSystem("arm_driver", SimulatedArmDriver(
        protocol, n, driver_period or status_period, limits, start_guard_s))
    builder.Connect(subscriber.get_output_port(), driver.GetInputPort("command"))
    state = builder.AddSystem(Demultiplexer([n, n]))
    torque = builder.AddSystem(PassThrough(n))
    builder.Connect(state.get_output_port(0), driver.GetInputPort("position_measured"))
    builder.Connect(state.get_output_port(0), sender.GetInputPort("position_measured"))
    builder.Connect(state.get_output_port(1), sender.GetInputPort(velocity_input))
    builder.Connect(driver.GetOutputPort("position_commanded"),
                    sender.GetInputPort("position_commanded"))
    builder.Connect(torque.get_output_port(), sender.GetInputPort("torque_commanded"))
    builder.Connect(torque.get_output_port(), sender.GetInputPort("torque_measured"))
    publisher = builder.AddSystem(LcmPublisherSystem.Make(
        status_channel, status_type, lcm, publish_period=status_period,
        use_cpp_serializer=True))
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    return StationArmLcm(state.get_input_port(), torque.get_input_port(),
                         *(driver.GetOutputPort(name) for name in (
                             "position_commanded", "command_utime", "command_received")),
                         driver)


def add_controller_arm_lcm(builder: DiagramBuilder, lcm, protocol: str, num_joints: int,
                           status_channel: str | None = None,
                           command_channel: str | None = None,
                           command_period: float = 0.005) -> ControllerArmLcm:
    """Adds to ``builder`` the controller's side of an arm of ``num_joints`` joints speaking
    ``protocol`` on ``lcm`` (a ``DrakeLcm`` or an ``LcmInterfaceSystem``): the status
    received on ``status_channel``, the position command published every ``command_period``
    s on ``command_channel`` (the protocol's `DEFAULT_CHANNELS` when None). An iiwa command's
    utime is the simulated time, a Panda one's the wall clock (`PandaPositionCommandSender`).
    drake-iiwa-driver aborts on a command within 0.25 s of its first status: holding the
    command back until then is the caller's."""
    require_choice("station.protocol", protocol, PROTOCOLS)
    n = num_joints
    status_channel = status_channel or DEFAULT_CHANNELS[protocol][0]
    command_channel = command_channel or DEFAULT_CHANNELS[protocol][1]
    if protocol == "iiwa":
        status_type, command_type, velocity_output = (
            lcmt_iiwa_status, lcmt_iiwa_command, "velocity_estimated")
        receiver = builder.AddSystem(IiwaStatusReceiver(n))
        sender = builder.AddSystem(IiwaCommandSender(n, IiwaControlMode.kPositionOnly))
        cpp_command = True
    else:
        status_type, command_type, velocity_output = (
            lcmt_panda_status, lcmt_panda_command, "velocity_measured")
        receiver = builder.AddSystem(PandaStatusReceiver(n))
        sender = builder.AddSystem(PandaPositionCommandSender(n))
        cpp_command = False
    subscriber = builder.AddSystem(LcmSubscriberSystem.Make(
        status_channel, status_type, lcm, use_cpp_serializer=True))
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    stamp_subscriber = LcmSubscriberSystem.Make(status_channel, status_type, lcm)
    stamp_subscriber.set_name(f"{status_channel}_stamp_subscriber")
    builder.AddSystem(stamp_subscriber)
    stamp = builder.AddSystem(MessageStamp(status_type))
    builder.Connect(stamp_subscriber.get_output_port(), stamp.GetInputPort("message"))

    position = builder.AddSystem(PassThrough(n))
    builder.Connect(position.get_output_port(), sender.GetInputPort("position"))
    publisher = builder.AddSystem(LcmPublisherSystem.Make(
        command_channel, command_type, lcm, publish_period=command_period,
        use_cpp_serializer=cpp_command))
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    return ControllerArmLcm(position.get_input_port(),
                            receiver.GetOutputPort("position_measured"),
                            receiver.GetOutputPort(velocity_output),
                            stamp.GetOutputPort("utime"), stamp.GetOutputPort("received"))
