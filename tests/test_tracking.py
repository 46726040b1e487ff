"""A target that moves (`target_motion`): the proportional law lags a target translating at V
parallel to the image plane by V / (lambda Z) in each point's normalized error, exactly the
theory's (continuous: (V / lambda Z)(1 - exp(-lambda t)); sampled every T with the twist held:
the lag d_k+1 = (1 - lambda T) d_k + V T, whose fixed point is the same V / lambda, and whose
samples are (V / lambda)(1 - (1 - lambda T)^k)); a sinusoid is followed with the first-order
lag's amplitude; the difference and Kalman feed-forwards remove the lag (the Kalman one with
a smoother twist), on the rendered camera with image noise too; a run tracks for its time
(`tracked`) or says when it lost the target."""

import json
import math

import numpy as np
import pytest

from diagrams.cli.main import main
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario

V, Z, FX = 0.05, 1.0, 800.0  # m/s, m, px (the free camera's default fx)
# A square of points at depth Z, the camera facing it, at the goal from the start.
FACING = f"""
camera_pose_initial: {{translation: [0, 0, {-Z}], rotation: !Rpy {{deg: [0, 0, 0]}}}}
camera_pose_desired: {{translation: [0, 0, {-Z}]}}
controller: {{interaction: current, period: 0.04, gain: 1.0}}
max_time: 10
"""
CONVEYOR = FACING + f"target_motion: {{constant_velocity: {{linear: [{V}, 0, 0]}}, " \
                    "settling_time: 6}\n"


def tracking(text: str, **overrides):
    return run(load_scenario("free-camera", scenario_text=text,
                             overrides={"camera.kind": "synthetic", **overrides}))


@pytest.mark.parametrize("period", [0.04, 0.0], ids=["sampled", "continuous"])
def test_the_proportional_law_lags_as_the_theory_says(period):
    result = tracking(CONVEYOR, **{"controller.period": period})
    series, metrics = result.series, result.metrics
    assert metrics["status"] == "tracked" and metrics["lost_at"] is None
    e = series["features"][:, 0::2] - series["desired_features"][0::2]  # each point's x
    t, lam = series["t"], 1.0
    lag = (V / (lam * Z) * (1 - (1 - lam * period) ** np.round(t / period)) if period
           else V / (lam * Z) * (1 - np.exp(-lam * t)))
    np.testing.assert_allclose(e, np.repeat(lag[:, None], 4, axis=1), rtol=0, atol=1e-9)
    y = series["features"][:, 1::2]
    np.testing.assert_allclose(y, np.broadcast_to(series["desired_features"][1::2], y.shape),
                               atol=1e-12)  # parallel to the image plane: no y error
    steady = FX * V / (lam * Z)  # px
    du, dv = metrics["tracking_error_mean_px"]
    assert du == pytest.approx(steady, rel=0.02) and abs(dv) < 1e-6
    assert metrics["tracking_lag_theory_px"] == pytest.approx(steady, rel=1e-12)


def test_the_theorys_lag_holds_to_first_order_off_the_image_plane_and_at_a_slant():
    # The target moving along all three axes, seen from a camera turned 20 degrees off the
    # board's normal. The theory (each point's image velocity at the goal over the gain) is
    # then first order in the lag over the depth (the lagging camera sees the points at
    # other depths): its relative miss, 4 % at gain 1, is a quarter of that at gain 4.
    slant = "{translation: [0, 0.34, -0.94], rotation: !Rpy {deg: [20, 0, 0]}}"
    text = FACING.replace(f"{{translation: [0, 0, {-Z}], rotation: !Rpy {{deg: [0, 0, 0]}}}}",
                          slant).replace(f"{{translation: [0, 0, {-Z}]}}", slant)
    assert text.count(slant) == 2
    text += "target_motion: {constant_velocity: {linear: [0.03, -0.02, 0.015]}, " \
            "settling_time: 6}\n"
    misses = []
    for gain in (1.0, 4.0):
        metrics = tracking(text, **{"controller.gain": gain}).metrics
        assert metrics["status"] == "tracked"
        misses.append(metrics["tracking_error_rms_px"] / metrics["tracking_lag_theory_px"] - 1)
    assert 0.01 < abs(misses[0]) < 0.06
    assert misses[1] / misses[0] == pytest.approx(0.25, abs=0.05)


