"""The joint- and task-space tracking runs of chapters 6 and 7 (Examples 6.6 to 6.10 and 7.4) as
a scenario kind, ``joint-tracking``: an arm in a ``MultibodyPlant``, a sinusoidal desired
trajectory (a setpoint when its amplitude is zero) and a torque controller.

Its series come from Drake's ``VectorLogSink`` (``LogVectorOutput``) at ``log_period``, joint
first (n, T). A run lasts ``max_time`` (unless its state diverges) and counts as `converged`
when its final tracking error norm is below ``CONVERGED_ERROR``.
"""

import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from diagrams.plants.robots import (SIX_DOF_POSTURE, add_six_dof_arm, add_spherical_arm,
                                    prismatic_positions, require_within_limits)
from diagrams.scenarios.loop import Loop, Observation, add_logs, build_diagram
from diagrams.scenarios.base import Scenario
from diagrams.systems.joint_control import PdGains
from diagrams.systems.joint_controllers import (JOINT_CONTROLLERS, bandwidth_gains,
                                                make_joint_controller)
from diagrams.systems.task_space_control import TaskSpaceComputedTorqueController
from diagrams.systems.trajectories import SinusoidTrajectory
from ibvs.validation import (FieldError, require_at_most, require_choice, require_non_negative,
                             require_positive)

KIND = "joint-tracking"
ARMS = {"spherical": add_spherical_arm, "six-dof": add_six_dof_arm}
TASK_CONTROLLERS = ("task-computed-torque",)
EXACT_CONTROLLERS = ("computed-torque", "task-computed-torque")
CONVERGED_ERROR = 1e-3  # final tracking error norm below which a run counts as converged
# A sanity limit on each gain (a natural frequency of 1e4 rad/s squared): far past it the
# sliding mode's Lyapunov equation has no accurate solution.
MAX_GAIN = 1e8


@dataclass
class JointTrackingScenario(Scenario):
    """One tracking run: arm, controller and its gain pair, initial state, desired trajectory.

    ``gains`` is (g0, g1) for the computed-torque, PD and sliding-mode controllers and
    (lambda, k) for the passivity controller; with ``joint_bandwidth > 0`` they are instead
    derived from the plant (``bandwidth_gains``, each joint critically damped at that natural
    frequency). ``desired_*`` describe a sinusoid in joint space, or of the tip position in
    world for the task-space controller. ``time_step`` 0 makes a continuous plant (the
    simulator's error-controlled integrator); the examples run continuous plants except
    Example 6.9, whose discontinuous law needs fixed steps. With ``analytic``, an exact law's
    error is compared with the solution of ``e'' + g1 e' + g0 e = 0``.
    """

    kind: str = KIND
    name: str = KIND
    max_time: float = 20.0  # long enough for the default setpoint to converge
    # Continuous plants: the error-controlled integrator at accuracy 1e-6.
    simulator: SimulatorConfig = field(default_factory=lambda: SimulatorConfig(accuracy=1e-6))
    arm: str = "spherical"
    controller: str = "computed-torque"
    gains: list[float] = field(default_factory=lambda: [1.0, 1.0])
    joint_bandwidth: float = 0.0
    model_scale: float = 1.0
    sliding_mode_k: float = 7.0
    q0: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    v0: list[float] = field(default_factory=list)  # empty: at rest
    desired_offset: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    desired_amplitude: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    desired_frequency: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    time_step: float = 1e-3
    log_period: float = 5e-3
    analytic: bool = False

    def validate(self) -> None:
        super().validate()
        require_choice("arm", self.arm, tuple(ARMS))
        require_choice("controller", self.controller, JOINT_CONTROLLERS + TASK_CONTROLLERS)
        if len(self.gains) != 2:
            raise FieldError("gains", f"must be a pair (got {list(self.gains)})")
        names = ("lam", "k") if self.controller == "passivity" else ("g0", "g1")
        for name, gain in zip(names, self.gains):
            require_positive(f"gains.{name}", gain)
            require_at_most(f"gains.{name}", gain, MAX_GAIN)
        require_non_negative("joint_bandwidth", self.joint_bandwidth)
        require_at_most("joint_bandwidth", self.joint_bandwidth, 1e4, " rad/s")
        require_non_negative("time_step", self.time_step)
        if self.controller == "sliding-mode" and self.time_step == 0:
            raise FieldError("time_step", "must be > 0 for the discontinuous sliding-mode "
                             "controller (an error-controlled integrator stalls on its switching)")
        require_positive("log_period", self.log_period)


