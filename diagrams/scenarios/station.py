"""The simulated station of ``station: {kind: lcm}`` (``ibvs-sim station``): the world a
controller servos in, behind Drake's LCM as a real arm and camera are. It publishes only what
real hardware publishes (the arm's status in the iiwa or Panda protocol, the camera's images
on ``DRAKE_RGBD_CAMERA_IMAGES_<camera_name>``) and takes position commands through a
`SimulatedArmDriver`, which refuses what the real driver would: the world
(``arm_and_board``), its driver, its joint controller and its publishers.
"""

import time
from typing import Optional

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem
from pydrake.systems.primitives import (AffineSystem, Demultiplexer, DiscreteDerivative,
                                        LogVectorOutput, MatrixGain, Multiplexer,
                                        StateInterpolatorWithDiscreteDerivative)

from diagrams.plants.robots import arm_actuators, arm_positions
from diagrams.scenarios.loop import Loop, Observation, build_diagram
from diagrams.scenarios.eye_in_hand import add_arm_and_board, make_eye_in_hand_joint_controller
from diagrams.scenarios.station_config import lcm_bus
from diagrams.systems.lcm_arm import add_station_arm_lcm
from diagrams.systems.lcm_camera import add_image_publisher
from ibvs.validation import FieldError

def selection(mask: np.ndarray) -> np.ndarray:
    """The matrix that picks the entries of ``mask`` (bool) from a vector."""
    return np.eye(len(mask))[np.flatnonzero(mask)]


class StationLoop(Loop):
    """The station's diagram as a run: it goes on until ``max_time`` or Ctrl-C, or ends
    ``driver_aborted`` when its driver aborts as the real one would."""

    own_statuses = ("driver_aborted",)

    def __init__(self, scenario, diagram, build_time_s, hooks, plant, arm, driver,
                 state_log, record_period):
        super().__init__(scenario, diagram, build_time_s, hooks)
        self.plant, self.arm, self.driver = plant, arm, driver
        self.state_log, self.record_period = state_log, record_period
        self.arm_q = arm_positions(plant, arm)

    def scene_points(self, root_context):
        """The target and the arm's base, for a view of the world."""
        scenario = self.scenario
        return np.vstack([scenario.target_pose.GetDeterministicValue().translation(),
                          scenario.robot.base_pose.GetDeterministicValue().translation()])

    def observe(self, root_context) -> Observation:
        aborted = self.driver.report.aborted is not None
        return Observation(root_context.get_time(), {},
                           status="driver_aborted" if aborted else None)

    def series(self, arrays: dict, root_context) -> dict:
        log = self.state_log.FindLog(root_context)
        n = self.plant.num_positions()
        state = log.data().T
        return {"t": log.sample_times(), "q": state[:, :n][:, self.arm_q],
                "v": state[:, n:][:, self.arm_q]}

    def metrics(self, run, root_context, arrays: dict) -> dict:
        report, station = self.driver.report, self.scenario.station
        status, command, images = station.channels
        return {"station": {"protocol": station.protocol, "lcm_url": station.lcm_url,
                            "status_channel": status, "command_channel": command,
                            "image_channel": images},
                "commands_accepted": report.accepted, "commands_expired": report.expired,
                "max_command_stamp_offset_s": (report.max_stamp_offset_s
                                               if station.protocol == "panda" else None),
                "driver_aborted": report.aborted,
                "q_final": arrays["q"][-1] if len(arrays.get("q", ())) else None}


def build_station(scenario, bus: Optional[DrakeLcm] = None, hooks=()) -> StationLoop:
    """The station of the eye-in-hand ``scenario`` on ``bus`` (None: its
    ``station.lcm_url``): the world, the driver taking the arm's commands over LCM (joint
    positions, as the protocol's driver does; the velocity its joint controller tracks is
    their discrete derivative at the command rate, ``status_period``, and its acceleration
    that one's), the arm's status and the camera's images published."""
    start = time.perf_counter()
    resolved = scenario.resolve()
    station = scenario.station
    if not resolved.rendered:
        raise FieldError("camera.kind", "must be rendered for an LCM station: it sends "
                         "images, as a real camera does (got synthetic)")
    builder = DiagramBuilder()
    arm_and_board, plant, arm, _, camera = add_arm_and_board(builder, resolved)
    interface = builder.AddSystem(LcmInterfaceSystem(bus or lcm_bus(station.lcm_url)))
    arm_q = arm_positions(plant, arm)
    n_all, n_arm = plant.num_positions(), int(arm_q.sum())
    status_channel, command_channel, _ = station.channels
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    arm_lcm = add_station_arm_lcm(builder, interface, station.protocol, n_arm,
                                  status_channel, command_channel, station.status_period,
                                  scenario.plant_time_step, (lower[arm_q], upper[arm_q]))
    pick = selection(arm_q)
    # The arm's commanded joints; the others (a gripper's) held where they start.
    q_held = np.where(arm_q, 0.0, plant.GetDefaultPositions())
    command = builder.AddNamedSystem("command_to_positions", AffineSystem(
        D=pick.T, y0=q_held))
    builder.Connect(arm_lcm.position_commanded, command.get_input_port())
    desired_state = builder.AddNamedSystem("desired_state",
                                           StateInterpolatorWithDiscreteDerivative(
                                               n_all, station.status_period,
                                               suppress_initial_transient=True))
    builder.Connect(command.get_output_port(), desired_state.get_input_port())
    velocity = builder.AddNamedSystem("desired_velocity", Demultiplexer([n_all, n_all]))
    builder.Connect(desired_state.get_output_port(), velocity.get_input_port())
    acceleration = builder.AddNamedSystem("desired_acceleration", DiscreteDerivative(
        n_all, station.status_period, suppress_initial_transient=True))
    builder.Connect(velocity.get_output_port(1), acceleration.get_input_port())
    desired = builder.AddNamedSystem("desired_trajectory", Multiplexer([2 * n_all, n_all]))
    builder.Connect(desired_state.get_output_port(), desired.get_input_port(0))
    builder.Connect(acceleration.get_output_port(), desired.get_input_port(1))
    joint_controller = builder.AddNamedSystem(
        "joint_controller", make_eye_in_hand_joint_controller(scenario, plant))
    state = arm_and_board.GetOutputPort("state")
    builder.Connect(state, joint_controller.get_estimated_state_input_port())
    builder.Connect(desired.get_output_port(), joint_controller.get_desired_input_port())
    builder.Connect(joint_controller.get_torque_output_port(),
                    arm_and_board.GetInputPort("actuation"))
    arm_state = builder.AddNamedSystem("arm_state", MatrixGain(
        np.kron(np.eye(2), pick)))
    builder.Connect(state, arm_state.get_input_port())
    builder.Connect(arm_state.get_output_port(), arm_lcm.state)
    arm_torque = builder.AddNamedSystem("arm_torque", MatrixGain(
        selection(arm_actuators(plant, arm))))
    builder.Connect(joint_controller.get_torque_output_port(), arm_torque.get_input_port())
    builder.Connect(arm_torque.get_output_port(), arm_lcm.torque)
    add_image_publisher(builder, interface, station.camera_name, camera.color_image,
                        camera.period, camera.depth_image)
    state_log = LogVectorOutput(state, builder, resolved.period)
    diagram = build_diagram(builder, f"{scenario.name}-station",
                            arm_and_board.GetOutputPort("query_object"), None, hooks)
    return StationLoop(scenario, diagram, time.perf_counter() - start, hooks, plant, arm,
                       arm_lcm.driver, state_log, resolved.period)


