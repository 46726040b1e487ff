"""What real arms impose (`arm_control`): on a redundant 7-joint arm the test writes (the gantry
of test_own_robot with a tool spin of +-0.1 rad, which the pseudo-inverse drives into its
limit), the pseudo-inverse halts and ends `joint_limit` without crossing the margin, joint-limit
avoidance and the QP converge within the bounds; on a gantry with a Z-Y-Z wrist that starts
near its singularity (pitch 0, also the goal), singularity scaling slows and stops the arm
(`singular`) while the damped and QP solvers converge within the speed limits; and the
solvers' and scalings' algebra on their own."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.multibody.plant import MultibodyPlant

from diagrams.cli.main import main
from diagrams.plants.robots import add_robot
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.systems.twist_to_joints import CameraTwistToJointTrajectory
from ibvs.arm_control import (ArmControl, Damping, approaching_singularity, classic_projection,
                              condition_number, damped_least_squares, large_projection,
                              posture_task, singularity_scale)
from test_own_robot import BASE_POSE, JOINTS, Q0, gantry_urdf

SPIN = ("spin", "revolute", "tool", "spin", "0 0 1", -0.1, 0.1, 50)
# The wrist yaw (z), pitch (y), roll (z): singular at pitch 0, where the camera looks down.
ZYZ = JOINTS[:5] + (("roll", "revolute", "pitch", "tool", "0 0 1", -3.1, 3.1, 50),)


@pytest.fixture
def redundant(tmp_path, monkeypatch):
    """The 7-joint gantry's `robot:` section."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    folder = tmp_path / "redundant"
    return {"model": gantry_urdf(folder, joints=JOINTS + (SPIN,)),
            "packages": {"gantry": str(folder)}, "flange_frame": "spin", "q0": Q0 + [0.0],
            "base_pose": BASE_POSE}


