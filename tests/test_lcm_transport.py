"""The station and the controller over Drake's LCM (``memq://``, in-process), in one diagram:
an arm's status and command round-trip exactly for both protocols and 6 or 7 joints, on the
wire as the real drivers read them; a Panda command carries the wall clock; a color image
round-trips exactly through zlib; a bad protocol is one line naming the field."""

import time

import numpy as np
import pytest
from drake import (lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image, lcmt_image_array,
                   lcmt_panda_command, lcmt_panda_status)
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.systems.sensors import ImageRgba8U

from diagrams.systems.lcm_arm import (DEFAULT_CHANNELS, add_controller_arm_lcm,
                                      add_station_arm_lcm)
from diagrams.systems.lcm_camera import add_image_publisher, add_image_receiver

PERIOD = 0.01
MESSAGES = {"iiwa": (lcmt_iiwa_status, lcmt_iiwa_command),
            "panda": (lcmt_panda_status, lcmt_panda_command)}


class Loop:
    """A station fed a constant state [q; v] and torque, and a controller commanding a
    constant position, in one diagram on one memq:// bus; ``wire[channel]`` collects the
    messages decoded on each of the protocol's channels."""

    def __init__(self, protocol: str, n: int):
        self.q, self.v = 0.1 * np.arange(n) + 0.05, -0.3 * np.arange(n) - 0.2
        self.tau, self.command = np.linspace(-2.0, 3.0, n), np.linspace(1.0, -1.0, n)
        builder = DiagramBuilder()
        bus = DrakeLcm("memq://")
        lcm = builder.AddSystem(LcmInterfaceSystem(bus))
        self.station = add_station_arm_lcm(builder, lcm, protocol, n, status_period=PERIOD,
                                           start_guard_s=0.0)  # both start together
        self.controller = add_controller_arm_lcm(builder, lcm, protocol, n,
                                                 command_period=PERIOD)
        for value, port in ((np.concatenate([self.q, self.v]), self.station.state),
                            (self.tau, self.station.torque),
                            (self.command, self.controller.position)):
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(),
                            port)
        self.wire = {}
        for channel, message_type in zip(DEFAULT_CHANNELS[protocol], MESSAGES[protocol]):
            self.wire[channel] = []
            bus.Subscribe(channel, lambda data, c=channel, t=message_type:
                          self.wire[c].append(t.decode(data)))
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.Initialize()

    def __call__(self, port) -> np.ndarray:
        context = port.get_system().GetMyContextFromRoot(self.simulator.get_context())
        return port.Eval(context)


@pytest.mark.parametrize("n", [6, 7])
@pytest.mark.parametrize("protocol", ["iiwa", "panda"])
def test_status_and_command_round_trip_exactly(protocol, n):
    """Before any message the controller reads zeros and nothing received, the station
    commands its measured q; then each side reads the other's values exactly. A message
    published at t is read from the simulator's next step on: at 3 periods, 2 periods' one."""
    loop = Loop(protocol, n)
    station, controller = loop.station, loop.controller
    np.testing.assert_array_equal(loop(controller.position_measured), np.zeros(n))
    assert loop(controller.status_received)[0] == 0.0
    assert loop(station.command_received)[0] == 0.0
    np.testing.assert_array_equal(loop(station.position_commanded), loop.q)

    loop.simulator.AdvanceTo(3 * PERIOD)
    np.testing.assert_array_equal(loop(controller.position_measured), loop.q)
    np.testing.assert_array_equal(loop(controller.velocity_estimated), loop.v)
    assert loop(controller.status_received)[0] == 1.0
    assert loop(controller.status_utime)[0] == pytest.approx(2 * PERIOD * 1e6)
    loop.simulator.AdvanceTo(3 * PERIOD + 1e-6)
    assert loop(controller.status_utime)[0] == pytest.approx(3 * PERIOD * 1e6)
    np.testing.assert_array_equal(loop(station.position_commanded), loop.command)
    assert loop(station.command_received)[0] == 1.0


