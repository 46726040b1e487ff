"""ViSP 3.5 (Debian's libvisp-dev 3.5.0-4), vpServo + vpFeaturePoint/vpFeatureTranslation/
vpFeatureThetaU on a vpSimulatorCamera, run once by the programs in `visp/` (ours; build with
`visp/build_and_run.sh`). The numbers below are what they printed. ViSP's conventions, as those
programs use them: iteration k computes e_k = s - s* at the pose after k steps, then applies
v_k for dt with the exact SE(3) exponential; its simulator caps each velocity axis (1 m/s,
90 deg/s), disabled in the cases marked "no cap", where the law is v = -lambda L^+ e alone, as
here."""

import math

import numpy as np
import pytest

from diagrams import load_scenario
from peer_helpers import (UNBOUNDED, book_geometry, camera_in_target, first_below,
                          pose_from_cMo, run_free_camera)

# tutorial-ibvs-4pts: cdMo (0, 0, 0.75), cMo (0.15, -0.1, 1; theta-u (10, -10, 50) deg),
# lambda 0.5, dt 0.04 s. Written in ViSP's own terms: the object frame is the target's, the
# camera's pose given as cMo (our X_CT).
TUTORIAL = """
target_points: [[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]]
camera_pose_desired: {translation: [0, 0, -0.75]}
controller: {gain: 0.5, period: 0.04, tolerance: 1.0e-8}
max_time: 60
"""

# ViSP, case A (caseA.cpp): per interaction, |e_0|, |e_50|, |e_149|, the first k with |e_k|
# below 1e-2, 1e-4, 1e-6 and 1e-8, v_0 = [v; w], cMo at k = 149 (t, theta-u).
CASE_A = {
    "current": (0.46910834244102045, 0.1705395965249038, 0.022999042086145574,
                (191, 419, 647, 875),
                [0.010033090113674148, -0.04475670204268756, -0.06391670757058644,
                 0.0751236901974035, 0.0011638611444083624, 0.5158536868953214],
                [0.005834396463445912, -0.003813060933576015, 0.7700907900010946],
                [0.00015333172085803457, -0.014260128788900485, 0.02910623164871742]),
    "desired": (0.46910834244102045, 0.25116855762070267, 0.0347624835862728,
                (211, 439, 667, 895),
                [0.09978442091717254, -0.06550805295801493, 0.20116637202056326,
                 -0.03560056244812567, -0.05737487004134101, 0.29080412080573087],
                [0.00243809851082874, -0.010373034008184664, 0.7480550973390216],
                [0.02808271249215738, 0.002944448948182811, 0.048566634604220865]),
    "mean": (0.46910834244102045, 0.2013339829474566, 0.029262272059792243,
             (203, 431, 659, 887),
             [0.18908099481896357, 0.00235142332561189, 0.13424639566286797,
              0.09401708525392083, -0.15595807281235974, 0.45171921991358455],
             [0.005866528087632605, -0.006912006938433607, 0.7615928892393307],
             [0.009032325989626526, -0.005421979408172469, 0.042221133710013715]),
}


def tutorial_text(extra: str = "") -> str:
    """The tutorial's scenario with cMo0 as X_TC0 = cMo0^-1 (the visp-4pts built-in's pose)."""
    return TUTORIAL + """
camera_pose_initial:
  translation: [-0.2428447698970662, 0.0983553890621852, -0.9817599682081497]
  rotation: !AngleAxis
    angle_deg: 51.96152422706632
    axis: [-0.19245008972987523, 0.19245008972987523, -0.9622504486493763]
""" + extra


@pytest.mark.parametrize("interaction", CASE_A)
def test_tutorial_4pts_equals_visp_iteration_for_iteration(interaction):
    e0, e50, e149, thresholds, v0, t149, tu149 = CASE_A[interaction]
    result = run_free_camera(tutorial_text(), {"controller.interaction": interaction})
    series = result.series
    e = series["error_norm"]
    assert result.metrics["status"] == "converged"
    np.testing.assert_allclose([e[0], e[50], e[149]], [e0, e50, e149], rtol=1e-9)
    assert [first_below(e, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)] == \
        list(thresholds)
    assert result.metrics["iterations"] == thresholds[-1]
    np.testing.assert_allclose(series["twist"][0], v0, rtol=1e-8, atol=1e-12)
    t, tu = camera_in_target(series, 149)
    np.testing.assert_allclose(t, t149, atol=1e-10)
    np.testing.assert_allclose(tu, tu149, atol=1e-10)


