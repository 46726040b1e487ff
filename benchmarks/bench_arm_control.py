"""Speed of one controller sample on a 7-joint arm (the Panda built-in, synthetic camera): the
IBVS law, the arm control (J_c, solver, secondary tasks, scalings) and one evaluation of the
joint controller (Drake's InverseDynamicsController), per `arm_control` setting. Prints JSON:
microseconds per sample and per part (best of 5 rounds of 200 calls), the QP separately.
"""

import json
import sys
import timeit

import numpy as np

from diagrams.scenarios.eye_in_hand import build_eye_in_hand
from diagrams.scenarios.registry import load_scenario

SETTINGS = {
    "pseudo-inverse": {},
    "damped": {"solver": "damped"},
    "avoidance (classic)": {"secondary": {"joint_limit_avoidance": {}}},
    "avoidance + posture (large)": {"secondary": {"joint_limit_avoidance": {}, "posture": {},
                                                  "projection": "large"}},
    "singularity scaling": {"singularity": {}},
    "qp": {"solver": "qp"},
}
CALLS, ROUNDS = 200, 5


def best_us(call) -> float:
    return min(timeit.repeat(call, number=CALLS, repeat=ROUNDS)) / CALLS * 1e6


def measure(arm_control: dict) -> dict:
    loop = build_eye_in_hand(load_scenario("panda-eye-in-hand", overrides={
        "camera.kind": "synthetic", "arm_control": arm_control}))
    law, layer, joint_controller = loop.law, loop.resolved_rate, loop.joint_controller
    rng = np.random.default_rng(0)
    s = law.s_desired + rng.normal(0, 0.02, law.s_desired.shape)
    Z = np.full(law.num_points, 0.5)
    q = layer.plant.GetDefaultPositions()
    step = law.step(s, Z)
    gradient = step.task_gradient
    context = joint_controller.CreateDefaultContext()
    n = layer.plant.num_positions()
    joint_controller.get_estimated_state_input_port().FixValue(context, np.zeros(2 * n))
    desired = np.concatenate([q, np.zeros(2 * n)])
    desired_port = joint_controller.get_desired_input_port()
    torque = joint_controller.get_torque_output_port()

    def control():
        desired_port.FixValue(context, desired)
        return torque.Eval(context)

    parts = {"law_us": best_us(lambda: law.step(s, Z)),
             "arm_control_us": best_us(lambda: layer.joint_velocity_command(q, step.twist,
                                                                            gradient)),
             "joint_controller_us": best_us(control)}
    parts = {name: round(value, 1) for name, value in parts.items()}
    parts["sample_us"] = round(sum(parts.values()), 1)
    return parts


def main():
    results = {name: measure(setting) for name, setting in SETTINGS.items()}
    json.dump({"panda_7_joints": results, "target_sample_us": 60}, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
