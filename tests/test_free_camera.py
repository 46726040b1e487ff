"""Closed-loop checks of the free-flying camera diagram (chapter 7, section 7.2)."""

import math

import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from conftest import example_7_1
from diagrams.outputs.summary import summary
from diagrams.studies import table_7_1
from diagrams.run.runner import run, run_loop
from diagrams.sweep.engines import batch_run
from diagrams.scenarios.free_camera import FreeCameraScenario, build_free_camera
from diagrams.scenarios.registry import load_scenario
from ibvs.batch import simulate_batch
from ibvs.textbook_ode import initial_conditions, textbook_closed_loop


@pytest.fixture(scope="module")
def default_run():
    return run(FreeCameraScenario())


def test_default_scenario_converges_to_the_desired_pose(default_run):
    metrics = default_run.metrics
    assert metrics["status"] == "converged"
    assert metrics["final_error_norm"] < 1e-6
    np.testing.assert_allclose(metrics["camera_pose_final"]["translation"], [0, 0, -0.75],
                               atol=1e-5)
    np.testing.assert_allclose(metrics["camera_pose_final"]["rpy_deg"], 0.0, atol=1e-3)
    # `iterations` of a sampled synthetic run: the sample index of the converged features,
    # whose results the run's monitor reads one sample later.
    assert metrics["sim_time_s"] == pytest.approx((metrics["iterations"] + 1) * 0.04)
    for key in ("wall_time_s", "build_time_s", "max_depth", "min_singular_value",
                "final_error_px"):
        assert metrics[key] > 0


def test_sampled_diagram_matches_the_batch_engine(default_run):
    """Same law, same exact rigid motion: the batch engine's run is the diagram's, sample for
    sample (tests/test_batch.py checks it on random scenarios)."""
    batch = simulate_batch([batch_run(FreeCameraScenario())])
    metrics = default_run.metrics
    assert batch["status"][0] == metrics["status"] == "converged"
    assert batch["iterations"][0] == metrics["iterations"]
    assert batch["final_error_norm"][0] == pytest.approx(metrics["final_error_norm"], rel=1e-9)
    for name in ("final_position_error_m", "final_rotation_error_deg"):
        assert batch[name][0] == pytest.approx(metrics[name], rel=1e-6, abs=1e-12), name
    # Converged to 1e-6 in the image: the camera is at its desired pose, to within what that
    # error allows at 0.5 m (a micrometre, a ten-thousandth of a degree).
    assert 0 < metrics["final_position_error_m"] < 2e-6
    assert metrics["final_rotation_error_deg"] < 1e-4
    norms = default_run.series["error_norm"]
    assert norms[-1] < 1e-6 <= norms[-2]  # `iterations` is the first sample below tolerance
    assert np.all(np.diff(norms) < 0)  # monotone decay, as e' = -lambda e promises


def test_three_points_continuous_law_decays_exactly_exponentially():
    """With 3 points L_sys is square, L L^+ = I, and Theorem 7.2 gives e(t) = e(0) exp(-lt)."""
    scenario = FreeCameraScenario(target_points=[[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0],
                                                 [0.0, 0.12, 0.0]])
    scenario.controller.period = 0.0
    scenario.controller.gain = 0.8
    scenario.max_time = 5.0
    result = run(scenario)
    t, norms = result.series["t"], result.series["error_norm"]
    np.testing.assert_allclose(norms, norms[0] * np.exp(-0.8 * t), rtol=1e-6)


@pytest.mark.slow  # a few seconds: out of `make test-fast`
@pytest.mark.parametrize("name, X_CfC0", [
    ("example-7.1", RigidTransform(RotationMatrix.MakeZRotation(math.pi / 4))),
    ("example-7.2", RigidTransform(RotationMatrix.MakeXRotation(math.pi / 4),
                                   [0, 8 / math.sqrt(2), 8 - 8 / math.sqrt(2)])),
])
def test_continuous_diagram_follows_the_textbook_ode(name, X_CfC0):
    scenario = load_scenario(name)
    points_Cf = np.array([[4, 4, 8], [4, -4, 8], [-4, -4, 8], [-4, 4, 8.0]])
    R_f0 = X_CfC0.rotation().matrix().T
    e0, u0, X0, u_star = initial_conditions(points_Cf, R_f0, X_CfC0.translation())
    np.testing.assert_allclose(u_star, [0.5, 0.5, 0.5, -0.5, -0.5, -0.5, -0.5, 0.5])
    ode = textbook_closed_loop(points_Cf, R_f0, X_CfC0.translation(), gain=1.0, t_final=4.0,
                               dt=1e-3, record_every=1)
    scenario.max_time = 4.0
    recorded = run(scenario).series
    np.testing.assert_allclose(recorded["p_CP"][0], X0, atol=1e-12)
    X_ode = np.stack([np.interp(recorded["t"], ode.t, ode.X[:, i, j])
                      for i in range(4) for j in range(3)], axis=1).reshape(-1, 4, 3)
    np.testing.assert_allclose(recorded["p_CP"], X_ode, atol=1e-5)
    np.testing.assert_allclose(ode.e, ode.u - u_star, atol=1e-9)  # the book's redundant state