@pytest.mark.parametrize("protocol", ["iiwa", "panda"])
def test_the_messages_on_the_wire_are_the_drivers(protocol):
    """On the default channels: the status's measured q, v, torque and the command echoed;
    the command's positions only (a Panda one in position mode, as drake-franka-driver run
    with --control_mode=position requires)."""
    n = 7
    loop = Loop(protocol, n)
    loop.simulator.AdvanceTo(3 * PERIOD)
    status_channel, command_channel = DEFAULT_CHANNELS[protocol]
    status, command = loop.wire[status_channel][-1], loop.wire[command_channel][-1]
    assert len(loop.wire[status_channel]) == len(loop.wire[command_channel]) == 3
    assert status.num_joints == n
    if protocol == "iiwa":
        q, v, commanded = (status.joint_position_measured, status.joint_velocity_estimated,
                           status.joint_position_commanded)
        assert (command.num_joints, command.num_torques) == (n, 0)
    else:
        q, v, commanded = (status.joint_position, status.joint_velocity,
                           status.joint_position_desired)
        assert command.control_mode_expected == lcmt_panda_status.CONTROL_MODE_POSITION
        assert (command.num_joint_position, command.num_joint_velocity,
                command.num_joint_torque) == (n, 0, 0)
    np.testing.assert_array_equal(q, loop.q)
    np.testing.assert_array_equal(v, loop.v)
    np.testing.assert_array_equal(status.joint_torque_measured if protocol == "iiwa"
                                  else status.joint_torque, loop.tau)
    np.testing.assert_array_equal(commanded, loop.command)
    np.testing.assert_array_equal(command.joint_position, loop.command)


def test_panda_commands_carry_the_wall_clock():
    """Each Panda command is stamped with the host's clock when computed (microseconds
    since the epoch): the one published after a 0.2 s pause is 0.2 s later than the first,
    though 2 simulated periods apart; an iiwa command carries the simulated time. (The
    station's driver judges each period the command that arrived before it.)"""
    panda = Loop("panda", 7)
    panda.simulator.AdvanceTo(PERIOD + 1e-6)
    first = panda(panda.station.command_utime)[0]
    assert abs(first / 1e6 - time.time()) < 1.0
    time.sleep(0.2)
    panda.simulator.AdvanceTo(3 * PERIOD + 1e-6)
    assert panda(panda.station.command_utime)[0] - first >= 0.2e6
    assert abs(panda.wire["PANDA_COMMAND"][-1].utime / 1e6 - time.time()) < 1.0

    iiwa = Loop("iiwa", 7)
    iiwa.simulator.AdvanceTo(2 * PERIOD + 1e-6)
    assert iiwa(iiwa.station.command_utime)[0] == pytest.approx(PERIOD * 1e6)


def test_gradient_image_round_trips_exactly():
    """A 64x48 RGBA gradient with a red dot, published zlib-compressed on
    DRAKE_RGBD_CAMERA_IMAGES_wrist at 20 Hz, is received equal to the original, stamped with
    its publication time."""
    u, v = np.meshgrid(np.arange(64), np.arange(48))
    pixels = np.stack([4 * u, 5 * v, (u + v) % 256, np.full_like(u, 255)],
                      axis=-1).astype(np.uint8)
    pixels[20:23, 30:33] = [255, 0, 0, 255]
    image = ImageRgba8U(64, 48)
    image.mutable_data[:] = pixels

    builder = DiagramBuilder()
    bus = DrakeLcm("memq://")
    lcm = builder.AddSystem(LcmInterfaceSystem(bus))
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(image)))
    add_image_publisher(builder, lcm, "wrist", source.get_output_port(), period=0.05)
    receiver = add_image_receiver(builder, lcm, "wrist")
    wire = []
    bus.Subscribe("DRAKE_RGBD_CAMERA_IMAGES_wrist",
                  lambda data: wire.append(lcmt_image_array.decode(data)))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_context()

    def value(port):
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    simulator.Initialize()
    assert value(receiver.color_image).width() == 0
    assert value(receiver.received)[0] == 0.0
    simulator.AdvanceTo(0.07)
    received = value(receiver.color_image)
    assert (received.width(), received.height()) == (64, 48)
    np.testing.assert_array_equal(received.data, pixels)
    assert value(receiver.received)[0] == 1.0
    assert value(receiver.utime)[0] == 0.05e6
    assert len(wire) == 2
    (sent,) = wire[-1].images
    assert sent.compression_method == lcmt_image.COMPRESSION_METHOD_ZLIB
    assert sent.pixel_format == lcmt_image.PIXEL_FORMAT_RGBA
    assert len(sent.data) < pixels.size


