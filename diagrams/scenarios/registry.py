"""The registry of scenario kinds and of the built-in scenario files.

A kind is a scenario dataclass and its builder, ``build(scenario, hooks) -> Loop``. A built-in
scenario is a YAML file in ``diagrams/scenarios/builtin/`` named after it (``example-7.1.yaml``),
whose ``kind`` field says which kind it is; each kind's name is also a built-in scenario (its
defaults, which the file may leave as they are).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import yaml

from diagrams.scenarios.base import Scenario, merge_yaml, overrides_yaml
from ibvs.files import read_text_file
from diagrams.scenarios.example_7_5 import Example75Scenario, build_example_7_5
from diagrams.scenarios.eye_in_hand import EyeInHandScenario
from diagrams.scenarios.free_camera import FreeCameraScenario, build_free_camera
from diagrams.scenarios.joint_tracking import JointTrackingScenario, build_joint_tracking
from diagrams.scenarios.lcm_controller import build_arm_servo
from ibvs.validation import FieldError

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"


@dataclass(frozen=True)
class ScenarioKind:
    """A scenario kind: its name, its dataclass and its builder."""

    name: str
    schema: type
    build: Callable


KINDS = {kind.name: kind for kind in (
    ScenarioKind("free-camera", FreeCameraScenario, build_free_camera),
    ScenarioKind("eye-in-hand", EyeInHandScenario, build_arm_servo),
    ScenarioKind("example-7.5", Example75Scenario, build_example_7_5),
    ScenarioKind("joint-tracking", JointTrackingScenario, build_joint_tracking),
)}


def builtin_scenarios() -> dict[str, Path]:
    """Every built-in scenario name and its file."""
    return {path.stem: path for path in sorted(BUILTIN_DIR.glob("*.yaml"))}


def builtin_kind(name: str) -> str:
    """The kind of the built-in scenario ``name`` (its file's ``kind`` field)."""
    files = builtin_scenarios()
    if name not in files:
        raise FieldError("scenario", f"must be one of {', '.join(files)} (got {name!r})")
    return file_kind(files[name])


def file_kind(path: Path) -> str:
    """The registered kind a scenario file's ``kind`` field names."""
    kind = kind_field(path.read_text())
    if kind not in KINDS:
        raise FieldError(f"{path}", f"kind must be one of {', '.join(KINDS)} (got {kind!r})")
    return kind


def kind_field(text: str) -> str | None:
    """The top-level ``kind`` of a scenario's YAML text, read without its tags (``!Rpy``);
    None when it has none (or is not YAML: its loading names the problem)."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return None
    if isinstance(root, yaml.MappingNode):
        for key, value in root.value:
            if key.value == "kind" and isinstance(value, yaml.ScalarNode):
                return value.value
    return None


def load_scenario(name: str, config=None, scenario_text: str | None = None,
                  overrides: dict | None = None, validate: bool = True) -> Scenario:
    """The scenario: the built-in ``name``'s kind defaults and file, then the YAML file
    ``config``, then the YAML ``scenario_text``, then the dotted ``overrides``
    (``{"controller.gain": 2.0}``); validated unless ``validate`` is false. A layer whose
    ``kind`` differs from the built-in's is bad input (ValueError naming ``kind``)."""
    kind = KINDS[builtin_kind(name)]
    scenario = merge_yaml(kind.schema(), filename=builtin_scenarios()[name])
    if config is not None:
        given = kind_field(read_text_file(Path(config), "--config"))
        if given is not None and given != kind.name:
            article = "an" if given[:1] in "aeiou" else "a"
            raise FieldError("--config", f"{config} is {article} {given} scenario, which "
                             f"`ibvs-sim {given} --config {config}` runs" + (
                                 "" if given in KINDS else f" (kinds: {', '.join(KINDS)})"))
        scenario = merge_yaml(scenario, filename=Path(config), origin="--config")
    if scenario_text:
        scenario = merge_yaml(scenario, text=scenario_text)
    if overrides:
        scenario = merge_yaml(scenario, text=overrides_yaml(overrides), origin="overrides")
    if scenario.kind != kind.name:
        raise FieldError("kind", f"this scenario is a {kind.name} (got {scenario.kind!r})")
    if validate:
        scenario.validate()
    return scenario


def kind_of(scenario: Scenario) -> ScenarioKind:
    if scenario.kind not in KINDS:
        raise FieldError("kind", f"must be one of {', '.join(KINDS)} (got {scenario.kind!r})")
    kind = KINDS[scenario.kind]
    if not isinstance(scenario, kind.schema):
        raise FieldError("kind", f"{scenario.kind} scenarios are {kind.schema.__name__} "
                         f"(got {type(scenario).__name__})")
    return kind


def build(scenario: Scenario, hooks=()):
    """The built loop of ``scenario``, by its kind's builder."""
    return kind_of(scenario).build(scenario, hooks)
