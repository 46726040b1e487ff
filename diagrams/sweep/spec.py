"""A sweep file and the runs it asks for.

The file names a built-in scenario (a kind, or any file of ``diagrams/scenarios/builtin``),
the base layer written over it (``base`` inline, or ``base_file`` relative to the sweep file),
optional ``cases`` (one run each; dotted keys allowed), an optional ``grid`` (each listed value
crossed with every case and sample), ``samples`` random draws of the distributions written in
the base (Drake's ``!Uniform``, ``!UniformVector``, ``!Gaussian``, ``!GaussianVector``,
``!UniformDiscrete``, and ``rotation: !Uniform {}`` for a uniformly random rotation) from
``seed``, and the ``engine``. The runs are the cases (or the base alone) crossed with the
samples (or none) and the grid.

Each case crossed with a grid point is a `Template`, the fully resolved scenario YAML; each
sample is a set of plain numbers at dotted paths that the worker sets on it. Sample ``j`` draws
the same values under every case and grid point (common random numbers).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.common.eigen_geometry import Quaternion

from diagrams.outputs.console import progress_bar
from diagrams.outputs.keys import RUN_ROW
from diagrams.scenarios.base import merge_yaml, scenario_yaml
from diagrams.scenarios.checks import check_yaml
from ibvs.files import read_text_file
from diagrams.scenarios.registry import builtin_scenarios, load_scenario
from diagrams.sweep.engines import ENGINES, batch_gap
from diagrams.sweep.overrides import Template, apply_values
from ibvs.validation import FieldError, require_choice

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
# A sweep's size, refused above these (planned up front, each in memory): split a larger one.
MAX_RUNS = 1_000_000
MAX_TEMPLATES = 10_000
PLANNING_BAR_FROM = 200  # templates: a plan this large shows its progress
DISTRIBUTIONS = ("Uniform", "UniformVector", "Gaussian", "GaussianVector", "UniformDiscrete")
SCENARIO_TAGS = ("Rpy", "AngleAxis")  # a pose's rotation (pydrake.common.schema)


class Tagged(NamedTuple):
    """A YAML node with a tag (``!Rpy {deg: [...]}``), kept as it is for the scenario loader."""

    tag: str
    value: object


class _Loader(yaml.SafeLoader):
    def construct_mapping(self, node, deep=False):
        """A mapping with no key given twice (YAML would keep the last silently)."""
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise FieldError(str(key), f"is given twice (line {key_node.start_mark.line + 1}"
                                 f"); give each field once")
            seen.add(key)
        return super().construct_mapping(node, deep)


class _Dumper(yaml.SafeDumper):
    pass


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return Tagged(suffix, loader.construct_mapping(node, deep=True))
    if isinstance(node, yaml.SequenceNode):
        return Tagged(suffix, loader.construct_sequence(node, deep=True))
    return Tagged(suffix, loader.construct_scalar(node))


def _represent_tagged(dumper, tagged: Tagged):
    tag = f"!{tagged.tag}"
    if isinstance(tagged.value, dict):
        return dumper.represent_mapping(tag, tagged.value)
    if isinstance(tagged.value, list):
        return dumper.represent_sequence(tag, tagged.value)
    return dumper.represent_scalar(tag, str(tagged.value))


_Loader.add_multi_constructor("!", _construct_tagged)
_Dumper.add_representer(Tagged, _represent_tagged)
_Dumper.add_representer(np.float64, lambda dumper, value: dumper.represent_float(float(value)))


def dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=None, sort_keys=False)


@dataclass
class SweepFile:
    """A sweep file's fields as written (``base`` and each case as data, tags kept as
    `Tagged`), checked by the scenarios' schema-driven `check_yaml` before they are read."""

    scenario: str = "free-camera"
    base: dict[str, Any] = field(default_factory=dict)
    base_file: str = ""
    cases: list[dict[str, Any]] = field(default_factory=list)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    engine: str = "auto"
    basin: list[str] = field(default_factory=list)  # the basin map's x and y (runs.csv columns)


FIELDS = tuple(entry.name for entry in fields(SweepFile))
COUNTS = ("samples", "seed")  # its integers


