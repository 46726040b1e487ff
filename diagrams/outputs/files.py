"""Writing what a run produces: metrics as JSON, time series as `.npz`, the resolved scenario as
YAML, and the results folder that holds all three (`save_run`)."""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from ibvs.files import write_atomically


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
    text = json.dumps(to_jsonable(metrics), indent=2) + "\n"
    return write_atomically(path, lambda file: file.write(text.encode()))


def write_npz(path, arrays: dict) -> Path:
    """The arrays as a compressed `.npz` at exactly ``path`` (whatever its suffix)."""
    return write_atomically(path, lambda file: np.savez_compressed(
        file, **{k: np.asarray(v) for k, v in arrays.items()}))


LATEST = "latest"


def new_results_dir(scenario: str, root: str | Path = "results") -> Path:
    """A fresh folder `results/<scenario>-<YYYYmmdd-HHMMSS>[-N]` for a run's files, created
    atomically: two runs started in the same second get two folders. `results/latest` then
    points to it (a relative symbolic link, replaced atomically), so a command can name the
    newest run without knowing its time."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    Path(root).mkdir(parents=True, exist_ok=True)
    for suffix in itertools.count(1):
        path = Path(root) / (f"{scenario}-{stamp}" + (f"-{suffix}" if suffix > 1 else ""))
        try:
            path.mkdir()
        except FileExistsError:
            continue
        point_latest(path)
        return path


def point_latest(folder: Path) -> None:
    """`latest` beside ``folder`` points to it; where links cannot be made, there is none."""
    link = folder.parent / LATEST
    temporary = folder.parent / f".{LATEST}-{os.getpid()}"
    try:
        temporary.unlink(missing_ok=True)
        temporary.symlink_to(folder.name, target_is_directory=True)
        os.replace(temporary, link)
    except OSError:
        temporary.unlink(missing_ok=True)


SCENARIO_FILE, METRICS_FILE, SERIES_FILE = "scenario.yaml", "metrics.json", "trajectory.npz"


def save_run(out_dir, result) -> list[Path]:
    """Writes a run folder: `scenario.yaml` (the fully resolved scenario, which reproduces the
    run), `metrics.json` and `trajectory.npz`. Returns the paths written."""
    from diagrams.scenarios.base import scenario_yaml  # here: a page needs no pydrake
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = scenario_yaml(result.scenario)
    return [write_json(out_dir / METRICS_FILE, result.metrics),
            write_npz(out_dir / SERIES_FILE, result.series),
            write_atomically(out_dir / SCENARIO_FILE, lambda file: file.write(text.encode()))]


def sibling(run_dir: Path, file) -> str | None:
    """``file`` as a path relative to ``run_dir`` when it is a file inside it; None otherwise.
    A run folder is untrusted input: its page shows only what the folder holds."""
    if not isinstance(file, str) or not file:
        return None
    path = Path(file) if Path(file).is_absolute() else run_dir / file
    try:
        inside = path.resolve().relative_to(run_dir.resolve())
    except (ValueError, OSError):
        return None
    return str(inside) if path.is_file() else None


def gather_media(run_dir: Path, metrics: dict) -> dict:
    """The run's metrics with its video and Meshcat replay copied into ``run_dir`` when they
    were written elsewhere (the run just made them: they are trusted), named there by the
    folder's relative path, so that its page can show them."""
    metrics = dict(metrics)
    video = metrics.get("video")
    for get, put in ((lambda: (video or {}).get("file"),
                      lambda name: metrics.__setitem__("video", {**video, "file": name})),
                     (lambda: metrics.get("meshcat_html"),
                      lambda name: metrics.__setitem__("meshcat_html", name))):
        file = get()
        if isinstance(file, str) and Path(file).is_file() and sibling(run_dir, file) is None:
            shutil.copy2(file, run_dir / Path(file).name)
            put(Path(file).name)
    return metrics
