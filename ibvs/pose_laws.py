"""Position-based (PBVS) and hybrid 2 1/2-D visual servoing, pure numpy: the same law
``v = -lambda pinv(L) e`` as IBVS, on errors built from the target's pose X_CT.

- ``pbvs``: ``e = (t, theta u)`` of X_C*C, the current camera in the desired one (ViSP's
  ``vpFeatureTranslation(cdMc)`` and ``vpFeatureThetaU(cdRc)``), ``L = diag(R_C*C, L_w)``: the
  camera centre goes to its goal in a straight line, but the target may leave the image.
- ``2.5d`` (Malis, Chaumette & Boudet, "2 1/2 D visual servoing", IEEE T-RA 15(2), 1999): one
  reference image point (x, y) (the image of the target points' centroid), ``log(Z / Z*)``
  of its depth, and theta u of R_C*C, with its block-triangular L: the reference point goes
  in a straight line in the image, and the rotation decouples.

``L_w = I + (theta/2) [u]x + (1 - sinc(theta) / sinc^2(theta/2)) [u]x^2`` is the interaction
of theta u with the camera's angular velocity (in C) for ``d/dt R_C*C = R_C*C [w]x``.
"""

from __future__ import annotations

import math

import numpy as np

from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.rigid_motion import skew, theta_u
from ibvs.validation import require_choice

POSE_LAWS = ("pbvs", "2.5d")


def theta_u_interaction(tu: np.ndarray) -> np.ndarray:
    """L_w (3 x 3): d(theta u)/dt = L_w w for the rotation R_C*C, w in C."""
    theta = float(np.linalg.norm(tu))
    if theta < 1e-9:
        return np.eye(3) + 0.5 * skew(tu)
    u = tu / theta
    sinc = math.sin(theta) / theta
    sinc_half = math.sin(theta / 2) / (theta / 2)
    U = skew(u)
    return np.eye(3) + 0.5 * theta * U + (1.0 - sinc / sinc_half ** 2) * U @ U


def relative_pose(R_CT: np.ndarray, p_CT: np.ndarray, R_DT: np.ndarray, p_DT: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """X_DC = X_DT X_CT^-1: the current camera C in the desired one D, from the target's pose
    in each."""
    R_DC = R_DT @ R_CT.T
    return R_DC, p_DT - R_DC @ p_CT


def pbvs_task(R_CT, p_CT, R_DT, p_DT) -> tuple[np.ndarray, np.ndarray]:
    """(L, e) of PBVS for the target at X_CT, desired at X_DT."""
    R_DC, p_DC = relative_pose(R_CT, p_CT, R_DT, p_DT)
    tu = theta_u(R_DC)
    L = np.zeros((6, 6))
    L[:3, :3] = R_DC
    L[3:, 3:] = theta_u_interaction(tu)
    return L, np.concatenate([p_DC, tu])


def hybrid_task(R_CT, p_CT, R_DT, p_DT, p_TR) -> tuple[np.ndarray, np.ndarray] | None:
    """(L, e) of 2 1/2-D servoing on the reference point R (p_TR in the target frame), or None
    when the point is not in front of the camera."""
    P = R_CT @ p_TR + p_CT
    P_desired = R_DT @ p_TR + p_DT
    if not (P[2] > 0 and P_desired[2] > 0):
        return None
    x, y, Z = P[0] / P[2], P[1] / P[2], P[2]
    R_DC, _ = relative_pose(R_CT, p_CT, R_DT, p_DT)
    tu = theta_u(R_DC)
    L = np.zeros((6, 6))
    L[:3, :3] = np.array([[-1.0, 0.0, x], [0.0, -1.0, y], [0.0, 0.0, -1.0]]) / Z
    L[:3, 3:] = [[x * y, -(1.0 + x * x), y], [1.0 + y * y, -x * y, -x], [-y, x, 0.0]]
    L[3:, 3:] = theta_u_interaction(tu)
    e = np.concatenate([[x - P_desired[0] / P_desired[2], y - P_desired[1] / P_desired[2],
                         math.log(Z / P_desired[2])], tu])
    return L, e


class PoseBasedLaw(IbvsLaw):
    """PBVS (``law: pbvs``) or 2 1/2-D (``law: 2.5d``) servoing to the desired target pose
    X_DT = (R_DT, p_DT), through `IbvsLaw`'s pseudo-inverse, gain and limits. The image
    features still make the image error (for the records and the monitor); the reference
    point of 2 1/2-D is the target points' centroid ``p_TR``."""

    needs_pose = True
    servos_on_image = False

    def __init__(self, settings: IbvsSettings, s_desired, Z_desired, R_DT, p_DT, p_TR):
        super().__init__(settings, s_desired, Z_desired)
        require_choice("law", settings.law, POSE_LAWS)
        self.R_DT, self.p_DT = np.asarray(R_DT, float), np.asarray(p_DT, float)
        self.p_TR = np.asarray(p_TR, float)

    @property
    def error_size(self) -> int:
        return 6

    def task(self, s, Z, image_error, visible, pose):
        if pose is None:
            return "not_enough_features"
        R_CT, p_CT = pose
        if self.settings.law == "pbvs":
            L, e = pbvs_task(R_CT, p_CT, self.R_DT, self.p_DT)
        else:
            task = hybrid_task(R_CT, p_CT, self.R_DT, self.p_DT, self.p_TR)
            if task is None:
                return "invalid_depth"
            L, e = task
        return L, e, e, None