def test_tutorial_4pts_adaptive_gain_equals_visp():
    """vpAdaptiveGain(4, 0.4, 30), evaluated by vpServo at |L^+ e|_inf."""
    result = run_free_camera(tutorial_text(), {"controller.gain_at_zero": 4.0,
                                               "controller.gain": 0.4,
                                               "controller.gain_slope_at_zero": 30.0})
    e = result.series["error_norm"]
    assert [first_below(e, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)] == \
        [91, 118, 144, 170]
    np.testing.assert_allclose([e[50], e[149]], [0.194947044, 3.88351319e-07], rtol=1e-8)
    np.testing.assert_allclose(result.series["twist"][0], [
        0.00803980404, -0.0358648343, -0.0512182985, 0.0601987764, 0.000932635452,
        0.413368415], rtol=1e-8)


# Case B (caseB.cpp, no cap): the textbook's points at (+-4, +-4, 8) in the desired camera
# frame, the camera turned by psi about its optical axis, lambda 1, dt 0.01 s, current L.
# Written in the book's frame: the camera at the origin, the target plane at z = 8.
# psi: (max Z over the run, first k with |e| < 1e-6, min over the run of sigma_min(L)).
CASE_B = {
    math.pi / 4: (8.66588944, 1383, 0.0397548933),
    math.pi / 2: (11.3502416, 1444, 0.0192912434),
    3 * math.pi / 4: (21.0996597, 1471, 0.00328303265),
    7 * math.pi / 8: (41.8207597, 1477, 0.000433390678),
}

@pytest.mark.slow
@pytest.mark.parametrize("psi", CASE_B, ids=["pi/4", "pi/2", "3pi/4", "7pi/8"])
def test_book_geometry_rotation_equals_visp(psi):
    max_z, iterations, sigma = CASE_B[psi]
    metrics = run_free_camera(book_geometry(psi, 0.01)).metrics
    assert metrics["status"] == "converged"
    assert metrics["iterations"] == iterations
    assert metrics["max_depth"] == pytest.approx(max_z, rel=1e-8)
    assert metrics["min_singular_value"] == pytest.approx(sigma, rel=1e-8)


# Case C (caseC.cpp, no cap): a 0.5 m square, the desired view 1 m away, the camera starting
# at Trans(1, 1, -6) Rz(0.6) in the square's frame, lambda 2, dt 0.04 s: |e| < 1e-6 at
# k = 161, the pixel error (f = 800 px) under 0.5 px at k = 84.
CORKE_GEOMETRY = """
target_points: [[-0.25, -0.25, 0], [-0.25, 0.25, 0], [0.25, 0.25, 0], [0.25, -0.25, 0]]
camera_pose_desired: {translation: [0, 0, -1]}
camera_pose_initial: {translation: [1, 1, -6], rotation: !Rpy {deg: [0, 0, 34.37746770784939]}}
camera: {width: 1000, height: 1000, fx: 800, fy: 800, cx: 500, cy: 500}
controller: {gain: 2.0, period: 0.04}
max_time: 30
"""


def test_far_start_equals_visp_in_normalized_and_pixel_error():
    normalized = run_free_camera(CORKE_GEOMETRY, {"controller.tolerance": 1e-6})
    pixels = run_free_camera(CORKE_GEOMETRY, {"controller.tolerance_px": 0.5})
    assert normalized.metrics["iterations"] == 161
    assert pixels.metrics["iterations"] == 84
    assert normalized.metrics["max_depth"] == pytest.approx(6.0)


# Case D (caseD.cpp): PBVS, vpFeatureTranslation(cdMc) + vpFeatureThetaU(cdRc), on the
# tutorial's geometry with the true pose: |e_0|, |e_149|, first k with |e| < 1e-4, and the
# camera centre's largest distance from the straight line to its goal (m).
def test_pbvs_on_the_tutorial_equals_visp():
    result = run_free_camera(tutorial_text(), {"controller.law": "pbvs",
                                               "controller.tolerance": 1e-4,
                                               "extractor.pose_source": "truth"})
    e = result.series["error_norm"]
    np.testing.assert_allclose([e[0], e[149]], [0.972022, 0.0479029], rtol=1e-5)
    assert result.metrics["iterations"] == 455
    centre = result.series["camera_position"]
    start, goal = centre[0], np.array([0.0, 0.0, -0.75])
    direction = (goal - start) / np.linalg.norm(goal - start)
    offsets = (centre - start) - np.outer((centre - start) @ direction, direction)
    assert np.max(np.linalg.norm(offsets, axis=1)) == pytest.approx(4.57023e-4, rel=1e-4)