@pytest.mark.parametrize("add", [add_station_arm_lcm, add_controller_arm_lcm])
def test_bad_protocol_names_the_field(add):
    """One line, the field and the choices: the scenario's ``station.protocol``."""
    with pytest.raises(ValueError,
                       match=r"^station\.protocol: must be one of iiwa, panda \(got 'ur5'\)$"):
        add(DiagramBuilder(), DrakeLcm("memq://"), "ur5", 6)


# --- The station's driver: what a real one does with the commands it receives ---

def driver_loop(protocol: str, commands, limits=None):
    """A `SimulatedArmDriver` of 2 joints measured at (0.1, -0.2), fed ``commands(t) ->
    message`` (a python message, or None for none yet) by a source; returns (driver,
    position_commanded at t)."""
    from diagrams.systems.simulated_driver import COMMAND_TYPES, SimulatedArmDriver

    class Commands(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort(
                "command", lambda: AbstractValue.Make(COMMAND_TYPES[protocol]()), self._calc,
                prerequisites_of_calc={self.time_ticket()})

        def _calc(self, context, out):
            message = commands(context.get_time())
            out.set_value(COMMAND_TYPES[protocol]() if message is None else message)

    builder = DiagramBuilder()
    source = builder.AddSystem(Commands())
    driver = builder.AddSystem(SimulatedArmDriver(protocol, 2, 0.01, limits))
    builder.Connect(source.get_output_port(), driver.GetInputPort("command"))
    measured = builder.AddSystem(ConstantVectorSource([0.1, -0.2]))
    builder.Connect(measured.get_output_port(), driver.GetInputPort("position_measured"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()

    def commanded(t):
        simulator.AdvanceTo(t)
        port = driver.GetOutputPort("position_commanded")
        return port.Eval(driver.GetMyContextFromRoot(simulator.get_context()))

    return driver, commanded


def iiwa_command(t: float, q):
    message = lcmt_iiwa_command()
    message.utime, message.num_joints, message.joint_position = int(t * 1e6), len(q), list(q)
    return message


def panda_command(utime: int, q):
    message = lcmt_panda_command()
    message.utime, message.num_joint_position, message.joint_position = utime, len(q), list(q)
    return message


def test_the_iiwa_driver_aborts_on_a_command_before_its_start_guard():
    """drake-iiwa-driver: no command within 0.25 s of its first status (the station's start);
    it aborts and holds where the arm was."""
    driver, commanded = driver_loop("iiwa", lambda t: iiwa_command(t, [0.5, 0.5]))
    np.testing.assert_array_equal(commanded(0.5), [0.1, -0.2])
    assert driver.report.accepted == 0
    assert driver.report.aborted.startswith("a command 0.000 s after the first status")


def test_the_iiwa_driver_clamps_to_its_limits_less_one_degree():
    later = lambda t: iiwa_command(t, [2.0, -0.3]) if t > 0.3 else None
    driver, commanded = driver_loop("iiwa", later, limits=([-1.0, -1.0], [1.0, 1.0]))
    np.testing.assert_array_equal(commanded(0.2), [0.1, -0.2])  # held before any command
    np.testing.assert_allclose(commanded(0.5), [1.0 - np.radians(1.0), -0.3])
    assert driver.report.aborted is None and driver.report.accepted > 10


def test_the_panda_driver_drops_a_command_stamped_with_simulated_time():
    """drake-franka-driver drops a command more than 0.1 s from its wall clock: one stamped
    with the simulated time (as Drake's PandaCommandSender stamps) never moves the arm; one
    stamped with the wall clock does."""
    driver, commanded = driver_loop("panda", lambda t: panda_command(int(t * 1e6), [0.4, 0.4]))
    np.testing.assert_array_equal(commanded(0.2), [0.1, -0.2])
    assert driver.report.accepted == 0 and driver.report.expired >= 19
    assert driver.report.max_stamp_offset_s > 1e8  # decades: the epoch against t ~ 0
    driver, commanded = driver_loop("panda", lambda t: panda_command(
        time.time_ns() // 1000, [0.4, 0.4]))
    np.testing.assert_array_equal(commanded(0.2), [0.4, 0.4])
    assert driver.report.expired == 0 and driver.report.max_stamp_offset_s < 0.1
