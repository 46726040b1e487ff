"""Lines as features (ibvs.lines): (rho, theta) of the target polygon's edges, their
interaction matrix against finite differences of the exact projection, the wrapped error, and
the law on the free camera and the arm. ViSP's numbers are in tests/peers/test_visp.py."""

import math

import numpy as np
import pytest
import yaml

from diagrams import load_scenario, run_scenario
from diagrams.cli.main import main
from ibvs.ibvs_law import IbvsSettings
from ibvs.lines import (LineLaw, check_polygon, edge_lines, line_error,
                        line_interaction_matrix, plane_through)
from ibvs.rigid_motion import exp_body_twist
from ibvs.validation import FieldError

SQUARE = [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]]
PENTAGON = [[0.12 * math.cos(a), 0.1 * math.sin(a), 0.0]
            for a in np.radians([90, 162, 234, 306, 18])]


def seen(points_T: np.ndarray, R_CT: np.ndarray, p_CT: np.ndarray):
    """(normalized images s (2N,), depths Z (N,)) of the target points at X_CT."""
    p_C = points_T @ R_CT.T + p_CT
    return (p_C[:, :2] / p_C[:, 2:]).reshape(-1), p_C[:, 2]


def random_pose(rng) -> tuple[np.ndarray, np.ndarray]:
    R, _ = exp_body_twist(np.concatenate([np.zeros(3), rng.uniform(-0.5, 0.5, 3)]), 1.0)
    return R, np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.5, 1.5)])


@pytest.mark.parametrize("polygon", [SQUARE, PENTAGON, [[0, 0, 0], [0.3, 0.05, 0.02],
                                                        [0.1, 0.25, 0.01]]])
def test_the_interaction_matrix_is_the_derivative_of_the_lines(polygon):
    """L xi = d/dt (rho, theta) under the camera twist xi, by central differences of the exact
    projection, for planes seen from random poses (a tilted triangle too)."""
    rng = np.random.default_rng(3)
    points = np.asarray(polygon, dtype=float)
    for _ in range(5):
        R_CT, p_CT = random_pose(rng)
        s, Z = seen(points, R_CT, p_CT)
        lines = edge_lines(s)
        L = line_interaction_matrix(lines, plane_through(s, Z))
        twist = rng.normal(size=6)
        h = 1e-6
        moved = []
        for sign in (1.0, -1.0):  # the camera moves by exp(h [v; w]): X_C'T = X_C'C X_CT
            R_CC1, p_CC1 = exp_body_twist(sign * twist, h)
            R = R_CC1.T @ R_CT
            moved.append(edge_lines(seen(points, R, R_CC1.T @ (p_CT - p_CC1))[0]))
        derivative = line_error(moved[0], moved[1]) / (2 * h)
        np.testing.assert_allclose(L @ twist, derivative, rtol=1e-5, atol=1e-7)


def test_lines_pass_through_their_endpoints_and_follow_visps_signs():
    rng = np.random.default_rng(5)
    s = rng.uniform(-0.4, 0.4, 10)
    rho, theta = edge_lines(s).reshape(-1, 2).T
    xy = s.reshape(-1, 2)
    for ends in (xy, np.roll(xy, -1, axis=0)):
        np.testing.assert_allclose(ends[:, 0] * np.cos(theta) + ends[:, 1] * np.sin(theta),
                                   rho, atol=1e-12)
    assert np.all((theta > -math.pi) & (theta <= math.pi))
    # The square seen from 0.75 m: ViSP's line 0 (y = -0.1, running +x) is (-0.1333, pi/2).
    square = np.asarray(SQUARE)[:, :2].reshape(-1) / 0.75
    np.testing.assert_allclose(edge_lines(square)[:2], [-0.1 / 0.75, math.pi / 2])


def test_the_error_on_theta_is_wrapped():
    error = line_error(np.array([0.1, 3.1]), np.array([0.1, -3.1]))
    assert error[1] == pytest.approx(6.2 - 2 * math.pi)
    assert line_error(np.array([0.0, -3.1]), np.array([0.0, 3.1]))[1] == pytest.approx(
        2 * math.pi - 6.2)


def test_the_plane_holds_the_points_with_its_distance_negative():
    rng = np.random.default_rng(7)
    R_CT, p_CT = random_pose(rng)
    s, Z = seen(np.asarray(PENTAGON), R_CT, p_CT)
    plane = plane_through(s, Z)
    points = np.column_stack([s.reshape(-1, 2) * Z[:, None], Z])
    np.testing.assert_allclose(points @ plane[:3] + plane[3], 0.0, atol=1e-12)
    assert plane[3] < 0 and np.linalg.norm(plane[:3]) == pytest.approx(1.0)
    assert plane_through(s[:4], Z[:2]) is None  # two points span no plane


