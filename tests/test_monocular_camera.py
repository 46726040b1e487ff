"""A real monocular camera in the closed loop: estimated depth, calibration error, lens
distortion, latency, a smooth start and acceleration limits. The synthetic camera checks each
exactly and fast; the rendered eye-in-hand main job (slow) checks the acceptance numbers."""

import math

import numpy as np
import pytest

from diagrams.notebook import load_scenario, run_scenario
from cameras.synthetic import SyntheticPointCamera
from diagrams.scenarios.loop import RunHook
from pydrake.math import RigidTransform
from diagrams.scenarios.registry import build as build_scenario
from ibvs.depth_estimation import DEPTH_STATUSES

HAND_EYE_2_DEG = ("controller: {camera_mount: {translation: [0, 0, 0.05], "
                  "rotation: !Rpy {deg: [2.0, 0, 0]}}}")
SYNTHETIC = {"camera.kind": "synthetic"}


def largest_depth_error(result, start: int = 0) -> float:
    error = np.where(result.series["visible"], np.abs(result.series["depth_error"]), 0.0)
    return float(error[start:].max())


def twist_steps(result) -> np.ndarray:
    """The change of the camera twist at each sample, the first from rest."""
    twist = result.series["twist"]
    return np.linalg.norm(np.diff(np.vstack([np.zeros(6), twist]), axis=0), axis=1)


@pytest.mark.parametrize("method", ["least_squares", "observer"])
def test_corke_classic_example_converges_with_estimated_depth_from_1_m(method):
    exact = run_scenario("corke-ibvs")
    result = run_scenario("corke-ibvs", {"extractor.depth_source": "estimated",
                                         "extractor.depth_estimator": method,
                                         "extractor.constant_depth": 1.0})
    assert exact.status == result.status == "converged"
    assert result.metrics["final_error_px"] < 0.5
    assert result.series["depth_error"][0].min() < -0.8  # the guess: 1 m for 6 m
    assert result.metrics["depth_error_final"] < 0.01
    assert result.metrics["iterations"] <= 1.15 * exact.metrics["iterations"]


@pytest.mark.parametrize("method", ["least_squares",
                                    pytest.param("observer", marks=pytest.mark.slow)])
@pytest.mark.slow
def test_the_synthetic_arm_estimates_its_depth_from_the_measured_joints(method):
    # A point near the focus of expansion moves little in the image: the two-frame estimate
    # must judge its parallax by what it measured, not by the wrong guess (it once kept the
    # guess all run and never converged).
    result = run_scenario("eye-in-hand", {**SYNTHETIC, "extractor.depth_source": "estimated",
                                          "extractor.depth_estimator": method,
                                          "extractor.constant_depth": 1.14})
    assert result.status == "converged"
    assert result.metrics["depth_error_at_1s"] < 0.01
    assert result.metrics["depth_error_final"] < 0.005


def test_constant_depth_on_the_synthetic_camera_is_what_the_law_reads():
    result = run_scenario("corke-ibvs", {"extractor.depth_source": "constant",
                                         "extractor.constant_depth": 2.0})
    assert result.status == "converged"
    seen = result.series["visible"]
    assert np.all(result.series["depths"][seen] == 2.0)
    assert result.metrics["depth_error_final"] == pytest.approx(1.0, abs=0.02)  # 2 m for 1 m


@pytest.mark.slow
def test_the_estimator_says_when_the_motion_gives_no_depth():
    # The camera turns about its optical axis, retreating a little along it: too little
    # parallax for depth, so the observer carries its guess (exact here) along and says so.
    text = ("camera_pose_initial: {translation: [0, 0, -0.75], rotation: !Rpy {deg: [0, 0, "
            "30]}}\nextractor: {depth_source: estimated, constant_depth: 0.75}")
    result = run_scenario(load_scenario("visp-4pts", None, text))
    assert result.status == "converged"
    statuses = result.series["depth_status"]
    assert set(statuses[1:]) == {DEPTH_STATUSES.index("holding")}
    assert result.metrics["depth_frames_holding"] == len(statuses)
    assert result.metrics["depth_error_final"] < 1e-3