# Case E (visp2/caseE.cpp): a 3-D target (five points off one plane), cdMo (0.02, -0.01, 0.8),
# cMo0 (-0.05, 0.08, 1.1; theta-u (5, -8, 40) deg), lambda 0.5, dt 0.04 s. Per interaction:
# |e_0|, |e_149|, the first k below 1e-2, 1e-4, 1e-6, 1e-8, and v_0.
THREE_D = f"""
target_points: [[-0.1, -0.1, 0], [0.1, -0.1, 0.05], [0.1, 0.1, -0.03], [-0.1, 0.1, 0.02],
                [0, 0, 0.08]]
camera_pose_desired: {pose_from_cMo([0.02, -0.01, 0.8], [0, 0, 0])}
camera_pose_initial: {pose_from_cMo([-0.05, 0.08, 1.1], np.radians([5, -8, 40]))}
controller: {{gain: 0.5, period: 0.04, tolerance: 1.0e-8}}
max_time: 60
"""
CASE_E = {
    "current": (0.3262131272388625, 0.01600830519712805, (173, 401, 629, 857),
                [0.07928531250144799, 0.08470740999908277, 0.03095549847476224,
                 0.013128328785840027, -0.077177739768384, 0.44155738939505174]),
    "desired": (0.3262131272388625, 0.026134502596508687, (198, 426, 654, 882),
                [0.027909328816673587, 0.052958585551129894, 0.17775075552099023,
                 0.031978950660586924, -0.06621322240113386, 0.23141444561933985]),
    "mean": (0.3262131272388625, 0.02088433054373364, (186, 415, 643, 871),
             [0.04223834867704922, 0.08038209516449374, 0.16210539312694425,
              0.036749645042858825, -0.07099557839934655, 0.34291369125204524]),
}


@pytest.mark.parametrize("interaction", CASE_E)
def test_3d_target_equals_visp(interaction):
    e0, e149, thresholds, v0 = CASE_E[interaction]
    result = run_free_camera(THREE_D, {"controller.interaction": interaction})
    e = result.series["error_norm"]
    np.testing.assert_allclose([e[0], e[149]], [e0, e149], rtol=1e-9)
    assert [first_below(e, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)] == \
        list(thresholds)
    np.testing.assert_allclose(result.series["twist"][0], v0, rtol=1e-8, atol=1e-12)
    assert result.metrics["max_depth"] == pytest.approx(1.1789612670528664, rel=1e-12)


# Case F (visp2/caseF.cpp): case B at psi = 0.99 pi. Current L retreats to 625.893757 m and
# needs 1478 iterations to |e| < 1e-6; the mean of L and L* turns in place (max Z 8) in 1456.
@pytest.mark.parametrize("interaction, max_z, iterations",
                         [("current", 625.8937572606492, 1478), ("mean", 8.0, 1456)])
def test_book_geometry_near_pi_equals_visp(interaction, max_z, iterations):
    metrics = run_free_camera(book_geometry(0.99 * math.pi, 0.01),
                              {"controller.interaction": interaction}).metrics
    assert metrics["status"] == "converged"
    assert metrics["iterations"] == iterations
    assert metrics["max_depth"] == pytest.approx(max_z, rel=1e-8)


# Case J (visp/caseJ.cpp): vpServo EYEINHAND_L_cVe_eJe on the tutorial's four points with a
# fixed 6 x 7 eJe (cVe = I), lambda 0.5, CURRENT L, dt 0.04, from cMo (0.1, -0.05, 1; theta-u
# (5, -5, 20) deg) to cdMo (0, 0, 0.75), joint 5 limited to +-0.15 rad (the others +-10);
# qdot = qdot1 + secondaryTaskJointLimitAvoidance(q, qdot1, qmin, qmax) (rho 0.1, rho1 0.3,
# lambda_tune 0.7, the large projection operator). ViSP 3.5's guard (its issue #1946) never acts
# in this run, so the fixed law we port gives ViSP 3.5's trajectory. Alone, the primary task
# takes joint 5 to 0.254026 rad, past its limit; with the secondary task its maximum is
# 0.125597577 (k = 26) and |e| < 1e-6 first at k = 619, q then as below.
EYE_JACOBIAN = np.array([[1, 0, 0, 0, 0.2, 0, 0.5], [0, 1, 0, -0.2, 0, 0, -0.5],
                         [0, 0, 1, 0, 0, 0, 0.5], [0, 0, 0, 1, 0, 0, 0.5],
                         [0, 0, 0, 0, 1, 0, -0.5], [0, 0, 0, 0, 0, 1, 0.5]], dtype=float)
