"""Image moments as features (ibvs.moments): the polygon's moments against a direct
integration, the interaction matrix against finite differences of the exact projection, and
the law on the free camera and the arm. ViSP's numbers are in tests/peers/test_visp.py."""

import math

import numpy as np
import pytest

from diagrams import load_scenario, run_scenario
from diagrams.cli.main import main
from ibvs.ibvs_law import IbvsSettings
from ibvs.moments import MomentLaw, _polygon_moments
from ibvs.rigid_motion import exp_body_twist

QUAD = [[-0.1, -0.08, 0.0], [0.12, -0.1, 0.0], [0.09, 0.11, 0.0], [-0.11, 0.07, 0.0]]
RECTANGLE = [[-0.12, -0.07, 0.0], [0.12, -0.07, 0.0], [0.12, 0.07, 0.0], [-0.12, 0.07, 0.0]]


def seen(points_T, R_CT, p_CT):
    p_C = np.asarray(points_T) @ R_CT.T + p_CT
    return (p_C[:, :2] / p_C[:, 2:]).reshape(-1), p_C[:, 2]


def test_the_polygons_moments_are_its_integrals():
    """m_pq of a polygon by Green's theorem equals the integral of x^p y^q over it (a fine
    grid), whichever way its vertices run."""
    s = np.array([0.1, -0.05, 0.3, 0.02, 0.25, 0.2, 0.05, 0.15])
    m = _polygon_moments(s)
    assert np.allclose(_polygon_moments(s.reshape(-1, 2)[::-1].reshape(-1)), m)
    from matplotlib.path import Path
    x, y = np.meshgrid(np.linspace(0.0, 0.35, 1401), np.linspace(-0.1, 0.25, 1401))
    inside = Path(s.reshape(-1, 2)).contains_points(np.column_stack([x.ravel(), y.ravel()]))
    cell = (0.35 / 1400) ** 2
    for p, q in [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (1, 2)]:
        integral = np.sum((x.ravel() ** p * y.ravel() ** q)[inside]) * cell
        assert m[p, q] == pytest.approx(integral, rel=3e-3), (p, q)


@pytest.mark.parametrize("polygon, invariants", [(QUAD, "pxpy"), (QUAD, "sxsy"),
                                                 (RECTANGLE, "sxsy")])
def test_the_interaction_matrix_is_the_derivative_of_the_features(polygon, invariants):
    """L xi = d/dt s under the camera twist xi, by central differences of the exact
    projection, from random poses of a tilted plane (L_xn's vx with its 1/2, unlike ViSP 3.5)."""
    rng = np.random.default_rng(11)
    s_desired, Z_desired = seen(polygon, np.eye(3), np.array([0.0, 0.0, 0.8]))
    law = MomentLaw(IbvsSettings(), s_desired, Z_desired, invariants)
    for _ in range(4):
        R_CT, _ = exp_body_twist(np.concatenate([np.zeros(3), rng.uniform(-0.4, 0.4, 3)]), 1.0)
        p_CT = np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(0.7, 1.1)])
        s, Z = seen(polygon, R_CT, p_CT)
        L, *_ = law.task(s, Z, None, None, None)
        twist, h = rng.normal(size=6), 1e-6
        moved = []
        for sign in (1.0, -1.0):
            R_CC1, p_CC1 = exp_body_twist(sign * twist, h)
            moved.append(law.features(seen(polygon, R_CC1.T @ R_CT,
                                           R_CC1.T @ (p_CT - p_CC1))[0])[0])
        difference = moved[0] - moved[1]
        difference[3] = math.remainder(difference[3], 2 * math.pi)  # alpha's turn
        np.testing.assert_allclose(L @ twist, difference / (2 * h), rtol=2e-5, atol=1e-8)


def test_the_invariants_follow_the_objects_symmetry():
    """auto: S_x, S_y for the rectangle (its third-order moments vanish), P_x, P_y for the
    quadrilateral; a square's orientation is undefined and refused, naming target_points."""
    for polygon, sxsy in ((RECTANGLE, True), (QUAD, False)):
        s, Z = seen(polygon, np.eye(3), np.array([0.0, 0.0, 0.8]))
        assert MomentLaw(IbvsSettings(), s, Z).sxsy == sxsy


