"""The controller of ``station: {kind: lcm}``: what would run beside a real arm. It reads the
arm's status and the camera's images from Drake's LCM and publishes joint position commands;
it holds its own model of the arm (``controller_model``) and nothing of the world: no plant of
the station's, no exact projection, no true pose. Its records are what it measured (features,
joints, the messages' arrivals on its own clock), and its run ends by the same rules as a
simulated one, plus ``station_lost`` when the status or the images stop arriving.

With ``lcm_url: memq://`` the station runs in this process, stepped beside the controller (one
process, the same messages); otherwise the controller runs against the wall clock.
"""

import math
import time
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array, lcmt_panda_status
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem
from pydrake.systems.primitives import AffineSystem, MatrixGain, Multiplexer

from cameras.rendering import RenderedCamera
from diagrams.plants.robots import arm_positions
from diagrams.scenarios.loop import Loop, Observation, add_logs, build_diagram
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.eye_in_hand import (ARM_CONTROL_STATUSES, add_arm_controller,
                                            arm_control_status, believed_model,
                                            build_eye_in_hand, initial_posture)
from diagrams.scenarios.families import FAMILIES
from diagrams.scenarios.ibvs_loop import (MEASUREMENT_PORTS, NOT_ENOUGH_FEATURES, add_extractor,
                                          has_converged, measured_by, run_end, stall_rule,
                                          tracking_metrics)
from diagrams.scenarios.station import build_station, selection
from diagrams.scenarios.station_config import lcm_bus
from diagrams.systems.lcm_arm import add_controller_arm_lcm
from diagrams.systems.lcm_camera import add_image_receiver
from diagrams.systems.simulated_driver import COMMAND_TYPES, IIWA_START_GUARD_S
from ibvs.ibvs_law import MIN_POINTS
from ibvs.validation import FieldError

STATUS_TYPES = {"iiwa": lcmt_iiwa_status, "panda": lcmt_panda_status}
SCENARIO_CHANNEL = "IBVS_SCENARIO"  # a log's first message: the scenario's YAML
END_CHANNEL = "IBVS_RUN_END"  # its last: how the run ended (a status, as text)
# How long after its first status the controller waits to command an iiwa: drake-iiwa-driver
# aborts on a command within IIWA_START_GUARD_S of its first status.
IIWA_START_WAIT_S = IIWA_START_GUARD_S + 0.05


def measured_positions(protocol: str, status) -> np.ndarray:
    return np.asarray(status.joint_position_measured if protocol == "iiwa"
                      else status.joint_position, dtype=float)


class LinkWatch:
    """Every status and image message that reaches the controller, stamped on its clock
    (``clock()``, seconds; set when the run starts): the arrivals, the sender's stamps and
    the last status. ``lost(t)`` names the channel that has gone quiet."""

    def __init__(self, bus, station):
        self.station = station
        self.protocol = station.protocol
        self.status_channel, self.command_channel, self.image_channel = station.channels
        self.clock = lambda: math.nan  # until the run starts: arrivals before it are not timed
        self.start = math.inf
        self.status, self.images = [], []  # (arrival, sender's utime)
        self.malformed = 0
        self.last_status = None
        bus.Subscribe(self.status_channel, self._on_status)
        bus.Subscribe(self.image_channel, self._on_image)

    def _on_status(self, data: bytes) -> None:
        try:  # a handler must not raise (LCM calls it from C)
            message = STATUS_TYPES[self.protocol].decode(data)
        except ValueError:
            self.malformed += 1
            return
        self.last_status = message
        self.status.append((self.clock(), message.utime))

    def _on_image(self, data: bytes) -> None:
        try:
            utime = lcmt_image_array.decode(data).header.utime
        except ValueError:
            self.malformed += 1
            return
        self.images.append((self.clock(), utime))

    def started(self, clock) -> None:
        """The run starts now on ``clock``: from here each arrival is timed."""
        self.clock, self.start = clock, clock()

    def lost(self, t: float) -> str | None:
        """The channel (and its silence) whose last message is older than its timeout."""
        station = self.station
        for channel, arrivals, timeout in (
                (self.status_channel, self.status, station.status_timeout_s),
                (self.image_channel, self.images, station.image_timeout_s)):
            last = arrivals[-1][0] if arrivals and math.isfinite(arrivals[-1][0]) else self.start
            if t - last > timeout:
                return f"no message on {channel} for {t - last:.3f} s (timeout {timeout:g} s)"
        return None

    def metrics(self, end: float, image_period: float) -> dict:
        """Each channel's message count, largest age (the longest wait between arrivals, and
        since the last one at ``end``), and messages dropped (gaps in the sender's stamps)
        and duplicated (a stamp seen again)."""
        out = {"malformed_messages": self.malformed}
        for name, arrivals, period in (("status", self.status, self.station.status_period),
                                       ("image", self.images, image_period)):
            started = [(t, utime) for t, utime in arrivals if math.isfinite(t)]
            times = np.array([self.start] + [t for t, _ in started] + [end])
            stamps = np.array([utime for _, utime in started], dtype=float) * 1e-6
            steps = np.diff(np.unique(stamps))
            out[f"{name}_messages"] = len(started)
            out[f"max_{name}_age_s"] = float(np.max(np.diff(times))) if len(times) > 1 else None
            out[f"{name}s_dropped" if name == "image" else "status_dropped"] = int(
                np.sum(np.maximum(np.round(steps / period) - 1, 0)))
            out[f"{name}s_duplicated" if name == "image" else "status_duplicated"] = int(
                len(stamps) - len(np.unique(stamps)))
        return out


