"""Speed of Peter Corke's Machine Vision Toolbox (MVTB) `IBVS.step` on ViSP's tutorial-ibvs-4pts.

Run with the MVTB virtual environment, not the project's (MVTB pulls opencv-python, which clashes
with our opencv-python-headless):

    python3 -m venv /work/mvtb-venv
    /work/mvtb-venv/bin/pip install machinevision-toolbox-python==2.4.1
    MPLBACKEND=Agg /work/mvtb-venv/bin/python benchmarks/mvtb_ibvs_step.py

The case: four points (+-0.1, +-0.1, 0) m in the target frame, desired cdMo = translation
(0, 0, 0.75), initial cMo = vpHomogeneousMatrix(0.15, -0.1, 1, theta-u = rad(10, -10, 50)), gain
0.5 /s, sample time 0.04 s, current interaction matrix with true depths, a 640 x 480 camera with
f = 800 px and the principal point at (320, 240), no noise, no pixel rounding.

MVTB has no sample time: `IBVS.step` applies v = -lmbda pinv(J) e as a displacement per step, so
lmbda = 0.5 * 0.04 = 0.02 gives ViSP's per-sample correction. The run ends with MVTB's own stop
rule (step returns 1 once the pixel error norm it measured is below eterm), with eterm = 1e-12 *
800 px, i.e. a normalized-coordinate error norm below 1e-12 (cap 3000 steps). Only the step()
calls are timed (time.perf_counter); the best of 3 runs is reported. Prints one JSON object.
"""

import json
import math
import os
import time
from importlib.metadata import version

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
from machinevisiontoolbox import IBVS, CentralCamera
from spatialmath import SE3, SO3

F_PX, GAIN, PERIOD, TOL, CAP, RUNS = 800.0, 0.5, 0.04, 1e-12, 3000, 3


def make_ibvs():
    P = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]]).T
    cMo = SE3.Rt(SO3.EulerVec(np.radians([10, -10, 50])), [0.15, -0.1, 1.0])  # ViSP theta-u
    cdMo = SE3.Trans(0, 0, 0.75)
    camera = CentralCamera(f=F_PX, imagesize=(640, 480), pp=(320, 240))  # rho = 1: f in pixels
    # MVTB poses are camera poses in the world (= target) frame: the inverses of cMo and cdMo.
    return IBVS(camera, P=P, pose_0=cMo.inv(), pose_d=cdMo.inv(), lmbda=GAIN * PERIOD,
                depth=None, eterm=TOL * F_PX, graphics=False)


def run(ibvs):
    ibvs.init()  # camera back to pose_0, history cleared (not timed)
    t0 = time.perf_counter()
    for k in range(CAP):
        if ibvs.step(k):
            break
    return time.perf_counter() - t0, k + 1


def main():
    ibvs = make_ibvs()
    elapsed, steps = min(run(ibvs) for _ in range(RUNS))
    last = ibvs.history[-1]  # what the last step measured, before its motion
    pp = ibvs.camera.pp.reshape(2, 1)
    e_norm = ((last.p - pp) / F_PX - (ibvs.p_star - pp) / F_PX).ravel(order="F")
    err = math.sqrt(e_norm @ e_norm)
    print(json.dumps({
        "mvtb_version": version("machinevision-toolbox-python"),
        "steps": steps,
        "us_per_step": round(elapsed / steps * 1e6, 2),
        "final_error_norm": err,
        "converged": bool(err < TOL),
        "notes": (
            f"final_error_norm: normalized image coordinates, measured by the last step (pixel "
            f"error norm {last.enorm:.3g} px); 640x480 camera, f = {F_PX:g} px; lmbda = "
            f"{GAIN} * {PERIOD} per step (MVTB has no sample time); true depths (depth=None); "
            f"graphics=False; best of {RUNS} runs of step() calls only, each step including "
            f"MVTB's history record (pose, error, cond(J))."),
    }))


if __name__ == "__main__":
    main()
