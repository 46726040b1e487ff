"""PBVS and 2 1/2-D servoing (ibvs.pose_laws) and the target's pose they run on
(cameras.pose_estimation): the interaction matrices by finite differences, the classic
outcomes (a straight path, no retreat, the target kept in view), and the pose by PnP."""

import json

import numpy as np
import pytest

from cameras.pose_estimation import estimate_pose
from diagrams.cli.main import main
from diagrams.studies.compare_laws import (comparison_scenario, line_deviation, out_of_view,
                                           summary_rows)
from diagrams.notebook import load_scenario, run_scenario
from diagrams.run.runner import run
from diagrams.scenarios.free_camera import example_7_1_pose
from ibvs.pose_laws import hybrid_task, pbvs_task
from ibvs.rigid_motion import exp_body_twist, theta_u

RNG = np.random.default_rng(7)


def rotation(tu) -> np.ndarray:
    return exp_body_twist(np.concatenate([np.zeros(3), tu]), 1.0)[0]


def moved(R_CT, p_CT, twist, dt):
    """X_CT after the camera moves with the body twist for dt."""
    R, p = exp_body_twist(twist, dt)  # X_C C'
    return R.T @ R_CT, R.T @ (p_CT - p)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.4, 2.0, 3.0, np.pi - 1e-4])
def test_theta_u_inverts_the_exponential(angle):
    for _ in range(10):
        u = RNG.normal(size=3)
        tu = angle * u / np.linalg.norm(u)
        np.testing.assert_allclose(theta_u(rotation(tu)), tu, atol=1e-9)


@pytest.mark.parametrize("law", ["pbvs", "2.5d"])
def test_the_interaction_matrix_is_the_derivative_of_the_error(law):
    R_DT, p_DT, p_TR = rotation([0.1, -0.2, 0.3]), np.array([0.0, 0.0, 0.8]), [0.05, 0.02, 0]
    task = ((lambda R, p: pbvs_task(R, p, R_DT, p_DT)) if law == "pbvs"
            else (lambda R, p: hybrid_task(R, p, R_DT, p_DT, p_TR)))
    for _ in range(20):
        R_CT = rotation(RNG.normal(size=3) * 0.8)
        p_CT = np.array([0.1, -0.2, 1.0]) + RNG.normal(size=3) * 0.1
        L, _ = task(R_CT, p_CT)
        twist, h = RNG.normal(size=6), 1e-6
        e_plus, e_minus = (task(*moved(R_CT, p_CT, twist, dt))[1] for dt in (h, -h))
        np.testing.assert_allclose((e_plus - e_minus) / (2 * h), L @ twist, atol=1e-7)


def test_pbvs_on_visp_tutorial_moves_the_camera_in_a_straight_line():
    scenario = load_scenario("visp-4pts", {"controller.law": "pbvs", "controller.tolerance": 1e-4})
    result = run(scenario)
    assert result.status == "converged"
    goal = scenario.camera_pose_desired.GetDeterministicValue().translation()
    assert line_deviation(result.series, goal) < 1e-3
    depths = result.series["p_CP"][..., 2]
    assert result.metrics["max_depth"] <= 1.05 * depths[0].max()
    # The tolerance is on the law's own error: (translation, theta u) below 1e-4.
    assert result.metrics["final_error_norm"] < 1e-4
    assert result.series["error_norm"][-2] >= 1e-4


@pytest.mark.parametrize("law, bound", [("pbvs", 1.001), ("2.5d", 1.001)])
def test_a_rotation_of_0_99_pi_about_the_optical_axis_needs_no_retreat(law, bound):
    overrides = {"controller.period": 0.01, "controller.gain": 1.0,
                 "controller.tolerance": 1e-4}
    scenario = load_scenario("example-7.1", {**overrides, "controller.law": law})
    scenario.camera_pose_initial = example_7_1_pose(178.2)
    result = run(scenario)
    assert result.status == "converged"
    assert result.metrics["max_depth"] <= bound * result.series["p_CP"][0, :, 2].max()


@pytest.mark.slow
def test_ibvs_retreats_past_600_at_0_99_pi():
    scenario = load_scenario("example-7.1", {"controller.period": 0.01, "controller.gain": 1.0,
                                             "controller.tolerance": 1e-4})
    scenario.camera_pose_initial = example_7_1_pose(178.2)
    result = run(scenario)
    assert result.status == "converged" and result.metrics["max_depth"] > 600