class Pump:
    """What moves the messages while the controller waits: the wall clock (the station is
    elsewhere), or the in-process station's simulator, stepped."""

    def __init__(self, bus, station_loop=None):
        self.bus, self.station_loop = bus, station_loop
        self.simulator = None
        self.tick = 0.01  # s: how long each wait for a message lasts
        if station_loop is not None:
            self.tick = station_loop.scenario.plant_time_step
            self.simulator = Simulator(station_loop.diagram)
            self.simulator.Initialize()
        self.stopped_at = math.inf  # a test's station that dies at this simulated time

    def wait(self, seconds: float) -> None:
        if self.simulator is None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                self.bus.HandleSubscriptions(int(1000 * min(0.05, end - time.monotonic())))
            return
        self.step_station(self.simulator.get_context().get_time() + seconds)

    def step_station(self, t: float) -> None:
        if self.simulator is not None and t <= self.stopped_at \
                and self.station_loop.driver.report.aborted is None:
            self.simulator.AdvanceTo(t)


def wait_for_messages(watch: LinkWatch, pump: Pump, station) -> np.ndarray:
    """The arm's measured joints from a status that arrives from now on, and an image after
    it, each waited for ``start_timeout_s``. None in time: a FieldError naming the channel and
    the URL (the command line exits 2)."""
    for arrivals, channel in ((watch.status, watch.status_channel),
                              (watch.images, watch.image_channel)):
        waited, before = 0.0, len(arrivals)
        while len(arrivals) == before and waited < station.start_timeout_s:
            pump.wait(pump.tick)
            waited += pump.tick
        if len(arrivals) == before:
            raise FieldError("station.lcm_url", f"no message on {channel} at "
                             f"{station.lcm_url} within start_timeout_s "
                             f"({station.start_timeout_s:g} s): start the station (ibvs-sim "
                             "station, or the arm's driver and camera) first")
    return measured_positions(watch.protocol, watch.last_status)


def wait_out_start_guard(watch: LinkWatch, pump: Pump, station) -> None:
    """Waits until the arm's own status stamps are ``IIWA_START_WAIT_S`` past the first one
    heard: the iiwa driver's guard runs on its clock, which falls behind this one when the
    station is slow (a loaded machine), so a wait on this clock alone can still be early. At
    most ``start_timeout_s``; then it goes on (a driver that aborts says why)."""
    first, waited = watch.last_status.utime, 0.0
    while (watch.last_status.utime - first) * 1e-6 < IIWA_START_WAIT_S \
            and waited < station.start_timeout_s:
        pump.wait(pump.tick)
        waited += pump.tick