def test_intrinsics_the_controller_believes_are_values_or_relative_errors():
    scenario = load_scenario("eye-in-hand", {"controller.intrinsics.fx_error": 0.1,
                                             "controller.intrinsics.cy": 250.0})
    resolved = scenario.resolve()
    believed, camera = resolved.believed, resolved.camera
    assert believed.fx == pytest.approx(1.1 * camera.fx) and believed.fy == camera.fy
    assert believed.cx == camera.cx and believed.cy == 250.0
    assert resolved.believed_distortion == (0.0,) * 5
    # The desired image is the same pixels, read through the wrong intrinsics.
    s_true = load_scenario("eye-in-hand").resolve().law.s_desired
    np.testing.assert_allclose(believed.normalized_to_pixel(resolved.law.s_desired),
                               camera.normalized_to_pixel(s_true), atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("overrides, text", [
    ({"controller.intrinsics.fx_error": 0.1, "controller.intrinsics.fy_error": 0.1}, None),
    ({"controller.intrinsics.cx": 324.5}, None),
    ({}, HAND_EYE_2_DEG),
])
def test_the_synthetic_arm_converges_to_the_desired_image_under_calibration_error(
        overrides, text):
    result = run_scenario(load_scenario("eye-in-hand", {**SYNTHETIC, **overrides}, text))
    assert result.status == "converged"
    assert result.metrics["final_error_px"] < 0.5


@pytest.mark.slow
def test_the_wrong_intrinsics_change_the_loop_not_the_goal():
    exact = run_scenario("eye-in-hand", SYNTHETIC)
    wrong = run_scenario("eye-in-hand", {**SYNTHETIC, "controller.intrinsics.fx_error": 0.1})
    assert np.abs(wrong.series["twist"][0] - exact.series["twist"][0]).max() > 1e-3
    # Converged to the same image, so the same pose, to what 0.5 px allows.
    p_exact, p_wrong = (np.asarray(r.metrics["camera_pose_final"]["translation"])
                        for r in (exact, wrong))
    assert np.linalg.norm(p_exact - p_wrong) < 2e-3


@pytest.mark.slow
def test_a_synthetic_lens_the_controller_knows_changes_nothing_and_one_it_ignores_does():
    plain = run_scenario("visp-4pts")
    known = run_scenario("visp-4pts", {"camera.distortion": [-0.2, 0.05, 1e-3, -1e-3, 0.0]})
    ignored = run_scenario("visp-4pts", {"camera.distortion": [-0.2, 0.0, 0.0, 0.0],
                                         "controller.intrinsics.distortion": []})
    assert plain.status == known.status == "converged"
    assert known.metrics["iterations"] == plain.metrics["iterations"]
    np.testing.assert_allclose(known.series["features"], plain.series["features"], atol=1e-9)
    assert np.abs(ignored.series["features"][0] - plain.series["features"][0]).max() > 1e-3


@pytest.mark.parametrize("camera", ["synthetic", pytest.param("rendered",
                                                             marks=pytest.mark.slow)])
def test_a_latency_longer_than_the_grace_time_is_waited_for_not_lost(camera):
    """Until the first delayed frame arrives nothing is measured, which is not a point lost:
    a 1.2 s latency (more than the 1 s grace time) converges."""
    result = run_scenario("visp-4pts" if camera == "synthetic" else "free-camera",
                          {"camera.latency": 1.2, "camera.kind": camera,
                           "controller.tolerance": 1e-4, "max_time": 40.0})
    assert result.status == "converged"
    assert result.metrics["iterations"] > 30  # frame 0 reaches the controller at sample 30


class RawLogs(RunHook):
    """Keeps every logger's raw samples (time-aligned, not paired by image)."""

    def finish(self, loop, root_context) -> dict:
        self.logs = {name: logger.FindLog(root_context).data().T.copy()
                     for name, logger in loop.logs.items()}
        return {}


@pytest.mark.parametrize("frames", [1, 2])
def test_latency_shifts_the_measurement_by_whole_frames(frames):
    hook = RawLogs()
    result = run_scenario("visp-4pts", {"camera.latency": 0.04 * frames}, hooks=[hook])
    assert result.status == "converged"
    n = 4
    exact = hook.logs["exact"][:, :2 * n]  # the image at each sample
    # What reached the controller at sample k is the image of sample k - frames ...
    np.testing.assert_array_equal(hook.logs["features"][frames:], exact[:-frames])
    assert np.all(hook.logs["visible"][:frames] < 0)  # nothing measured before the first
    # ... and the law's error held after sample k (logged at k + 1) is that image's.
    error = hook.logs["controller"][1 + frames:, 6:6 + 2 * n]
    np.testing.assert_allclose(error, exact[:-(1 + frames)] - result.series["desired_features"],
                               atol=1e-15)
    # The records pair each result with the truth when its image was taken.
    p_CP = result.series["p_CP"]
    seen = np.repeat(result.series["visible"], 2, axis=1)
    truth = (p_CP[..., :2] / p_CP[..., 2:]).reshape(len(p_CP), -1)
    np.testing.assert_allclose(result.series["features"][seen], truth[seen], atol=1e-12)


@pytest.mark.slow
def test_one_frame_of_latency_costs_iterations_not_convergence():
    plain = run_scenario("eye-in-hand", SYNTHETIC)
    late = run_scenario("eye-in-hand", {**SYNTHETIC, "camera.latency": 0.04})
    assert plain.status == late.status == "converged"
    assert late.metrics["final_error_px"] < 0.5


@pytest.mark.slow
def test_a_smooth_start_starts_from_rest_and_its_first_steps_are_five_times_smaller():
    plain = run_scenario("eye-in-hand", SYNTHETIC)
    smooth = run_scenario("eye-in-hand", {**SYNTHETIC, "controller.smooth_start": 4.0})
    assert smooth.status == "converged"
    first = int(round(0.2 / 0.04))
    assert np.all(smooth.series["twist"][0] == 0.0)
    assert twist_steps(plain)[:first].max() >= 5 * twist_steps(smooth)[:first].max()
    plain_torque, smooth_torque = (np.abs(r.series["tau"][:first]).max()
                                   for r in (plain, smooth))
    assert smooth_torque < plain_torque


@pytest.mark.parametrize("name, stride, atol", [("visp-4pts", 1, 1e-12),
                                                ("example-7.1", 7, 1e-9)],
                         ids=["sampled", "continuous"])
def test_a_smooth_start_servos_on_the_decaying_offset(name, stride, atol):
    # The law at each record: -lambda pinv(L) (e - e(0) exp(-mu t)), e(0) taken at t = 0 (at
    # the first sample, or at a continuous law's initialization).
    mu = 3.0
    scenario = load_scenario(name, {"controller.smooth_start": mu, "max_time": 0.5})
    result = run_scenario(scenario)
    law = scenario.resolve().law
    series = result.series
    e0 = series["features"][0] - law.s_desired
    for k in range(0, len(series["t"]), stride):
        expected = law.step(series["features"][k], series["depths"][k],
                            error_offset=e0 * math.exp(-mu * series["t"][k])).twist
        np.testing.assert_allclose(series["twist"][k], expected, atol=atol)
    assert np.abs(series["twist"][0]).max() < 1e-12 and np.abs(series["twist"][-1]).max() > 0


@pytest.mark.slow
@pytest.mark.parametrize("limits", [(0.05, 0.0), (0.0, 0.5), (0.05, 0.5)])
def test_acceleration_limits_bound_each_twist_change_and_keep_its_direction(limits):
    linear, angular = limits
    result = run_scenario("visp-4pts", {"controller.max_linear_acceleration": linear,
                                        "controller.max_angular_acceleration": angular})
    plain = run_scenario("visp-4pts")
    assert result.status == "converged"
    twist = np.vstack([np.zeros(6), result.series["twist"]])
    change = np.diff(twist, axis=0) / 0.04
    for limit, part in ((linear, slice(0, 3)), (angular, slice(3, 6))):
        if limit:
            assert np.linalg.norm(change[:, part], axis=1).max() <= limit * (1 + 1e-9)
    # The first change is a scaled copy of the unlimited law's first twist.
    first, unlimited = change[0], plain.series["twist"][0]
    assert abs(first @ unlimited / np.linalg.norm(first) / np.linalg.norm(unlimited) - 1) < 1e-9
    assert result.metrics["iterations"] > plain.metrics["iterations"]


@pytest.mark.parametrize("overrides, message", [
    ({"camera.latency": 0.05}, "camera.latency: must be a whole number of controller.period"),
    ({"camera.latency": -0.04}, "camera.latency: must be >= 0"),
    ({"camera.latency": 0.04, "controller.period": 0.0}, "camera.latency: needs controller.period"),
    ({"extractor.depth_source": "estimated", "controller.period": 0.0},
     "extractor.depth_source: estimated needs controller.period > 0"),
    ({"extractor.depth_estimator": "kalman"}, "extractor.depth_estimator: must be one of"),
    ({"extractor.observer_gain": 0.0}, "extractor.observer_gain: must be > 0"),
    ({"controller.max_linear_acceleration": 1.0, "controller.period": 0.0},
     "controller.max_linear_acceleration: needs period > 0"),
    ({"controller.smooth_start": -1.0}, "controller.smooth_start: must be >= 0"),
    ({"camera.distortion": [0.1, 0.0, 0.0]}, "camera.distortion: must have 0, 4 or 5"),
    ({"controller.intrinsics.distortion": [0.1]}, "controller.intrinsics.distortion: must have"),
    ({"controller.intrinsics.fx_error": -1.0}, "controller.intrinsics.fx_error: must be"),
    ({"controller.intrinsics.fx": 700.0, "controller.intrinsics.fx_error": 0.1},
     "give fx or fx_error, not both"),
    ({"controller.intrinsics.cx": 1e4}, "controller.intrinsics.cx: must lie inside the image"),
    ({"extractor.depth_source": "constant", "controller.period": 0.0},
     "extractor.depth_source: constant needs controller.period > 0"),
    ({"camera.distortion": [-0.8, 0.0, 0.0, 0.0]},
     "camera.distortion: must have an inverse over the whole image"),
])
def test_bad_monocular_settings_name_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        load_scenario("visp-4pts", overrides).validate()


def test_a_lens_sees_only_what_it_inverts_and_the_desired_image_is_where_it_puts_it():
    # Past k1 = -0.3's fold (r = 1.05) a point far outside lands back inside the image.
    scenario = load_scenario("visp-4pts", {"camera.distortion": [-0.3, 0.0, 0.0, 0.0],
                                           "camera.fx": 600.0, "camera.fy": 600.0})
    resolved = scenario.resolve()
    projection = SyntheticPointCamera(np.array([[1.5, 0.0, 1.0], [0.1, 0.0, 1.0]]),
                                      resolved.camera, lens=resolved.synthetic_lens).projection
    context = projection.CreateDefaultContext()
    projection.get_input_port().FixValue(context, RigidTransform())
    visible = projection.get_output_port().Eval(context)[6:8]
    assert visible.tolist() == [0.0, 1.0]
    # A barrel lens pulls a wide target into the image: the desired image is checked there.
    wide = {"target_points": (2.35 * np.array(load_scenario("free-camera").target_points)
                              ).tolist()}
    with pytest.raises(ValueError, match="falls outside"):
        load_scenario("free-camera", wide).validate()
    load_scenario("free-camera", {**wide, "camera.distortion": [-0.4, 0.0, 0.0, 0.0]}
                  ).validate()


@pytest.mark.slow
def test_the_direct_form_keeps_a_memory_of_its_joint_command():
    result = run_scenario("eye-in-hand", {**SYNTHETIC, "ibvs_form": "direct",
                                          "controller.smooth_start": 4.0,
                                          "controller.max_angular_acceleration": 2.0})
    assert result.status == "converged"
    change = np.diff(np.vstack([np.zeros(6), result.series["twist"]]), axis=0)[:, 3:] / 0.04
    assert np.linalg.norm(change, axis=1)[1:].max() < 3.0  # J_c moves between samples


def test_the_free_camera_has_no_hand_eye_transform():
    with pytest.raises(ValueError, match="controller.camera_mount: must not be set for the "
                                         "free camera"):
        load_scenario("visp-4pts", None, HAND_EYE_2_DEG).validate()


# The rendered eye-in-hand main job: the acceptance numbers.

@pytest.fixture(scope="module")
def rendered_main_job():
    return run_scenario("eye-in-hand")


@pytest.mark.slow
def test_the_rendered_main_job_converges_with_estimated_depth_from_a_guess_twice_off(
        rendered_main_job):
    Z0 = rendered_main_job.series["p_CP"][0, :, 2].mean()
    result = run_scenario("eye-in-hand", {"extractor.depth_source": "estimated",
                                          "extractor.constant_depth": 2 * Z0})
    assert result.status == "converged"
    assert result.metrics["sim_time_s"] <= 1.3 * rendered_main_job.metrics["sim_time_s"]
    error_px = result.series["error_px_norm"]
    halved = int(np.argmax(error_px <= error_px[0] / 2))
    assert halved > 0 and largest_depth_error(result, halved) < 0.02
    assert result.metrics["depth_error_at_1s"] < 0.02


def test_a_monocular_rendered_camera_renders_no_depth_image():
    for source, renders_depth in (("depth_image", True), ("estimated", False),
                                  ("constant", False)):
        loop = build_scenario(load_scenario("eye-in-hand", {"extractor.depth_source": source}))
        arm_and_board = loop.diagram.GetSubsystemByName("arm_and_board")
        assert arm_and_board.HasOutputPort("depth_image") == renders_depth


@pytest.mark.slow
@pytest.mark.parametrize("overrides, text", [
    ({"controller.intrinsics.fx_error": 0.1, "controller.intrinsics.fy_error": 0.1}, None),
    ({"controller.intrinsics.cx": 324.5, "controller.intrinsics.cy": 244.5}, None),
    ({}, HAND_EYE_2_DEG),
], ids=["focal-10-percent", "principal-point-5-px", "hand-eye-2-deg"])
def test_the_rendered_main_job_converges_under_calibration_error(overrides, text):
    result = run_scenario(load_scenario("eye-in-hand", overrides, text))
    assert result.status == "converged"
    assert result.metrics["final_error_px"] < 0.5


@pytest.mark.slow
def test_the_rendered_lens_is_undone_to_0_3_px_and_the_goal_pose_kept_to_1_mm(
        rendered_main_job):
    result = run_scenario("eye-in-hand", {"camera.distortion": [-0.2, 0.0, 0.0, 0.0, 0.0]})
    assert result.status == "converged"
    assert result.metrics["detection_error_px"] < 0.3
    poses = [np.asarray(r.metrics["camera_pose_final"]["translation"])
             for r in (rendered_main_job, result)]
    assert np.linalg.norm(poses[0] - poses[1]) < 1e-3


@pytest.mark.slow
def test_the_rendered_main_job_converges_with_one_frame_of_latency(rendered_main_job):
    result = run_scenario("eye-in-hand", {"camera.latency": 0.04})
    assert result.status == "converged"
    assert result.metrics["final_error_px"] < 0.5
