"""Station, controller and truth apart: the controller runs on a plant of its own, made from
what it believes (``robot:``, ``controller.robot``, ``controller.camera_mount``), and never
holds the world's plant."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame

from diagrams.plants.robots import MODELS
from diagrams.run.runner import run, run_loop
from diagrams.scenarios.registry import build, load_scenario

# The systems of the station (the world's plant, its driver) and of the truth (the camera's
# true pose, which the exact projection reads): the only ones that may hold the world's plant.
WORLD_SIDE = {"arm_and_board", "joint_controller", "driver", "camera_pose"}


def plants_held(system) -> set:
    """The plants a Python system refers to, directly or through a frame, one level down."""
    held = set()
    for value in vars(system).values():
        if isinstance(value, MultibodyPlant):
            held.add(id(value))
        elif isinstance(value, Frame):
            held.add(id(value.GetParentPlant()))
    return held


def systems_holding(diagram, plant) -> set:
    """The names of the diagram's systems (at every depth) that hold ``plant``."""
    names = set()
    for system in diagram.GetSystems():
        if hasattr(system, "GetSystems"):
            names |= {f"{system.get_name()}/{name}" for name in systems_holding(system, plant)}
        if id(plant) in plants_held(system) or system is plant:
            names.add(system.get_name())
    return names


@pytest.mark.parametrize("name", ["eye-in-hand", "eye-to-hand"])
def test_the_controller_holds_no_reference_to_the_worlds_plant(name):
    scenario = load_scenario(name, overrides={"camera.kind": "synthetic",
                                              "extractor.depth_source": "estimated",
                                              "arm_control.smoothing": "butterworth"})
    loop = build(scenario)
    holding = {path.split("/")[0] for path in systems_holding(loop.diagram, loop.plant)}
    assert holding <= WORLD_SIDE, holding - WORLD_SIDE
    controller_side = [loop.diagram.GetSubsystemByName(name)
                       for name in ("resolved_rate", "camera_motion", "command_smoothing")]
    models = set().union(*(plants_held(system) for system in controller_side))
    assert len(models) == 1 and id(loop.plant) not in models


def scaled_arm(path, scale: float) -> str:
    """The built-in arm's SDF with every link's offset from its joint scaled by ``scale``."""

    def scaled(match):
        numbers = [float(x) for x in match[2].split()]
        numbers[:3] = [scale * x for x in numbers[:3]]
        return f'{match[1]}{" ".join(repr(x) for x in numbers)}</pose>'

    text = (MODELS / "six_dof_arm.sdf").read_text()
    text = re.sub(r'(<pose relative_to="joint\d">)([^<]+)</pose>', scaled, text)
    path.write_text(text)
    return str(path)


def test_a_believed_arm_one_percent_long_changes_the_path_not_the_truth(tmp_path):
    exact = load_scenario("eye-in-hand", overrides={"camera.kind": "synthetic"})
    believed = load_scenario("eye-in-hand", overrides={
        "camera.kind": "synthetic",
        "controller.robot.model": scaled_arm(tmp_path / "long_arm.sdf", 1.01)})
    runs = [run(scenario) for scenario in (exact, believed)]
    for result in runs:
        assert result.status == "converged"
    exact_series, believed_series = (result.series for result in runs)
    # The world is the same: the same first view, from the same posture.
    np.testing.assert_array_equal(exact_series["q"][0], believed_series["q"][0])
    np.testing.assert_array_equal(exact_series["features"][0], believed_series["features"][0])
    # The controller's Jacobian is not the world's: the joints take another path.
    steps = min(len(exact_series["q"]), len(believed_series["q"]))
    gap = np.max(np.abs(exact_series["q"][:steps] - believed_series["q"][:steps]))
    assert gap > 1e-3
    assert exact.controller.robot is None


def test_a_believed_robot_with_other_joints_is_refused(tmp_path):
    panda = load_scenario("panda-eye-in-hand").robot
    scenario = load_scenario("eye-in-hand", overrides={"camera.kind": "synthetic"})
    scenario.controller.robot = panda
    with pytest.raises(ValueError, match=r"controller\.robot: must have robot's joints"):
        build(scenario)


# --- The controller over Drake's LCM (memq://: the station stepped beside it, in process) ---

def lcm_scenario(name: str, **fields):
    overrides = {"station.kind": "lcm", "station.lcm_url": "memq://"}
    overrides.update({f"station.{key}": value for key, value in fields.items()})
    return load_scenario(name, overrides=overrides)