class LcmControllerLoop(Loop):
    """The controller over LCM as a run; in process, it steps the station beside itself."""

    own_statuses = ("tracked", *ARM_CONTROL_STATUSES, "station_lost")

    def __init__(self, scenario, resolved, diagram, build_time_s, hooks, arm_controller,
                 model, extractor, watch, bus, pump, logs, arm_q):
        super().__init__(scenario, diagram, build_time_s, hooks)
        self.resolved, self.law = resolved, resolved.law
        self.controller, self.resolved_rate = (arm_controller.controller,
                                               arm_controller.resolved_rate)
        self.model, self.extractor, self.watch, self.bus, self.pump = (
            model, extractor, watch, bus, pump)
        self.logs, self.arm_q = logs, arm_q
        self.record_period = resolved.period
        self.lagged = True  # the extractor holds each frame's results one sample
        self.lost_grace_time = scenario.lost_grace_time
        self.tracking = scenario.target_motion is not None  # the station's world moves it
        self.stall_rule = stall_rule(scenario)
        self.step = scenario.plant_time_step
        self.limited_since = None
        self.lost_why = None
        self.lcm_log = []  # the writer of station.log_file, while it is written
        self._ports = [self.controller.GetOutputPort(name) for name in
                       ("camera_twist", "error_norms", "step_status", "converged")]

    def initialize(self, root_context) -> None:
        station, period = self.pump.simulator, self.record_period
        # The station's lead on this clock: whole camera frames, so that each frame the
        # controller samples is the one rendered at that instant, as in one diagram.
        lead = station.get_context().get_time() if station else 0.0
        self.offset = math.floor(lead / period + 1e-9) * period
        self.watch.started(root_context.get_time)
        self._context = self.controller.GetMyContextFromRoot(root_context)

    def advance_to(self, simulator, t: float):
        if self.pump.simulator is None:  # beside a real arm: its clock is the wall's
            simulator.set_target_realtime_rate(1.0)
            return simulator.AdvanceTo(t)
        status = None
        while simulator.get_context().get_time() < t - 1e-12:
            now = min(simulator.get_context().get_time() + self.step, t)
            self.pump.step_station(now + self.offset)
            status = simulator.AdvanceTo(now)
            if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                break
        return status

    def observe(self, root_context) -> Observation:
        twist, (error_norm, _), (status,), (converged,) = (
            port.Eval(self._context) for port in self._ports)
        t = root_context.get_time()
        own = arm_control_status(self, root_context)
        self.lost_why = self.watch.lost(t)
        if self.lost_why is not None:
            own = "station_lost"
        return Observation(t - self.record_period, {},
                           diverged=not math.isfinite(twist.sum()),
                           seen=status != NOT_ENOUGH_FEATURES,
                           converged=has_converged(self.scenario, converged),
                           error_norm=error_norm, status=own)

    def final_status(self, status: str, arrays: dict) -> str:
        return run_end(self.scenario, status)

    def stop(self, root_context, status: str) -> None:
        """The arm told to hold where it was last measured (a real driver would hold too,
        once commands stop; this says so at once); the log ended with the run's ``status``
        and closed."""
        if self.watch.last_status is not None:
            self.bus.Publish(self.watch.command_channel, self.hold_command(root_context))
            self.pump.step_station(root_context.get_time() + self.offset + 2 * self.step)
            self.bus.HandleSubscriptions(0)  # the hold command reaches the log too
        if self.lcm_log:
            self.lcm_log[0].Publish(END_CHANNEL, status.encode())
            self.lcm_log.clear()

    def hold_command(self, root_context) -> bytes:
        """The protocol's command of the last measured joints, encoded."""
        q = measured_positions(self.watch.protocol, self.watch.last_status)
        if self.watch.protocol == "iiwa":
            command = lcmt_iiwa_command()
            command.utime = int(root_context.get_time() * 1e6)
            command.num_joints, command.joint_position = len(q), list(q)
        else:
            command = COMMAND_TYPES["panda"]()
            command.utime = time.time_ns() // 1000
            command.num_joint_position, command.joint_position = len(q), list(q)
            command.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION
        return command.encode()

    def series(self, arrays: dict, root_context) -> dict:
        n = self.law.num_points
        logs = {name: logger.FindLog(root_context) for name, logger in self.logs.items()}
        count = max(0, min(len(log.sample_times()) for log in logs.values()) - 1)
        logged = {name: log.data().T[1:1 + count] for name, log in logs.items()}
        outputs = self.controller.layout.split(logged.pop("controller"))
        camera = self.resolved.believed
        features = logged.pop("features")
        status = logged.pop("status")
        nq = int(self.arm_q.sum())
        return {
            "t": logs["controller"].sample_times()[:count], "features": features,
            "depths": logged.pop("depths"), "visible": logged.pop("visible") > 0.5,
            "twist": outputs["camera_twist"], "error_norm": outputs["error_norms"][:, 0],
            "error_px_norm": outputs["error_norms"][:, 1],
            "min_singular_value": outputs["min_singular_value"][:, 0],
            "q": status[:, :nq], "v": status[:, nq:],
            "features_px": camera.normalized_to_pixel(features.reshape(-1, 2)).reshape(-1, n, 2),
            "desired_features": self.law.s_desired,
            "desired_features_px": camera.normalized_to_pixel(self.law.s_desired),
            "camera_K": camera.K, "image_size": np.array([camera.width, camera.height]),
            "bounded_image": np.array(self.scenario.camera.bounded_image)}

    def metrics(self, run, root_context, arrays: dict) -> dict:
        scenario, station = self.scenario, self.scenario.station
        recorded = len(arrays["t"]) > 0
        seen = int(np.count_nonzero(arrays["visible"][-1])) if recorded else 0
        final = {key: float(arrays[key][-1]) if seen >= MIN_POINTS
                 and math.isfinite(arrays[key][-1]) else None
                 for key in ("error_norm", "error_px_norm")}
        period = scenario.controller.period
        status_channel, command_channel, image_channel = station.channels
        sv = arrays["min_singular_value"]
        # What a tracking run measured in its own images; the theory's lag needs the target's
        # motion, which only the station knows.
        tracking = ({**tracking_metrics(arrays, scenario.target_motion.settling_time, run),
                     "tracking_lag_theory_px": None} if self.tracking else {})
        return {
            **tracking,
            "iterations": (int(round(run.end_time / period))
                           if run.status == "converged" else None),
            "final_error_norm": final["error_norm"], "final_error_px": final["error_px_norm"],
            "final_visible_points": seen,
            "min_singular_value": float(np.nanmin(sv)) if np.any(np.isfinite(sv)) else None,
            "q_final": arrays["q"][-1] if recorded else None,
            "controller": {"law": scenario.controller.law,
                           "interaction": scenario.controller.interaction,
                           "period": period, "gain": scenario.controller.gain},
            "camera_kind": scenario.camera.kind,
            "station": {"kind": "lcm", "protocol": station.protocol,
                        "lcm_url": station.lcm_url, "status_channel": status_channel,
                        "command_channel": command_channel, "image_channel": image_channel,
                        "in_process": self.pump.simulator is not None},
            # What an in-process station's driver dropped (a Panda's: stamped too far from
            # the wall clock, as on a loaded machine).
            "commands_expired": (self.pump.station_loop.driver.report.expired
                                 if self.pump.station_loop is not None else None),
            "station_lost": self.lost_why,
            **self.watch.metrics(root_context.get_time(), self.resolved.period),
            **self.extractor.stats(self.extractor.GetMyContextFromRoot(root_context)),
        }


