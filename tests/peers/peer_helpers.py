"""What the peer tests share: scenarios written in a peer's own geometry (YAML text over the
free camera's defaults), run through the library's API, and the quantities a peer reports."""

import math

import numpy as np

from diagrams import load_scenario, run_scenario
from ibvs.rigid_motion import theta_u

# A camera that sees every point the peer sees: the peers' simulated cameras have no image
# border, and ViSP's cases work in normalized coordinates.
UNBOUNDED = ("camera: {width: 2001, height: 2001, fx: 1000.0, fy: 1000.0, cx: 1000.0, "
             "cy: 1000.0, bounded_image: false}\n")


def book_geometry(psi: float, period: float) -> str:
    """The textbook's chapter-7 geometry (four points at depth 8, the camera at the origin,
    the goal there too), started turned by ``psi`` about the optical axis; ``period`` 0 is
    the continuous law."""
    return ("target_points: [[4.0, 4.0, 8.0], [4.0, -4.0, 8.0], [-4.0, -4.0, 8.0], "
            "[-4.0, 4.0, 8.0]]\n"
            "camera_pose_desired: {translation: [0, 0, 0]}\n"
            f"controller: {{gain: 1.0, period: {period!r}, tolerance: 1.0e-6}}\n"
            "max_time: 100\n" + UNBOUNDED
            + f"camera_pose_initial: {{translation: [0, 0, 0], rotation: !Rpy "
              f"{{deg: [0, 0, {math.degrees(psi)!r}]}}}}\n")


def pose_from_cMo(t, thetau) -> str:
    """The YAML pose X_TC of the camera whose target pose is ViSP's cMo = (t, theta-u)."""
    thetau = np.asarray(thetau, dtype=float)
    angle = float(np.linalg.norm(thetau))
    axis = thetau / angle if angle > 0 else np.array([0.0, 0.0, 1.0])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R_CT = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    p_TC = -R_CT.T @ np.asarray(t, dtype=float)
    return (f"{{translation: {p_TC.tolist()}, rotation: !AngleAxis {{angle_deg: "
            f"{math.degrees(angle)!r}, axis: {(-axis).tolist()}}}}}")


def run_free_camera(text: str, overrides: dict | None = None):
    """The free-camera scenario of the YAML ``text`` (and dotted ``overrides``), run."""
    return run_scenario(load_scenario("free-camera", overrides, text))


def first_below(error_norm: np.ndarray, threshold: float) -> int:
    """The first sample k with |e_k| < threshold (ViSP's and our `iterations`)."""
    return int(np.flatnonzero(np.asarray(error_norm) < threshold)[0])


def camera_in_target(series: dict, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, theta-u) of ViSP's cMo at record k: the target's pose in the camera, X_CT = X_TC^-1
    (the free camera's world is the target frame)."""
    R_TC, p_TC = series["camera_rotation"][k], series["camera_position"][k]
    return -R_TC.T @ p_TC, theta_u(R_TC.T)