@pytest.mark.parametrize("text, message", [
    ("features: moments", "target_points: moments need an object whose orientation is "
     "defined"),  # the default square
    ("{features: moments, moment_invariants: hu}", "moment_invariants: must be one of auto, "
     "pxpy, sxsy (got 'hu')"),
    ("{features: moments, target: markers}", "features: moments needs target dots (got "
     "markers)"),
])
def test_bad_moment_settings_are_one_line(capsys, text, message):
    assert main(["free-camera", "--scenario-text", text, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("corners", [
    [[-0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [0.1, -0.1, 0.0], [-0.1, 0.1, 0.0]],  # no area
    [[-0.1, -0.1, 0.0], [0.15, 0.1, 0.0], [0.1, -0.1, 0.0], [-0.1, 0.12, 0.0]],  # one lobe more
])
def test_a_polygon_whose_edges_cross_is_refused_naming_them(capsys, corners):
    """A bow tie (the corners out of order) has no region: refused at build time, as ViSP's
    DENSE_POLYGON needs a simple polygon (it divides by its area, or gives another's moments)."""
    text = f"{{features: moments, target_points: {corners}}}"
    assert main(["free-camera", "--scenario-text", text, "--print-scenario"]) == 2
    assert capsys.readouterr().err == (
        "ibvs-sim: error: target_points: moments need a simple polygon, its points in order "
        "around it: the edges [0]-[1] and [2]-[3] cross in the desired image\n")


@pytest.mark.parametrize("interaction", ["current", "desired"])
def test_a_region_seen_edge_on_or_folded_holds_the_task(interaction):
    """A measured polygon without an area (seen edge-on) or whose edges cross holds the
    twist at zero, as a hidden vertex does (its moments would divide by zero)."""
    s, Z = seen(RECTANGLE, np.eye(3), np.array([0.0, 0.0, 0.8]))
    law = MomentLaw(IbvsSettings(interaction=interaction), s, Z)
    edge_on = np.column_stack([s[::2], np.zeros(4)]).reshape(-1)  # on the image's x axis
    folded = s.reshape(-1, 2)[[0, 2, 1, 3]].reshape(-1)
    for image in (edge_on, folded):
        step = law.step(image, Z)
        assert step.status == "not_enough_features" and not step.twist.any()


@pytest.mark.parametrize("interaction", ["current", "desired", "mean", "constant_depth"])
def test_every_interaction_estimate_servos_on_moments(interaction):
    """The free camera's default start, on the rectangle's moments (S_x, S_y): each L estimate
    converges to the desired pose."""
    result = run_scenario(load_scenario("free-camera", {
        "features": "moments", "target_points": RECTANGLE, "camera.kind": "synthetic",
        "controller.interaction": interaction}))
    metrics = result.metrics
    assert metrics["status"] == "converged", metrics["status"]
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 1e-2


def test_a_hidden_vertex_holds_the_moments_task():
    s, Z = seen(RECTANGLE, np.eye(3), np.array([0.0, 0.0, 0.8]))
    law = MomentLaw(IbvsSettings(), s, Z)
    step = law.step(s * 1.1, Z, np.array([True, True, False, True]))
    assert step.status == "not_enough_features" and not step.twist.any()


@pytest.mark.slow  # an arm run
def test_the_arm_servos_on_moments():
    scenario = load_scenario("eye-in-hand", {
        "features": "moments", "target_points": RECTANGLE, "camera.kind": "synthetic",
        "controller.tolerance": 1e-5, "controller.tolerance_px": 0.0})
    metrics = run_scenario(scenario).metrics
    assert metrics["status"] == "converged"
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 0.01
    assert not math.isnan(metrics["final_error_px"])


@pytest.mark.slow  # a rendered run
def test_the_rendered_camera_servos_on_the_regions_moments():
    result = run_scenario(load_scenario("free-camera", {
        "features": "moments", "target_points": RECTANGLE, "camera.kind": "rendered",
        "max_time": 15.0}))
    metrics = result.metrics
    assert metrics["status"] == "converged"
    assert metrics["detection_error_px"] < 0.2
    assert metrics["final_position_error_m"] < 1e-2
    assert metrics["final_rotation_error_deg"] < 0.6