def check_link(metrics, protocol: str, status_period: float) -> None:
    """Nothing lost, late or sent twice on an in-process bus."""
    assert metrics["station"]["protocol"] == protocol
    assert metrics["status_dropped"] == metrics["images_dropped"] == 0
    assert metrics["status_duplicated"] == metrics["images_duplicated"] == 0
    assert metrics["max_status_age_s"] <= status_period + 0.002
    assert metrics["max_image_age_s"] <= 0.04 + 0.002
    # Every frame the controller sampled came over LCM, one per period.
    assert metrics["image_messages"] == pytest.approx(metrics["frames_rendered"], abs=2)
    assert metrics["station_lost"] is None


@pytest.mark.slow
def test_the_main_job_over_lcm_converges_as_in_one_diagram():
    """The 6-joint built-in speaking iiwa at its 200 Hz: the same images, sampled at the same
    instants; the arm a few ms behind its commands (one status period, and the derivative of
    the positions its driver tracks)."""
    simulated = run(load_scenario("eye-in-hand"))
    over_lcm = run(lcm_scenario("eye-in-hand"))
    assert simulated.status == over_lcm.status == "converged"
    assert abs(over_lcm.metrics["iterations"] - simulated.metrics["iterations"]) <= 2
    assert over_lcm.metrics["final_error_px"] < 0.5
    check_link(over_lcm.metrics, "iiwa", 0.005)
    # The joints the controller measured are the station's: it ends where the world ends.
    np.testing.assert_allclose(over_lcm.series["q"][-1], simulated.series["q"][-1], atol=0.01)


@pytest.mark.slow
def test_the_panda_protocol_follows_the_one_diagram_run_sample_by_sample():
    """The Panda built-in (7 joints and a gripper the station holds) over Panda messages at
    500 Hz, for its first 2 s: each sample's image error within 1 % (and 1 px) of the
    one-diagram run's (the first within 1e-6 px: the same first image)."""
    short = {"max_time": 2.0}
    simulated = run(load_scenario("panda-eye-in-hand", overrides=short))
    over_lcm = run(load_scenario("panda-eye-in-hand", overrides={
        **short, "station.kind": "lcm", "station.lcm_url": "memq://",
        "station.protocol": "panda", "station.status_period": 0.002}))
    assert simulated.status == over_lcm.status == "max_time"
    errors = [result.series["error_px_norm"] for result in (simulated, over_lcm)]
    steps = min(map(len, errors))
    assert steps >= 49
    assert abs(errors[0][0] - errors[1][0]) < 1e-6
    assert errors[1][steps - 1] < 0.5 * errors[1][0]  # well on its way
    # A command that reached the driver more than 0.1 s of wall time after it was stamped
    # (a step of the loaded machine) is dropped, as drake-franka-driver drops it: the path
    # then departs from the one diagram's, and the run says how many were.
    if over_lcm.metrics["commands_expired"] == 0:
        np.testing.assert_allclose(errors[1][:steps], errors[0][:steps], rtol=0.01, atol=1.0)
    check_link(over_lcm.metrics, "panda", 0.002)


def test_the_lcm_controller_holds_nothing_of_the_world():
    loop = build(lcm_scenario("eye-in-hand"))
    world = loop.pump.station_loop.plant
    assert systems_holding(loop.diagram, world) == set()
    kinds = {type(system).__name__ for system in loop.diagram.GetSystems()}
    assert not kinds & {"MultibodyPlant", "SceneGraph", "RgbdSensor", "SyntheticPointCamera"}
    held = set().union(*(plants_held(system) for system in loop.diagram.GetSystems()))
    assert held == {id(loop.model.plant)}


@pytest.mark.slow
def test_a_station_that_dies_ends_the_run_station_lost():
    scenario = lcm_scenario("eye-in-hand")
    loop = build(scenario)
    loop.pump.stopped_at = loop.pump.simulator.get_context().get_time() + 1.0
    result = run_loop(loop)
    assert result.status == "station_lost"
    ended = result.metrics["sim_time_s"]
    assert 1.0 < ended < 1.0 + 0.5
    assert "IIWA_STATUS" in result.metrics["station_lost"]
    # What was recorded up to the loss is kept.
    assert result.series["t"][-1] > 0.9 and len(result.series["q"]) == len(result.series["t"])


# --- Two processes over udpm://, inside a network namespace of the test's own ---

