"""Writing what a run produces: metrics as JSON, time series as `.npz`, the resolved scenario as
YAML, and the results folder that holds all three (`save_run`)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from diagrams.scenarios.base import scenario_yaml


def to_jsonable(value):
    """Converts numpy scalars and arrays, and non-finite floats (as null), for `json.dump`."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def write_json(path, metrics: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    return path


def write_npz(path, arrays: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in arrays.items()})
    return path


def new_results_dir(scenario: str, root: str | Path = "results") -> Path:
    """A fresh folder `results/<scenario>-<YYYYmmdd-HHMMSS>` for a run's files."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(root) / f"{scenario}-{stamp}"
    suffix = 1
    while path.exists():
        suffix += 1
        path = Path(root) / f"{scenario}-{stamp}-{suffix}"
    path.mkdir(parents=True)
    return path


SCENARIO_FILE, METRICS_FILE, SERIES_FILE = "scenario.yaml", "metrics.json", "trajectory.npz"


def save_run(out_dir, result) -> list[Path]:
    """Writes a run folder: `scenario.yaml` (the fully resolved scenario, which reproduces the
    run), `metrics.json` and `trajectory.npz`. Returns the paths written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = out_dir / SCENARIO_FILE
    scenario.write_text(scenario_yaml(result.scenario))
    return [scenario, write_json(out_dir / METRICS_FILE, result.metrics),
            write_npz(out_dir / SERIES_FILE, result.series)]