def start_log(bus, scenario) -> list:
    """The LCM log of ``station.log_file`` (Drake's ``file://`` provider): the scenario's YAML
    first, then every message on ``bus`` as it arrives, while the returned list holds the
    writer (empty when there is no log). Clearing the list closes the file."""
    path = scenario.station.log_file
    if not path:
        return []
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = [lcm_bus(f"file://{path}?mode=w")]
    writer[0].Publish(SCENARIO_CHANNEL, scenario_yaml(scenario).encode())
    bus.SubscribeAllChannels(lambda channel, data: writer and writer[0].Publish(channel, data))
    return writer


def check_controllable(resolved) -> None:
    """What a controller without the world's truth cannot run, as FieldErrors."""
    scenario = resolved.scenario
    if not resolved.rendered:
        raise FieldError("camera.kind", "must be rendered with station.kind lcm: the "
                         "controller reads the station's images (got synthetic)")
    if not scenario.family.over_lcm:
        served = ", ".join(name for name, family in FAMILIES.items() if family.over_lcm)
        raise FieldError("features", f"must be one of {served} with station.kind lcm (got "
                         f"{scenario.features}: its controller is not built over LCM yet)")
    if scenario.extractor.pose_source == "truth" and resolved.law.needs_pose:
        raise FieldError("extractor.pose_source", "must be pnp with station.kind lcm: the "
                         "true pose is the station's (got truth)")


