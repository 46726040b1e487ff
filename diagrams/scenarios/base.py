"""What every scenario kind has, and reading scenarios from YAML.

A scenario is a dataclass loaded with ``pydrake.common.yaml.yaml_load_typed`` (no
``from __future__ import annotations`` in the kinds' modules: it needs the field types as
classes). Every field has a default, so a scenario runs with no file, and a file names only
what it changes. Layers merge in order, as Drake's ``hardware_sim`` does: the kind's defaults,
a built-in scenario file, ``--config FILE``, ``--scenario-text 'YAML'``, then dotted overrides.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from cameras.calibration_files import read_hand_eye, read_intrinsics
from cameras.config import calibration_values
from diagrams.scenarios.checks import check_yaml
from diagrams.scenarios.dotted import undotted
from ibvs.files import read_text_file
from ibvs.validation import FieldError, require_at_most, require_choice, require_non_negative, require_positive


MAX_TIME = 1e5  # s: a sanity limit on a run's simulated time


@dataclass
class Scenario:
    """The fields every kind has: its kind (the registry's name), a name for its results, the
    simulated time limit, and Drake's ``SimulatorConfig`` (the integrator)."""

    kind: str = ""
    name: str = ""
    max_time: float = 100.0
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)

    def validate(self) -> None:
        require_positive("max_time", self.max_time)
        require_at_most("max_time", self.max_time, MAX_TIME, " s")
        simulator = self.simulator
        require_choice("simulator.integration_scheme", simulator.integration_scheme,
                       GetIntegrationSchemes())
        require_positive("simulator.max_step_size", simulator.max_step_size)
        require_positive("simulator.accuracy", simulator.accuracy)
        require_non_negative("simulator.target_realtime_rate", simulator.target_realtime_rate)
        if simulator.start_time != 0:
            raise FieldError("simulator.start_time", "must be 0 (a run starts at t = 0; got "
                             f"{simulator.start_time})")
        if not self.name or "/" in self.name or self.name.startswith(".") or "\\" in self.name:
            raise FieldError("name", "must be a plain name for the results folder: no '/', no "
                             f"leading '.' (got {self.name!r})")


def merge_yaml(scenario: Scenario, text: str | None = None, filename: str | Path | None = None,
               origin: str = "--scenario-text") -> Scenario:
    """``scenario`` with the fields of the YAML ``text`` (or file ``filename``) written over
    it (a new object). Raises ValueError naming the field (or the source) and the problem."""
    source = str(filename) if filename is not None else origin
    if filename is not None:
        text = read_text_file(Path(filename), origin)
    text = with_files_read(undotted(text, source, type(scenario)))
    check_yaml(type(scenario), text, source)
    try:
        return yaml_load_typed(schema=type(scenario), data=text, defaults=scenario)
    except (RuntimeError, yaml.YAMLError, TypeError, AssertionError) as error:
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise FieldError(f"{source}", f"malformed scenario: {first_line}") from None


def with_files_read(text: str) -> str:
    """The YAML ``text`` with the calibration files it names read into it, so that the
    scenario, saved, holds the values it ran with: ``controller.camera_mount: {file: PATH}``
    replaced by the mount the hand_eye.yaml at PATH holds (``translation``, ``rotation`` as
    roll-pitch-yaw degrees), ``controller.intrinsics: {file: PATH}`` by the values of the
    camera calibration at PATH (`calibration_values`, its ``image_size`` among them)."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return text  # check_yaml names the problem
    read = False
    for section, values_in in (("camera_mount", mount_values),
                               ("intrinsics", intrinsics_values)):
        node = root
        for name in ("controller", section):
            node = next((value for key, value in node.value
                         if isinstance(key, yaml.ScalarNode) and key.value == name),
                        None) if isinstance(node, yaml.MappingNode) else None
        if not isinstance(node, yaml.MappingNode):
            continue
        given = {key.value: value for key, value in node.value
                 if isinstance(key, yaml.ScalarNode)}
        path = given.pop("file", None)
        if not isinstance(path, yaml.ScalarNode) or path.value == "" or "calibration" in given:
            continue  # (not a name: check_yaml says; a saved scenario's ''; the calibration
            # refuses a file itself)
        if given:
            raise FieldError(f"controller.{section}.file", f"give a file or "
                             f"{', '.join(given)}, not both")
        node.value = yaml.compose(values_in(Path(str(path.value)),
                                            f"controller.{section}.file")).value
        read = True
    return yaml.serialize(root) if read else text


def mount_values(path: Path, field: str) -> str:
    R, t = read_hand_eye(path, field)
    rpy = np.degrees(RollPitchYaw(RotationMatrix(R)).vector())
    numbers = [", ".join(repr(float(v)) for v in vector) for vector in (t, rpy)]
    return f"translation: [{numbers[0]}]\nrotation: !Rpy {{deg: [{numbers[1]}]}}"


def intrinsics_values(path: Path, field: str) -> str:
    return yaml.safe_dump(calibration_values(read_intrinsics(path, field)),
                          default_flow_style=True)


def overrides_yaml(overrides: dict) -> str:
    """Dotted overrides ``{"controller.gain": 2}`` as YAML text (`merge_yaml` nests the
    dotted keys); numpy numbers and arrays are given as plain ones."""
    return yaml.safe_dump({path: value.tolist() if hasattr(value, "tolist") else value
                           for path, value in overrides.items()}, default_flow_style=None)


def scenario_yaml(scenario: Scenario) -> str:
    """The fully resolved scenario, every field, as YAML that ``merge_yaml`` reads back."""
    return yaml_dump_typed(scenario)
