"""The facade for notebooks and scripts: any scenario, by name or from a YAML file, with
overrides, in one call; its figures in another; a sweep in a third. Also visible as
``diagrams.run_scenario``, ``diagrams.load_scenario``, ``diagrams.figures`` and
``diagrams.run_sweep``:

    import diagrams
    result = diagrams.run_scenario("example-7.1", {"controller.interaction": "mean"})
    diagrams.figures(result)
    table = diagrams.run_sweep("basin-rotation", samples=200)  # a pandas DataFrame
"""

from __future__ import annotations

import io
from pathlib import Path

from diagrams.outputs.plots import draw_figures
from diagrams.run.result import RunResult
from diagrams.run.runner import run
from diagrams.scenarios import registry
from diagrams.scenarios.base import Scenario
from ibvs.validation import FieldError


def load_scenario(scenario: str | Path, overrides: dict | None = None,
                  text: str | None = None) -> Scenario:
    """The scenario named ``scenario`` (a built-in: ``registry.builtin_scenarios()``) or in the
    YAML file ``scenario`` (over its kind's defaults), then the YAML ``text``, then the dotted
    ``overrides`` (``{"controller.gain": 2.0}``); validated."""
    path = Path(scenario)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise FieldError("scenario", f"no such file {path}")
        return registry.load_scenario(registry.file_kind(path), path, text, overrides)
    return registry.load_scenario(str(scenario), None, text, overrides)


def run_scenario(scenario: str | Path | Scenario, overrides: dict | None = None,
                 text: str | None = None, hooks=()) -> RunResult:
    """Runs a scenario to its end and returns its `RunResult`.

    ``scenario``: a `Scenario` object, a built-in's name (``registry.builtin_scenarios()``)
    or a YAML file; ``overrides`` (dotted paths: ``{"controller.gain": 2.0}``) and ``text``
    (YAML) change it, as ``load_scenario`` does. ``hooks``: `RunHook`s that also show the run
    (``diagrams.outputs.video.CameraVideo``, ``diagrams.outputs.meshcat.MeshcatView``).

    Bad input raises `FieldError` (a ValueError) naming the field, before anything runs;
    nothing that happens during the run raises: it ends with a status (``result.status``,
    one of ``diagrams.outputs.keys.STATUSES``; ``error`` with ``result.metrics["error"]``).
    ``result.metrics`` and ``result.series`` are what `metrics.json` and `trajectory.npz`
    hold (``diagrams.outputs.keys`` says what each key means and its unit);
    ``result.write(folder)`` writes the run folder and ``result.report(folder)`` its page.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, overrides, text)
    return run(scenario, hooks=hooks)


class Figures(list):
    """matplotlib Figures that a notebook shows as PNG images whatever its backend (they are
    drawn on Agg canvases, which IPython does not display by itself)."""

    def _ipython_display_(self):
        from IPython.display import Image, display
        for figure in self:
            buffer = io.BytesIO()
            figure.savefig(buffer, format="png")
            display(Image(buffer.getvalue()))


def run_sweep(sweep: str | Path, out_dir: str | Path | None = None, workers: int | None = None,
              client=None, other_versions: bool = False, **fields):
    """Runs the sweep file (or built-in sweep) ``sweep``, with its ``fields`` changed
    (``samples=200``), on a new LocalCluster of ``workers`` processes or on ``client`` (whose
    workers must run this process's versions, unless ``other_versions``); returns its table
    (a pandas DataFrame, one row per run). Its files go to ``out_dir`` (default
    ``results/sweep-<name>-<time>``), its page to ``out_dir/report.html``."""
    from diagrams.sweep.execute import sweep as run_sweep_spec
    from diagrams.sweep.spec import FIELDS, load_sweep
    spec = load_sweep(sweep)
    for name, value in fields.items():
        if name not in FIELDS:
            raise FieldError(f"{name}", f"not a sweep field (allowed: {', '.join(FIELDS)})")
        setattr(spec, name, value)
    return run_sweep_spec(spec, out_dir, workers, client=client, progress=False,
                          other_versions=other_versions)


def figures(result: RunResult) -> Figures:
    """The run's figures (matplotlib Figures, shown inline when a notebook cell ends with
    them)."""
    return Figures(draw_figures(result.series, result.metrics).values())
