"""What a real driver accepts (`driver_limits`, `arm_control.smoothing`): the Butterworth
stage is MoveIt Servo's filter to 1e-12; the driver's check differentiates the commanded
positions at its rate as libfranka does, keeps each quantity's largest value and names the
first violation; from rest with a large error the Panda's first command breaks Franka's jerk
limit (the status says which joint, at which instant; counted instead, it is the run's one
command step), and the Butterworth and Ruckig stages keep every command within, the rendered
Panda with image noise too; a preset checks what its interface is sent; bad limits are one
line naming the field."""

import re

import numpy as np
import pytest
import yaml
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from diagrams.cli.main import main
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.systems.driver import ButterworthSmoothing
from ibvs.driver_limits import INTERFACES, PRESETS, DriverLimits, LimitWatch, violation_text


@pytest.mark.parametrize("c", [1.5, 4.0])
def test_the_butterworth_step_response_is_moveit_servos_formula(c):
    """A step from rest: y_k = 1 - c / (1 + c) ((c - 1) / (c + 1))^k, the closed form of
    MoveIt Servo's y_k = (x_k + x_{k-1} - (1 - c) y_{k-1}) / (1 + c)."""
    T, steps = 1e-3, 30
    builder = DiagramBuilder()
    stage = builder.AddSystem(ButterworthSmoothing(np.zeros(2), T, c))
    step = builder.AddSystem(ConstantVectorSource(np.array([1.0, -2.0, 0, 0, 0, 0])))
    builder.Connect(step.get_output_port(), stage.command_port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = stage.GetMyContextFromRoot(simulator.get_mutable_context())
    y, ydot = [], []
    for k in range(steps):
        simulator.AdvanceTo(k * T + T / 2)  # after the k-th update
        out = stage.GetOutputPort("smoothed_trajectory").Eval(context)
        y.append(out[:2])
        ydot.append(out[2:4])
    k = np.arange(steps)
    closed = 1 - c / (1 + c) * ((c - 1) / (c + 1)) ** k
    np.testing.assert_allclose(np.array(y), np.outer(closed, [1.0, -2.0]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(ydot)[1:], np.diff(np.array(y), axis=0) / T, atol=1e-9)


def test_the_driver_check_differentiates_the_commands_at_its_rate():
    """q = a t^3 / 6 sampled every T: the third backward difference is a exactly; the
    first violation is kept with its joint, value, limit and time."""
    T, a = 1e-3, np.array([6000.0, -20000.0])
    limits = {"jerk": np.array([7500.0, 10000.0]), "velocity": np.array([10.0, 10.0])}
    watch = LimitWatch(limits, T, 2)
    for k in range(12):
        t = k * T
        watch.step(t, a * t ** 3 / 6, np.zeros(2))
    np.testing.assert_allclose(watch.largest["jerk"], np.abs(a), rtol=1e-6)
    t, joint, name, value, limit = watch.violation
    # From rest at t = 0, the cubic's third difference is a / 6 at T, 5 a / 6 at 2 T, then a.
    assert (joint, name, limit, value) == (1, "jerk", 10000.0, pytest.approx(-20000.0 * 5 / 6))
    assert t == pytest.approx(2 * T)
    assert violation_text(watch.violation).startswith("joint 2 jerk -")
    assert watch.largest["torque"].tolist() == [0.0, 0.0]


FRANKA = {"driver_limits.preset": "franka"}  # what Franka checks of joint positions


def panda(smoothing: str, limits: dict = FRANKA, **overrides):
    return run(load_scenario("panda-eye-in-hand", overrides={
        "camera.kind": "synthetic", "plant_time_step": 0.001, **limits,
        "arm_control.smoothing": smoothing, **overrides})).metrics


def assert_within_franka(metrics: dict, quantities=INTERFACES["position"]) -> None:
    assert metrics["driver_limit_exceeded"] is None
    for name in quantities:
        assert np.all(np.asarray(metrics[f"max_joint_{name}"])
                      < np.asarray(PRESETS["franka"][name])), name


@pytest.mark.slow  # three arm runs
def test_the_first_command_from_rest_breaks_frankas_jerk_limit_unless_smoothed():
    """The Panda built-in from rest: its first joint commands jump in acceleration (the
    first-order lag of arm_control), a jerk Franka's driver aborts on; with the Butterworth
    stage every command of the run is within Franka's velocity, acceleration, jerk and torque
    limits, and the run converges within 25 % of the samples it takes unchecked."""
    plain = panda("none")
    assert plain["status"] == "driver_limit"
    assert re.fullmatch(r"joint 7 jerk -1\.\d+e\+04 rad/s\^3 beyond the driver's 1e\+04 "
                        r"rad/s\^3 at t = 0\.00[1-3] s", plain["driver_limit_exceeded"])
    # The same run, its violations counted and not stopped at: one command step, the first
    # command; none at its end.
    unchecked = panda("none", {**FRANKA, "driver_limits.on_violation": "count"})
    assert unchecked["status"] == "converged"
    assert unchecked["max_joint_jerk_overall"] == plain["max_joint_jerk_overall"]
    assert unchecked["driver_limit_violations"] == {
        "velocity": 0, "acceleration": 0, "jerk": 1, "torque": 0}
    assert (unchecked["command_steps_at_start"], unchecked["command_steps_at_stop"]) == (1, 0)
    smoothed = panda("butterworth")
    assert smoothed["status"] == "converged"
    assert_within_franka(smoothed)
    assert (smoothed["command_steps_at_start"], smoothed["command_steps_at_stop"]) == (0, 0)
    assert smoothed["iterations"] <= 1.25 * unchecked["iterations"]
    assert smoothed["command_to_driver_rate"] == 1.0


@pytest.mark.slow  # two rendered arm runs
def test_the_rendered_panda_with_image_noise_runs_on_a_franka_with_ruckig():
    """The Panda built-in as it ships (rendered camera, image noise of 3 levels) converges
    unchecked; commanded at Franka's 1 kHz without a stage, Franka aborts it on its first
    commands; with Ruckig every command of the run is within Franka's limits and it still
    converges, within 25 % of the built-in's samples."""
    noise = {"camera.noise_stddev": 3.0}
    shipped = run(load_scenario("panda-eye-in-hand", overrides=noise)).metrics
    assert shipped["status"] == "converged"
    plain = panda("none", **{"camera.kind": "rendered", **noise})
    assert plain["status"] == "driver_limit"
    assert plain["driver_limit_exceeded"].startswith("joint 7 jerk")
    smoothed = panda("ruckig", **{"camera.kind": "rendered", **noise})
    assert smoothed["status"] == "converged"
    assert_within_franka(smoothed)
    assert smoothed["iterations"] <= 1.25 * shipped["iterations"]


def test_the_preset_checks_what_its_interface_is_sent():
    """Joint positions: velocity, acceleration, jerk and torque (the driver's own controller
    makes the torque, its rate is not the command); joint torques: the torque and its
    rate (libfranka's 1000 N m/s)."""
    position, _ = DriverLimits(preset="franka").resolved(7)
    torque, _ = DriverLimits(preset="franka", interface="torque").resolved(7)
    assert sorted(position) == ["acceleration", "jerk", "torque", "velocity"]
    assert sorted(torque) == ["torque", "torque_rate"]
    np.testing.assert_array_equal(torque["torque_rate"], [1000.0] * 7)
    given, _ = DriverLimits(preset="franka", torque_rate=[500.0] * 7).resolved(7)
    assert given["torque_rate"].tolist() == [500.0] * 7  # a list given is checked


def test_the_ur5_preset_is_universal_robots_published_limits():
    """UR5 user manual (CB3): every joint 180 deg/s; UR's "Max. joint torques": 150 N m
    (base, shoulder, elbow), 28 N m (wrists); no published acceleration or jerk, so Ruckig
    cannot use it alone."""
    limits, rate = DriverLimits(preset="ur5").resolved(6)
    np.testing.assert_allclose(limits["velocity"], np.radians(180.0))
    assert limits["torque"].tolist() == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    assert sorted(limits) == ["torque", "velocity"] and rate == 500.0
    metrics = run(load_scenario("ur5-eye-in-hand", overrides={
        "camera.kind": "synthetic", "max_time": 1.0, "driver_limits.preset": "ur5"})).metrics
    assert metrics["driver_limit_exceeded"] is None
    assert 0 < metrics["max_joint_velocity_overall"] < np.pi


def test_a_command_slower_than_the_driver_is_seen_as_steps():
    """The Panda built-in commands every 2 ms: a 1 kHz driver sees each command twice, its
    velocity alternating between zero and double, and the run ends at the first cycles."""
    metrics = run(load_scenario("panda-eye-in-hand", overrides={
        "camera.kind": "synthetic", "max_time": 0.1,
        "driver_limits.preset": "franka"})).metrics
    assert metrics["command_to_driver_rate"] == 0.5
    assert metrics["status"] == "driver_limit"


@pytest.mark.parametrize("limits, message", [
    ({"preset": "kuka"}, "driver_limits.preset: must be one of franka, ur5 (got 'kuka')"),
    ({"preset": "franka", "on_violation": "warn"},
     "driver_limits.on_violation: must be one of stop, count (got 'warn')"),
    ({"preset": "franka", "interface": "velocity"},
     "driver_limits.interface: must be one of position, torque (got 'velocity')"),
    ({"velocity": [1.0, 2.0]}, "driver_limits.velocity: velocity must have 7 values, one per "
                               "arm joint (got 2)"),
    ({"jerk": [1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0]}, "driver_limits.jerk: must be finite "
                                                     "numbers > 0"),
    ({"preset": "franka", "rate_hz": 1.0e9}, "driver_limits.rate_hz: must be at most"),
])
def test_bad_driver_limits_are_one_line_naming_the_field(tmp_path, capsys, limits, message):
    text = yaml.safe_dump({"driver_limits": limits})
    assert main(["eye-in-hand", "--config", "diagrams/scenarios/builtin/panda-eye-in-hand.yaml",
                 "--camera", "synthetic", "--scenario-text", text, "--max-time", "0.04",
                 "-q", "--json", str(tmp_path / "m.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"ibvs-sim: error: {message}") and err.count("\n") == 1, err


def test_ruckig_needs_the_drivers_acceleration_and_jerk(capsys):
    assert main(["eye-in-hand", "--camera", "synthetic", "--scenario-text",
                 "arm_control: {smoothing: ruckig}", "--max-time", "0.04", "-q"]) == 2
    assert capsys.readouterr().err == (
        "ibvs-sim: error: arm_control.smoothing: ruckig needs the driver's acceleration and "
        "jerk limits: give driver_limits (a preset, or acceleration and jerk)\n")


def test_the_franka_preset_is_for_seven_joints(capsys):
    assert main(["eye-in-hand", "--camera", "synthetic", "--scenario-text",
                 "driver_limits: {preset: franka}", "--max-time", "0.04", "-q"]) == 2
    assert capsys.readouterr().err == ("ibvs-sim: error: driver_limits.preset: preset franka's "
                                       "velocity must have 6 values, one per arm joint (got "
                                       "7)\n")


def test_the_run_page_draws_the_commands_against_the_driver_limits():
    """Each record's largest acceleration and jerk since the previous one, per joint: they
    cover every driver cycle (their largest is the run's), and the figure draws them over
    the limits."""
    from diagrams.outputs.plots import draw_figures
    result = run(load_scenario("panda-eye-in-hand", overrides={
        "camera.kind": "synthetic", "plant_time_step": 0.001, "max_time": 0.4,
        "arm_control.smoothing": "butterworth", **FRANKA}))
    series, metrics = result.series, result.metrics
    for name in ("acceleration", "jerk"):
        windows = series[f"joint_{name}"]
        assert windows.shape == (len(series["t"]), 7)
        np.testing.assert_array_equal(np.nanmax(windows, axis=0), metrics[f"max_joint_{name}"])
    figure = draw_figures(series, metrics)["driver"]
    jerk_axes = figure.axes[1]
    limit = np.asarray(PRESETS["franka"]["jerk"])
    for j, line in enumerate(jerk_axes.get_lines()[:7]):
        np.testing.assert_allclose(line.get_ydata(), series["joint_jerk"][:, j] / limit[j])
    assert list(jerk_axes.get_lines()[7].get_ydata()) == [1.0, 1.0]  # the limit