@dataclass
class SweepSpec(SweepFile):
    """A sweep file's fields, its name (the file's stem) and the folder ``base_file`` is
    relative to."""

    name: str = "sweep"
    folder: Path = Path(".")
    source: Path | None = None  # the sweep file it was read from

    def input_files(self) -> list[Path]:
        """The files the sweep was read from (the sweep file, its base file)."""
        files = [] if self.source is None else [self.source]
        return files + ([self.folder / self.base_file] if self.base_file else [])

    def base_layer(self) -> dict:
        """The base: ``base``, or the mapping read from ``base_file``."""
        if not self.base_file:
            return self.base
        base = load_yaml(read_text_file(self.folder / self.base_file, "base_file"), "base_file")
        base = {} if base is None else base
        if not isinstance(base, dict):
            raise FieldError("base_file", f"{self.base_file} must hold a mapping of fields")
        return base

    def resolved_text(self) -> str:
        """The sweep as a self-contained file (``base_file`` read into ``base``)."""
        data = {"scenario": self.scenario, "base": self.base_layer(), "cases": self.cases,
                "grid": self.grid, "samples": self.samples, "seed": self.seed,
                "engine": self.engine}
        if self.basin:
            data["basin"] = self.basin
        return dump(data)


def builtin_sweeps() -> dict[str, Path]:
    return {path.stem: path for path in sorted(BUILTIN_DIR.glob("*.yaml"))}


def load_yaml(text: str, source: str):
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as error:
        raise FieldError(f"{source}", f"malformed YAML: {str(error).splitlines()[0]}") from None


def load_sweep(source: str | Path) -> SweepSpec:
    """The sweep of the file ``source`` (or of the built-in sweep of that name). Raises
    ValueError naming the field and what it allows."""
    path = builtin_sweeps().get(str(source), Path(source))
    text = read_text_file(path, "sweep")
    data = load_yaml(text, str(path))
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise FieldError(f"{path}", f"a sweep file is a mapping of {', '.join(FIELDS)}")
    check_yaml(SweepFile, text, str(path))
    spec = SweepSpec(name=path.stem, folder=path.parent, source=path)
    for name, value in data.items():
        # A number in quotes passes check_yaml (Drake's loader reads it for a scenario).
        setattr(spec, name, int(value) if name in COUNTS else value)
    require_choice("scenario", spec.scenario, tuple(builtin_scenarios()))
    require_choice("engine", spec.engine, ENGINES)
    for name in COUNTS:
        if getattr(spec, name) < 0:
            raise FieldError(f"{name}", f"must be >= 0 (got {getattr(spec, name)})")
    if spec.base and spec.base_file:
        raise FieldError("base_file", "give the base inline (base) or as a file, not both")
    if spec.basin and (len(spec.basin) != 2 or spec.basin[0] == spec.basin[1]):
        raise FieldError("basin", "must be two different runs.csv columns, x then y (got "
                         f"{spec.basin!r})")
    for name, values in spec.grid.items():
        if not values:
            raise FieldError(f"grid.{name}", "must be a non-empty list of values (got [])")
    return spec


class Run(NamedTuple):
    """One run of a sweep: its index, its case and sample (None when there are none), its
    template's index and the sampled values at dotted paths."""

    run: int
    case: int | None
    sample: int | None
    template: int
    values: dict


@dataclass
class SweepPlan:
    """What a sweep runs: its templates (each with its grid point, engine and case) and runs."""

    spec: SweepSpec
    templates: list[Template]
    grid_points: list[dict]  # per template: grid field -> value
    engines: list[str]  # per template: "batch" or "diagram"
    runs: list[Run]

    def columns(self, run: Run) -> dict:
        """The run's identifying columns: run, case, sample, its grid values, its samples."""
        row = {"run": run.run, "case": run.case, "sample": run.sample}
        for name, value in self.grid_points[run.template].items():
            row[name] = column_value(value)
        for path, value in run.values.items():
            if np.ndim(value):
                row.update({f"{path}.{i}": float(v) for i, v in enumerate(value)})
            else:
                row[path] = value
        return row


def column_value(value):
    """A grid value as a table cell: itself when it is a number or a word, else its YAML."""
    return value if isinstance(value, (int, float, str, bool)) else dump(value).strip()