def build_lcm_controller(scenario, hooks=(), bus=None) -> LcmControllerLoop:
    """The controller of ``scenario`` on ``bus`` (None: ``station.lcm_url``); with a
    ``memq://`` URL the simulated station too, stepped beside it. Waits for the station's
    first status (its joints are the controller's initial posture) and image."""
    start = time.perf_counter()
    resolved = scenario.resolve()
    check_controllable(resolved)
    station = scenario.station
    bus = bus or lcm_bus(station.lcm_url)
    log = start_log(bus, scenario)
    watch = LinkWatch(bus, station)
    pump = Pump(bus, build_station(scenario, bus) if station.in_process else None)
    q_arm = wait_for_messages(watch, pump, station)
    if station.protocol == "iiwa":  # the station may have just started: its guard
        wait_out_start_guard(watch, pump, station)
    model = believed_model(resolved)
    arm_q = arm_positions(model.plant, model.arm)
    if arm_q.sum() != len(q_arm):
        raise FieldError("station.protocol", f"the station's arm has {len(q_arm)} joints, "
                         f"the controller's model {int(arm_q.sum())}")
    _, q0 = initial_posture(resolved, model.plant, model.arm)
    q0[arm_q] = q_arm
    model.plant.SetDefaultPositions(model.arm.model_instance, q0)

    builder = DiagramBuilder()
    interface = builder.AddSystem(LcmInterfaceSystem(bus))
    status_channel, command_channel, _ = station.channels
    arm_lcm = add_controller_arm_lcm(builder, interface, station.protocol, len(q_arm),
                                     status_channel, command_channel, station.status_period)
    images = add_image_receiver(builder, interface, station.camera_name)
    wants_depth = scenario.extractor.depth_source == "depth_image"
    camera = RenderedCamera(None, images.color_image,
                            images.depth_image if wants_depth else None, resolved.camera,
                            resolved.period)
    extractor = add_extractor(builder, resolved, camera)
    measurement = measured_by(builder, resolved, extractor, extractor)
    status = builder.AddNamedSystem("arm_status", Multiplexer([len(q_arm), len(q_arm)]))
    builder.Connect(arm_lcm.position_measured, status.get_input_port(0))
    builder.Connect(arm_lcm.velocity_estimated, status.get_input_port(1))
    pick = selection(arm_q)
    model_state = builder.AddNamedSystem("model_state", AffineSystem(
        D=np.kron(np.eye(2), pick.T), y0=np.concatenate([np.where(arm_q, 0.0, q0),
                                                          np.zeros(len(q0))])))
    builder.Connect(status.get_output_port(), model_state.get_input_port())
    arm_controller = add_arm_controller(builder, resolved, model, measurement,
                                        model_state.get_output_port())
    command = builder.AddNamedSystem("arm_command", MatrixGain(  # [q; v; vdot] -> the arm's q
        np.hstack([pick, np.zeros_like(pick), np.zeros_like(pick)])))
    builder.Connect(arm_controller.command, command.get_input_port())
    builder.Connect(command.get_output_port(), arm_lcm.position)
    logs = add_logs(builder, {"controller": arm_controller.controller.outputs_port(),
                              **measurement.ports, "status": status.get_output_port(),
                              "arm_control": arm_controller.resolved_rate.GetOutputPort(
                                  "arm_control")}, resolved.period)
    diagram = build_diagram(builder, scenario.name, None, extractor, hooks)
    # The diagram's subscribers hold what arrives from their making on: a status and an image.
    wait_for_messages(watch, pump, station)
    loop = LcmControllerLoop(scenario, resolved, diagram, time.perf_counter() - start, hooks,
                             arm_controller, model, extractor, watch, bus, pump, logs, arm_q)
    loop.lcm_log = log
    return loop


def build_arm_servo(scenario, hooks=()):
    """The eye-in-hand kind's builder: the world and the controller in one diagram
    (``station.kind: simulated``), or the controller over LCM."""
    if scenario.station.kind == "lcm":
        return build_lcm_controller(scenario, hooks)
    return build_eye_in_hand(scenario, hooks)
