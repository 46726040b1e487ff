"""The batch engine (ibvs.batch) against the single-run Drake diagram, and its small-matrix
kernels against LAPACK."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.sweep.engines import BATCH_COVERS, UNREAD, batch_gap, batch_run
from ibvs.batch import simulate_batch
from ibvs.run_rules import RUN_STATUSES as STATUSES
from ibvs.small_matrices import (CERTIFIED_RELATIVE, cholesky_into, smallest_eigenvalue,
                                 solve_factored_into)

AGREEMENT_RUNS = 240


@settings(max_examples=200, deadline=None)
@given(arrays(float, (7, 6), elements=st.floats(-10, 10)),
       arrays(float, 6, elements=st.floats(0.01, 100)))
def test_the_certified_smallest_eigenvalue_matches_lapack(M, column_scales):
    G = (M * column_scales).T @ (M * column_scales)
    expected = np.linalg.eigvalsh(G)
    found = smallest_eigenvalue(G)
    rounding = 1e-13 * expected[-1]  # LAPACK's own error on lambda_min is eps * lambda_max
    if found != -1.0:  # certified: from above, to CERTIFIED_RELATIVE
        assert expected[0] - rounding <= found <= expected[0] * (1 + CERTIFIED_RELATIVE) + rounding
    assert found != -1.0 or expected[0] <= 1e-6 * expected[-1]  # only refused when ill-posed


def test_cholesky_solve_matches_numpy_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(8, 6))
    G, b, x, inverse_diagonal = M.T @ M, rng.normal(size=6), np.empty(6), np.empty(6)
    factor = G.copy()
    assert cholesky_into(factor, 6, inverse_diagonal)
    solve_factored_into(factor, inverse_diagonal, 6, b, x)
    assert np.allclose(x, np.linalg.solve(G, b), rtol=1e-12)
    assert not cholesky_into(np.outer(M[0], M[0]), 6, inverse_diagonal)
    assert smallest_eigenvalue(np.outer(M[0], M[0])) == -1.0


def test_the_smallest_eigenvalue_of_a_near_equal_pair_is_certified():
    """A symmetric target's normal matrix: its two smallest eigenvalues 1 and 1 + 1e-9."""
    Q = np.linalg.qr(np.random.default_rng(4).normal(size=(6, 6)))[0]
    G = Q @ np.diag([1.0, 1.0 + 1e-9, 180.0, 320.0, 1.4e4, 1.4e4]) @ Q.T
    assert smallest_eigenvalue(G) == pytest.approx(1.0, rel=CERTIFIED_RELATIVE)


