"""The studies, each a built-in sweep file (``diagrams/sweep/builtin``) run by the one sweep
engine: the book's Table 7.1 (``table-7-1``) and Examples 6.6 to 6.10 and 7.4
(``example-6.6`` ...), here; the comparison of the laws (``compare_laws``); what calibration
error does to each law (``calibration_to_servo``); and the calibrations themselves
(``calibration``: calibrate-camera's figures; ``hand_eye``).

A study has a few runs and needs each run whole (its series draw the book's figures), so it
runs in this process, one run after another, as full Drake diagrams; ``ibvs-sim sweep
table-7-1`` runs the same file on a cluster instead. A study's base may be any scenario of its
kind (a file, a command's flags), and its grid or cases a subset of the file's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from pydrake.math import RollPitchYaw

from diagrams.run.result import RunResult
from diagrams.scenarios.base import Scenario, scenario_yaml
from diagrams.scenarios.joint_tracking import TASK_CONTROLLERS
from diagrams.run.runner import run_loop
from diagrams.scenarios.registry import build
from diagrams.sweep.engines import metrics_row
from diagrams.sweep.overrides import apply_values
from diagrams.sweep.spec import SweepSpec, load_sweep, load_yaml, plan_sweep
from diagrams.systems.joint_controllers import JOINT_CONTROLLERS
from ibvs.validation import FieldError, require_choice

TABLE_7_1 = "table-7-1"


class StudyRun(NamedTuple):
    """One run of a study: its case's name (None without cases), its grid values, its result,
    and its row as the sweep of the same file writes it in runs.csv when it runs the diagram
    (the plan's columns and RUN_ROW; the error when there is one)."""

    case: str | None
    grid: dict
    result: RunResult
    row: dict


def study_spec(name: str, base: Scenario | None = None, grid: dict | None = None,
               cases: list[str] | None = None) -> SweepSpec:
    """The built-in sweep ``name``, over ``base`` (a whole scenario of its kind, in place of
    the file's base), with the grid fields of ``grid`` replaced and only the ``cases`` named
    kept."""
    spec = load_sweep(name)
    if base is not None:
        spec.base = load_yaml(scenario_yaml(base), "base")
        if spec.cases:
            spec.base.pop("name")  # each case names its own run
    if grid:
        spec.grid = {**grid, **{key: value for key, value in spec.grid.items()
                                if key not in grid}}
    if cases is not None:
        names = [case.get("name") for case in spec.cases]
        for case in cases:
            require_choice("case", case, names)
        spec.cases = [spec.cases[names.index(case)] for case in cases]
    return spec


def run_study(spec: SweepSpec) -> list[StudyRun]:
    """Every run of ``spec`` in this process, in the sweep's order, each kept whole and run as
    a full diagram (whatever the file's ``engine``); bad input raises (a FieldError naming the
    field) before anything runs. Ctrl-C ends the study after the run it interrupts (that run's
    status is `interrupted`). `diagrams.sweep.execute.sweep` runs the same plan on Dask
    workers, keeping the rows."""
    plan = plan_sweep(spec)
    loops = [build(apply_values(plan.templates[run.template].load(), run.values))
             for run in plan.runs]
    runs = []
    for run, loop in zip(plan.runs, loops):
        result = run_loop(loop)
        case = None if run.case is None else spec.cases[run.case].get("name", str(run.case))
        runs.append(StudyRun(case, plan.grid_points[run.template], result,
                             {**plan.columns(run), **metrics_row(result.metrics)}))
        if result.status == "interrupted":
            break
    return runs


def table_7_1(base: Scenario | None = None) -> list[dict]:
    """Rows of Table 7.1: Example 7.1 (or ``base``) at each rotation of the study, with the
    retreat (``max_range``, the largest depth) and the smallest singular value of L."""
    rows = []
    for run in run_study(study_spec(TABLE_7_1, base)):
        metrics, scenario = run.result.metrics, run.result.scenario
        yaw = RollPitchYaw(scenario.camera_pose_initial.GetDeterministicValue().rotation())
        angle = yaw.yaw_angle()
        rows.append({"angle_rad": angle, "angle_over_pi": angle / math.pi,
                     "max_range": metrics.get("max_depth"),
                     "min_singular_value": metrics.get("min_singular_value"),
                     "status": metrics["status"], "sim_time_s": metrics.get("sim_time_s")})
    return rows


@dataclass(frozen=True)
class Example:
    """A book example of the tracking runs: its title and the controllers it may run."""

    title: str
    controllers: tuple = JOINT_CONTROLLERS


EXAMPLES = {
    "example-6.6": Example("Example 6.6: exact computed torque, setpoint q_d = (1, 1, 1)"),
    "example-6.7": Example("Example 6.7: exact computed torque, sinusoidal tracking"),
    "example-6.8": Example("Example 6.8: PD with gravity compensation, setpoint q_d = (1, 1, 1)"),
    "example-6.9": Example("Example 6.9: sliding mode with a 20% mass error, setpoint "
                           "q_d = (1, 1, 1)"),
    "example-6.10": Example("Example 6.10: passivity-based tracking"),
    "example-7.4": Example("Example 7.4: task-space computed torque of the tip, "
                           "x_d = 1 + 0.1 sin 2t", controllers=TASK_CONTROLLERS),
}


def example_spec(name: str, base: Scenario | None = None, gains=None, model_scales=None
                 ) -> SweepSpec:
    """Example ``name``'s study: its gain pairs (and model scales), or these."""
    if name not in EXAMPLES:
        raise FieldError("example", f"must be one of {', '.join(EXAMPLES)} (got {name!r})")
    if base is not None:
        require_choice("controller", base.controller, EXAMPLES[name].controllers)
    grid = {}
    if model_scales:
        grid["model_scale"] = [float(scale) for scale in model_scales]
    if gains:
        grid["gains"] = [[float(g) for g in pair] for pair in gains]
    return study_spec(name, base, grid)


def run_example(name: str, base: Scenario | None = None, gains=None, model_scales=None
                ) -> tuple[list[dict], dict]:
    """Runs example ``name`` over its gain pairs and model scales (the book's unless given).
    Returns the metrics of each run and their time series, keyed ``run<i>_<series>``."""
    runs, series = [], {}
    for run in run_study(example_spec(name, base, gains, model_scales)):
        result = run.result
        series.update({f"run{len(runs)}_{key}": value for key, value in result.series.items()})
        runs.append(result.metrics)
    return runs, series
