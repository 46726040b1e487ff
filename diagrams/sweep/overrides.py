"""What a sweep's task receives, and how a worker turns it into a run's scenario: a `Template`
(the scenario YAML of a case crossed with a grid point, loaded once per worker, its files
where `diagrams.sweep.luggage` brought them) and each run's sampled values, plain numbers at
dotted paths (``camera_pose_initial.translation``, ``controller.gain``), set on the loaded
scenario without a YAML parse per run.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from diagrams.scenarios.base import merge_yaml
from diagrams.scenarios.dotted import set_at
from diagrams.sweep.luggage import unpacked
from ibvs.validation import FieldError


@dataclass(frozen=True)
class Template:
    """A sweep's scenario before its sampled values: the kind and the fully resolved YAML."""

    kind: str
    text: str

    def scenario(self, luggage=None):
        """The scenario of ``text``, loaded once per thread and shared by its runs (each run
        sets the same sampled paths, so one run's values never leak into the next; a worker
        of several threads runs several at once, each on its own), its file fields naming
        where ``luggage`` (a `diagrams.sweep.luggage.Luggage`) is here."""
        key = (self.kind, self.text, luggage.digest if luggage else None)
        loaded = getattr(_LOADED, "scenarios", {})
        if key not in loaded:  # one template at a time: a worker's tasks come grouped
            loaded = _LOADED.scenarios = {key: unpacked(self.load(), luggage)}
        return loaded[key]

    def load(self):
        """A new scenario object of ``text``."""
        from diagrams.scenarios.registry import KINDS  # the registry imports every kind
        return merge_yaml(KINDS[self.kind].schema(), text=self.text, origin="template")


_LOADED = threading.local()  # .scenarios: {key: scenario} of this thread's template


def apply_values(scenario, values: dict):
    """``scenario`` (changed in place, and returned) with each dotted path of ``values`` set:
    fields by name, list entries by index (``translation.2``), and a rotation's ``deg`` (the
    Rpy or AngleAxis it holds)."""
    for path, value in values.items():
        set_at(scenario, path, value)
    return scenario
