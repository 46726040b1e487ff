"""Property test: scenario files of every kind, mutated at random (wrong types, NaN, inf, huge
values, wrong list lengths, extra keys), are either accepted and build, or rejected with one
ValueError whose message starts with the field it names; never another exception. Through the
command line the same files give exit status 2 and one line, never a traceback."""

import dataclasses
import math
import os
import re
import threading
import typing

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st
from pydrake.common.schema import Transform

from cameras.calibration_files import Intrinsics, write_camera_info, write_hand_eye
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


# The sections added since the first rounds, and the calibration files they read.
NEW_SECTIONS = ("robot", "arm_control", "features", "photometric", "controller.intrinsics",
                "controller.camera_mount")
FILE_FIELDS = ("controller.intrinsics.file", "controller.camera_mount.file", "robot.model",
               "photometric.texture")


def damaged_files(folder) -> list[str]:
    """Files as a user's disk may hold them where a calibration (or a model, a texture) is
    asked for: a FIFO, truncated, mis-indented, binary, empty, a folder, missing, a camera of
    another size, a lens of OpenCV's rational model, a hand-eye R that is not a rotation."""
    os.mkfifo(folder / "fifo.yaml")
    storage = "%YAML:1.0\n---\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
    (folder / "truncated.yaml").write_text(storage[:30])
    (folder / "mis-indented.yaml").write_text(storage.replace("   rows", "rows"))
    (folder / "binary.yaml").write_bytes(b"%YAML:1.0\n\0\xfb\x01")
    (folder / "empty.yaml").write_text("")
    (folder / "folder.yaml").mkdir()
    K = np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]])
    write_camera_info(folder / "small.yaml", Intrinsics(K / 2, np.zeros(5), (320, 240)))
    lens = cv2.FileStorage(str(folder / "rational.yaml"), cv2.FILE_STORAGE_WRITE)
    for key, value in (("image_width", 640), ("image_height", 480), ("camera_matrix", K),
                       ("distortion_coefficients", np.array([[0.1, 0, 0, 0, 0, 0.2, 0, 0]]))):
        lens.write(key, value)
    lens.release()
    write_hand_eye(folder / "not-a-rotation.yaml", np.eye(3) * 2, np.zeros(3))
    return sorted(str(path) for path in folder.iterdir()) + [str(folder / "missing.yaml")]


@st.composite
def new_section_mutations(draw, kind: str, files: list[str]):
    """(the field, the YAML that sets it): a third of the time a file field of ``kind`` set to
    one of ``files``, else any field of the new sections set to a bad value."""
    paths = [path for path in leaf_paths(type(load_scenario(kind)))
             if path.split(".")[0] in NEW_SECTIONS or path.startswith(NEW_SECTIONS[-2:])]
    file_fields = [path for path in FILE_FIELDS if path in paths
                   or path.rsplit(".", 1)[0] in paths]
    if draw(st.integers(0, 2)) == 0:
        path, value = draw(st.sampled_from(file_fields)), draw(st.sampled_from(files))
    else:
        path, value = draw(st.sampled_from(paths)), draw(BAD_VALUES)
    return path, yaml.safe_dump(nested(path, value), default_flow_style=True)


def names_a_field(message: str, paths: list[str]) -> bool:
    """Whether ``message`` starts with a whole dotted field of the schema (its section
    first, never a key alone) or an option."""
    head = FIELD_FIRST.match(message)
    if head is None:
        return message.startswith("--scenario-text")
    field = re.sub(r"\[\d+\]", "", head.group(1))
    return field.startswith("--") or any(path == field or path.startswith(f"{field}.")
                                         or field.startswith(f"{path}.") for path in paths)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["eye-in-hand", "free-camera"])
def test_the_new_sections_and_their_files_mutated_are_one_field_error(kind, tmp_path_factory):
    """robot, arm_control, features, photometric, controller.intrinsics, camera_mount and
    the calibration files, mutated and damaged: accepted and built, or one ValueError
    starting with its whole field, within 60 s; never another exception, never a hang."""
    files = damaged_files(tmp_path_factory.mktemp("files"))
    paths = leaf_paths(type(load_scenario(kind))) + list(FILE_FIELDS)

    @settings(max_examples=60, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(new_section_mutations(kind, files))
    def property_(mutation):
        path, text = mutation
        ended = []

        def attempt():
            try:
                build(load_scenario(kind, scenario_text=text, overrides=BASES[kind] or None))
                ended.append(None)
            except ValueError as error:
                ended.append(str(error))
            except BaseException as error:  # noqa: BLE001 -- the failure shown below
                ended.append(error)

        worker = threading.Thread(target=attempt, daemon=True)
        worker.start()
        worker.join(60)
        assert ended, f"{text}: no end after 60 s"
        assert not isinstance(ended[0], BaseException), f"{text}: {ended[0]!r}"
        assert ended[0] is None or names_a_field(ended[0], paths), f"{text}: {ended[0]}"

    property_()