CASE_J_Q_AT_CONVERGENCE = [-0.08806965118794673, 0.2041088503030026, 0.023437696807517658,
                           -0.1416609824355062, 0.1389864923092603, 0.12476750620795404,
                           0.4508356976422917]
CASE_J_SECONDARY_AT_25 = [-0.02256256518457411, 0.015048422529271882, -0.01883817068329908,
                          -0.018813606887984273, 0.01888560152988934, -0.020460859676262842,
                          0.03770112639975448]


def test_joint_limit_avoidance_equals_visp():
    from pydrake.math import RotationMatrix
    from pydrake.common.eigen_geometry import AngleAxis

    from ibvs.arm_control import classic_projection, joint_limit_avoidance, large_projection
    from ibvs.interaction import interaction_matrix
    from ibvs.rigid_motion import exp_body_twist

    points = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])
    desired = points + [0, 0, 0.75]
    s_desired = (desired[:, :2] / desired[:, 2:]).reshape(-1)
    theta_u = np.radians([5, -5, 20])
    R_CO = RotationMatrix(AngleAxis(np.linalg.norm(theta_u), theta_u / np.linalg.norm(theta_u)))
    R_CO, p_CO = R_CO.matrix(), np.array([0.1, -0.05, 1.0])  # the camera moves, O stays
    q_min, q_max = np.full(7, -10.0), np.full(7, 10.0)
    q_min[5], q_max[5] = -0.15, 0.15
    q, peak, secondary = np.zeros(7), -np.inf, {}
    for k in range(2000):
        p_CP = points @ R_CO.T + p_CO
        s = (p_CP[:, :2] / p_CP[:, 2:]).reshape(-1)
        e = s - s_desired
        J1 = interaction_matrix(s, p_CP[:, 2]) @ EYE_JACOBIAN
        qdot1 = -0.5 * np.linalg.pinv(J1, rcond=1e-6) @ e
        P = large_projection(classic_projection(J1), J1.T @ e, np.linalg.norm(e), 0.1, 0.7)
        secondary[k] = joint_limit_avoidance(q, qdot1, q_min, q_max, P, 0.1, 0.3, 0.7)
        peak = max(peak, q[5])
        if np.linalg.norm(e) < 1e-6:
            break
        qdot = qdot1 + secondary[k]
        R_C0C1, p_C0C1 = exp_body_twist(EYE_JACOBIAN @ qdot, 0.04)
        R_CO, p_CO = R_C0C1.T @ R_CO, R_C0C1.T @ (p_CO - p_C0C1)
        q = q + 0.04 * qdot
    assert k == 619
    assert peak == pytest.approx(0.12559757677666955, abs=1e-9)
    assert not np.any(secondary[24]) and np.any(secondary[25])  # q5 entered its zone at 25
    np.testing.assert_allclose(secondary[25], CASE_J_SECONDARY_AT_25, atol=1e-10)
    np.testing.assert_allclose(q, CASE_J_Q_AT_CONVERGENCE, atol=1e-8)


# Case G (visp/caseG.cpp): vpServo on four vpFeatureLine, the edges of a 0.2 m square on the
# object plane z = 0, built as ViSP's servoSimuSquareLine2DCamVelocityDisplay does; cdMo
# (0, 0, 0.75), cMo_0 (0.05, -0.03, 1; theta-u (5, -5, 25) deg), lambda 0.5, dt 0.04, L
# current, no velocity cap. ViSP's example gives lines 1 and 2 the other direction than the
# square's corners run (its planes' order), so their (rho, theta) are ours with rho negated
# and theta turned by pi; the servo is the same.
CASE_G = {
    "s_star": [-0.1333333333333333, 1.5707963267948966, 0.1333333333333333, 0,
               0.1333333333333333, 1.5707963267948966, -0.1333333333333333, 0],
    "s_0": [-0.1494897052341183, 2.019752098460807, 0.13014556016026557, 0.448835408002013,
            0.051388765288402125, 1.9989460358572515, -0.06750258482732399,
            0.4358431960116298],
    "e_norms": (0.8874715562765992, 0.3232157850815558, 0.0437405677644608),  # k 0, 50, 149
    "thresholds": (223, 450, 678, 906),
    "v_0": [0.07935886545112122, 0.035973835213301816, 0.16366457660101758,
            0.056111360893041626, -0.04601893126896828, 0.21580787510846472],
    "cMo_149": ([0.0012392082321287523, -0.0017705600127307791, 0.7594144918542747],
                [0.002893323873163426, -0.003933831321675559, 0.021702611810190044]),
    "cMo_stop": ([2.70349242992296e-10, -4.047450118116469e-10, 0.7500000021213619],
                 [6.418772041660858e-10, -8.931633765918434e-10, 4.9521518283648924e-09]),
}