def test_doubling_the_gain_halves_the_lag():
    lags = [tracking(CONVEYOR, **{"controller.gain": gain}).metrics["tracking_error_mean_px"][0]
            for gain in (1.0, 2.0)]
    assert lags[1] / lags[0] == pytest.approx(0.5, rel=0.01)
    assert lags[1] == pytest.approx(FX * V / (2.0 * Z), rel=0.001)


def test_a_sinusoid_is_followed_with_the_first_order_lag():
    """x_T = A sin(w t): the lag d obeys d' = x_T' - lambda d, so |d| = A w / sqrt(lambda^2 +
    w^2) once settled (the continuous law)."""
    A, f, lam = 0.05, 0.25, 1.5
    text = FACING + (f"target_motion: {{sinusoid: {{amplitude: {A}, frequency: {f}, axis: "
                     "[1, 0, 0]}, settling_time: 5}\n")
    result = tracking(text, **{"controller.period": 0.0, "controller.gain": lam,
                               "max_time": 13.0})
    series = result.series
    settled = series["t"] >= 5.0
    e = series["features"][settled, 0] - series["desired_features"][0]
    w = 2 * math.pi * f
    assert np.abs(e).max() == pytest.approx(A * w / math.hypot(lam, w) / Z, rel=0.02)
    assert result.metrics["status"] == "tracked"


def twist_change_rms(result) -> float:
    """The RMS of the commanded twist's change between samples, once settled: how smooth."""
    series = result.series
    settled = series["t"] >= result.metrics["tracking_settling_time"]
    change = np.diff(series["twist"][settled], axis=0)
    return float(np.sqrt(np.mean(np.sum(change ** 2, axis=1))))


@pytest.mark.parametrize("camera", ["synthetic",
                                    pytest.param("rendered", marks=pytest.mark.slow)])
def test_the_feedforward_removes_the_lag(camera):
    """`difference` leaves below 5 % of the proportional law's lag, `kalman` below 20 % and a
    smoother twist than `difference`, on the rendered camera with image noise too (measured:
    0.02 % and 0.01 %, the twist's change 2.6 times smaller)."""
    # Rendered: at twice the gain, settled in half the time (the renderer's cost).
    faster = ({"camera.noise_stddev": 3.0, "controller.gain": 2.0, "max_time": 5.0,
               "target_motion.settling_time": 3.0} if camera == "rendered" else {})
    plain, difference, kalman = (
        tracking(CONVEYOR, **{"camera.kind": camera, **faster, "controller.feedforward": kind})
        for kind in ("none", "difference", "kalman"))
    lag = plain.metrics["tracking_error_rms_px"]
    assert lag == pytest.approx(FX * V / (plain.metrics["controller"]["gain"] * Z), rel=0.02)
    assert difference.metrics["status"] == kalman.metrics["status"] == "tracked"
    assert difference.metrics["tracking_error_rms_px"] < 0.05 * lag
    assert kalman.metrics["tracking_error_rms_px"] < 0.2 * lag
    assert twist_change_rms(kalman) < twist_change_rms(difference)


def test_waypoints_are_followed_straight_and_held_after_the_last():
    """Out 5 cm along x in 1 s (the conveyor's speed), then back in 2 s, then held: the
    target's recorded path is the waypoints' straight lines, and once held the camera
    catches up (the error decays as the proportional law's, exp(-lambda t))."""
    text = FACING + ("target_motion: {waypoints: {times: [0, 1, 3], positions: [[0, 0, 0], "
                     "[0.05, 0, 0], [0.02, 0, 0]]}, settling_time: 8}\n")
    result = tracking(text)
    series = result.series
    x = series["target_pose"][:, 0]
    np.testing.assert_allclose(x, np.interp(series["t"], [0, 1, 3], [0, 0.05, 0.02]),
                               atol=1e-12)
    assert result.metrics["status"] == "tracked"
    assert result.metrics["tracking_error_max_px"] < 1e-3 * FX  # held since 3 s: caught up


def test_a_target_that_outruns_the_camera_is_lost_and_says_when():
    """At 1 m/s the proportional lag (1 m at gain 1) leaves the 640 x 480 view."""
    text = FACING + "target_motion: {constant_velocity: {linear: [1.0, 0, 0]}}\n"
    metrics = tracking(text, **{"controller.gain": 1.0}).metrics
    assert metrics["status"] == "features_lost"
    assert 0.2 < metrics["lost_at"] < 2.0