def random_overrides(rng: np.random.Generator, more: np.random.Generator) -> dict:
    """A free-camera scenario drawn across every setting the batch engine reads (BATCH_COVERS):
    the law's, the camera's, the run-ending rules; half near the goal with time to converge,
    half far from it with tight run-ending rules. ``more`` draws the image's size and centre
    and a desired image given in pixels (drawn apart, so that ``rng``'s draws stay those the
    agreement was first measured on)."""
    near = rng.random() < 0.5
    n = int(rng.integers(4, 7))
    corners = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]  # never collinear
    extra = rng.permutation([[0.0, 0.0], [0.0, -0.12], [0.12, 0.02]])[:n - 4].tolist()
    points = np.column_stack([corners + extra, np.zeros(n)])  # dots on a board
    interaction = str(rng.choice(["current", "desired", "mean", "constant_depth"]))
    controller = {
        "interaction": interaction,
        "gain": float(rng.uniform(0.6, 1.5) if near else rng.uniform(0.2, 1.5)),
        "period": float(rng.choice([0.02, 0.04, 0.05, 0.1])),
        "constant_depth": float(rng.choice([0.0, rng.uniform(0.4, 1.5)])),
    }
    if rng.random() < 0.3:
        controller.update(pseudo_inverse="damped", damping=float(rng.uniform(1e-3, 0.3)))
    else:
        controller["rank_threshold"] = float(rng.choice([1e-9, 1e-3, 0.05]))
    if rng.random() < 0.3:
        controller.update(gain_at_zero=controller["gain"] * float(rng.uniform(1.5, 4.0)),
                          gain_slope_at_zero=float(rng.uniform(1.0, 30.0)))
    if rng.random() < 0.3:
        controller.update(max_linear_speed=float(rng.uniform(0.02, 0.3)),
                          max_angular_speed=float(rng.uniform(0.1, 2.0)))
    if rng.random() < 0.5:
        controller["tolerance"] = float(10 ** (rng.uniform(-4, -2.5) if near
                                               else rng.uniform(-6, -3)))
    else:
        controller["tolerance_px"] = float(rng.uniform(0.1, 3.0))
    spread, angle = (0.1, 60) if near else (0.3, 180)
    drawn = {
        "target_points": points.tolist(),
        "camera_pose_desired.translation": [0.0, 0.0, float(-rng.uniform(0.6, 1.0))],
        "camera_pose_initial.translation": [*rng.uniform(-spread, spread, 2).tolist(),
                                            float(-rng.uniform(0.5, 1.3 if near else 1.6))],
        "camera_pose_initial.rotation": {"deg": [*rng.uniform(-spread * 100, spread * 100, 2)
                                                 .tolist(), float(rng.uniform(-angle, angle))]},
        "camera.bounded_image": bool(rng.random() < 0.7),
        "camera.fx": float(rng.uniform(400, 1000)), "camera.fy": float(rng.uniform(400, 1000)),
        "controller": controller,
        "max_time": float(rng.choice([6.0, 10.0]) if near else rng.choice([1.0, 2.0, 3.3, 4.0])),
        "lost_grace_time": float(rng.choice([0.0, 0.2, 0.5])),
        "divergence_depth_factor": float(1000.0 if near else rng.choice([1.3, 2.0, 1000.0])),
        "stall_time": float(rng.choice([0.2, 0.5, 2.0])),
        "stall_tolerance": float(1e-9 if near else rng.choice([1e-9, 1e-3, 0.05])),
    }
    width, height = (800, 600) if more.random() < 0.3 else (640, 480)
    cx, cy = ((size - 1) / 2 + float(more.uniform(-15, 15)) for size in (width, height))
    drawn.update({"camera.width": width, "camera.height": height, "camera.cx": cx,
                  "camera.cy": cy})
    if more.random() < 0.2:  # the desired image given in pixels (one a camera pose makes)
        depth = -drawn["camera_pose_desired.translation"][2]
        drawn["desired_features_px"] = (
            np.column_stack([drawn["camera.fx"] * points[:, 0], drawn["camera.fy"] * points[:, 1]])
            / depth + [cx, cy]).tolist()
    return drawn


def scenario_of(overrides: dict):
    flat = {key: value for key, value in overrides.items() if key != "controller"}
    flat.update({f"controller.{key}": value for key, value in overrides["controller"].items()})
    rotation = flat.pop("camera_pose_initial.rotation")
    scenario = load_scenario("free-camera", overrides=flat, validate=False)
    scenario.camera_pose_initial.set_rotation_rpy_deg(rotation["deg"])
    scenario.validate()
    return scenario


def close(a, b, rtol) -> bool:
    a, b = (math.nan if value is None else value for value in (a, b))
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


@pytest.mark.slow  # 240 diagram runs
def test_the_batch_engine_agrees_with_the_diagram_on_random_scenarios():
    rng, more = np.random.default_rng(2026), np.random.default_rng(7)
    scenarios = [scenario_of(random_overrides(rng, more)) for _ in range(AGREEMENT_RUNS)]
    assert all(batch_gap(scenario) is None for scenario in scenarios)
    batch = simulate_batch([batch_run(scenario) for scenario in scenarios])
    statuses = {}
    for i, scenario in enumerate(scenarios):
        metrics = run(scenario).metrics
        where = f"run {i}: {metrics['status']} vs batch {batch['status'][i]}"
        assert batch["status"][i] == metrics["status"], where
        statuses[metrics["status"]] = statuses.get(metrics["status"], 0) + 1
        iterations = metrics["iterations"]
        assert batch["iterations"][i] == (-1 if iterations is None else iterations), where
        assert close(batch["sim_time_s"][i], metrics["sim_time_s"], 1e-12), where
        assert close(batch["max_depth"][i], metrics["max_depth"], 1e-9), where
        assert close(batch["min_singular_value"][i], metrics["min_singular_value"], 1e-6), where
        for name in ("final_error_norm", "final_error_px", "final_position_error_m",
                     "final_rotation_error_deg"):
            assert close(batch[name][i], metrics[name], 1e-6), (where, name)
        assert batch["final_visible_points"][i] == metrics["final_visible_points"], where
    assert set(statuses) == set(STATUSES), statuses  # every status was exercised
    assert statuses["converged"] >= AGREEMENT_RUNS // 4, statuses  # iterations compared