@pytest.fixture
def near_singular(tmp_path, monkeypatch):
    """The Z-Y-Z gantry's `robot:` section, starting 0.15 rad from its wrist singularity."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    folder = tmp_path / "zyz"
    return {"model": gantry_urdf(folder, joints=ZYZ), "packages": {"gantry": str(folder)},
            "flange_frame": "tool", "q0": [-0.45, -0.1, 0.8, 0.4, 0.15, -0.1],
            "base_pose": BASE_POSE}


def run_arm(robot: dict, arm_control: dict, camera: str = "synthetic"):
    return run(load_scenario("eye-in-hand", scenario_text=yaml.safe_dump(
        {"robot": robot, "camera": {"kind": camera}, "arm_control": arm_control})))


def test_the_pseudo_inverse_halts_at_the_margin_and_ends_joint_limit(redundant):
    result = run_arm(redundant, {"joint_limit_margin_deg": 1.0, "joint_limit_time": 0.5})
    metrics, spin = result.metrics, result.series["q"][:, 6]
    assert metrics["status"] == "joint_limit"
    bound = 0.1 - math.radians(1.0)
    assert spin.max() == pytest.approx(bound, abs=1e-4)  # the halt holds it at the margin,
    assert metrics["min_joint_limit_margin_deg"] > 1.0 - 0.01  # up to the joints' tracking
    assert metrics["final_error_px"] > 50  # far from the goal


@pytest.mark.parametrize("smoothing, kept", [("butterworth", 1.0 - 0.01), ("ruckig", 0.95)])
def test_a_smoothing_stage_keeps_the_margin(redundant, smoothing, kept):
    """Butterworth's command is a weighted mean of the commands (all weights > 0): it never
    passes the bound they stop at (to the joints' tracking, 0.01 deg). Ruckig closes its gap
    to them and slows towards a bound so as to stop before it, from rest in acceleration: its
    jerk-limited braking from an accelerating state costs a little more (0.98 deg of 1 kept
    with acceleration 20 rad/s^2, jerk 2000 rad/s^3)."""
    result = run(load_scenario("eye-in-hand", scenario_text=yaml.safe_dump({
        "robot": redundant, "camera": {"kind": "synthetic"},
        "arm_control": {"joint_limit_margin_deg": 1.0, "joint_limit_time": 0.5,
                        "smoothing": smoothing},  # Ruckig's limits, which it keeps:
        **({"driver_limits": {"acceleration": [20.0] * 7, "jerk": [2000.0] * 7}}
           if smoothing == "ruckig" else {})})))
    spin = result.series["q"][:, 6]
    assert result.metrics["status"] == "joint_limit"
    if smoothing == "ruckig":
        assert result.metrics["driver_limit_exceeded"] is None
    assert spin.max() < 0.1 - math.radians(kept)
    assert result.metrics["min_joint_limit_margin_deg"] > kept


@pytest.mark.slow  # arm runs
@pytest.mark.parametrize("arm_control", [
    {"secondary": {"joint_limit_avoidance": {}}, "joint_limit_margin_deg": 1.0},
    {"secondary": {"joint_limit_avoidance": {}, "projection": "large"},
     "joint_limit_margin_deg": 1.0},
    {"solver": "qp", "joint_limit_margin_deg": 1.0}],
    ids=["avoidance", "avoidance, large projection", "qp"])
def test_avoidance_and_the_qp_converge_within_the_bounds(redundant, arm_control):
    result = run_arm(redundant, arm_control)
    metrics, q = result.metrics, result.series["q"]
    assert metrics["status"] == "converged", metrics["status"]
    assert metrics["min_joint_limit_margin_deg"] > 1.0 - 0.01
    assert q[:, 3].min() < 0.15  # the base yaw took over the spin's share of the turn
    assert result.series["condition_number"].shape == (len(q),)


@pytest.mark.slow  # arm runs
@pytest.mark.parametrize("solver", ["pseudo-inverse", "qp"])
def test_a_posture_task_takes_the_arm_to_its_posture_in_the_null_space(redundant, solver):
    # The goal's camera pose with the base yaw doing all the turning and the spin at 0.
    posture = [-0.5, -0.15, 0.5, 0.0, 0.0, 0.0, 0.0]
    result = run_arm(redundant, {"solver": solver, "secondary": {"posture": {"q": posture}}})
    spin = result.series["q"][:, 6]
    assert result.metrics["status"] == "converged"
    assert abs(spin[-1]) < 0.01 and np.abs(spin).max() < 0.07  # not to its limit, 0.1


@pytest.mark.slow
def test_avoidance_converges_on_the_rendered_camera(redundant):
    metrics = run_arm(redundant, {"secondary": {"joint_limit_avoidance": {}}},
                      "rendered").metrics
    assert metrics["status"] == "converged", metrics["status"]
    assert metrics["min_joint_limit_margin_deg"] > 0


def test_singularity_scaling_slows_then_stops_the_arm(near_singular):
    result = run_arm(near_singular, {"singularity": {}})
    metrics, series = result.metrics, result.series
    assert metrics["status"] == "singular"
    assert 17 < metrics["max_condition_number"] <= 30
    assert metrics["min_velocity_scale"] < 0.1
    # The scale falls as the condition number rises past 17 (MoveIt's lower threshold).
    rising = series["condition_number"] > 17
    assert np.all(series["velocity_scale"][~rising] == 1.0)
    assert np.all(series["velocity_scale"][rising] < 1.0)
    # Approaching all the way: the scale on the approach ramp, falling at every sample (a
    # test that mistook the approach for a retreat made it jump up onto the leaving ramp).
    assert np.all(np.diff(series["condition_number"][rising]) > 0)
    assert np.all(np.diff(series["velocity_scale"][rising]) < 0)


@pytest.mark.slow  # arm runs
@pytest.mark.parametrize("solver", ["damped", "qp"])
def test_damped_and_qp_cross_the_singularity_within_the_speed_limits(near_singular, solver):
    result = run_arm(near_singular, {"solver": solver})
    metrics = result.metrics
    assert metrics["status"] in ("converged", "singular"), metrics["status"]
    assert metrics["max_condition_number"] > 1000  # the goal is at the singularity
    assert np.abs(result.series["v"]).max() <= 2.0 * 1.02  # the model's 2 rad/s (m/s)


@pytest.mark.slow  # arm runs
def test_velocity_scale_bounds_every_joint_keeping_the_direction(near_singular):
    result = run_arm(near_singular, {"velocity_scale": 0.1})
    assert result.metrics["status"] == "converged"
    assert np.abs(result.series["v"]).max() <= 0.2 * 1.05  # 0.1 of 2 rad/s, up to tracking
    assert result.metrics["min_velocity_scale"] < 1.0


def layer_on(robot: dict, control: ArmControl) -> tuple:
    plant = MultibodyPlant(0.0)
    config = load_scenario("eye-in-hand", scenario_text=yaml.safe_dump({"robot": robot})).robot
    arm = add_robot(plant, config)
    plant.Finalize()
    q0 = np.asarray(robot["q0"])
    return CameraTwistToJointTrajectory(plant, arm.tool, q0, 1e-3, control), q0


def test_the_qp_equals_the_pseudo_inverse_when_no_bound_acts(redundant):
    twist = np.array([0.02, -0.01, 0.03, 0.05, 0.0, -0.1])
    qp, q0 = layer_on(redundant, ArmControl(solver="qp"))
    exact, _ = layer_on(redundant, ArmControl(damping=Damping(constant=0.0)))
    np.testing.assert_allclose(qp.joint_velocity_command(q0, twist)[0],
                               exact.joint_velocity_command(q0, twist)[0], atol=1e-9)


def test_the_qp_keeps_the_models_acceleration_limits(redundant):
    # The gantry's joints given 0.5 rad/s^2 (m/s^2) in the URDF (drake:acceleration): from
    # rest, each command changes by at most 0.5 times the command period (1 ms) per joint.
    path = Path(redundant["model"])
    path.write_text(path.read_text().replace(
        '<robot name="gantry">', '<robot name="gantry" xmlns:drake="http://drake.mit.edu">')
        .replace('velocity="2"/>', 'velocity="2" drake:acceleration="0.5"/>'))
    qp, q0 = layer_on(redundant, ArmControl(solver="qp"))
    twist = np.array([0.2, -0.1, 0.3, 0.5, 0.0, -1.0])
    commands = [np.zeros(7)]
    for _ in range(3):
        commands.append(qp.joint_velocity_command(q0, twist, previous=commands[-1])[0])
    steps = np.abs(np.diff(commands, axis=0))
    assert steps.max() <= 0.5e-3 * (1 + 1e-6) and steps.max() > 0.4e-3
    free, _ = layer_on(redundant | {"model": gantry_urdf(path.parent / "free",
                                                          joints=JOINTS + (SPIN,))},
                       ArmControl(solver="qp"))
    assert np.abs(free.joint_velocity_command(q0, twist, previous=np.zeros(7))[0]).max() > 0.01


def test_damped_least_squares_is_the_pseudo_inverse_far_from_singularities():
    rng = np.random.default_rng(4)
    J, x = rng.normal(size=(6, 7)), rng.normal(size=6)
    assert np.linalg.svd(J, compute_uv=False)[-1] > 0.05
    np.testing.assert_allclose(damped_least_squares(J, x, 0.05, 0.1)[0], np.linalg.pinv(J) @ x,
                               atol=1e-12)
    J[:, :] = np.outer(J[:, 0], np.ones(7)) + 1e-6 * J  # nearly rank one
    # sigma / (sigma^2 + mu^2) <= 1 / (2 mu) = 5 with mu = 0.1; the pseudo-inverse's is 1e6.
    assert np.linalg.norm(damped_least_squares(J, x, 0.05, 0.1)[0]) <= 5 * np.linalg.norm(x)
    assert np.linalg.norm(np.linalg.pinv(J) @ x) > 1e4 * np.linalg.norm(x)


def test_singularity_scale_is_moveits_ramp():
    # MoveIt Servo's defaults: 17, 30, leaving multiplier 2 (its ramp ends at 17 + 13 * 2).
    assert singularity_scale(10, True, 17, 30, 2) == 1.0
    assert singularity_scale(23.5, True, 17, 30, 2) == pytest.approx(0.5)
    assert singularity_scale(23.5, False, 17, 30, 2) == pytest.approx(0.75)
    assert singularity_scale(30, False, 17, 30, 2) == 0.0


def test_a_command_approaches_a_singularity_when_it_raises_the_condition_number():
    def jacobian(q):  # a planar two-link arm of unit links: singular when stretched, q1 = 0
        return np.array([[-math.sin(q[0]) - math.sin(q[0] + q[1]), -math.sin(q[0] + q[1])],
                         [math.cos(q[0]) + math.cos(q[0] + q[1]), math.cos(q[0] + q[1])]])
    def condition_at(q):
        return condition_number(jacobian(q))
    q = np.array([0.3, 0.4])
    condition = condition_at(q)
    assert approaching_singularity(condition, condition_at, q, np.array([0.0, -0.5]))  # stretch
    assert not approaching_singularity(condition, condition_at, q, np.array([0.0, 0.5]))
    assert not approaching_singularity(condition, condition_at, q, np.zeros(2))  # at rest


def test_the_projections_keep_the_task():
    rng = np.random.default_rng(5)
    J, e = rng.normal(size=(6, 7)), rng.normal(size=6)
    P = classic_projection(J)
    np.testing.assert_allclose(J @ P, 0.0, atol=1e-12)
    np.testing.assert_array_equal(large_projection(P, J.T @ e, 0.05, 0.1, 0.7), P)  # < e0
    large = large_projection(P, J.T @ e, 1.0, 0.1, 0.7)  # > e1: only |e| must not change
    np.testing.assert_allclose((J.T @ e) @ large, 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(large) == 6
    q = rng.normal(size=7)
    np.testing.assert_allclose(J @ posture_task(q, np.zeros(7), 0.5, P), 0.0, atol=1e-12)


@pytest.mark.parametrize("change, message", [
    ({"solver": "newton"}, "arm_control.solver: must be one of pseudo-inverse, damped, qp"),
    ({"secondary": {"projection": "huge"}},
     "arm_control.secondary.projection: must be one of classic, large"),
    ({"singularity": {"lower_condition": 30, "hard_condition": 20}},
     "arm_control.singularity.hard_condition: must be > lower_condition"),
    ({"velocity_scale": 1.5}, "arm_control.velocity_scale: must be at most 1"),
    ({"velocity_scale": 0}, "arm_control.velocity_scale: must be > 0"),
    ({"secondary": {"joint_limit_avoidance": {"gain": -1}}},
     "arm_control.secondary.joint_limit_avoidance.gain: must be > 0"),
    ({"joint_limit_margin_deg": 6.0}, "arm_control.joint_limit_margin_deg: must leave a range"),
    ({"solver": "damped", "form": "direct"}, "arm_control.solver: must be pseudo-inverse"),
    ({"secondary": {"posture": {"gain": 1.0e12}}},
     "arm_control.secondary.posture.gain: must be at most 10000 /s (got 1e+12)"),
    ({"secondary": {"posture": {"q": [-0.5, -0.15, 0.5, 0.0, 0.0, 0.0, 9.0]}}},
     "arm_control.secondary.posture.q[6]: must be within the joint's limits [-0.1, 0.1] "
     "(got 9)"),
])
def test_bad_arm_control_is_one_line_naming_the_field(redundant, change, message, capsys,
                                                      tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"robot": redundant, "arm_control": change}))
    assert main(["eye-in-hand", "--config", str(path), "--camera", "synthetic", "-q",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_a_secondary_task_needs_redundancy(capsys, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"arm_control": {"secondary": {"posture": {}}}}))
    assert main(["eye-in-hand", "--config", str(path), "--camera", "synthetic", "-q",
                 "--out", str(tmp_path / "out")]) == 2
    assert "arm_control.secondary: needs an arm with more than 6 joints (a null space; this " \
           "arm has 6)" in capsys.readouterr().err


def test_the_older_names_still_work_and_not_with_the_new_ones(capsys, tmp_path):
    scenario = load_scenario("eye-in-hand", scenario_text="ibvs_form: direct\n"
                                                          "resolved_rate_damping: 0.0\n")
    control = scenario.resolve().arm_control
    assert control.form == "direct" and control.damping.constant == 0.0
    path = tmp_path / "s.yaml"
    path.write_text("joint_limit_time: 0.5\narm_control: {joint_limit_time: 2.0}\n")
    assert main(["eye-in-hand", "--config", str(path), "-q"]) == 2
    assert "joint_limit_time: give joint_limit_time or arm_control.joint_limit_time, not " \
           "both" in capsys.readouterr().err


@pytest.mark.slow  # arm runs
def test_the_run_page_shows_the_joints_against_their_limits_and_margins(redundant, tmp_path):
    import cv2

    from diagrams.outputs.plots import write_figures

    result = run_arm(redundant, {"secondary": {"joint_limit_avoidance": {}},
                                 "joint_limit_margin_deg": 1.0})
    paths = {path.name: path for path in write_figures(result.series, result.metrics, tmp_path)}
    image = cv2.imread(str(paths["arm_control.png"]))
    # The spin's margin (tab:orange at alpha 0.3 on white: BGR (182, 216, 255)) is drawn.
    orange = np.all(np.abs(image.astype(int) - [182, 216, 255]) < 6, axis=2)
    assert orange.sum() > 500
    np.testing.assert_allclose(result.series["joint_bounds"][6], [-0.1 + math.radians(1),
                                                                  0.1 - math.radians(1)])


PANDA_SETTINGS = {
    "damped": {"solver": "damped"},
    "qp": {"solver": "qp"},
    "avoidance, posture, large projection": {"secondary": {
        "joint_limit_avoidance": {}, "posture": {}, "projection": "large"}},
    "singularity scaling": {"singularity": {}},
    "velocity scale": {"velocity_scale": 0.2},
}


@pytest.mark.slow
@pytest.mark.parametrize("arm_control", PANDA_SETTINGS.values(), ids=PANDA_SETTINGS)
def test_every_setting_servos_the_panda(arm_control):
    result = run(load_scenario("panda-eye-in-hand", overrides={
        "camera.kind": "synthetic", "arm_control": arm_control}))
    metrics = result.metrics
    assert metrics["status"] == "converged", metrics["status"]
    assert metrics["min_joint_limit_margin_deg"] > 0
    if "velocity_scale" in arm_control:
        limits = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # Franka's, rad/s
        assert np.all(np.abs(result.series["v"]).max(axis=0) <= 0.2 * limits * 1.05)
    if "singularity" in arm_control:  # its J_c starts at a condition number of 20 (> 17)
        assert metrics["min_velocity_scale"] < 0.9


@pytest.mark.slow
def test_the_qp_servos_the_panda_on_the_rendered_camera():
    metrics = run(load_scenario("panda-eye-in-hand", overrides={
        "arm_control": {"solver": "qp", "joint_limit_margin_deg": 5.0}})).metrics
    assert metrics["status"] == "converged", metrics["status"]
    assert metrics["min_joint_limit_margin_deg"] > 5.0 - 0.01
