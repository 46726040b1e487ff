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
import yaml
from pydrake.common.yaml import yaml_dump_typed

from diagrams.outputs.keys import RUN_ROW
from diagrams.run.runner import one_line, run
from diagrams.scenarios.free_camera import FreeCameraScenario
from diagrams.sweep.overrides import apply_values
from diagrams.sweep.versions import refusal
from ibvs.batch import BatchRun, simulate_batch

ENGINES = ("auto", "batch", "diagram")


# What the batch engine honours of a free-camera scenario (a path names every field below it).
# Every other field must keep FreeCameraScenario's default, or the diagram runs the scenario:
# a new setting is the diagram's until it is added here, and the agreement test
# (tests/test_batch.py) draws each of these.
BATCH_COVERS = (
    "name", "max_time", "target_points", "camera_pose_initial", "camera_pose_desired",
    "desired_features_px", "camera.width", "camera.height", "camera.fx", "camera.fy",
    "camera.cx", "camera.cy", "camera.bounded_image", "controller.gain",
    "controller.gain_at_zero", "controller.gain_slope_at_zero", "controller.interaction",
    "controller.constant_depth", "controller.pseudo_inverse", "controller.rank_threshold",
    "controller.damping", "controller.max_linear_speed", "controller.max_angular_speed",
    "controller.period", "controller.tolerance", "controller.tolerance_px",
    "lost_grace_time", "divergence_depth_factor", "stall_time", "stall_tolerance")
# What a run of the synthetic camera on points does not read, so that the batch engine need
# not either: the rendered camera's and its boards' looks, the image extractor's settings
# but its depth source, the other families' and feed-forward's settings, and the
# simulator's integration, which the batch engine does exactly (tests/test_batch.py changes
# each and finds the diagram's run unchanged).
UNREAD = (
    "simulator", "camera.clipping_near", "camera.clipping_far", "camera.depth_min",
    "camera.depth_max", "camera.renderer", "camera.renderer_name", "camera.noise_seed",
    "target_board", "marker_board", "photometric", "moment_invariants",
    "extractor.threshold", "extractor.min_area_px", "extractor.max_area_fraction",
    "extractor.max_elongation", "extractor.gate_px", "extractor.area_ratio",
    "extractor.constant_depth", "extractor.depth_estimator", "extractor.observer_gain",
    "extractor.min_parallax_px", "extractor.pose_source", "extractor.corner_refinement",
    "controller.feedforward_time_constant", "controller.kalman_rate_noise",
    "controller.kalman_measurement_noise")


def batch_gap(scenario) -> str | None:
    """Why the batch engine does not cover ``scenario``, or None when it does: it runs the
    synthetic free camera with a sampled law on a family it covers, and reads only
    BATCH_COVERS (the other fields at their defaults, but those UNREAD)."""
    if not isinstance(scenario, FreeCameraScenario):
        return f"it runs the free camera (got a {scenario.kind} scenario)"
    if scenario.camera.kind != "synthetic":
        return f"it runs the synthetic camera (got camera.kind {scenario.camera.kind})"
    if not scenario.controller.period > 0:
        return f"it runs a sampled law (got controller.period {scenario.controller.period})"
    if not scenario.family.batch_covered:
        return f"it servos on points (got features {scenario.features})"
    for path, value in changed_fields(scenario, FreeCameraScenario()):
        if not covered(path):
            return f"it reads {path} at its default only (got {value})"
    return None


def covered(path: str) -> bool:
    """Whether the field at the dotted ``path`` is one of, or below one of, BATCH_COVERS or
    UNREAD."""
    return any(path == name or path.startswith(name + ".") for name in BATCH_COVERS + UNREAD)


def changed_fields(scenario, defaults) -> list[tuple[str, str]]:
    """(dotted path, value as YAML) of each field of ``scenario`` that differs from
    ``defaults``, at the deepest level where a plain mapping ends."""
    changed = []

    def walk(node, path):
        if isinstance(node, yaml.MappingNode) and node.tag == "tag:yaml.org,2002:map":
            for key, value in node.value:
                walk(value, f"{path}.{key.value}" if path else key.value)
        else:
            changed.append((path, node.value if isinstance(node, yaml.ScalarNode)
                            else " ".join(yaml.serialize(node).split())))

    walk(yaml.compose(yaml_dump_typed(scenario, defaults=defaults)), "")
    return [(path, value) for path, value in changed if path]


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


def error_rows(runs, error: BaseException) -> list[dict]:
    """The row ``error`` of each run numbered in ``runs``."""
    return [{"run": run, **error_row(error)} for run in runs]


def number(value):
    """A metric as a plain number, NaN for none."""
    return np.nan if value is None else value


def batch_task(template, runs: list[tuple[int, dict]], threads: int = 1,
               versions: dict | None = None) -> list[dict]:
    """Rows of the runs ``(run, values)``: the scenario ``template`` (a `Template`) with each
    run's dotted ``values``, all on the batch engine in one call; rows ``error`` on a worker
    whose packages differ from ``versions`` (`diagrams.sweep.versions.refusal`)."""
    refused = refusal(versions)
    if refused is not None:
        return error_rows([index for index, _ in runs], RuntimeError(refused))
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


def diagram_task(template, index: int, values: dict, luggage=None,
                 versions: dict | None = None) -> dict:
    """The row of run ``index``: the scenario ``template`` with its dotted ``values``, run as a
    full Drake diagram, reading the files of ``luggage`` (`diagrams.sweep.luggage`); a row
    ``error`` on a worker whose packages differ from ``versions``."""
    refused = refusal(versions)
    if refused is not None:
        return {"run": index, **error_row(RuntimeError(refused))}
    try:
        metrics = run(apply_values(template.scenario(luggage), values)).metrics
    except Exception as error:  # noqa: BLE001 -- a run that raises is a row, not the sweep
        return {"run": index, **error_row(error)}
    return {"run": index, **metrics_row(metrics)}


def metrics_row(metrics: dict) -> dict:
    """A run's row of RUN_ROW from its metrics (NaN for what it has none of), with its
    ``error`` when it has one: the same for a sweep's task and a study's run in process."""
    row = {name: number(metrics.get(name)) for name in RUN_ROW}
    if "error" in metrics:
        row["error"] = metrics["error"]
    return row
