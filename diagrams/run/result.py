"""`RunResult`: what a run produced, and the folder and page it writes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from diagrams.outputs.files import METRICS_FILE, save_run
from ibvs.validation import FieldError


@dataclass
class RunResult:
    """What a run produced: its metrics (JSON-ready; ``diagrams.outputs.keys.METRICS`` says
    what each means), its time series (``keys.SERIES``) and the fully resolved scenario that
    produced them (its ``scenario.yaml`` reproduces the run)."""

    metrics: dict
    series: dict = field(default_factory=dict)
    scenario: object = None

    @property
    def status(self) -> str:
        return self.metrics["status"]

    def write(self, folder, overwrite: bool = False) -> list[Path]:
        """Writes the run folder ``folder`` (created if needed): `scenario.yaml`,
        `metrics.json`, `trajectory.npz`, as ``ibvs-sim`` does. A folder that holds a run
        already is refused unless ``overwrite``. Returns the paths written."""
        if (Path(folder) / METRICS_FILE).exists() and not overwrite:
            raise FieldError("folder", f"{folder} already holds a run; overwrite=True "
                             "replaces it")
        return save_run(folder, self)

    def report(self, folder, overwrite: bool = False) -> Path:
        """Writes the run folder (as ``write``) and its page, `report.html` with its figures;
        returns the page's path."""
        from diagrams.outputs.report import write_report  # matplotlib: only when a page is made
        self.write(folder, overwrite)
        return write_report(folder)