UDPM = "udpm://239.255.76.67:7667?ttl=0"
SMALL_CAMERA = "camera: {width: 320, height: 240, fx: 300, fy: 300, cx: 159.5, cy: 119.5}"
NAMESPACE_SETUP = ("ip link set lo up && ip link set lo multicast on && "
                   "ip route add 224.0.0.0/4 dev lo")


def namespace_unavailable() -> str | None:
    """Why a network namespace with multicast on its loopback cannot be made here (None: it
    can). LCM's multicast must never reach the machine's real network."""
    if os.geteuid() != 0:
        return "making a network namespace (unshare -n) needs root"
    if not (shutil.which("unshare") and shutil.which("ip")):
        return "unshare or ip is missing"
    made = subprocess.run(["unshare", "-n", "sh", "-c", NAMESPACE_SETUP],
                          capture_output=True, text=True)
    return None if made.returncode == 0 else f"unshare -n failed: {made.stderr.strip()}"


@pytest.mark.slow
def test_the_station_and_the_controller_in_two_processes_over_udpm(tmp_path):
    """`ibvs-sim station` in one process, the controller in another, started 2 s before it
    (it waits for the station's first status); both against the wall clock."""
    reason = namespace_unavailable()
    if reason is not None:
        print(f"skipped: {reason}")
        pytest.skip(reason)
    ibvs = Path(sys.executable).parent / "ibvs-sim"
    script = f"""
        {NAMESPACE_SETUP}
        {ibvs} eye-in-hand --station lcm --lcm-url '{UDPM}' --no-report -q --out {tmp_path}/run \
            --scenario-text '{{station: {{start_timeout_s: 30}}, {SMALL_CAMERA}}}' \
            > {tmp_path}/controller.log 2>&1 &
        controller=$!
        sleep 2
        {ibvs} station --lcm-url '{UDPM}' --scenario-text '{{{SMALL_CAMERA}}}' --max-time 60 \
            --json {tmp_path}/station.json > {tmp_path}/station.log 2>&1 &
        station=$!
        wait $controller; echo "controller $?"
        kill -INT $station; wait $station; echo "station $?"
    """
    done = subprocess.run(["unshare", "-n", "bash", "-c", script], capture_output=True,
                          text=True, timeout=240, env={**os.environ, "DISPLAY": ""})
    logs = {name: (tmp_path / f"{name}.log").read_text() for name in ("controller", "station")}
    assert "controller 0" in done.stdout and "station 0" in done.stdout, (done.stdout, logs)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "converged" and metrics["final_error_px"] < 0.6
    assert metrics["station"]["lcm_url"] == UDPM and not metrics["station"]["in_process"]
    # A station on a loaded machine falls behind the wall clock and sends fewer frames than
    # 25 a second (93 in a 9 s run beside eight busy processes here): the bound is that they
    # flowed all along, not their rate.
    assert metrics["status_messages"] > 100 and metrics["image_messages"] > 40
    station = json.loads((tmp_path / "station.json").read_text())
    assert station["commands_accepted"] > 100 and station["driver_aborted"] is None


def test_late_dropped_and_duplicated_messages_are_counted():
    """The controller's watch of the link, fed a status stream with two statuses missing and
    one sent twice, and frames with one missing, on a clock it is given."""
    from drake import lcmt_iiwa_status, lcmt_image_array
    from pydrake.lcm import DrakeLcm

    from diagrams.scenarios.lcm_controller import LinkWatch
    from diagrams.scenarios.station_config import StationConfig

    bus = DrakeLcm("memq://")
    station = StationConfig(kind="lcm", lcm_url="memq://")
    watch = LinkWatch(bus, station)
    now = [0.0]
    watch.started(lambda: now[0])

    def send(channel, message, utime, t):
        if hasattr(message, "header"):
            message.header.utime = utime
        else:
            message.utime = utime
        now[0] = t
        bus.Publish(channel, message.encode())
        bus.HandleSubscriptions(0)

    status = lcmt_iiwa_status()
    for k in (0, 1, 2, 5, 5, *range(6, 23)):  # 3 and 4 lost, 5 twice; 10 ms late after
        send("IIWA_STATUS", status, k * 5000, 0.005 * k + (0.01 if k >= 5 else 0.0))
    for k in (0, 1, 3):
        send("DRAKE_RGBD_CAMERA_IMAGES_camera", lcmt_image_array(), k * 40000, 0.04 * k)
    metrics = watch.metrics(end=0.12, image_period=0.04)
    assert metrics["status_messages"] == 22
    assert metrics["status_dropped"] == 2 and metrics["status_duplicated"] == 1
    assert metrics["max_status_age_s"] == pytest.approx(0.025)  # 0.010 -> 0.035
    assert metrics["image_messages"] == 3
    assert metrics["images_dropped"] == 1 and metrics["images_duplicated"] == 0
    assert metrics["max_image_age_s"] == pytest.approx(0.08)
    assert watch.lost(0.12 + 0.2) is None
    assert "IIWA_STATUS" in watch.lost(0.12 + station.status_timeout_s + 0.01)
    bus.Publish("IIWA_STATUS", b"not a status")
    bus.HandleSubscriptions(0)
    assert watch.metrics(end=0.12, image_period=0.04)["malformed_messages"] == 1