@pytest.mark.slow
def test_the_classic_comparison_pbvs_loses_the_target_where_2_5d_keeps_it():
    results = {(case, law): run(comparison_scenario(case, law))
               for case in ("rotation-170", "combined") for law in ("pbvs", "2.5d")}
    rows = {(row["case"], row["law"]): row for row in summary_rows(results)}
    assert all(row["status"] == "converged" for row in rows.values())
    assert not rows["combined", "pbvs"]["target_stayed_in_view"]
    assert rows["combined", "2.5d"]["target_stayed_in_view"]
    for case in ("rotation-170", "combined"):
        assert rows[case, "2.5d"]["reference_stayed_in_view"]
        assert rows[case, "2.5d"]["retreat"] < 1.001
    points_out, _ = out_of_view(results["combined", "pbvs"].series)
    assert not points_out[0] and points_out.any()  # it starts in view, then leaves it


def test_pnp_gives_the_truth_on_exact_points_and_nothing_with_three():
    p_TP = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0],
                     [0.0, 0.05, 0.0]])
    R_CT, p_CT = rotation([0.3, -0.2, 0.5]), np.array([0.05, -0.02, 0.7])
    P = p_TP @ R_CT.T + p_CT
    xy = P[:, :2] / P[:, 2:]
    R, p = estimate_pose(p_TP, xy, np.ones(5, bool))
    np.testing.assert_allclose(R, R_CT, atol=1e-9)
    np.testing.assert_allclose(p, p_CT, atol=1e-9)
    assert estimate_pose(p_TP, xy, np.array([1, 1, 1, 0, 0], bool)) is None
    assert estimate_pose(p_TP, np.full_like(xy, np.nan), np.ones(5, bool)) is None


@pytest.mark.parametrize("law", ["pbvs", "2.5d"])
def test_the_pose_by_pnp_on_exact_points_runs_as_the_truth(law):
    results = [run_scenario("visp-4pts", {"controller.law": law, "controller.tolerance": 1e-4,
                                          "extractor.pose_source": source})
               for source in ("pnp", "truth")]
    assert results[0].metrics["iterations"] == results[1].metrics["iterations"]
    np.testing.assert_allclose(results[0].series["twist"], results[1].series["twist"],
                               atol=1e-8)


@pytest.mark.slow
def test_depth_from_the_pose_is_the_true_depth_on_exact_points():
    result = run_scenario("visp-4pts", {"extractor.depth_source": "pose"})
    assert result.status == "converged"
    np.testing.assert_allclose(result.series["depths"], result.series["p_CP"][..., 2],
                               rtol=1e-7)  # PnP's refinement
    assert result.metrics["depth_error_final"] < 1e-9


@pytest.mark.slow
def test_compare_laws_command_writes_its_table_and_figures(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare-laws", "--case", "rotation-90", "--law", "pbvs", "--law", "ibvs",
                 "--out", str(out)]) == 0
    rows = json.loads((out / "comparison.json").read_text())
    assert [(row["case"], row["law"]) for row in rows] == [("rotation-90", "pbvs"),
                                                          ("rotation-90", "ibvs")]
    assert rows[1]["retreat"] > 1.3 and rows[0]["retreat"] < 1.001
    for stem in ("camera_paths", "image_trajectories", "max_depth"):
        assert (out / f"{stem}.png").stat().st_size > 10_000
    assert "rotation-90   pbvs        converged" in capsys.readouterr().out


def test_compare_laws_compares_ibvs_on_lines_with_ibvs_on_points(tmp_path, capsys):
    # Turned 90 degrees about the optical axis, IBVS on the points retreats (the book's
    # Table 7.1); on the square's lines it turns in place.
    out = tmp_path / "cmp"
    assert main(["compare-laws", "--case", "rotation-90", "--law", "ibvs", "--features",
                 "lines", "--out", str(out)]) == 0
    rows = json.loads((out / "comparison.json").read_text())
    assert [(row["law"], row["status"]) for row in rows] == [("ibvs", "converged"),
                                                            ("lines", "converged")]
    assert rows[0]["retreat"] > 1.3 and rows[1]["retreat"] < 1.001
    assert rows[1]["line_deviation_m"] < 1e-9
    assert "rotation-90   lines       converged" in capsys.readouterr().out
    assert (out / "max_depth.png").stat().st_size > 10_000


