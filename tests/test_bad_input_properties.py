"""Property test: scenario files of every kind, mutated at random (wrong types, NaN, inf, huge
values, wrong list lengths, extra keys), are either accepted and build, or rejected with one
ValueError whose message starts with the field it names; never another exception. Through the
command line the same files give exit status 2 and one line, never a traceback."""

import dataclasses
import math
import re
import typing

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st
from pydrake.common.schema import Transform

from diagrams.cli.main import main
from diagrams.scenarios.checks import fields_of
from diagrams.scenarios.registry import build, load_scenario

# The kinds with a camera, on the synthetic camera: the same checks, builds in milliseconds.
BASES = {"free-camera": {}, "eye-in-hand": {"camera.kind": "synthetic"},
         "example-7.5": {"camera.kind": "synthetic"}, "joint-tracking": {}}
FIELD_FIRST = re.compile(r"^(--[\w-]+|[A-Za-z_][\w]*(\[\d+\])?(\.[\w]+(\[\d+\])?)*)(:| must)")


def leaf_paths(schema, prefix: str = "") -> list[str]:
    """Every dotted field of a scenario schema, down to the numbers of a pose."""
    paths = []
    for name, kind in fields_of(schema).items():
        path = f"{prefix}{name}"
        if kind is Transform:
            paths += [f"{path}.translation", f"{path}.rotation"]
        elif dataclasses.is_dataclass(kind) or hasattr(kind, "__fields__"):
            paths += leaf_paths(kind, f"{path}.")
        else:
            paths.append(path)
    return paths


def nested(path: str, value) -> dict:
    """``{"a": {"b": value}}`` for the dotted ``path`` ``a.b``."""
    for key in reversed(path.split(".")):
        value = {key: value}
    return value


BAD_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0, -1, "x", None, True,
                     [], [1.0], [1.0, 2.0], [[1.0, 2.0]], {"a": 1}]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4),
    st.text(max_size=5), st.integers(min_value=-10**6, max_value=10**6))


@st.composite
def mutations(draw, kind: str):
    paths = leaf_paths(type(load_scenario(kind)))
    path = draw(st.sampled_from(paths))
    if draw(st.integers(0, 9)) == 0:  # an extra key, beside a real one
        path = path.rsplit(".", 1)[0] + ".no_such_field" if "." in path else "no_such_field"
    return yaml.safe_dump(nested(path, draw(BAD_VALUES)), default_flow_style=True)


def check(kind: str, text: str) -> str | None:
    """None when the mutated scenario is accepted and builds, else the error's message."""
    try:
        build(load_scenario(kind, scenario_text=text, overrides=BASES[kind] or None))
    except ValueError as error:
        message = str(error)
        assert FIELD_FIRST.match(message) or message.startswith("--scenario-text"), message
        return message
    return None


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(BASES))
def test_mutated_scenarios_are_accepted_or_rejected_by_field(kind):
    @settings(max_examples=150, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(mutations(kind))
    def property_(text):
        check(kind, text)

    property_()


@pytest.mark.parametrize("text", [
    "camera: 5", "controller: null", "occlusion: 3", "camera_pose_initial: "
    "{rotation: !Rpy {deg: [10, 20]}}", "target_pose: {translation: [0, -1]}",
    "joint_position_limits_deg: [-180, 180]", "joint_bandwidth: 1.0e300",
    "target_pose: {rotation: !Uniform {}}", "camera_mount: {translation: [.nan, 0, 0]}",
    "plant_time_step: 1.0e-7", "camera: {width: 100000, height: 100000, kind: rendered}"])
def test_the_reported_bad_inputs_exit_2_in_one_line(text, capsys):
    assert main(["eye-in-hand", "--scenario-text", text, "--print-scenario"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ibvs-sim: error: ") and err.count("\n") == 1
    assert "Traceback" not in err and FIELD_FIRST.match(err[len("ibvs-sim: error: "):]), err


@pytest.mark.parametrize("argv", [["--occlude", "inf", "0", "1"], ["--occlude", "nan", "0", "1"]])
def test_bad_option_values_exit_2_naming_the_option(argv, capsys):
    assert main(["eye-in-hand", *argv, "--print-scenario"]) == 2
    assert capsys.readouterr().err.startswith("ibvs-sim: error: --occlude")