def test_lines_equal_visp_iteration_for_iteration():
    from ibvs.lines import edge_lines

    text = ("target_points: [[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]]\n"
            "features: lines\ncamera_pose_desired: {translation: [0, 0, -0.75]}\n"
            "controller: {gain: 0.5, period: 0.04, tolerance: 1.0e-8}\nmax_time: 60\n"
            + UNBOUNDED + "camera_pose_initial: "
            + pose_from_cMo([0.05, -0.03, 1.0], np.radians([5.0, -5.0, 25.0])) + "\n")
    result = run_free_camera(text)
    series, metrics = result.series, result.metrics
    flipped = np.array([1, 1, -1, 1, -1, 1, 1, 1.0])  # ViSP's lines 1 and 2 run the other way

    def as_visp(lines):
        lines = lines * flipped
        lines[[3, 5]] = np.angle(np.exp(1j * (lines[[3, 5]] + math.pi)))
        return lines

    np.testing.assert_allclose(as_visp(edge_lines(series["desired_features"])),
                               CASE_G["s_star"], atol=1e-12)
    np.testing.assert_allclose(as_visp(edge_lines(series["features"][0])), CASE_G["s_0"],
                               atol=1e-12)
    e = series["error_norm"]
    np.testing.assert_allclose([e[0], e[50], e[149]], CASE_G["e_norms"], rtol=1e-9)
    assert [first_below(e, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)] == \
        list(CASE_G["thresholds"])
    assert metrics["status"] == "converged" and metrics["iterations"] == 906
    np.testing.assert_allclose(series["twist"][0], CASE_G["v_0"], rtol=1e-8, atol=1e-12)
    for k, (t_visp, tu_visp) in ((149, CASE_G["cMo_149"]), (906, CASE_G["cMo_stop"])):
        t, tu = camera_in_target(series, k)
        np.testing.assert_allclose(t, t_visp, atol=1e-10)
        np.testing.assert_allclose(tu, tu_visp, atol=1e-10)
    assert metrics["final_position_error_m"] < 1e-8


# Case H (visp/caseH.cpp): vpServo on vpFeatureMomentCommon's x_n, y_n, a_n, alpha and two
# C-invariants (P_x, P_y; or S_x, S_y) of a dense quadrilateral, as ViSP's servoMomentPolygon
# does; cdMo (0, 0, 0.8), cMo_0 (0.05, -0.04, 1; theta-u (3, -4, 30) deg), lambda 0.5, dt
# 0.04, L current, its pseudo-inverse's threshold 1e-6, no velocity cap. Per invariants: s*,
# s_0, |e| at k 0, 50, 149, the first k below 1e-2 ... 1e-8, v_0, cMo at k 149 and at the stop.
MOMENTS_POLYGON = [[-0.1, -0.08, 0], [0.12, -0.1, 0], [0.09, 0.11, 0], [-0.11, 0.07, 0]]
CASE_H = {
    "pxpy": ([0.005999999999999991, -0.0006666666666666618, 0.8, -0.15722788023281475,
              0.021333681111427683, 0.05751181853371573],
             [0.05478425249529649, -0.038516527300406826, 1.0024505096723335,
              0.3720045943512183, 0.020348968495309858, 0.052806479911236354],
             (0.5700077597129128, 0.2122661394123375, 0.028711514482431106),
             (202, 430, 658, 886),
             [-0.0032224555542825304, 0.1442631753312448, 0.10774357309403398,
              0.17929512838435285, 0.014629563013801779, 0.3329084089388952],
             ([0.0024898340925981616, -0.001819166837253347, 0.8104333333850844],
              [0.018138755350007776, -0.005301395234278224, 0.029395575322693466]),
             ([8.537967416399894e-10, -6.088055060082809e-10, 0.8000000035853085],
              [7.137183514333e-09, -1.9924752611699644e-09, 1.0124980269129984e-08])),
    "sxsy": ([0.005999999999999991, -0.0006666666666666618, 0.8, -0.15722788023281475,
              0.2099918330277358, -0.11582421420138037],
             [0.05478425249529649, -0.038516527300406826, 1.0024505096723335,
              0.3720045943512183, 0.12032219129515476, -0.19577806361584166],
             (0.5825109431994261, 0.21212374560303937, 0.028704817224532216),
             (202, 430, 658, 886),
             [-0.05178720148501184, -0.062494120352914295, 0.1082354937223564,
              -0.028149476001103513, 0.06485823892480483, 0.2701719310964436],
             ([0.002596626392536369, -0.0019420171012320755, 0.8098359542070851],
              [0.00527924442397615, -0.012023065361331707, 0.02556313394152691]),
             ([8.894387865110431e-10, -6.605899507960977e-10, 0.8000000033751062],
              [2.068537768157297e-09, -4.241838276464183e-09, 8.689985184565097e-09])),
}