def plan_sweep(spec: SweepSpec, progress: bool = False) -> SweepPlan:
    """The templates and runs of ``spec``, each template loaded and validated, and its engine
    chosen (a bar of the templates planned when ``progress`` and there are many). Raises a
    FieldError naming the field of a bad sweep, and refuses one of more than MAX_RUNS runs or
    MAX_TEMPLATES templates (a case crossed with a grid point: each is loaded and validated)."""
    count_templates = max(len(spec.cases), 1) * math.prod(len(v) for v in spec.grid.values())
    if count_templates > MAX_TEMPLATES:
        raise FieldError("grid", f"the cases crossed with the grid make {count_templates:,} "
                         f"scenarios, more than {MAX_TEMPLATES:,} (each is loaded and "
                         "validated); split the sweep, or draw the values as samples")
    count_runs = count_templates * max(spec.samples, 1)
    if count_runs > MAX_RUNS:
        raise FieldError("samples", f"the sweep makes {count_runs:,} runs, more than "
                         f"{MAX_RUNS:,}; split it into several (seed and samples)")
    base = spec.base_layer()
    distributions = find_distributions(base, "")
    if spec.samples and not distributions:
        raise FieldError("samples", f"{spec.samples} draws asked, but base has no distribution "
                         f"to draw ({', '.join('!' + tag for tag in DISTRIBUTIONS)})")
    if distributions and not spec.samples:
        raise FieldError("samples", f"base draws {distributions[0][0] or 'a value'} from a "
                         "distribution; give samples > 0")
    draws = [draw_sample(distributions, spec.seed, j) for j in range(spec.samples)]
    first_values = {path: value for path, value in draws[0]} if draws else {}
    base_text = dump(substitute(base, first_values, "")) if base else ""
    grid_names = list(spec.grid)
    grid_points = [dict(zip(grid_names, values))
                   for values in itertools.product(*spec.grid.values())]
    cases = spec.cases or [None]
    templates, points, engines, runs = [], [], [], []
    bar = progress_bar(count_templates, "scenario", "planning",
                       enabled=progress and count_templates >= PLANNING_BAR_FROM)
    for c, case in enumerate(cases):
        for point in grid_points:
            bar.update()
            scenario = load_scenario(spec.scenario, validate=False)
            if base_text:
                scenario = merge_layer(scenario, base_text, "base")
            if case is not None:
                scenario = merge_layer(scenario, dump(case), f"cases[{c}]")
            if point:
                scenario = merge_layer(scenario, dump(point), "grid")
            validate_with_a_draw(scenario, draws)
            engines.append(choose_engine(spec.engine, scenario))
            templates.append(Template(scenario.kind, scenario_yaml(scenario)))
            points.append(point)
            for j in (range(spec.samples) if spec.samples else [None]):
                values = {} if j is None else dict(draws[j])
                runs.append(Run(len(runs), None if case is None else c, j, len(templates) - 1,
                                values))
    bar.close()
    plan = SweepPlan(spec, templates, points, engines, runs)
    columns = list(plan.columns(runs[0])) + list(RUN_ROW) if runs else []
    for name in spec.basin:
        if name not in columns:
            raise FieldError("basin", f"{name} is not a column of the sweep's runs.csv "
                             f"(its columns: {', '.join(columns)})")
    return plan


def validate_with_a_draw(scenario, draws: list) -> None:
    """Validates ``scenario`` with the first draw that makes it valid, if any does; a draw
    that makes it invalid is that run's error (status `error`), not the sweep's."""
    first_error = None
    for values in draws or [{}]:
        try:
            apply_values(scenario, dict(values))
            scenario.validate()
            return
        except ValueError as error:
            first_error = first_error or error
    raise first_error


def merge_layer(scenario, text: str, where: str):
    """``scenario`` with the YAML ``text`` of the sweep's ``where`` written over it; its errors
    name the field as ``where.field``."""
    try:
        return merge_yaml(scenario, text=text, origin=where)
    except FieldError as error:
        raise (error if error.field.startswith(where) else error.within(where)) from None


def choose_engine(engine: str, scenario) -> str:
    gap = batch_gap(scenario)
    if engine == "batch" and gap is not None:
        raise FieldError("engine", f"batch does not cover this scenario: {gap}; use auto or "
                         "diagram")
    return "diagram" if engine == "diagram" or gap is not None else "batch"