@pytest.mark.slow
def test_table_7_1_trend_continuous_law():
    rows = table_7_1(load_scenario("example-7.1"))
    ranges = [row["max_range"] for row in rows]
    sigmas = [row["min_singular_value"] for row in rows]
    assert all(row["status"] == "converged" for row in rows)
    assert 8.0 < ranges[0] < 9.0 and ranges[-1] > 300
    assert np.all(np.diff(ranges) > 0) and np.all(np.diff(sigmas) < 0)
    assert sigmas[0] / sigmas[-1] > 1e4


def near_pi(angle, interaction):
    scenario = example_7_1(angle)
    scenario.controller.period = 0.04
    scenario.controller.gain = 0.25
    scenario.controller.interaction = interaction
    return run(scenario).metrics


@pytest.mark.slow
def test_near_pi_mean_converges_in_place_while_current_retreats():
    mean = near_pi(0.99 * math.pi, "mean")
    current = near_pi(0.99 * math.pi, "current")
    assert mean["status"] == "converged" and mean["max_depth"] < 8.1
    assert current["status"] == "converged" and current["max_depth"] > 300


def test_exactly_pi_mean_stalls_and_current_diverges():
    mean = near_pi(math.pi, "mean")
    assert mean["status"] == "stalled"
    assert mean["max_depth"] == pytest.approx(8.0) and mean["final_error_norm"] > 1.0
    current = near_pi(math.pi, "current")
    assert current["status"] == "diverged" and current["max_depth"] > 1000 * 8.0


@pytest.fixture(scope="module")
def rendered_run():
    scenario = FreeCameraScenario()
    scenario.camera.kind = "rendered"
    scenario.controller.tolerance_px = 0.5
    return run(scenario)


@pytest.mark.slow
def test_rendered_free_camera_converges_below_half_a_pixel(rendered_run):
    metrics = rendered_run.metrics
    assert metrics["status"] == "converged"
    n = 4
    assert metrics["final_error_px"] / math.sqrt(n) < 0.5  # RMS over the points
    # Truth, not just what the extractor believes: the camera reached the desired pose.
    np.testing.assert_allclose(metrics["camera_pose_final"]["translation"], [0, 0, -0.75],
                               atol=2e-3)
    assert metrics["detection_error_px"] < 0.2
    assert metrics["frames_rendered"] == metrics["iterations"] + 1  # frames 0 .. k
    assert 0 < metrics["extract_time_s"] < metrics["render_time_s"] < metrics["wall_time_s"]


@pytest.mark.slow
def test_rendered_example_7_2_geometry_converges():
    """The book's Example 7.2 scaled by 1/20 (0.4 m square at 0.4 m, tilted 45 degrees) for a
    640 x 480 camera with f = 300 px: the steep initial view tests the acquisition."""
    scenario = load_scenario("example-7.2-rendered")
    metrics = run(scenario).metrics
    assert metrics["status"] == "converged"
    assert metrics["final_error_px"] / 2.0 < 0.5  # RMS over the 4 points
    np.testing.assert_allclose(metrics["camera_pose_final"]["translation"], [0, 0, -0.4],
                               atol=3e-3)
    assert metrics["detection_error_px"] < 0.5


def test_controller_convergence_flag_matches_the_run_status(default_run):
    """The IbvsController's `converged` output rises at the sample where the run's status
    became `converged` (the same ConvergenceTest), not before."""
    from pydrake.systems.analysis import Simulator
    loop = build_free_camera(FreeCameraScenario())
    simulator = Simulator(loop.diagram)
    controller_context = loop.controller.GetMyContextFromRoot(simulator.get_context())
    flag = loop.controller.GetOutputPort("converged")
    k = default_run.metrics["iterations"]
    simulator.AdvanceTo((k - 1) * 0.04 + 0.01)  # holds the evaluation of sample k - 1
    assert flag.Eval(controller_context)[0] == 0.0
    simulator.AdvanceTo(k * 0.04 + 0.01)  # holds sample k's
    assert flag.Eval(controller_context)[0] == 1.0


