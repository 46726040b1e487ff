"""The IBVS law's loop in numpy, on ViSP's tutorial-ibvs-4pts: a camera servoing on a 0.2 m
square until |s - s*| < 1e-12 (python examples/ibvs_loop.py)."""
import numpy as np

from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.rigid_motion import advance_pose, exp_body_twist

p_TP = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])  # m


def features(R_TC, p_TC):
    """What an ideal camera at X_TC sees: s = (X/Z, Y/Z) of each point, and the depths Z."""
    p_CP = (p_TP - p_TC) @ R_TC  # R_CT (p_TP - p_TC), one point per row
    return (p_CP[:, :2] / p_CP[:, 2:]).ravel(), p_CP[:, 2]


law = IbvsLaw(IbvsSettings(gain=0.5, interaction="current"), *features(np.eye(3), [0, 0, -0.75]))
axis = np.array([-1.0, 1.0, -5.0]) / np.sqrt(27.0)  # ViSP's cMo: theta u = (10, -10, 50) deg
R, _ = exp_body_twist(np.r_[0, 0, 0, np.radians(51.96152422706632) * axis], 1.0)
p = np.array([-0.2428447698970662, 0.0983553890621852, -0.9817599682081497])
for k in range(10_000):
    step = law.step(*features(R, p))  # v = -lambda pinv(L_hat) (s - s*)
    if np.linalg.norm(step.error) < 1e-12:
        break
    R, p = advance_pose(R, p, step.twist, 0.04)  # the twist held for one period
print(f"converged after {k} iterations; camera at {np.round(p, 6) + 0.0} m")