@pytest.mark.parametrize("text, message", [
    ("target_motion: {settling_time: 1}",
     "target_motion: must give one motion: constant_velocity, sinusoid, waypoints (got none)"),
    ("target_motion: {constant_velocity: {}, sinusoid: {}}",
     "target_motion: must give one motion: constant_velocity, sinusoid, waypoints (got "
     "constant_velocity, sinusoid)"),
    ("target_motion: {waypoints: {times: [0, 2, 1], positions: [[0, 0, 0], [1, 0, 0], [0, 0, 0]]}}",
     "target_motion.waypoints.times: must be at least 2 increasing times from 0 (got [0.0, "
     "2.0, 1.0])"),
    ("target_motion: {waypoints: {times: [0, 1], positions: [[0, 0, 0]]}}",
     "target_motion.waypoints.positions: must have one position per time (2; got 1)"),
    ("target_motion: {sinusoid: {amplitude: 0.1, frequency: -1}}",
     "target_motion.sinusoid.frequency: must be >= 0"),
    ("target_motion: {sinusoid: {amplitude: 0.1, frequency: 1, axis: [0, 0, 0]}}",
     "target_motion.sinusoid.axis: must be a non-zero vector (got [0.0, 0.0, 0.0])"),
    ("target_motion: {constant_velocity: {linear: [1, 2]}}",
     "target_motion.constant_velocity.linear: must have 3 entries (got [1.0, 2.0])"),
    ("controller: {feedforward: ekf}",
     "controller.feedforward: must be one of none, difference, kalman (got 'ekf')"),
    ("controller: {feedforward: kalman, kalman_rate_noise: 0}",
     "controller.kalman_rate_noise: must be > 0"),
    ("{controller: {feedforward: difference}, features: lines}",
     "controller.feedforward: difference estimates the error's motion from L_hat v: it needs "
     "point features (features points)"),
])
def test_bad_motion_is_one_line_naming_the_field(capsys, text, message):
    assert main(["free-camera", "--camera", "synthetic", "--scenario-text", text,
                 "--print-scenario"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"ibvs-sim: error: {message}") and err.count("\n") == 1, err


def test_a_moving_board_on_the_arm_is_eye_in_hand(capsys):
    assert main(["eye-in-hand", "--config", "diagrams/scenarios/builtin/eye-to-hand.yaml",
                 "--scenario-text", "target_motion: {constant_velocity: {linear: [0.05, 0, 0]}}",
                 "--print-scenario"]) == 2
    assert capsys.readouterr().err == (
        "ibvs-sim: error: target_motion: moves an arm's board eye-in-hand, without "
        "occlusion, for now (got camera_placement eye-to-hand, occlusion.dot -1)\n")


# The Panda built-in over a conveyor: the board 0.45 m below the camera, carried 1 m sideways
# in 20 s at 5 cm/s; the start found for the camera above it.
PANDA_CONVEYOR = """{robot: {q0: []}, camera_pose_initial: {translation: [0, 0, -0.45]},
target_pose: {translation: [-0.45, -0.5, 0.0], rotation: !Rpy {deg: [180, 0, 0]}},
target_motion: {constant_velocity: {linear: [0, 0.05, 0]}, settling_time: 5}, max_time: 20,
controller: {interaction: current}}"""


def panda_on_the_conveyor(**overrides):
    return run(load_scenario("panda-eye-in-hand", scenario_text=PANDA_CONVEYOR,
                             overrides={"camera.kind": "synthetic", **overrides})).metrics


@pytest.mark.slow  # three arm runs, two at Franka's 1 kHz
def test_the_panda_tracks_a_conveyor_within_its_limits_and_frankas():
    """Proportional: the theory's lag (the camera's fx 600, lambda 0.8), every joint inside
    its limits for the 20 s. With the Kalman feed-forward at Franka's 1 kHz its first command
    is one a Franka would abort on (the status says so); with Ruckig before the driver, none
    (its first 10 s: measured over 20, the same), and the lag is gone."""
    plain = panda_on_the_conveyor()
    assert plain["status"] == "tracked"
    assert plain["min_joint_limit_margin_deg"] > 10.0
    assert plain["tracking_error_rms_px"] == pytest.approx(600 * 0.05 / (0.8 * 0.45), rel=0.02)
    at_1khz = {"controller.feedforward": "kalman", "plant_time_step": 0.001,
               "driver_limits.preset": "franka"}
    aborted = panda_on_the_conveyor(**at_1khz)
    assert aborted["status"] == "driver_limit"
    assert aborted["driver_limit_exceeded"].startswith("joint 2 jerk")
    smoothed = panda_on_the_conveyor(**at_1khz, **{"arm_control.smoothing": "ruckig",
                                                   "max_time": 10.0})  # settled by then
    assert smoothed["status"] == "tracked" and smoothed["driver_limit_exceeded"] is None
    assert smoothed["min_joint_limit_margin_deg"] > 10.0
    assert smoothed["tracking_error_rms_px"] < 0.05 * plain["tracking_error_rms_px"]


@pytest.mark.slow  # two rendered arm runs
def test_the_rendered_panda_tracks_the_conveyor_in_one_diagram_and_over_lcm():
    """The board, a geometry of its own in the station's scene, moves under the rendered
    camera. Over LCM (Panda messages at 500 Hz) the controller sees it only in the images that
    come to it, and the Kalman feed-forward removes the lag as in one diagram (measured over
    8 s: 0.063 px over LCM, 0.028 px in one diagram; over 20 s in one diagram 0.059 px; the
    proportional law's lag 83.3 px)."""
    rendered = {"camera.kind": "rendered", "max_time": 5.0, "target_motion.settling_time": 3.0,
                "controller.feedforward": "kalman"}
    alone = panda_on_the_conveyor(**rendered)
    over_lcm = panda_on_the_conveyor(**rendered, **{
        "station.kind": "lcm", "station.lcm_url": "memq://", "station.protocol": "panda",
        "station.status_period": 0.002})
    assert alone["status"] == over_lcm["status"] == "tracked"
    lag = 600 * 0.05 / (0.8 * 0.45)
    assert alone["tracking_error_rms_px"] < 0.05 * lag
    assert over_lcm["tracking_error_rms_px"] < 0.05 * lag
    assert over_lcm["lost_at"] is None and over_lcm["station_lost"] is None
    # The theory's lag needs the motion, which the controller is not given.
    assert alone["tracking_lag_theory_px"] == pytest.approx(lag, rel=1e-9)
    assert over_lcm["tracking_lag_theory_px"] is None


@pytest.mark.slow
def test_the_builtin_lag_sweep_tabulates_the_lag_against_gain_and_speed_beside_the_theory(
        tmp_path, client):
    import pandas as pd
    from matplotlib.image import imread

    from diagrams.sweep.summary import draw_tracking_lag
    out = tmp_path / "lag"
    assert main(["sweep", "tracking-lag", "--scheduler", client.scheduler.address,
                 "--out", str(out), "--quiet"]) == 0
    table = pd.read_csv(out / "runs.csv")
    assert len(table) == 18 and set(table["status"]) == {"tracked"}
    # The theory's lag: fx V / (gain Z) at the goal, 0.75 m away at fx 800.
    speed = table["target_motion.constant_velocity.linear"].map(lambda text: json.loads(text)[0])
    np.testing.assert_allclose(table["tracking_lag_theory_px"],
                               FX * speed / (table["controller.gain"] * 0.75), rtol=1e-12)
    proportional = table[table["controller.feedforward"] == "none"]
    np.testing.assert_allclose(proportional["tracking_error_rms_px"],
                               proportional["tracking_lag_theory_px"], rtol=0.005)
    kalman = table[table["controller.feedforward"] == "kalman"]
    assert (kalman["tracking_error_rms_px"] < 0.005 * kalman["tracking_lag_theory_px"]).all()
    # The page's figure plots these rows on the theory's line.
    figure = draw_tracking_lag(table)
    points = {tuple(offset) for collection in figure.axes[0].collections
              for offset in collection.get_offsets()}
    assert points == set(zip(table["tracking_lag_theory_px"], table["tracking_error_rms_px"]))
    line = figure.axes[0].lines[0]
    np.testing.assert_allclose(line.get_xdata(), line.get_ydata())
    assert imread(out / "tracking_lag.png").std() > 0.01
    assert "tracking_lag.png" in (out / "report.html").read_text()