def test_points_leaving_the_image_end_the_run_after_the_grace_time():
    scenario = FreeCameraScenario(lost_grace_time=0.4)
    # Shifted sideways so that two of the four points are outside the image from the start.
    scenario.camera_pose_initial = Transform(RigidTransform([0.35, 0.0, -0.75]))
    metrics = run(scenario).metrics
    assert metrics["status"] == "features_lost"
    assert metrics["sim_time_s"] == pytest.approx(0.4, abs=0.081)
    # Two points seen at the end: no final error is measured (none is reported as 0).
    assert metrics["final_visible_points"] == 2
    assert metrics["final_error_norm"] is None and metrics["final_error_px"] is None


def test_max_depth_is_over_points_in_front_of_the_camera():
    """A camera that starts past the board sees every point behind it: no depth to report."""
    scenario = FreeCameraScenario(lost_grace_time=0.0, max_time=0.2)
    scenario.camera_pose_initial = Transform(RigidTransform([0.0, 0.0, 1.0]))
    metrics = run(scenario).metrics
    assert metrics["status"] == "features_lost" and metrics["max_depth"] is None
    assert "final error n/a px; max depth n/a" in summary(metrics)


@pytest.mark.slow
def test_rendered_run_waits_for_its_first_frame_and_keeps_its_frames_aligned():
    """No `features_lost` before the first frame even with no grace time, and a period that
    does not survive 1/(1/T) keeps one record per frame."""
    scenario = FreeCameraScenario(lost_grace_time=0.0, max_time=0.5)
    scenario.camera.kind = "rendered"
    scenario.controller.period = 0.013
    result = run(scenario)
    assert result.metrics["status"] == "max_time"
    t = result.series["t"]
    # One record per frame; the last frame (t = 0.494) would be recorded at t = 0.507.
    assert len(t) == result.metrics["frames_rendered"] - 1
    np.testing.assert_allclose(np.diff(t), 0.013, atol=1e-9)
    assert result.metrics["detection_error_px"] < 0.2


def test_a_rendered_camera_stops_on_half_a_pixel_unless_told_otherwise():
    scenario = FreeCameraScenario()
    assert scenario.resolve().convergence.tolerance_px == 0
    scenario.camera.kind = "rendered"
    assert scenario.resolve().convergence.tolerance_px == 0.5
    scenario.controller.tolerance_px = 0.2
    assert scenario.resolve().convergence.tolerance_px == 0.2


@pytest.mark.slow  # a few seconds: out of `make test-fast`
@pytest.mark.parametrize("kind", ["synthetic", "rendered"])
def test_a_failure_during_the_run_ends_it_with_status_error_and_its_records(kind, tmp_path):
    from diagrams.outputs.plots import write_figures
    scenario = FreeCameraScenario()
    scenario.camera.kind = kind
    loop = build_free_camera(scenario)
    step, calls = loop.law.step, []

    def failing_step(*args, **kwargs):
        calls.append(1)
        if len(calls) > 10:
            raise np.linalg.LinAlgError("Singular matrix")
        return step(*args, **kwargs)

    loop.law.step = failing_step  # the controller evaluates the law once per sample
    result = run_loop(loop)
    assert result.status == "error"
    assert result.metrics["error"] == "LinAlgError: Singular matrix"
    assert 0 < len(result.series["t"]) <= 10 and result.metrics["final_error_px"] > 0
    assert result.metrics["camera_pose_final"] is not None
    assert "LinAlgError" in summary(result.metrics)
    assert len(write_figures(result.series, result.metrics, tmp_path)) == 5


def test_a_run_that_recorded_nothing_still_reports(tmp_path):
    from diagrams.outputs.plots import write_figures
    scenario = FreeCameraScenario(max_time=0.02)  # before the first rendered frame is reported
    scenario.camera.kind = "rendered"
    result = run(scenario)
    assert result.status == "max_time" and len(result.series["t"]) == 0
    assert write_figures(result.series, result.metrics, tmp_path) == []
    assert "final error n/a px; max depth n/a; min singular value n/a" in summary(result.metrics)