def moments_text(invariants: str) -> str:
    return (f"target_points: {MOMENTS_POLYGON}\nfeatures: moments\n"
            f"moment_invariants: {invariants}\ncamera_pose_desired: {{translation: [0, 0, -0.8]}}\n"
            "controller: {gain: 0.5, period: 0.04, tolerance: 1.0e-8, rank_threshold: 1.0e-6}\n"
            "max_time: 60\n" + UNBOUNDED + "camera_pose_initial: "
            + pose_from_cMo([0.05, -0.04, 1.0], np.radians([3.0, -4.0, 30.0])) + "\n")


class VispMomentLaw:
    """The moment law with ViSP 3.5's L_xn[vx] (-a_n C - A x_n - B y_n, where the derivative
    has A x_n / 2): to show that this one entry is all that differs."""

    def __new__(cls, law):
        features = law.features

        def visp_features(s, plane=None):
            moments, L = features(s, plane)
            if plane is not None:
                L = L.copy()
                L[0, 0] -= 0.5 * plane[0] * moments[0]
            return moments, L
        law.features = visp_features
        return law


def visp_loop(law, R_CT, p_CT, polygon, dt=0.04, tolerance=1e-8, limit=3000):
    """ViSP's loop: e_k at cMo_k, then cMo_k+1 = exp(v_k dt)^-1 cMo_k. Returns |e_k|, v_0,
    and cMo (t, theta-u) at k = 149 and at the stop."""
    from ibvs.rigid_motion import exp_body_twist, theta_u

    norms, twists, poses = [], [], []
    for _ in range(limit):
        p_C = np.asarray(polygon, float) @ R_CT.T + p_CT
        step = law.step((p_C[:, :2] / p_C[:, 2:]).reshape(-1), p_C[:, 2])
        norms.append(float(np.linalg.norm(step.error)))
        twists.append(step.twist)
        poses.append((p_CT, theta_u(R_CT)))
        if norms[-1] < tolerance:
            return np.array(norms), twists[0], poses[149], poses[-1]
        R_step, p_step = exp_body_twist(step.twist, dt)
        R_CT, p_CT = R_step.T @ R_CT, R_step.T @ (p_CT - p_step)
    raise AssertionError("did not converge")


@pytest.mark.parametrize("invariants", CASE_H)
def test_moments_equal_visp(invariants):
    """The features, the error and the iterations are ViSP's. One entry of the interaction
    matrix is not (ViSP 3.5's L_xn[vx] lacks a half; ours is the derivative, as
    tests/test_moments.py checks): with S_x, S_y the servo still ends at ViSP's pose, at the
    same iteration; with P_x, P_y (a task near rank 5 here, sigma_min / sigma_max 5e-5) it
    ends one iteration earlier, at another pose with the same features (6.8 cm and 4.9 deg
    from the desired one; ViSP's path reaches the goal). With ViSP's entry (VispMomentLaw) our
    law makes ViSP's run to the iteration and to 1e-9 m."""
    s_star, s_0, norms, thresholds, v_0, (t149, tu149), (t_stop, tu_stop) = CASE_H[invariants]
    result = run_free_camera(moments_text(invariants))
    series, metrics = result.series, result.metrics
    scenario = load_scenario("free-camera", None, moments_text(invariants))
    law = scenario.resolve().law
    np.testing.assert_allclose(law.moments_desired, s_star, atol=1e-14)
    np.testing.assert_allclose(law.features(series["features"][0])[0], s_0, atol=1e-14)
    e = series["error_norm"]
    assert e[0] == pytest.approx(norms[0], rel=1e-12)
    assert metrics["status"] == "converged"
    found = [first_below(e, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)]
    assert all(abs(ours - visp) <= 1 for ours, visp in zip(found, thresholds)), found
    t, tu = camera_in_target(series, metrics["iterations"])
    if invariants == "sxsy":
        assert found == list(thresholds)
        np.testing.assert_allclose([e[50], e[149]], norms[1:], rtol=1e-4)
        np.testing.assert_allclose(t, t_stop, atol=1e-8)
        assert metrics["final_position_error_m"] < 1e-8
    else:
        assert 0.06 < metrics["final_position_error_m"] < 0.08
        assert 4.0 < metrics["final_rotation_error_deg"] < 6.0
    R_CT0 = np.linalg.inv(scenario.camera_pose_initial.GetDeterministicValue().rotation()
                          .matrix())
    p_CT0 = -R_CT0 @ scenario.camera_pose_initial.GetDeterministicValue().translation()
    visp = VispMomentLaw(load_scenario("free-camera", None, moments_text(invariants))
                         .resolve().law)
    norms_visp, v_visp, at_149, at_stop = visp_loop(visp, R_CT0, p_CT0, MOMENTS_POLYGON)
    np.testing.assert_allclose(norms_visp[[0, 50, 149]], norms, rtol=1e-9)
    assert [first_below(norms_visp, threshold) for threshold in (1e-2, 1e-4, 1e-6, 1e-8)] \
        == list(thresholds)
    np.testing.assert_allclose(v_visp, v_0, rtol=1e-9, atol=1e-13)
    for (t_ours, tu_ours), (t_v, tu_v) in ((at_149, (t149, tu149)), (at_stop, (t_stop, tu_stop))):
        np.testing.assert_allclose(t_ours, t_v, atol=1e-9)
        np.testing.assert_allclose(tu_ours, tu_v, atol=1e-9)