def test_the_agreement_draws_every_setting_the_batch_engine_reads():
    rng, more = np.random.default_rng(2026), np.random.default_rng(7)
    drawn = set()
    for _ in range(AGREEMENT_RUNS):
        overrides = random_overrides(rng, more)
        drawn |= {key for key in overrides if key != "controller"}
        drawn |= {f"controller.{key}" for key in overrides["controller"]}
    undrawn = [path for path in BATCH_COVERS if path != "name" and not any(
        key == path or key.startswith(f"{path}.") for key in drawn)]
    assert not undrawn


# A value other than the default for each setting the batch engine leaves unread.
UNREAD_VALUES = {
    "simulator": {"integration_scheme": "runge_kutta3", "accuracy": 1e-8},
    "camera.clipping_near": 0.02, "camera.clipping_far": 5.0, "camera.depth_min": 0.1,
    "camera.depth_max": 4.0, "camera.renderer": "gl", "camera.renderer_name": "other",
    "camera.noise_seed": 7, "target_board": {"dot_radius": 0.02, "board_margin": 0.1},
    "marker_board": {"margin": 0.05}, "photometric": {"downsample": 2, "mu": 0.01},
    "moment_invariants": "pxpy", "extractor.threshold": 80.0, "extractor.min_area_px": 20,
    "extractor.max_area_fraction": 0.1, "extractor.max_elongation": 3.0,
    "extractor.gate_px": 40.0, "extractor.area_ratio": 2.0, "extractor.constant_depth": 1.0,
    "extractor.depth_estimator": "least_squares", "extractor.observer_gain": 10.0,
    "extractor.min_parallax_px": 1.0, "extractor.pose_source": "truth",
    "extractor.corner_refinement": "subpix", "controller.feedforward_time_constant": 0.3,
    "controller.kalman_rate_noise": 0.1, "controller.kalman_measurement_noise": 0.01,
}


def test_what_the_batch_engine_leaves_unread_changes_nothing_in_the_diagram():
    """Each UNREAD setting changed: the batch engine still covers the scenario, and the
    diagram's run is the same as without it (to the simulator's accuracy for its own)."""
    assert set(UNREAD_VALUES) == set(UNREAD)
    base = run(load_scenario("visp-4pts", overrides={"max_time": 3.0})).metrics
    for path, value in UNREAD_VALUES.items():
        overrides = ({f"{path}.{key}": item for key, item in value.items()}
                     if isinstance(value, dict) else {path: value})
        scenario = load_scenario("visp-4pts", overrides={"max_time": 3.0, **overrides})
        assert batch_gap(scenario) is None, path
        metrics = run(scenario).metrics
        assert metrics["status"] == base["status"] and \
            metrics["iterations"] == base["iterations"], path
        assert metrics["final_error_norm"] == pytest.approx(
            base["final_error_norm"], rel=1e-6 if path == "simulator" else 1e-12), path


@pytest.mark.parametrize("overrides, gap", [
    ({"camera.kind": "rendered"}, "synthetic camera"),
    ({"controller.period": 0.0}, "sampled law"),
    ({"extractor.depth_source": "estimated"}, "extractor.depth_source at its default only"),
    ({"extractor.depth_source": "constant"}, "extractor.depth_source"),
    ({"extractor.depth_source": "pose"}, "extractor.depth_source"),
    ({"controller.law": "pbvs"}, "controller.law at its default only (got pbvs)"),
    ({"controller.smooth_start": 2.0}, "controller.smooth_start"),
    ({"controller.max_angular_acceleration": 2.0}, "controller.max_angular_acceleration"),
    ({"camera.latency": 0.04}, "camera.latency"),
    ({"camera.distortion": [-0.1, 0, 0, 0]}, "camera.distortion"),
    ({"controller.intrinsics.fx_error": 0.1}, "controller.intrinsics.fx_error"),
    ({"controller.feedforward": "difference"}, "controller.feedforward"),
    ({"target_motion.constant_velocity.linear": [0.05, 0.0, 0.0]}, "target_motion"),
    ({"camera.noise_stddev": 1.0}, "camera.noise_stddev"),
    ({"camera.skew": 1.0}, "camera.skew"),
])
def test_the_batch_engine_says_what_it_does_not_cover(overrides, gap):
    assert gap in batch_gap(load_scenario("visp-4pts", overrides=overrides))
    assert "free camera" in batch_gap(load_scenario("eye-in-hand"))