def test_the_controller_waits_out_the_iiwa_guard_on_the_arms_clock():
    """A station whose clock runs at a fifth of the controller's (a loaded machine; CI saw
    the driver abort on a command 0.051 s after its first status, by its clock, after the
    controller had waited 0.3 s by its own): the controller waits until the status stamps
    have passed the driver's guard."""
    from drake import lcmt_iiwa_status
    from pydrake.lcm import DrakeLcm

    from diagrams.scenarios.lcm_controller import (IIWA_START_WAIT_S, LinkWatch,
                                                   wait_out_start_guard)
    from diagrams.scenarios.station_config import StationConfig
    from diagrams.systems.simulated_driver import IIWA_START_GUARD_S

    bus = DrakeLcm("memq://")
    station = StationConfig(kind="lcm", lcm_url="memq://")
    watch = LinkWatch(bus, station)

    class SlowStation:
        tick, waited, utime = 0.01, 0.0, 0

        def wait(self, seconds):
            self.waited += seconds
            self.utime += int(seconds * 1e6 / 5)
            status = lcmt_iiwa_status()
            status.utime = self.utime
            bus.Publish("IIWA_STATUS", status.encode())
            bus.HandleSubscriptions(0)

    pump = SlowStation()
    pump.wait(0.0)
    wait_out_start_guard(watch, pump, station)
    assert watch.last_status.utime * 1e-6 >= IIWA_START_WAIT_S > IIWA_START_GUARD_S
    assert pump.waited == pytest.approx(5 * IIWA_START_WAIT_S, abs=0.02)


def test_a_run_over_lcm_logged_and_replayed_into_a_run_folder(tmp_path):
    """The controller's LCM log (station.log_file) read back by `ibvs-sim replay`: the joints
    the arm reported, the camera's frames as a video, how the run ended, and the page."""
    from diagrams.cli.main import main

    log = tmp_path / "run.lcmlog"
    scenario = lcm_scenario("eye-in-hand", log_file=str(log))
    scenario.max_time = 1.0
    result = run(scenario)
    assert result.status == "max_time" and log.is_file()
    assert main(["replay", str(log), "--out", str(tmp_path / "replayed"), "-q"]) == 0
    folder = tmp_path / "replayed"
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["status"] == "max_time" and metrics["replay_of"] == str(log)
    assert metrics["image_messages"] >= result.metrics["image_messages"]
    assert metrics["status_messages"] >= result.metrics["status_messages"]
    assert metrics["command_messages"] > 100
    series = np.load(folder / "trajectory.npz")
    # The last posture the controller recorded is one the arm reported in the log.
    closest = np.min(np.max(np.abs(series["q"] - result.series["q"][-1]), axis=1))
    assert closest < 1e-3
    assert np.all(np.diff(series["t"]) > 0)
    assert (folder / "camera.mp4").stat().st_size > 10_000
    page = (folder / "report.html").read_text()
    assert "camera.mp4" in page and "joint_positions.png" in page


def test_a_controller_without_a_station_stops_at_its_start_timeout():
    """No status within start_timeout_s: one line naming the channel and the URL (the command
    line's exit 2), after waiting that long on the wall clock."""
    import time as clock

    from pydrake.lcm import DrakeLcm

    from diagrams.scenarios.lcm_controller import build_lcm_controller

    scenario = load_scenario("eye-in-hand", overrides={
        "station.kind": "lcm", "station.lcm_url": UDPM, "station.start_timeout_s": 0.3})
    start = clock.monotonic()
    with pytest.raises(ValueError, match=r"^station\.lcm_url: no message on IIWA_STATUS at "
                       r"udpm://239\.255\.76\.67:7667\?ttl=0 within start_timeout_s \(0\.3 s\)"):
        build_lcm_controller(scenario, bus=DrakeLcm("memq://"))  # a bus nobody talks on
    assert 0.3 <= clock.monotonic() - start < 2.0
