"""Speed of one controller sample on a 7-joint arm (the Panda built-in, synthetic camera): the
IBVS law, the arm control (J_c, solver, secondary tasks, scalings) and one evaluation of the
joint controller (Drake's InverseDynamicsController, its desired input changed in place as
the simulator changes it, not replaced), per `arm_control` setting. Prints JSON: microseconds
per part and their sum (best of 25 rounds of 200 calls: this machine's timings vary by half
from one round to the next), and the three called in turn (``chained_sample_us``: each then
finds less of its code and data in the caches), the QP separately.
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
CALLS, ROUNDS = 200, 25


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
    desired_value = joint_controller.get_desired_input_port().FixValue(context, desired)
    torque = joint_controller.get_torque_output_port()

    def control():
        desired_value.GetMutableData().get_mutable_value().SetFromVector(desired)
        return torque.Eval(context)

    parts = {"law_us": best_us(lambda: law.step(s, Z)),
             "arm_control_us": best_us(lambda: layer.joint_velocity_command(q, step.twist,
                                                                            gradient)),
             "joint_controller_us": best_us(control)}
    parts = {name: round(value, 1) for name, value in parts.items()}
    parts["sample_us"] = round(sum(parts.values()), 1)

    def sample():  # the three in turn, as a sample runs them
        step = law.step(s, Z)
        layer.joint_velocity_command(q, step.twist, step.task_gradient)
        return control()

    parts["chained_sample_us"] = round(best_us(sample), 1)
    return parts


def main():
    results = {name: measure(setting) for name, setting in SETTINGS.items()}
    json.dump({"panda_7_joints": results, "target_sample_us": 60}, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