class JointTrackingLoop(Loop):
    """The built tracking diagram; its series are the loggers'."""

    def __init__(self, scenario: JointTrackingScenario, diagram, build_time_s: float, plant,
                 controller, loggers: dict, q0: np.ndarray, v0: np.ndarray, gains):
        super().__init__(scenario, diagram, build_time_s)
        self.plant, self.controller, self.loggers = plant, controller, loggers
        self.q0, self.v0, self.gains = q0, v0, gains
        self.record_period = scenario.log_period

    def initialize(self, root_context) -> None:
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositions(plant_context, self.q0)
        self.plant.SetVelocities(plant_context, self.v0)

    def observe(self, root_context) -> Observation:
        t = root_context.get_time()
        x = self.plant.get_state_output_port().Eval(
            self.plant.GetMyContextFromRoot(root_context))
        return Observation(t, {}, diverged=not np.all(np.isfinite(x)))

    def series(self, arrays: dict, root_context) -> dict:
        logs = {key: logger.FindLog(root_context) for key, logger in self.loggers.items()}
        n = self.plant.num_positions()
        x = logs["state"].data()
        desired = logs["desired"].data()
        size = desired.shape[0] // 3
        tracked = logs["task_state"].data() if "task_state" in logs else x  # (value, rate)
        series = {"time": logs["state"].sample_times(), "q": x[:n], "v": x[n:],
                  "joint_is_prismatic": prismatic_positions(self.plant),
                  "torque": logs["torque"].data(), "desired": desired,
                  "error": tracked[:size] - desired[:size],
                  "error_rate": tracked[size:] - desired[size:2 * size]}
        if self.analytic:
            series["analytic_error"] = analytic_error(
                *self.gains, series["error"][:, 0], series["error_rate"][:, 0], series["time"])
        return series

    @property
    def analytic(self) -> bool:
        return (self.scenario.analytic and self.scenario.controller in EXACT_CONTROLLERS
                and self.scenario.model_scale == 1.0)

    def scenario_as_run(self):
        """With ``joint_bandwidth``, the gain pair it gave, when it is one pair for every
        joint (it is per joint for the PD and passivity laws: the file keeps the bandwidth)."""
        if self.scenario.joint_bandwidth > 0 and all(np.ndim(g) == 0 for g in self.gains):
            return replace(self.scenario, gains=[float(g) for g in self.gains])
        return self.scenario

    def final_status(self, status: str, arrays: dict) -> str:
        if arrays["error"].shape[1] == 0:  # nothing logged (the run failed at once)
            return status
        if status == "max_time" and np.linalg.norm(arrays["error"][:, -1]) < CONVERGED_ERROR:
            return "converged"
        return status

    def metrics(self, run, root_context, arrays: dict) -> dict:
        scenario = self.scenario
        error, torque = arrays["error"], arrays["torque"]
        if error.shape[1] == 0:  # nothing logged (the run failed at once)
            return {"arm": scenario.arm, "controller": scenario.controller,
                    "final_error_norm": None}
        metrics = {
            "arm": scenario.arm, "controller": scenario.controller,
            "gains": [np.asarray(g).tolist() for g in self.gains],
            "model_scale": scenario.model_scale, "time_step": scenario.time_step,
            "duration": scenario.max_time, "converged_error": CONVERGED_ERROR,
            "final_error": np.abs(error[:, -1]), "final_error_norm": np.linalg.norm(error[:, -1]),
            "peak_error": np.abs(error).max(axis=1),
            "peak_torque": np.abs(torque).max(axis=1),
            "effort_limit": self.plant.GetEffortUpperLimits(),
        }
        if self.analytic:
            metrics["analytic_deviation"] = np.abs(error - arrays["analytic_error"]).max()
        return metrics


