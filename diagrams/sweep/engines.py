"""The two engines a sweep's runs go to, each a function of plain data (scenario YAML text and
numbers) so that it runs in any Dask worker: the batch engine (``ibvs.batch``) for the runs it
covers, and full Drake diagram runs (``diagrams.run.runner.run``) for every other.

Both give a run the same row: its ``status``, ``converged``, ``iterations``, ``max_depth``,
``min_singular_value``, ``final_error_norm``, ``final_error_px``, ``sim_time_s`` and
``wall_time_s`` (a batch run's share of its task's wall time), or status ``error`` and the
``error`` message when its scenario is bad or the run raised.
"""

from __future__ import annotations

import time

import numpy as np

from cameras.config import BelievedIntrinsics
from diagrams.outputs.keys import RUN_ROW
from diagrams.run.runner import one_line, run
from diagrams.scenarios.free_camera import FreeCameraScenario
from diagrams.sweep.overrides import apply_values
from ibvs.batch import BatchRun, simulate_batch

ENGINES = ("auto", "batch", "diagram")


def batch_gap(scenario) -> str | None:
    """Why the batch engine does not cover ``scenario``, or None when it does: it runs the
    synthetic free camera with a sampled law."""
    if not isinstance(scenario, FreeCameraScenario):
        return f"it runs the free camera (got a {scenario.kind} scenario)"
    if scenario.camera.kind != "synthetic":
        return f"it runs the synthetic camera (got camera.kind {scenario.camera.kind})"
    if not scenario.controller.period > 0:
        return f"it runs a sampled law (got controller.period {scenario.controller.period})"
    if scenario.controller.law != "ibvs":
        return f"it runs the IBVS law (got controller.law {scenario.controller.law})"
    if not scenario.family.batch_covered:
        return f"it servos on points (got features {scenario.features})"
    if scenario.extractor.depth_source in ("estimated", "constant", "pose"):
        return ("it measures the exact depth (got extractor.depth_source "
                f"{scenario.extractor.depth_source})")
    controller = scenario.controller
    for name in ("smooth_start", "max_linear_acceleration", "max_angular_acceleration"):
        if getattr(controller, name) > 0:
            return f"it has no controller.{name} (got {getattr(controller, name)})"
    if scenario.camera.latency > 0:
        return f"it has no camera.latency (got {scenario.camera.latency})"
    if scenario.target_motion is not None:
        return "its target stands still (got target_motion)"
    if controller.feedforward != "none":
        return f"it has no controller.feedforward (got {controller.feedforward})"
    if any(scenario.camera.distortion) or scenario.controller.intrinsics != BelievedIntrinsics():
        return ("it reads the exact normalized features (got camera.distortion or "
                "controller.intrinsics)")
    return None


def batch_run(scenario: FreeCameraScenario) -> BatchRun:
    """The batch engine's run of a covered free-camera scenario (resolved here)."""
    resolved = scenario.resolve()
    X_TC0, law = resolved.X_TC0, resolved.law
    controller = scenario.controller
    return BatchRun(
        law=law, camera=resolved.camera, bounded_image=scenario.camera.bounded_image,
        p_WP=resolved.target_points, R_WC0=X_TC0.rotation().matrix(), p_WC0=X_TC0.translation(),
        period=controller.period, max_time=scenario.max_time, tolerance=controller.tolerance,
        tolerance_px=controller.tolerance_px, lost_grace_time=scenario.lost_grace_time,
        depth_limit=scenario.divergence_depth_factor * float(np.max(law.Z_desired)),
        stall_time=scenario.stall_time, stall_tolerance=scenario.stall_tolerance,
        p_CP_desired=resolved.desired_p_CP)


def error_row(error: BaseException) -> dict:
    return {"status": "error", "converged": False, "error": one_line(error)}


def number(value):
    """A metric as a plain number, NaN for none."""
    return np.nan if value is None else value


def batch_task(template, runs: list[tuple[int, dict]], threads: int = 1) -> list[dict]:
    """Rows of the runs ``(run, values)``: the scenario ``template`` (a `Template`) with each
    run's dotted ``values``, all on the batch engine in one call."""
    start = time.perf_counter()
    rows, covered = {}, []
    for index, values in runs:
        try:
            covered.append((index, batch_run(apply_values(template.scenario(), values))))
        except Exception as error:  # noqa: BLE001 -- a run that raises is a row, not the sweep
            rows[index] = error_row(error)
    try:
        results = simulate_batch([batch for _, batch in covered], threads)
    except Exception as error:  # noqa: BLE001 -- the engine failing costs these rows only
        return [{"run": index, **rows.get(index, error_row(error))} for index, _ in runs]
    share = (time.perf_counter() - start) / max(len(runs), 1)
    for position, (index, _) in enumerate(covered):
        rows[index] = {
            "status": results["status"][position],
            "converged": results["status"][position] == "converged",
            "iterations": (int(results["iterations"][position])
                           if results["iterations"][position] >= 0 else np.nan),
            **{name: float(results[name][position]) for name in (
                "max_depth", "min_singular_value", "final_error_norm", "final_error_px",
                "final_position_error_m", "final_rotation_error_deg", "sim_time_s")},
            "wall_time_s": share}
    return [{"run": index, **rows[index]} for index, _ in runs]


def diagram_task(template, index: int, values: dict, luggage=None) -> dict:
    """The row of run ``index``: the scenario ``template`` with its dotted ``values``, run as a
    full Drake diagram, reading the files of ``luggage`` (`diagrams.sweep.luggage`)."""
    try:
        metrics = run(apply_values(template.scenario(luggage), values)).metrics
    except Exception as error:  # noqa: BLE001 -- a run that raises is a row, not the sweep
        return {"run": index, **error_row(error)}
    row = {"run": index, **{name: number(metrics.get(name)) for name in RUN_ROW}}
    if "error" in metrics:
        row["error"] = metrics["error"]
    return row