def test_an_edge_is_measured_when_both_its_ends_are_seen():
    """A pentagon with one vertex hidden keeps its three other edges (six rows); a square with
    one hidden keeps two, too few."""
    for polygon, rows in ((PENTAGON, 6), (SQUARE, None)):
        points = np.asarray(polygon)
        s_desired, Z_desired = seen(points, np.eye(3), np.array([0, 0, 0.8]))
        law = LineLaw(IbvsSettings(), s_desired, Z_desired)
        s, Z = seen(points, *random_pose(np.random.default_rng(1)))
        visible = np.ones(len(points), bool)
        visible[2] = False
        step = law.step(s, Z, visible)
        if rows is None:
            assert step.status == "not_enough_features" and not step.twist.any()
        else:
            assert step.status == "ok"
            hidden_edges = [1, 2]  # edges 1 -> 2 and 2 -> 3
            assert not step.error.reshape(-1, 2)[hidden_edges].any()
            assert np.count_nonzero(step.error) == rows


@pytest.mark.parametrize("points, field, message", [
    (SQUARE[:2], "target_points", "at least 3 edges"),
    (SQUARE[:3] + [[-0.1, 0.1, 0.05]], "target_points", "on one plane"),
    ([SQUARE[0], SQUARE[0], SQUARE[1], SQUARE[2]], "target_points[0]", "non-zero length"),
    ([SQUARE[0], [0.0, -0.1, 0.0], SQUARE[1], SQUARE[2]], "target_points[1]", "to turn"),
])
def test_a_polygon_that_makes_no_lines_is_refused(points, field, message):
    with pytest.raises(FieldError) as error:
        check_polygon(np.asarray(points, dtype=float))
    assert error.value.field == field and message in error.value.problem


@pytest.mark.parametrize("text, message", [
    ("features: circles", "features: must be one of points, lines, moments, photometric (got 'circles')"),
    ("{features: lines, controller: {law: pbvs}}", "features: lines needs controller.law ibvs"),
    ("{features: lines, camera: {kind: rendered}, extractor: {depth_source: estimated}}",
     "extractor.depth_source: must be one of depth_image, constant with features lines on "
     "the rendered camera (got estimated)"),
    ("{features: lines, target_points: [[0, 0, 0], [0.1, 0, 0]]}",
     "target_points: lines need a polygon of at least 3 edges"),
])
def test_bad_line_settings_are_one_line(capsys, text, message):
    assert main(["free-camera", "--scenario-text", text, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("interaction", ["current", "desired", "mean", "constant_depth"])
def test_every_interaction_estimate_servos_on_lines(interaction):
    """The free camera's default geometry, on the pentagon's lines: each L estimate converges
    to the desired pose (the task error below 1e-6, the camera within 0.1 mm and 0.01 deg)."""
    result = run_scenario(load_scenario("free-camera", {
        "features": "lines", "target_points": PENTAGON, "camera.kind": "synthetic",
        "controller.interaction": interaction}))
    metrics = result.metrics
    assert metrics["status"] == "converged", metrics["status"]
    assert result.series["error_norm"][-1] < 1e-6
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 1e-2


@pytest.mark.slow  # an arm run
def test_the_arm_servos_on_lines():
    scenario = load_scenario("eye-in-hand", text=yaml.safe_dump({
        "features": "lines", "camera": {"kind": "synthetic"},
        "controller": {"tolerance": 1e-5, "tolerance_px": 0.0}}))
    metrics = run_scenario(scenario).metrics
    assert metrics["status"] == "converged"
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 0.01


@pytest.mark.slow  # a rendered run
def test_the_rendered_camera_measures_the_polygons_lines():
    """The rendered free camera (the board prints the filled pentagon): its corners are found
    from its fitted sides to a tenth of a pixel, and the lines converge (to the default 0.5 px
    of the corners) within 3 mm and 0.3 deg of the desired pose."""
    result = run_scenario(load_scenario("free-camera", {
        "features": "lines", "target_points": PENTAGON, "camera.kind": "rendered",
        "max_time": 15.0}))
    metrics = result.metrics
    assert metrics["status"] == "converged"
    assert metrics["detection_error_px"] < 0.15
    assert metrics["final_position_error_m"] < 3e-3
    assert metrics["final_rotation_error_deg"] < 0.3
    assert result.series["visible"].all()


@pytest.mark.slow  # a rendered run
def test_a_polygon_partly_out_of_view_at_the_start_is_not_acquired():
    """The polygon's region touches the image's border: no corner is taken from it (a side
    along the border is not the polygon's), the twist stays zero and the run ends
    features_lost, without raising."""
    result = run_scenario(load_scenario("free-camera", {
        "features": "lines", "target_points": PENTAGON, "camera.kind": "rendered",
        "max_time": 3.0}, text="camera_pose_initial: {translation: [0.28, 0.0, -0.75]}"))
    assert result.metrics["status"] == "features_lost"
    assert not result.series["visible"].any()
    assert not result.series["twist"].any()