# ViSP, case K (caseK.cpp: its photometricVisualServoing examples on our texture, the built-in
# value-noise, which gen_texture.py wrote): vpFeatureLuminance on a 320 x 240 image (px = py =
# 870, u0 = 160, v0 = 120), border 10, Z = 1 for every pixel, the plane 0.6 x 0.43 m at cdMo
# (0, 0, 1), cMo_0 (0, 0, 1.2; theta-u (15, -5, 20) deg). Its desired and initial images
# (vpImageSimulator) are visp/caseK_desired.pgm and visp/caseK_initial.pgm. Numbers at k = 0:
# Lsd^T Lsd, Lsd^T e_0, L(I_0)'s singular values, and v_0 of its two laws: the LM-like law
# -30 (Hsd + 0.01 diag(Hsd))^-1 Lsd^T e (photometricVisualServoingWithoutVpServo) and vpServo's
# -30 L(I_0)^+ e (photometricVisualServoing, current L, threshold 1e-6).
CASE_K = {
    "sse_0": 105267212,
    "Hsd": [[1289084500061.7668, -8680230432.882774, -1308205830.25154, 8247523981.509987,
             1301910801918.011, -1868809060.4539099],
            [-8680230432.882774, 1986644744332.3853, 6733883656.342499, -1997292240251.2373,
             -8596933233.27009, 10615455754.781757],
            [-1308205830.25154, 6733883656.342499, 23473797775.045334, -6866524889.693263,
             -1415177002.8028648, 349409251.76017195],
            [8247523981.509987, -1997292240251.2373, -6866524889.693263, 2008115229478.2825,
             8157892389.949417, -10718155108.571594],
            [1301910801918.011, -8596933233.27009, -1415177002.8028648, 8157892389.949417,
             1315065591536.4858, -1882238161.3468652],
            [-1868809060.4539099, 10615455754.781757, 349409251.76017195, -10718155108.571594,
             -1882238161.3468652, 26544298847.32548]],
    "Lsd_t_e0": [-19634518.107626535, 99044812.56236702, -27952802.503801484,
                 -98802475.60479997, -22166373.30293952, -46029306.50273237],
    "sigma_L0": [8703.26975157078, 13095.844019286422, 176339.5098120438, 194413.24164796827,
                 1801931.0717489477, 2348214.425147484],
    "v0_lm": [-0.0025068964992614557, -0.0013686070518905654, 0.03518568664779669,
              0.0005046089201807323, 0.0030568951291150663, 0.05183156022930073],
    "v0_current": [-0.4417127776486905, -0.0152348873137468, 0.04239359439110328,
                   -0.014848733205767349, 0.4394243993535102, 0.029105689279745318],
    # The LM run: mu 0.01 for k = 0 ... 88, 1e-4 from k = 89 (the example's switch); it stops
    # after the first pass with sse = |e|^2 <= 1e4: 137 passes, then 1.91150696 mm and
    # 0.108935137 deg from the desired pose (after the last velocity); sse at k = 1, 50, 88.
    "passes": 137, "final_mm": 1.91150696, "final_deg": 0.108935137,
    "sse": {1: 104854949, 50: 88603096, 88: 73502027},
}
VISP_PLANE = np.array([[-0.3, -0.215, 0], [0.3, -0.215, 0], [0.3, 0.215, 0], [-0.3, 0.215, 0]])


