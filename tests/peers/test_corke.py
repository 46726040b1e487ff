"""Peter Corke's machinevision-toolbox-python 2.4.1 (spatialmath-python 1.1.19), run once by
`corke/run_corke.py` (ours). Its classic IBVS example (the IBVS class docstring; Robotics,
Vision and Control, 3rd ed., section 15.2.2), in the toolbox's own world frame: the camera
`CentralCamera.Default()` (f = 800 px, principal point (500, 500), 1000 x 1000) at
Trans(1, 1, -3) Rz(0.6), the points `mkgrid(2, 0.5, pose=SE3.Tz(3))`, the desired pixels
200 [[-1, -1, 1, 1], [-1, 1, 1, -1]] + pp (the camera at Tz(2)), lambda 0.08 per step,
stopping when the pixel error norm, measured before a step's motion, is below eterm = 0.5 px.

Its step moves the camera by the first-order `SE3.Delta(v)`, ours by the exact motion of the
held twist, so the errors agree at step 0 only and the step counts may differ by one (with
the exact exponential in Corke's loop the count is the same, 85 steps)."""

import numpy as np
import pytest

from ibvs.interaction import interaction_matrix
from peer_helpers import run_free_camera

CORKE_WORLD = """
target_points: [[-0.25, -0.25, 3], [-0.25, 0.25, 3], [0.25, 0.25, 3], [0.25, -0.25, 3]]
camera_pose_desired: {translation: [0, 0, 2]}
camera_pose_initial: {translation: [1, 1, -3], rotation: !Rpy {deg: [0, 0, 34.37746770784939]}}
desired_features_px: [[300, 300], [300, 700], [700, 700], [700, 300]]
camera: {width: 1000, height: 1000, fx: 800, fy: 800, cx: 500, cy: 500}
controller: {gain: 2.0, period: 0.04, tolerance_px: 0.5}
max_time: 20
"""
PERIOD = 0.04  # lambda 0.08 per step = 2 /s over 0.04 s: Corke's v is our twist times this

# The toolbox's run (results.json, runs.classic_niter1000): the pixel error norm at step 0,
# the raw velocity of step 0 ([v; w], per step), and the last step, whose error (0.4986 px)
# is below eterm.
ERROR_0_PX = 618.9307814185785
VELOCITY_0 = [-0.48000000000002885, -0.4799999999999951, 1.8969665709398766,
              2.220446049250313e-16, 4.6629367034256575e-15, -0.2710283872296166]
LAST_STEP = 84


def test_classic_example_equals_the_toolbox():
    result = run_free_camera(CORKE_WORLD)
    series = result.series
    assert series["error_px_norm"][0] == pytest.approx(ERROR_0_PX, rel=1e-12)
    np.testing.assert_allclose(series["twist"][0] * PERIOD, VELOCITY_0, atol=1e-12)
    assert result.metrics["status"] == "converged"
    assert result.metrics["iterations"] == LAST_STEP
    assert result.metrics["max_depth"] == pytest.approx(6.0)  # no retreat, as the toolbox's


# The toolbox with a fixed depth (IBVS(depth=Z)): Z -> (steps, step 0's velocity) -- the
# step count is the last step's index + 1.
FIXED_DEPTH = {1.0: (108, [-0.08, -0.08, 0.3161610952, 0.0, 0.0, -0.2710283872]),
               10.0: (71, None)}


@pytest.mark.parametrize("depth", FIXED_DEPTH)
def test_classic_example_with_a_fixed_depth_equals_the_toolbox(depth):
    steps, velocity = FIXED_DEPTH[depth]
    result = run_free_camera(CORKE_WORLD, {"controller.interaction": "constant_depth",
                                           "controller.constant_depth": depth})
    assert result.metrics["iterations"] == steps - 1
    if velocity is not None:
        np.testing.assert_allclose(result.series["twist"][0] * PERIOD, velocity, atol=1e-10)


def test_interaction_matrix_equals_visjac_p():
    """`CentralCamera.Default().visjac_p((u, v), 2)`: the pixel interaction matrix, rows
    (du, dv), columns [v; w] of the camera, = diag(f, f) times ours at (x, y) = K^-1 (u, v)."""
    toolbox = {(400, 300): [[-400.0, 0.0, -50.0, 25.0, -812.5, -200.0],
                            [0.0, -400.0, -100.0, 850.0, -25.0, 100.0]],
               (200, 300): [[-400.0, 0.0, -150.0, 75.0, -912.5, -200.0],
                            [0.0, -400.0, -100.0, 850.0, -75.0, 300.0]]}
    for (u, v), expected in toolbox.items():
        s = np.array([(u - 500) / 800, (v - 500) / 800])
        L = interaction_matrix(s, np.array([2.0]))
        np.testing.assert_allclose(800.0 * L, expected, atol=1e-12)
