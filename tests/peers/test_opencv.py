"""OpenCV 5.1.0 (opencv-python-headless 5.1.0.95), run once: its projection with lens
distortion (`cv2.projectPoints`) and its PnP (`cv2.solvePnP` SQPnP refined by
`cv2.solvePnPRefineLM`). Our lens model is our own code; our pose estimate wraps OpenCV with
conventions of our own (normalized coordinates, frames), which these numbers check."""

import numpy as np

from cameras.lens import distort_normalized, undistort_pixels
from cameras.pose_estimation import estimate_pose
from ibvs.camera import PinholeCamera

# cv2.projectPoints(p_CP, rvec=0, tvec=0, K, dist) with this K and these coefficients
# (k1, k2, p1, p2, k3): the pixels it printed.
CAMERA = PinholeCamera(640, 480, 612.5, 608.0, 331.25, 241.75)
DISTORTION = [-0.21, 0.065, 0.0011, -0.0007, -0.012]
P_CP = np.array([[0.05, -0.03, 0.9], [-0.12, 0.08, 1.1], [0.2, 0.15, 0.7], [-0.25, -0.18, 1.3]])
PROJECTED_PX = [[365.2408801953338, 221.50704465939273], [264.643480847643, 285.8347294172202],
                [501.7010175261796, 368.7750636603067], [214.806736354093, 158.58157430339475]]


def test_projection_with_distortion_equals_opencv():
    xy = P_CP[:, :2] / P_CP[:, 2:]
    px = CAMERA.normalized_to_pixel(distort_normalized(xy, DISTORTION))
    np.testing.assert_allclose(px, PROJECTED_PX, atol=1e-9)
    np.testing.assert_allclose(undistort_pixels(PROJECTED_PX, CAMERA, DISTORTION), xy,
                               atol=1e-12)


# A 3-D target seen from rvec (0.1, -0.2, 0.3), tvec (0.02, -0.01, 0.8), its normalized
# image points perturbed by up to 3e-4; what cv2.solvePnP (SQPnP) + solvePnPRefineLM gave.
P_TP = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0.05], [0.1, 0.1, -0.03], [-0.1, 0.1, 0.02],
                 [0, 0, 0.08]])
SEEN_XY = np.array([[-0.055952135554855495, -0.1729252136823629],
                    [0.15595120073155946, -0.09620378582232428],
                    [0.11127244566310711, 0.14695674689754082],
                    [-0.13346693026087197, 0.06719860038149714],
                    [0.006228754989646207, -0.022691152654229968]])
R_CT = [[0.9353073277495323, -0.3029386229476265, -0.18283433316700906],
        [0.2837856758772527, 0.9508675111161335, -0.12376052064653131],
        [0.21134306902503333, 0.06386835703543159, 0.975322992728396]]
P_CT = [0.020049992510417784, -0.01006151756253087, 0.7996902666200905]


def test_pose_of_a_3d_target_equals_opencv():
    R, p = estimate_pose(P_TP, SEEN_XY, np.ones(5, dtype=bool))
    np.testing.assert_allclose(R, R_CT, atol=1e-9)
    np.testing.assert_allclose(p, P_CT, atol=1e-9)
