"""Joint- and task-space control scenarios of chapters 6 and 7: Examples 6.6 to 6.10 and 7.4.

``simulate(TrackingRun)`` builds a diagram (an arm in a ``MultibodyPlant``, a sinusoidal
desired trajectory, a torque controller) and returns its metrics and time series. ``EXAMPLES``
holds each example's book defaults (initial state, target, gains); ``add_commands`` adds the
``ibvs-sim example-6.6`` ... ``example-7.4`` subcommands.

Exit status of a subcommand: 0 when every run converged (final error below
``CONVERGED_ERROR``), 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput
from pydrake.multibody.plant import MultibodyPlant

from diagrams.outputs.files import write_json, write_npz
from diagrams.plants.robots import add_six_dof_arm, add_spherical_arm, require_within_limits
from diagrams.systems.joint_control import (ComputedTorqueController, PassivityController, PassivityGains,
                                PdGains, PdGravityController, SlidingModeController,
                                SlidingModeSettings)
from diagrams.systems.task_space_control import TaskSpaceComputedTorqueController
from ibvs.validation import require_choice, require_non_negative, require_positive

ARMS = {"spherical": add_spherical_arm, "six-dof": add_six_dof_arm}
JOINT_CONTROLLERS = ("computed-torque", "pd-gravity", "sliding-mode",
                     "sliding-mode-regularized", "passivity")
TASK_CONTROLLERS = ("task-computed-torque",)
# Plant time steps: the examples run a continuous plant (time_step 0) except Example 6.9,
# whose discontinuous law needs fixed steps. A 1 ms discrete plant evaluates the law once per
# step: the error then departs from the analytic solution by up to ~1e-3, and damping gains of
# 100 go unstable on the spherical arm (its (M^-1)_11 reaches 40 at theta2 = 0).
CONVERGED_ERROR = 1e-3  # final tracking error norm below which a run counts as converged
INTEGRATOR_ACCURACY = 1e-6  # target accuracy of the error-controlled integrator (continuous)


class SinusoidTrajectory(LeafSystem):
    """``y(t) = offset + amplitude * sin(frequency * t)`` per entry, with its derivatives.

    .. pydrake_system::

        name: SinusoidTrajectory
        output_ports:
        - trajectory

    ``trajectory`` stacks (y, ydot, yddot). A zero amplitude gives a setpoint.
    """

    def __init__(self, offset, amplitude, frequency, size: int, name: str = "desired"):
        super().__init__()
        self.offset, self.amplitude, self.frequency = (
            _vector(f"{name}.{field_name}", value, size)
            for field_name, value in (("offset", offset), ("amplitude", amplitude),
                                      ("frequency", frequency)))
        self.DeclareVectorOutputPort("trajectory", 3 * size, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def evaluate(self, t: float) -> np.ndarray:
        """(y, ydot, yddot) at time ``t``, shape (3, size)."""
        a, w = self.amplitude, self.frequency
        return np.stack([self.offset + a * np.sin(w * t), a * w * np.cos(w * t),
                         -a * w * w * np.sin(w * t)])

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self.evaluate(context.get_time()).ravel())


def _vector(name: str, value, size: int) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.shape != (size,) or not np.all(np.isfinite(value)):
        raise ValueError(f"{name} must be {size} finite numbers (got {value.tolist()})")
    return value


@dataclass
class TrackingRun:
    """One simulation: arm, controller and its gain pair, initial state, desired trajectory.

    ``gains`` is (g0, g1) for the computed-torque, PD and sliding-mode controllers and
    (lambda, k) for the passivity controller; each a scalar, a per-joint list or a matrix.
    ``desired_*`` describe a ``SinusoidTrajectory`` in joint space, or of the tip position in
    world for the task-space controller.
    ``time_step`` 0 makes a continuous plant (error-controlled integrator).
    """

    arm: str = "spherical"
    controller: str = "computed-torque"
    gains: tuple = (1.0, 1.0)
    model_scale: float = 1.0
    sliding_mode_k: float = 7.0
    q0: tuple = (0.0, 0.0, 1.0)
    v0: tuple | None = None
    desired_offset: tuple = (1.0, 1.0, 1.0)
    desired_amplitude: tuple = (0.0, 0.0, 0.0)
    desired_frequency: tuple = (0.0, 0.0, 0.0)
    duration: float = 10.0
    time_step: float = 1e-3
    log_period: float = 5e-3


def make_controller(run: TrackingRun, plant, arm):
    """The controller named by ``run.controller``, built with ``run.gains``."""
    a, b = _gain_pair(run.gains)
    scale = run.model_scale
    if run.controller == "computed-torque":
        return ComputedTorqueController(plant, PdGains(a, b), scale)
    if run.controller == "pd-gravity":
        return PdGravityController(plant, PdGains(a, b), scale)
    if run.controller in ("sliding-mode", "sliding-mode-regularized"):
        regularized = run.controller == "sliding-mode-regularized"
        settings = SlidingModeSettings(g0=a, g1=b, k=run.sliding_mode_k,
                                       epsilon=0.01 if regularized else 1e-12,
                                       regularized=regularized)
        return SlidingModeController(plant, settings, scale)
    if run.controller == "passivity":
        return PassivityController(plant, PassivityGains(lam=a, k=b), scale)
    return TaskSpaceComputedTorqueController(plant, arm.tool, np.zeros(3), PdGains(a, b), scale)


def _gain_pair(gains) -> tuple:
    """The two gains of a run; each a scalar, a per-joint list or a matrix."""
    if len(gains) != 2:
        raise ValueError(f"gains must be a pair (got {list(gains)})")
    return gains[0], gains[1]


@dataclass
class Built:
    """A built diagram and the parts a run reads."""

    diagram: object
    plant: MultibodyPlant
    controller: object
    loggers: dict
    q0: np.ndarray
    v0: np.ndarray


def build(run: TrackingRun) -> Built:
    """Builds the closed loop of ``run``; bad input raises a ValueError naming the field."""
    require_choice("arm", run.arm, tuple(ARMS))
    require_choice("controller", run.controller, JOINT_CONTROLLERS + TASK_CONTROLLERS)
    require_positive("duration", run.duration)
    require_non_negative("time_step", run.time_step)
    if run.controller == "sliding-mode" and run.time_step == 0:
        raise ValueError("time_step must be > 0 for the discontinuous sliding-mode controller "
                         "(an error-controlled integrator stalls on its switching)")
    require_positive("log_period", run.log_period)
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(run.time_step))
    arm = ARMS[run.arm](plant)
    plant.Finalize()
    q0 = require_within_limits(plant, "q0", run.q0, "position")
    v0 = require_within_limits(plant, "v0", np.zeros(plant.num_velocities())
                               if run.v0 is None else run.v0, "velocity")
    controller = builder.AddSystem(make_controller(run, plant, arm))
    task = run.controller in TASK_CONTROLLERS
    size = 3 if task else plant.num_positions()
    desired = builder.AddSystem(SinusoidTrajectory(
        run.desired_offset, run.desired_amplitude, run.desired_frequency, size,
        "desired_task_trajectory" if task else "desired_trajectory"))
    builder.Connect(plant.get_state_output_port(), controller.get_estimated_state_input_port())
    builder.Connect(desired.get_output_port(), controller.get_desired_input_port())
    builder.Connect(controller.get_torque_output_port(), plant.get_actuation_input_port())
    outputs = {"state": plant.get_state_output_port(),
               "torque": controller.get_torque_output_port(),
               "desired": desired.get_output_port()}
    if task:
        outputs["task_state"] = controller.get_task_state_output_port()
    loggers = {key: LogVectorOutput(port, builder, run.log_period)
               for key, port in outputs.items()}
    return Built(builder.Build(), plant, controller, loggers, q0, v0)


SIX_DOF_POSTURE = (0.3, -1.2, 1.4, -1.6, -1.5, 0.2)


def six_dof_tracking_run(controller: str, duration: float = 2.0, amplitude: float = 0.2,
                         frequency: float = 1.0, omega: float = 10.0) -> TrackingRun:
    """The 6-DOF arm tracking ``SIX_DOF_POSTURE + amplitude sin(frequency t)`` on every joint.

    Gains give each joint a natural frequency ``omega`` (critically damped). The laws that
    multiply their outer loop by M take them as they are; the PD and passivity laws, whose
    feedback is a torque, scale them by each joint's effective inertia ``1 / (M^-1)_ii`` at the
    posture, so the light wrist joints are not overdriven (nor unstable at a 1 ms step).
    """
    plant = MultibodyPlant(0.0)
    add_six_dof_arm(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, SIX_DOF_POSTURE)
    inertia = 1.0 / np.diag(np.linalg.inv(plant.CalcMassMatrix(context)))
    gains = {"pd-gravity": (omega**2 * inertia, 2 * omega * inertia),
             "passivity": (omega, 2 * omega * inertia)}.get(controller, (omega**2, 2 * omega))
    n = len(SIX_DOF_POSTURE)
    return TrackingRun(arm="six-dof", controller=controller, gains=gains, q0=SIX_DOF_POSTURE,
                       desired_offset=SIX_DOF_POSTURE,
                       desired_amplitude=(amplitude,) * n, desired_frequency=(frequency,) * n,
                       duration=duration, time_step=1e-3)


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


def simulate(run: TrackingRun, analytic: bool = False) -> tuple[dict, dict]:
    """Runs ``run``; returns (metrics, time series).

    Metrics: final and peak tracking error (per coordinate and as a norm), peak torque per
    joint, and with ``analytic`` the largest deviation of the error from ``analytic_error``
    (which only the exact computed-torque laws promise).
    """
    built = build(run)
    plant = built.plant
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, built.q0)
    plant.SetVelocities(plant_context, built.v0)
    if run.time_step == 0:
        integrator = simulator.get_mutable_integrator()
        integrator.set_target_accuracy(INTEGRATOR_ACCURACY)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(run.duration)
    wall = time.perf_counter() - start

    logs = {key: logger.FindLog(context) for key, logger in built.loggers.items()}
    t = logs["state"].sample_times()
    n = plant.num_positions()
    x = logs["state"].data()
    desired = logs["desired"].data()
    size = desired.shape[0] // 3
    tracked = logs["task_state"].data() if "task_state" in logs else x  # (value, rate)
    error = tracked[:size] - desired[:size]
    error_rate = tracked[size:] - desired[size:2 * size]
    torque = logs["torque"].data()
    metrics = {
        "arm": run.arm, "controller": run.controller, "gains": list(run.gains),
        "model_scale": run.model_scale, "time_step": run.time_step,
        "duration": run.duration,
        "final_error": np.abs(error[:, -1]), "final_error_norm": np.linalg.norm(error[:, -1]),
        "peak_error": np.abs(error).max(axis=1),
        "peak_torque": np.abs(torque).max(axis=1),
        "effort_limit": plant.GetEffortUpperLimits(),
        "wall_time_s": wall, "realtime_factor": run.duration / wall,
    }
    metrics["converged"] = bool(metrics["final_error_norm"] < CONVERGED_ERROR)
    series = {"time": t, "q": x[:n], "v": x[n:], "torque": torque, "desired": desired,
              "error": error, "error_rate": error_rate}
    if analytic:
        reference = analytic_error(*_gain_pair(run.gains), error[:, 0], error_rate[:, 0], t)
        metrics["analytic_deviation"] = np.abs(error - reference).max()
        series["analytic_error"] = reference
    return metrics, series


@dataclass(frozen=True)
class Example:
    """A book example: its default run and the gain pairs (and model scales) it sweeps."""

    title: str
    run: TrackingRun
    gains: tuple
    controllers: tuple = JOINT_CONTROLLERS
    model_scales: tuple = (1.0,)
    analytic: bool = False  # compare with the error ODE when the law is exact computed torque


_SETPOINT = dict(q0=(0.0, 0.0, 1.0), desired_offset=(1.0, 1.0, 1.0))
_TRACKING = dict(q0=(0.0, 0.0, 1.0), desired_offset=(0.0, 0.0, 1.0),
                 desired_amplitude=(-1.0 / 16.0, -1.0, -0.25), desired_frequency=(4.0, 1.0, 2.0))
_BOOK_GAINS = ((1.0, 1.0), (5.0, 5.0), (10.0, 10.0), (100.0, 100.0))
EXAMPLES = {
    "example-6.6": Example(
        "Example 6.6: exact computed torque, setpoint q_d = (1, 1, 1)",
        TrackingRun(controller="computed-torque", duration=50.0, time_step=0.0, **_SETPOINT),
        _BOOK_GAINS, analytic=True),
    "example-6.7": Example(
        "Example 6.7: exact computed torque, sinusoidal tracking",
        TrackingRun(controller="computed-torque", duration=20.0, time_step=0.0, **_TRACKING),
        _BOOK_GAINS, analytic=True),
    "example-6.8": Example(
        "Example 6.8: PD with gravity compensation, setpoint q_d = (1, 1, 1)",
        TrackingRun(controller="pd-gravity", duration=20.0, time_step=0.0, **_SETPOINT),
        _BOOK_GAINS),
    "example-6.9": Example(
        "Example 6.9: sliding mode with a 20% mass error, setpoint q_d = (1, 1, 1)",
        TrackingRun(controller="sliding-mode", duration=10.0, **_SETPOINT), ((40.0, 4.0),),
        model_scales=(0.8, 1.2)),
    "example-6.10": Example(
        "Example 6.10: passivity-based tracking",
        TrackingRun(controller="passivity", duration=20.0, time_step=0.0, **_TRACKING),
        ((1.0, 10.0), (2.0, 10.0), (4.0, 10.0), (20.0, 100.0))),
    "example-7.4": Example(
        "Example 7.4: task-space computed torque of the tip, x_d = 1 + 0.1 sin 2t",
        TrackingRun(controller="task-computed-torque", duration=20.0, time_step=0.0,
                    q0=(math.pi / 2, math.pi / 2, 1.0), desired_offset=(1.0, 1.0, 1.0),
                    desired_amplitude=(0.1, 0.1, 0.1), desired_frequency=(2.0, 2.0, 2.0)),
        _BOOK_GAINS, controllers=TASK_CONTROLLERS, analytic=True),
}


def run_example(name: str, gains=None, controller: str | None = None, model_scales=None,
                **overrides) -> tuple[list[dict], dict]:
    """Runs an example over its gain pairs and model scales (the book's unless given).

    ``overrides`` replace fields of the example's ``TrackingRun`` (``duration``,
    ``time_step``...). Returns the metrics of each run and their time series, keyed
    ``run<i>_<series>``.
    """
    example = EXAMPLES[require_choice("scenario", name, tuple(EXAMPLES))]
    controller = require_choice("controller", controller or example.run.controller,
                                example.controllers)
    base = replace(example.run, controller=controller, **overrides)
    analytic = example.analytic and controller in ("computed-torque", "task-computed-torque")
    runs, series = [], {}
    for scale in model_scales or example.model_scales:
        for pair in gains or example.gains:
            metrics, data = simulate(replace(base, gains=tuple(pair), model_scale=scale),
                                     analytic=analytic and scale == 1.0)
            series.update({f"run{len(runs)}_{key}": value for key, value in data.items()})
            runs.append(metrics)
    return runs, series


def parse_numbers(name: str, text: str, size: int | None = None) -> tuple[float, ...]:
    """``"a,b,..."`` as floats (``size`` of them when given), or a ValueError naming ``name``."""
    try:
        numbers = tuple(float(part) for part in text.split(","))
    except ValueError:
        numbers = ()
    if not numbers or size is not None and len(numbers) != size:
        count = f"{size} " if size is not None else ""
        raise ValueError(f"{name} must be {count}comma-separated numbers (got {text!r})")
    return numbers


def add_commands(subparsers) -> None:
    for name, example in EXAMPLES.items():
        title = example.title.replace("%", "%%")  # argparse formats help strings with %
        parser = subparsers.add_parser(name, help=title, description=title)
        parser.add_argument("--gains", nargs="+", metavar="A,B",
                            help="gain pairs: g0,g1 (lambda,k for passivity); default: the "
                            "book's " + " ".join(f"{a:g},{b:g}" for a, b in example.gains))
        parser.add_argument("--controller", help="one of " + ", ".join(example.controllers)
                            + f" (default {example.run.controller})")
        parser.add_argument("--model-scale", type=float, nargs="+",
                            help="model mass / true mass used by the controller (default "
                            + " ".join(f"{s:g}" for s in example.model_scales) + ")")
        parser.add_argument("--q0", metavar="Q1,Q2,Q3", help="initial joint positions "
                            "(default " + ",".join(f"{x:g}" for x in example.run.q0) + ")")
        parser.add_argument("--duration", type=float, default=example.run.duration,
                            help=f"simulated time in s (default {example.run.duration:g})")
        parser.add_argument("--time-step", type=float, default=example.run.time_step,
                            help="plant time step in s, 0 = continuous (default "
                            f"{example.run.time_step:g})")
        parser.add_argument("--json", type=Path, help="write the metrics here")
        parser.add_argument("--npz", type=Path, help="write the time series here")
        parser.set_defaults(run=lambda args, name=name: run_command(name, args))


def run_command(name: str, args) -> int:
    gains = [parse_numbers("gains", text, 2) for text in args.gains] if args.gains else None
    overrides = dict(duration=args.duration, time_step=args.time_step)
    if args.q0 is not None:
        overrides["q0"] = parse_numbers("q0", args.q0)
    runs, series = run_example(name, gains, args.controller, args.model_scale, **overrides)
    for metrics in runs:
        print(summary(metrics))
    result = {"scenario": name, "runs": runs}
    if args.json is not None:
        print(f"  wrote {write_json(args.json, result)}")
    if args.npz is not None:
        print(f"  wrote {write_npz(args.npz, series)}")
    return 0 if all(metrics["converged"] for metrics in runs) else 1


def summary(metrics: dict) -> str:
    text = (f"  {metrics['controller']} gains {metrics['gains']} model scale "
            f"{metrics['model_scale']:g}: final error {metrics['final_error_norm']:.3g}, peak "
            f"torque {np.array2string(metrics['peak_torque'], precision=3)}, "
            f"{metrics['realtime_factor']:.1f}x realtime")
    if "analytic_deviation" in metrics:
        text += f", deviation from the analytic error {metrics['analytic_deviation']:.2g}"
    return text
