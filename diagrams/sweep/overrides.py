"""What a sweep's task receives, and how a worker turns it into a run's scenario: a `Template`
(the scenario YAML of a case crossed with a grid point, loaded once per worker, its files
where `diagrams.sweep.luggage` brought them) and each run's sampled values, plain numbers at
dotted paths (``camera_pose_initial.translation``, ``controller.gain``), set on the loaded
scenario without a YAML parse per run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diagrams.scenarios.base import merge_yaml
from diagrams.sweep.luggage import unpacked
from ibvs.validation import FieldError


@dataclass(frozen=True)
class Template:
    """A sweep's scenario before its sampled values: the kind and the fully resolved YAML."""

    kind: str
    text: str

    def scenario(self, luggage=None):
        """The scenario of ``text``, loaded once per process and shared by its runs (each run
        sets the same sampled paths, so one run's values never leak into the next), its file
        fields naming where ``luggage`` (a `diagrams.sweep.luggage.Luggage`) is here."""
        key = (self.kind, self.text, luggage.digest if luggage else None)
        if key not in _LOADED:
            _LOADED.clear()  # one template at a time: a worker's tasks come grouped
            _LOADED[key] = unpacked(self.load(), luggage)
        return _LOADED[key]

    def load(self):
        """A new scenario object of ``text``."""
        from diagrams.scenarios.registry import KINDS  # the registry imports every kind
        return merge_yaml(KINDS[self.kind].schema(), text=self.text, origin="template")


_LOADED: dict = {}


def apply_values(scenario, values: dict):
    """``scenario`` (changed in place, and returned) with each dotted path of ``values`` set:
    fields by name, list entries by index (``translation.2``), and a rotation's ``deg`` (the
    Rpy or AngleAxis it holds)."""
    for path, value in values.items():
        set_path(scenario, path.split("."), value, path)
    return scenario


def set_path(node, keys: list[str], value, path: str):
    """``node`` with ``value`` at ``keys``; each level is written back, since pydrake's schema
    objects hand out copies."""
    key, rest = keys[0], keys[1:]
    if isinstance(node, (list, np.ndarray)):
        if not key.isdigit() or int(key) >= len(node):
            raise FieldError(f"{path}", f"{key!r} is not an index of a list of {len(node)}")
        node = np.array(node, dtype=float) if isinstance(node, np.ndarray) else list(node)
        node[int(key)] = set_path(node[int(key)], rest, value, path) if rest else value
        return node
    holder = node
    if hasattr(node, "value") and hasattr(node.value, key):
        holder = node.value  # a variant (schema.Rotation): its alternative holds the field
    if not hasattr(holder, key) or key.startswith("_"):
        raise FieldError(f"{path}", f"{type(holder).__name__} has no field {key!r}")
    new = set_path(getattr(holder, key), rest, value, path) if rest else value
    if isinstance(getattr(holder, key), np.ndarray):
        new = np.asarray(new, dtype=float)
    setattr(holder, key, new)
    if holder is not node:
        node.value = holder
    return node