@pytest.mark.parametrize("overrides, message", [
    ({"controller.law": "pbvs", "target_points": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]},
     "target_points: must be at least 4 for a pose by PnP"),
    ({"extractor.depth_source": "pose", "target_points": [[0, 0, 0], [0.1, 0, 0],
                                                          [0, 0.1, 0]]},
     "target_points: must be at least 4"),
    ({"controller.law": "pbvs", "controller.tolerance": 0.0, "controller.tolerance_px": 0.5},
     "controller.tolerance: must be > 0"),
])
def test_a_pose_needs_four_points_and_a_pose_law_its_own_tolerance(overrides, message):
    with pytest.raises(ValueError, match=message):
        load_scenario("free-camera", overrides).validate()
    with pytest.raises(ValueError, match="extractor.depth_source: must be one of depth_image, "
                                         "constant, estimated, pose with target markers"):
        load_scenario("eye-in-hand-apriltag", {"extractor.depth_source": "input"}).validate()


def test_a_pose_law_without_a_pose_reports_no_task_error():
    law = load_scenario("visp-4pts", {"controller.law": "pbvs"}).resolve().law
    step = law.step(law.s_desired, law.Z_desired, None, pose=None)
    assert step.status == "not_enough_features" and np.all(np.isnan(step.error))
    assert np.all(step.twist == 0)


def test_an_unknown_law_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="controller.law: must be one of ibvs, pbvs, 2.5d"):
        load_scenario("visp-4pts", {"controller.law": "hybrid"}).validate()
    with pytest.raises(ValueError, match="extractor.pose_source: must be one of pnp, truth"):
        load_scenario("visp-4pts", {"extractor.pose_source": "guess"}).validate()
    for overrides in ({"camera.latency": 0.04}, {"camera.kind": "rendered"},
                      {"extractor.depth_source": "constant"}):
        with pytest.raises(ValueError, match="extractor.pose_source: truth is the synthetic"):
            load_scenario("visp-4pts", {"extractor.pose_source": "truth", **overrides}
                          ).validate()


def test_2_5d_on_visp_tutorial_converges_with_no_retreat():
    result = run_scenario("visp-4pts", {"controller.law": "2.5d", "controller.tolerance": 1e-4})
    assert result.status == "converged"
    assert result.metrics["max_depth"] <= 1.001 * result.series["p_CP"][0, :, 2].max()


# The main job on a fiducial marker.

def goal_errors(result) -> tuple[float, float]:
    """(m, degrees) between the camera's final pose and its desired pose."""
    scenario = result.scenario
    X_WC_goal = (scenario.target_pose.GetDeterministicValue()
                 @ scenario.camera_pose_desired.GetDeterministicValue())
    R_final = result.series["camera_rotation"][-1]
    p_final = result.series["camera_position"][-1]
    cos = (np.trace(X_WC_goal.rotation().matrix().T @ R_final) - 1) / 2
    return (float(np.linalg.norm(p_final - X_WC_goal.translation())),
            float(np.degrees(np.arccos(np.clip(cos, -1, 1)))))


@pytest.mark.parametrize("law", ["pbvs", pytest.param("2.5d", marks=pytest.mark.slow),
                                 pytest.param("ibvs", marks=pytest.mark.slow)])
@pytest.mark.slow
def test_the_synthetic_arm_servos_on_the_tag_corners_with_each_law(law):
    result = run_scenario("eye-in-hand-apriltag", {"camera.kind": "synthetic",
                                                   "controller.law": law})
    assert result.status == "converged"
    position, angle = goal_errors(result)
    assert position < 1e-3 and angle < 0.1
    assert result.series["features"].shape[1] == 8  # the tag's four corners


@pytest.mark.slow
@pytest.mark.parametrize("law", ["pbvs", "ibvs"])
def test_the_rendered_arm_servos_on_an_apriltag(law):
    result = run_scenario("eye-in-hand-apriltag", {"controller.law": law})
    assert result.status == "converged"
    position, angle = goal_errors(result)
    if law == "pbvs":
        assert position < 1e-3 and angle < 0.1
    else:
        assert result.metrics["final_error_px"] < 0.5
    assert result.metrics["detection_error_px"] < 0.1  # the corners, refined