def build_joint_tracking(scenario: JointTrackingScenario, hooks=()) -> JointTrackingLoop:
    """Builds the closed loop of ``scenario``; bad input raises a ValueError naming the field."""
    start = time.perf_counter()
    scenario.validate()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(scenario.time_step))
    arm = ARMS[scenario.arm](plant)
    plant.Finalize()
    q0 = require_within_limits(plant, "q0", scenario.q0, "position")
    v0 = require_within_limits(plant, "v0", scenario.v0 or np.zeros(plant.num_velocities()),
                               "velocity")
    gains = tuple(scenario.gains)
    if scenario.joint_bandwidth > 0:
        gains = bandwidth_gains(plant, scenario.controller, scenario.joint_bandwidth,
                                SIX_DOF_POSTURE if scenario.arm == "six-dof" else q0)
    task = scenario.controller in TASK_CONTROLLERS
    if task:
        controller = TaskSpaceComputedTorqueController(
            plant, arm.tool, np.zeros(3), PdGains(*gains), scenario.model_scale)
    else:
        controller = make_joint_controller(scenario.controller, plant, gains,
                                           scenario.model_scale, scenario.sliding_mode_k)
    controller = builder.AddNamedSystem("controller", controller)
    size = 3 if task else plant.num_positions()
    desired = builder.AddNamedSystem("desired", SinusoidTrajectory(
        scenario.desired_offset, scenario.desired_amplitude, scenario.desired_frequency, size,
        "desired_task_trajectory" if task else "desired_trajectory"))
    builder.Connect(plant.get_state_output_port(), controller.get_estimated_state_input_port())
    builder.Connect(desired.get_output_port(), controller.get_desired_input_port())
    builder.Connect(controller.get_torque_output_port(), plant.get_actuation_input_port())
    outputs = {"state": plant.get_state_output_port(),
               "torque": controller.get_torque_output_port(),
               "desired": desired.get_output_port()}
    if task:
        outputs["task_state"] = controller.get_task_state_output_port()
    loggers = add_logs(builder, outputs, scenario.log_period)
    diagram = build_diagram(builder, scenario.name, hooks=hooks)
    return JointTrackingLoop(scenario, diagram, time.perf_counter() - start, plant, controller,
                             loggers, q0, v0, gains)


def analytic_error(g0: float, g1: float, e0, edot0, t) -> np.ndarray:
    """The solution of ``e'' + g1 e' + g0 e = 0`` from (e0, edot0), at the times ``t``.

    Per entry of e0: with the roots r1, r2 of ``r^2 + g1 r + g0``,
    ``e = ((edot0 - r2 e0) exp(r1 t) - (edot0 - r1 e0) exp(r2 t)) / (r1 - r2)``, or
    ``(e0 + (edot0 - r e0) t) exp(r t)`` for a double root r.
    """
    e0, edot0 = np.asarray(e0, float)[:, None], np.asarray(edot0, float)[:, None]
    t = np.asarray(t, dtype=float)[None, :]
    root = np.sqrt(complex(g1 * g1 - 4.0 * g0))
    r1, r2 = (-g1 + root) / 2.0, (-g1 - root) / 2.0
    if abs(r1 - r2) < 1e-9 * max(1.0, g1):
        return (e0 + (edot0 - r1.real * e0) * t) * np.exp(r1.real * t)
    e = ((edot0 - r2 * e0) * np.exp(r1 * t) - (edot0 - r1 * e0) * np.exp(r2 * t)) / (r1 - r2)
    return e.real