def visp_photometric_law(mu: float, interaction: str):
    import cv2
    from pathlib import Path
    from ibvs.ibvs_law import IbvsSettings
    from ibvs.photometric import PhotometricLaw

    here = Path(__file__).parent / "visp"
    desired, initial = (cv2.imread(str(here / f"caseK_{name}.pgm"), cv2.IMREAD_GRAYSCALE)
                        .astype(float) for name in ("desired", "initial"))
    law = PhotometricLaw(IbvsSettings(gain=30.0, interaction=interaction, rank_threshold=1e-6),
                         VISP_PLANE[:, :2].reshape(-1), np.ones(4), desired,
                         (870.0, 870.0, 160.0, 120.0), 10, mu)
    return law, initial


def test_photometric_law_equals_visp_on_its_own_images():
    """From ViSP's images: its L (through H = L^T L), its error, its singular values and both
    of its laws' first twists."""
    lm, initial = visp_photometric_law(0.01, "desired")
    np.testing.assert_allclose(lm.H_desired, CASE_K["Hsd"], rtol=1e-12,
                               atol=1e-13 * np.abs(CASE_K["Hsd"]).max())
    step = lm.step(initial.reshape(-1), np.ones(1))
    assert step.error @ step.error == CASE_K["sse_0"]
    np.testing.assert_allclose(lm.L_desired_image.T @ step.error, CASE_K["Lsd_t_e0"],
                               rtol=1e-10)
    np.testing.assert_allclose(step.twist, CASE_K["v0_lm"], rtol=1e-10, atol=1e-15)
    current, _ = visp_photometric_law(0.0, "current")
    step = current.step(initial.reshape(-1), np.ones(1))
    np.testing.assert_allclose(step.twist, CASE_K["v0_current"], rtol=1e-9)
    sigma = np.linalg.svd(current.interaction(initial), compute_uv=False)
    np.testing.assert_allclose(sigma[::-1], CASE_K["sigma_L0"], rtol=1e-10)


def test_photometric_servo_makes_visp_run_with_our_images():
    """ViSP's LM loop (its mu schedule and stopping rule) on our exact images of the same plane,
    rounded to grey levels as ViSP's are (its simulator also truncates 62 of the 256 levels by
    one, which we do not): the same pass count within 2, sse within 0.5 %, and the final pose
    within 0.2 mm and 0.01 deg of ViSP's."""
    from cameras.photometric_camera import plane_image
    from cameras.textures import value_noise
    from ibvs.camera import PinholeCamera
    from ibvs.rigid_motion import exp_body_twist, theta_u

    camera = PinholeCamera(320, 240, 870.0, 870.0, 160.0, 120.0)
    texture = value_noise().astype(float)

    def image(R_CT, p_CT):
        return np.floor(plane_image(texture, VISP_PLANE @ R_CT.T + p_CT, camera) + 0.5)

    law, _ = visp_photometric_law(0.01, "desired")
    law = type(law)(law.settings, law.s_desired, law.Z_desired, image(np.eye(3), [0, 0, 1.0]),
                    (870.0, 870.0, 160.0, 120.0), 10, 0.01)
    angle = np.radians([15.0, -5.0, 20.0])
    theta = np.linalg.norm(angle)
    K = np.cross(np.eye(3), angle / theta)
    R_CT = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
    p_CT = np.array([0.0, 0.0, 1.2])
    sse = {}
    for k in range(400):
        law.mu = 0.01 if k < 89 else 1e-4
        step = law.step(image(R_CT, p_CT).reshape(-1), np.ones(1))
        sse[k] = float(step.error @ step.error)
        R_step, p_step = exp_body_twist(step.twist, 0.04)
        R_CT, p_CT = R_step.T @ R_CT, R_step.T @ (p_CT - p_step)
        if sse[k] <= 1e4:
            break
    assert abs(k + 1 - CASE_K["passes"]) <= 2
    for at, visp in CASE_K["sse"].items():
        assert sse[at] == pytest.approx(visp, rel=5e-3)
    # the camera's pose in the desired camera's frame: cdMc = cdMo cMo^-1
    position_mm = 1e3 * np.linalg.norm(-R_CT.T @ p_CT + [0.0, 0.0, 1.0])
    rotation_deg = math.degrees(np.linalg.norm(theta_u(R_CT)))
    assert position_mm == pytest.approx(CASE_K["final_mm"], abs=0.2)
    assert rotation_deg == pytest.approx(CASE_K["final_deg"], abs=0.01)