def find_distributions(node, path: str) -> list[tuple[str, Tagged]]:
    """Every distribution in ``node`` with its dotted path, in document order; a tag that is
    neither a distribution nor a scenario's is refused, naming it."""
    if isinstance(node, Tagged) and node.tag in DISTRIBUTIONS:
        return [(path, node)]
    if isinstance(node, Tagged) and node.tag not in SCENARIO_TAGS:
        raise FieldError(f"base.{path}", f"unknown tag !{node.tag} (allowed: "
                         f"{', '.join('!' + tag for tag in DISTRIBUTIONS + SCENARIO_TAGS)})")
    children = node.value if isinstance(node, Tagged) else node
    if isinstance(children, dict):
        return [found for key, value in children.items()
                for found in find_distributions(value, f"{path}.{key}" if path else str(key))]
    if isinstance(children, list):
        return [found for i, value in enumerate(children)
                for found in find_distributions(value, f"{path}.{i}")]
    return []


def draw_sample(distributions, seed: int, sample: int) -> list[tuple[str, object]]:
    """Sample ``sample``'s values, (dotted path, value), one per distribution; a random
    rotation becomes its roll-pitch-yaw in degrees at ``<path>.deg``."""
    rng = np.random.default_rng([seed, sample])
    return [draw(rng, path, tagged) for path, tagged in distributions]


def draw(rng: np.random.Generator, path: str, tagged: Tagged):
    spec = tagged.value if isinstance(tagged.value, dict) else {}
    fields = {"Uniform": ("min", "max"), "UniformVector": ("min", "max"),
              "Gaussian": ("mean", "stddev"), "GaussianVector": ("mean", "stddev"),
              "UniformDiscrete": ("values",)}[tagged.tag]
    if tagged.tag == "Uniform" and not spec:
        if path.rsplit(".", 1)[-1] != "rotation":
            raise FieldError(f"base.{path}", f"!Uniform {{}} (no min, max) is a random rotation, "
                             "for a rotation field only")
        q = rng.normal(size=4)
        rpy = RollPitchYaw(RotationMatrix(Quaternion(q / np.linalg.norm(q))))
        return f"{path}.deg", np.degrees(rpy.vector()).tolist()
    missing = [name for name in fields if name not in spec]
    if missing or set(spec) - set(fields):
        raise FieldError(f"base.{path}", f"!{tagged.tag} takes {', '.join(fields)} "
                         f"(got {', '.join(spec) or 'none'})")
    try:
        if tagged.tag == "UniformDiscrete":
            return path, float(rng.choice(np.asarray(spec["values"], dtype=float)))
        a, b = (np.asarray(spec[name], dtype=float) for name in fields)
        for name, bound in zip(fields, (a, b)):
            if not np.all(np.isfinite(bound)):
                raise FieldError(f"base.{path}", f"!{tagged.tag}: {name} must be finite "
                                 f"numbers (got {spec[name]})")
        value = rng.uniform(a, b) if tagged.tag.startswith("Uniform") else rng.normal(a, b)
    except (TypeError, ValueError, OverflowError) as error:
        if isinstance(error, FieldError):
            raise
        raise FieldError(f"base.{path}", f"!{tagged.tag}: {error}") from None
    if tagged.tag.endswith("Vector") != bool(np.ndim(value)):
        raise FieldError(f"base.{path}", f"!{tagged.tag} takes "
                         f"{'lists' if tagged.tag.endswith('Vector') else 'numbers'}")
    return path, value.tolist() if np.ndim(value) else float(value)


def substitute(node, values: dict, path: str):
    """``node`` with each distribution replaced by its value in ``values`` (a random rotation
    by ``!Rpy {deg: ...}``)."""
    if isinstance(node, Tagged) and node.tag in DISTRIBUTIONS:
        if f"{path}.deg" in values:
            return Tagged("Rpy", {"deg": values[f"{path}.deg"]})
        return values[path]
    if isinstance(node, Tagged):
        return Tagged(node.tag, substitute(node.value, values, path))
    if isinstance(node, dict):
        return {key: substitute(value, values, f"{path}.{key}" if path else str(key))
                for key, value in node.items()}
    if isinstance(node, list):
        return [substitute(value, values, f"{path}.{i}") for i, value in enumerate(node)]
    return node
