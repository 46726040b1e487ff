"""Writing what a run produces: metrics as JSON, time series as `.npz`, the results folder."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np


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
