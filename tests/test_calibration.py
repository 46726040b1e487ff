"""Camera calibration simulated end to end: the rendered camera with a lens, a chessboard from
20 seeded poses, OpenCV's corners and calibrateCamera; the estimate is within 0.2 % in fx and
fy, 1 px in cx and cy and 5 % in k1 of the camera's truth; the corners are where the true
camera projects the board's; the files are OpenCV's FileStorage and ROS's camera_info, read
back by OpenCV and by us; bad input is one line naming the option or the file's key."""

import json
import os
import re
import threading

import cv2
import numpy as np
import pytest
import yaml

from cameras.calibration_files import Intrinsics, read_intrinsics, write_camera_info
from cameras.chessboard import Chessboard
from cameras.config import CameraConfig
from cameras.calibration import render_views, true_intrinsics, view_poses
from diagrams.cli.main import main
from ibvs.validation import FieldError

LENS = [-0.12, 0.05, 0.001, -0.0005]  # k1, k2, p1, p2: a mild barrel lens


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibration")
    status = main(["calibrate-camera", "--views", "20", "--out", str(out), "-q",
                   "--scenario-text", yaml.safe_dump({"camera": {"distortion": LENS}})])
    assert status == 0
    return out, json.loads((out / "calibration.json").read_text())


@pytest.mark.slow  # twenty rendered views
def test_twenty_views_calibrate_the_camera_within_the_tolerances(calibration):
    _, report = calibration
    errors = report["estimate_vs_truth"]
    assert abs(errors["fx"]["error_percent"]) < 0.2 and abs(errors["fy"]["error_percent"]) < 0.2
    assert abs(errors["cx"]["error_px"]) < 1.0 and abs(errors["cy"]["error_px"]) < 1.0
    assert abs(errors["k1"]["error_percent"]) < 5.0
    assert errors["k1"]["true"] == LENS[0] and errors["fx"]["true"] == 600.0
    assert report["rms_reprojection_error_px"] < 0.2
    assert len(report["views_used"]) + len(report["views_rejected"]) == 20
    assert len(report["views_used"]) >= 15


@pytest.mark.slow  # twenty rendered views (the fixture)
def test_the_files_are_opencvs_and_ross_and_read_back_alike(calibration):
    out, report = calibration
    storage = cv2.FileStorage(str(out / "camera.yaml"), cv2.FILE_STORAGE_READ)
    K = storage.getNode("camera_matrix").mat()
    assert int(storage.getNode("image_width").real()) == 640
    assert storage.getNode("distortion_coefficients").mat().shape == (1, 5)
    storage.release()
    assert K[0, 0] == pytest.approx(report["estimate_vs_truth"]["fx"]["estimate"], rel=1e-12)
    info = yaml.safe_load((out / "camera_info.yaml").read_text())
    assert info["distortion_model"] == "plumb_bob" and info["image_height"] == 480
    assert len(info["projection_matrix"]["data"]) == 12
    opencv, ros = (read_intrinsics(out / name, "file") for name in ("camera.yaml",
                                                                   "camera_info.yaml"))
    np.testing.assert_allclose(opencv.K, K, rtol=1e-12)
    np.testing.assert_allclose(ros.K, K, rtol=1e-12)
    np.testing.assert_allclose(ros.distortion, opencv.distortion, rtol=1e-12)
    assert opencv.size == ros.size == (640, 480)
    for name in ("reprojection_error.png", "coverage.png"):
        assert cv2.imread(str(out / name)) is not None


def test_the_corners_found_are_the_true_cameras_projections():
    """The renderer, the lens and the corner order agree with OpenCV's projection of the
    board at its true pose, to a fifth of a pixel."""
    config = CameraConfig(kind="rendered", fx=600.0, fy=600.0, distortion=LENS)
    board, truth = Chessboard(), true_intrinsics(config)
    poses = view_poses(truth, board, 4, seed=7)
    checked = 0
    for X_CB, image in zip(poses, render_views(config, board, poses)):
        found = board.find_corners(image)
        if found is None:
            continue
        checked += 1
        objects, corners = found
        expected, _ = cv2.projectPoints(objects,
                                        cv2.Rodrigues(X_CB.rotation().matrix())[0],
                                        X_CB.translation(), truth.K, truth.distortion)
        assert np.abs(corners - expected.reshape(-1, 2)).max() < 0.2
    assert checked >= 3


def test_a_ros_camera_info_and_an_opencv_file_written_elsewhere_are_read(tmp_path):
    # ROS's camera_calibration format, the values of its tutorial's example camera
    # (wiki.ros.org/camera_calibration_parsers, "ost.yaml").
    (tmp_path / "ost.yaml").write_text("""image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [623.2, 0, 317.6, 0, 625.3, 243.1, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0.001, 0.002, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [623.2, 0, 317.6, 0, 0, 625.3, 243.1, 0, 0, 0, 1, 0]
""")
    ros = read_intrinsics(tmp_path / "ost.yaml", "controller.intrinsics.file")
    assert ros.K[0, 0] == 623.2 and ros.K[1, 2] == 243.1 and ros.distortion[1] == -0.2
    storage = cv2.FileStorage(str(tmp_path / "cv.yaml"), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 320)
    storage.write("image_height", 240)
    storage.write("camera_matrix", np.array([[300.0, 0, 160], [0, 301.0, 120], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([[0.01, 0.02, 0.0, 0.0]]))
    storage.release()
    opencv = read_intrinsics(tmp_path / "cv.yaml", "controller.intrinsics.file")
    assert opencv.size == (320, 240) and opencv.K[1, 1] == 301.0
    np.testing.assert_array_equal(opencv.distortion, [0.01, 0.02, 0, 0, 0])
    write_camera_info(tmp_path / "again.yaml", Intrinsics(opencv.K, opencv.distortion,
                                                          opencv.size))
    np.testing.assert_array_equal(read_intrinsics(tmp_path / "again.yaml", "f").K, opencv.K)


@pytest.mark.parametrize("text, message", [
    ("image_width: 640\n", "lacks camera_matrix.data"),
    ("camera_matrix: {data: [1, 2]}\n", "camera_matrix must have 9 values"),
    ("[1, 2]\n", "neither an OpenCV FileStorage nor a ROS camera_info file"),
    ("%YAML:1.0\n---\nimage_width: 640\n", "lacks camera_matrix"),
])
def test_a_file_without_what_it_needs_is_named_with_the_key(tmp_path, text, message):
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    with pytest.raises(FieldError, match=message) as error:
        read_intrinsics(path, "controller.intrinsics.file")
    assert str(error.value).startswith(f"controller.intrinsics.file: {path}")


@pytest.mark.parametrize("views, message", [("2", "--views: must be at least 3 (got 2)"),
                                            ("100000", "--views: must be at most 200 (got 100000)")])
def test_too_few_or_too_many_views_are_refused_naming_the_option(tmp_path, capsys, views,
                                                                  message):
    assert main(["calibrate-camera", "--views", views, "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(message) and len(err.splitlines()) == 1


@pytest.mark.slow  # four runs
@pytest.mark.parametrize("law", ["ibvs", "pbvs"])
def test_a_calibration_file_is_what_the_controller_believes(tmp_path, law):
    """A camera.yaml whose fx is 10 % off runs exactly as `fx_error: 0.1` does: IBVS still
    converges to the desired image, PBVS ends elsewhere (where its believed camera puts the
    target: its pose error is that of the believed camera)."""
    from cameras.calibration_files import write_opencv_yaml
    from diagrams.notebook import load_scenario, run_scenario

    overrides = {"camera.kind": "synthetic", "controller.law": law}
    truth = true_intrinsics(load_scenario("free-camera", overrides).camera)
    K = truth.K.copy()
    K[0, 0] *= 1.1
    write_opencv_yaml(tmp_path / "camera.yaml", Intrinsics(K, truth.distortion, truth.size))
    by_file = run_scenario("free-camera", {
        **overrides, "controller.intrinsics.file": str(tmp_path / "camera.yaml")})
    by_error = run_scenario("free-camera", {**overrides, "controller.intrinsics.fx_error": 0.1})
    assert by_file.metrics["status"] == by_error.metrics["status"]
    assert by_file.metrics["iterations"] == by_error.metrics["iterations"]
    assert law == "pbvs" or by_file.metrics["status"] == "converged"
    np.testing.assert_allclose(by_file.series["camera_position"][-1],
                               by_error.series["camera_position"][-1], atol=1e-12)
    ideal = run_scenario("free-camera", overrides)
    moved = np.linalg.norm(by_file.series["camera_position"][-1]
                           - ideal.series["camera_position"][-1])
    assert (moved > 1e-3) == (law == "pbvs")  # IBVS reaches the desired image all the same


def test_a_calibration_file_and_error_fields_together_are_refused(tmp_path, capsys):
    write_camera_info(tmp_path / "c.yaml", Intrinsics(np.array(
        [[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]]), np.zeros(5), (640, 480)))
    text = yaml.safe_dump({"controller": {"intrinsics": {"file": str(tmp_path / "c.yaml"),
                                                         "fx_error": 0.1}}})
    assert main(["free-camera", "--scenario-text", text, "-q"]) == 2
    assert "controller.intrinsics.file: give a file or fx_error, not both" in \
        capsys.readouterr().err
    assert main(["free-camera", "--scenario-text", yaml.safe_dump(
        {"controller": {"intrinsics": {"file": str(tmp_path / "none.yaml")}}}), "-q"]) == 2
    assert "controller.intrinsics.file: no such file" in capsys.readouterr().err


def test_a_calibration_shows_its_progress_unless_quiet(tmp_path, capsys):
    """In a log (stderr not a terminal): a line every few seconds and one at the end."""
    assert main(["calibrate-camera", "--views", "4", "--out", str(tmp_path / "c")]) == 0
    assert re.search(r"^  rendered: 4/4 views \(\d+ s\)$", capsys.readouterr().err, re.M)
    assert main(["calibrate-camera", "--views", "4", "--out", str(tmp_path / "q"), "-q"]) == 0
    assert capsys.readouterr().err == ""


def intrinsics_text(path) -> str:
    return yaml.safe_dump({"controller": {"intrinsics": {"file": str(path)}}})


def believed_of(path):
    from diagrams.notebook import load_scenario
    return load_scenario("free-camera", {"controller.intrinsics.file": str(path)}
                         ).controller.intrinsics


def test_a_calibration_file_is_read_into_the_scenario_it_runs_in(tmp_path, capsys):
    """The saved scenario holds the file's values, so that the run's folder runs the same
    after the file changed; a file of another image size is refused."""
    K = np.array([[812.5, 0.25, 321.0], [0, 798.0, 238.5], [0, 0, 1]])
    write_camera_info(tmp_path / "c.yaml", Intrinsics(K, np.array(LENS + [0.0]), (640, 480)))
    assert main(["free-camera", "--scenario-text", intrinsics_text(tmp_path / "c.yaml"),
                 "--print-scenario"]) == 0
    saved = capsys.readouterr().out
    believed = believed_of(tmp_path / "c.yaml")
    assert believed.file == "" and believed.image_size == [640, 480]
    assert [getattr(believed, name) for name in ("fx", "fy", "cx", "cy", "skew")] == [
        812.5, 798.0, 321.0, 238.5, 0.25]
    assert believed.distortion == LENS + [0.0]
    write_camera_info(tmp_path / "c.yaml", Intrinsics(K * 2, np.zeros(5), (320, 240)))
    (tmp_path / "saved.yaml").write_text(saved)
    assert main(["free-camera", "--config", str(tmp_path / "saved.yaml"),
                 "--print-scenario"]) == 0
    assert capsys.readouterr().out == saved
    assert main(["free-camera", "--scenario-text", intrinsics_text(tmp_path / "c.yaml")]) == 2
    assert capsys.readouterr().err == (
        "ibvs-sim: error: controller.intrinsics.image_size: the intrinsics calibrate a 320 x "
        "240 image; the camera's is 640 x 480\n")


@pytest.mark.parametrize("fx, cx, far", [
    (800.0, 319.5, ""), (820.0, 340.0, ""),  # the free camera's own, and near it
    (600.0, 319.5, "fx 600 is -25.0% from the camera's 800"),
    (800.0, 360.0, "cx 360 is +40.5 px from the camera's 319.5")])
def test_a_calibration_far_from_the_camera_is_said(tmp_path, capsys, fx, cx, far):
    K = np.array([[fx, 0, cx], [0, 800.0, 239.5], [0, 0, 1]])
    write_camera_info(tmp_path / "c.yaml", Intrinsics(K, np.zeros(5), (640, 480)))
    assert main(["free-camera", "--scenario-text", intrinsics_text(tmp_path / "c.yaml"),
                 "--print-scenario"]) == 0
    err = capsys.readouterr().err
    assert err == ("" if not far else "ibvs-sim: warning: controller.intrinsics: a calibration "
                   f"far from the camera it is believed for ({far}): is it this camera's?\n")


@pytest.mark.parametrize("coefficients, message", [
    (LENS[:3], "distortion_coefficients must have 4, 5, 8, 12 or 14 values, as OpenCV's models "
               "have (got 3)"),
    (LENS + [0, 0.1, 0, 0], "8 distortion coefficients, OpenCV's rational model: the camera "
                            "model here is k1 k2 p1 p2 k3 (those past the fifth must be 0)"),
    (LENS + [0] * 9 + [0.01], "14 distortion coefficients, OpenCV's rational with thin prism "
                              "and tilt model"),
    (LENS + [0] * 8, None)])  # a rational model whose further coefficients are 0: read
def test_a_lens_the_camera_model_cannot_hold_is_refused(tmp_path, capsys, coefficients,
                                                        message):
    """OpenCV's FileStorage, as cv2.calibrateCamera with CALIB_RATIONAL_MODEL writes it."""
    storage = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([coefficients], dtype=float))
    storage.release()
    status = main(["free-camera", "--scenario-text", intrinsics_text(tmp_path / "c.yaml"),
                   "--print-scenario"])
    err = capsys.readouterr().err
    if message is None:
        assert status == 0 and believed_of(tmp_path / "c.yaml").distortion == LENS + [0.0]
    else:
        assert status == 2 and err.startswith(
            f"ibvs-sim: error: controller.intrinsics.file: {tmp_path / 'c.yaml'}: {message}")


def damaged_calibration_file(folder, damage: str):
    """A calibration file damaged as ``damage`` says: a FIFO (which blocks whoever opens it), a
    truncated or mis-indented OpenCV FileStorage, a binary file."""
    path = folder / f"{damage}.yaml"
    if damage == "fifo":
        os.mkfifo(path)
    elif damage == "binary":
        path.write_bytes(b"%YAML:1.0\n\0\xfb\x01")
    else:
        whole = "%YAML:1.0\n---\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        path.write_text(whole[:30] if damage == "truncated" else whole.replace("   rows", "rows"))
    return path


@pytest.mark.parametrize("damage", ["fifo", "truncated", "mis-indented", "binary"])
@pytest.mark.parametrize("command, field", [
    ("free-camera", "controller.intrinsics.file"),
    ("eye-in-hand", "controller.camera_mount.file")])
def test_a_damaged_calibration_file_is_one_line_naming_its_field(tmp_path, capsys, damage,
                                                                  command, field):
    path = damaged_calibration_file(tmp_path, damage)
    section, key = field.rsplit(".", 1)
    text = yaml.safe_dump({"controller": {section.split(".")[1]: {key: str(path)}}})
    status = []

    def run():
        try:
            status.append(main([command, "--camera", "synthetic", "--scenario-text", text, "-q",
                                "--max-time", "0.1", "--out", str(tmp_path / "run")]))
        except BaseException as error:  # noqa: BLE001 -- shown by the assertion
            status.append(error)

    worker = threading.Thread(target=run, daemon=True)  # a read that blocks fails the test
    worker.start()
    worker.join(60)
    assert status == [2], status or f"{damage}: still reading after 60 s"
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"ibvs-sim: error: {field}: ") and len(err.splitlines()) == 1, err


@pytest.mark.slow  # fifteen rendered postures each
@pytest.mark.parametrize("scenario", ["eye-in-hand", "panda-eye-in-hand", "eye-to-hand",
                                      "panda-eye-to-hand"])
def test_fifteen_postures_calibrate_the_hand_eye_mount_by_every_method(tmp_path, scenario):
    """X_FC of the camera on the flange, or X_WC of the camera in the world (eye-to-hand)."""
    from diagrams.studies.hand_eye import METHODS, calibrate_hand_eye
    from diagrams.notebook import load_scenario

    report = calibrate_hand_eye(load_scenario(scenario), 15, tmp_path, method="park")
    assert len(report["poses_used"]) >= 14
    assert report["estimated"] == ("X_WC" if "to-hand" in scenario else "X_FC")
    assert set(report["methods"]) == set(METHODS)
    for name, entry in report["methods"].items():
        assert entry["translation_error_mm"] < 1.0, name
        assert entry["rotation_error_deg"] < 0.1, name
    storage = cv2.FileStorage(str(tmp_path / "hand_eye.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(storage.getNode("t").mat().ravel(), report["methods"]["park"]["t"])
    assert storage.getNode("R").mat().shape == (3, 3)
    storage.release()


@pytest.mark.slow  # two hand-eye calibrations
def test_encoder_noise_costs_the_hand_eye_estimate(tmp_path):
    from diagrams.studies.hand_eye import calibrate_hand_eye
    from diagrams.notebook import load_scenario

    errors = [calibrate_hand_eye(load_scenario("eye-in-hand"), 15, tmp_path / str(noise),
                                 joint_noise_deg=noise)["methods"]["tsai"]
              for noise in (0.0, 0.05)]
    assert errors[1]["translation_error_mm"] > 2 * errors[0]["translation_error_mm"]
    assert errors[1]["rotation_error_deg"] > 2 * errors[0]["rotation_error_deg"]


@pytest.mark.parametrize("arguments, message", [
    (["--poses", "2"], "--poses: must be at least 3 (got 2)"),
    (["--poses", "100000"], "--poses: must be at most 100 (got 100000)"),
    (["--method", "zhang"], "invalid choice: 'zhang'"),
])
def test_bad_hand_eye_input_is_one_line(tmp_path, capsys, arguments, message):
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    arguments = [str(root / a) if a.endswith(".yaml") else a for a in arguments]
    assert main(["calibrate-hand-eye", *arguments, "--out", str(tmp_path / "h")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_hand_eye_file_is_the_mount_the_controller_believes(tmp_path, capsys):
    """The hand_eye.yaml that calibrate-hand-eye writes, given as controller.camera_mount:
    {file: ...}, is that mount, to 1e-12, and the run saves the values it ran with."""
    from cameras.calibration_files import write_hand_eye
    from diagrams.notebook import load_scenario
    from pydrake.math import RollPitchYaw

    R = RollPitchYaw(np.radians([1.0, -2.0, 93.0])).ToRotationMatrix().matrix()
    write_hand_eye(tmp_path / "hand_eye.yaml", R, [0.001, -0.002, 0.051])
    scenario = load_scenario("eye-in-hand", text=yaml.safe_dump(
        {"controller": {"camera_mount": {"file": str(tmp_path / "hand_eye.yaml")}}}))
    X_FC = scenario.controller.camera_mount.GetDeterministicValue()
    np.testing.assert_allclose(X_FC.rotation().matrix(), R, atol=1e-12)
    np.testing.assert_allclose(X_FC.translation(), [0.001, -0.002, 0.051], atol=1e-15)
    (tmp_path / "bad.yaml").write_text("%YAML:1.0\n---\nR: !!opencv-matrix\n   rows: 3\n"
                                       "   cols: 3\n   dt: d\n   data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n")
    text = yaml.safe_dump({"controller": {"camera_mount": {"file": str(tmp_path / "bad.yaml")}}})
    assert main(["eye-in-hand", "--scenario-text", text, "-q"]) == 2
    assert f"controller.camera_mount.file: {tmp_path / 'bad.yaml'} lacks t" in \
        capsys.readouterr().err


def test_each_view_has_its_own_noise_of_the_asked_deviation():
    """The camera's noise is on each image pixel (after the supersampled pixels are averaged),
    a new draw for each view: the image's noise is what `camera.noise_stddev` says."""
    from cameras.rendering import with_noise

    grey = np.full((200, 300, 3), 128, dtype=np.uint8)
    noisy = with_noise(grey, 8.0, np.random.default_rng(0)).astype(float) - 128
    assert noisy.std() == pytest.approx(8.0, rel=0.02) and abs(noisy.mean()) < 0.1
    config = CameraConfig(fx=600.0, fy=600.0, noise_stddev=8.0)
    poses = view_poses(true_intrinsics(config), Chessboard(), 2, 0)
    clean = render_views(CameraConfig(fx=600.0, fy=600.0), Chessboard(), poses[:1] * 2)
    noisy = render_views(config, Chessboard(), poses[:1] * 2)
    differences = [image.astype(float) - c for image, c in zip(noisy, clean)]
    unclipped = (clean[0] > 40) & (clean[0] < 215)
    assert differences[0][unclipped].std() == pytest.approx(8.0, rel=0.1)
    assert not np.array_equal(differences[0], differences[1])  # same pose, another draw


def scenario_believing(calibration: dict, law: str = "ibvs", **fields):
    from diagrams.notebook import load_scenario

    return load_scenario("eye-in-hand", {
        "camera.kind": "synthetic", "camera.distortion": LENS, "controller.law": law,
        "controller.intrinsics.calibration": calibration, "controller.tolerance": 1e-5,
        "controller.tolerance_px": 0.01, **fields})


def test_a_simulated_calibration_is_made_once_and_believed(tmp_path, monkeypatch):
    """`controller.intrinsics.calibration` believes what calibrate-camera finds for the
    camera (its lens too), made the first time in the cache and read from it after; more
    image noise gives a larger reprojection error."""
    from cameras.calibration import calibration_folder

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    scenario = scenario_believing({"views": 4, "noise_stddev": 0.0})
    resolved = scenario.resolve()
    folder = calibration_folder(scenario.camera, scenario.controller.intrinsics.calibration)
    assert folder.parent == tmp_path / "ibvs" / "calibrations"
    report = json.loads((folder / "calibration.json").read_text())
    estimate = read_intrinsics(folder / "camera.yaml", "file")
    assert resolved.believed.fx == estimate.K[0, 0] != 600.0
    assert abs(resolved.believed.fx / 600.0 - 1) < 0.01
    assert resolved.believed_distortion == tuple(estimate.distortion)
    assert abs(resolved.believed_distortion[0] / LENS[0] - 1) < 0.2
    written = (folder / "calibration.json").stat().st_mtime_ns
    scenario_believing({"views": 4, "noise_stddev": 0.0}).resolve()
    assert (folder / "calibration.json").stat().st_mtime_ns == written  # from the cache
    assert not list(folder.parent.glob(".partial-*"))
    noisy = scenario_believing({"views": 4, "noise_stddev": 64.0})
    noisy_report = json.loads((calibration_folder(
        noisy.camera, noisy.controller.intrinsics.calibration) / "calibration.json").read_text())
    assert noisy_report["rms_reprojection_error_px"] > 2 * report["rms_reprojection_error_px"]
    charuco = scenario_believing({"views": 4, "board": "charuco"})
    folder = calibration_folder(charuco.camera, charuco.controller.intrinsics.calibration)
    assert json.loads((folder / "calibration.json").read_text())["board"]["kind"] == "charuco"
    assert abs(charuco.resolve().believed.fx / 600.0 - 1) < 0.01


def believed_pose_error(scenario) -> tuple[float, float]:
    """Where a pose-based law ends when it believes the scenario's intrinsics, found without
    the simulation: the pose X_TC from which the true camera's image of the target (OpenCV's
    projectPoints through the true lens) gives, to PnP with the believed intrinsics
    (solvePnP), the desired pose; by the fixed point X <- X E^-1 D (E: the estimate at X)."""
    from pydrake.math import RigidTransform, RotationMatrix
    from ibvs.rigid_motion import camera_pose_error

    resolved = scenario.resolve()
    p_TP, p_CP_desired = resolved.target_points, resolved.desired_p_CP

    def matrix(camera):
        return np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1]])

    def estimate(X_TC: RigidTransform) -> RigidTransform:
        X_CT = X_TC.inverse()
        pixels, _ = cv2.projectPoints(p_TP, cv2.Rodrigues(X_CT.rotation().matrix())[0],
                                      X_CT.translation(), matrix(resolved.camera),
                                      np.array(LENS))
        _, rvec, tvec = cv2.solvePnP(p_TP, pixels, matrix(resolved.believed),
                                     np.array(resolved.believed_distortion),
                                     flags=cv2.SOLVEPNP_ITERATIVE)
        return RigidTransform(RotationMatrix(cv2.Rodrigues(rvec)[0]), tvec.ravel()).inverse()

    X_TD = scenario.camera_pose_desired.GetDeterministicValue()
    X_TC = X_TD
    for _ in range(20):
        X_TC = X_TC @ estimate(X_TC).InvertAndCompose(X_TD)
    X_CT = X_TC.inverse()
    return camera_pose_error(p_CP_desired, p_TP @ X_CT.rotation().matrix().T
                             + X_CT.translation())


@pytest.mark.slow  # six arm runs
@pytest.mark.parametrize("views, noise", [(4, 64.0), (16, 0.0)])
def test_calibration_error_moves_the_pose_laws_endpoint_and_not_ibvs(views, noise):
    """On the arm, believing a calibration: IBVS ends at the desired pose (the desired image is
    the true camera's), PBVS and 2 1/2-D where the believed camera says the desired pose is,
    as OpenCV's projection and PnP predict it, to 3 % and 0.02 mm."""
    from diagrams.notebook import run_scenario

    calibration = {"views": views, "noise_stddev": noise}
    predicted_m, predicted_deg = believed_pose_error(scenario_believing(calibration, "pbvs"))
    assert predicted_m > 1e-4  # the calibration is off enough to be measured
    for law in ("ibvs", "pbvs", "2.5d"):
        result = run_scenario(scenario_believing(calibration, law))
        metrics = result.metrics
        assert metrics["status"] == "converged", law
        if law == "ibvs":
            assert metrics["final_position_error_m"] < 2e-5
            assert metrics["final_rotation_error_deg"] < 3e-3
        else:
            assert metrics["final_position_error_m"] == pytest.approx(
                predicted_m, rel=0.03, abs=2e-5), law
            assert metrics["final_rotation_error_deg"] == pytest.approx(
                predicted_deg, rel=0.03, abs=3e-3), law


@pytest.mark.parametrize("calibration, message", [
    ({"views": 2}, "controller.intrinsics.calibration.views: must be at least 3 (got 2)"),
    ({"views": 100000},
     "controller.intrinsics.calibration.views: must be at most 200 (got 100000)"),
    ({"views": 4, "noise_stddev": -1.0},
     "controller.intrinsics.calibration.noise_stddev: must be >= 0"),
    ({"views": 4.5}, "controller.intrinsics.calibration.views: must be an integer"),
    ({"seed": -1}, "controller.intrinsics.calibration.seed: must be >= 0 (got -1)"),
    ({"board": "circles"}, "controller.intrinsics.calibration.board: must be one of "
                           "chessboard, charuco"),
])
def test_a_bad_simulated_calibration_is_one_line(capsys, calibration, message):
    text = yaml.safe_dump({"controller": {"intrinsics": {"calibration": calibration}}})
    assert main(["eye-in-hand", "--camera", "synthetic", "--scenario-text", text, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_simulated_calibration_with_a_file_or_errors_is_refused(capsys):
    for other in ({"file": "camera.yaml"}, {"fx_error": 0.1}):
        text = yaml.safe_dump({"controller": {"intrinsics": {"calibration": {"views": 4},
                                                             **other}}})
        assert main(["free-camera", "--scenario-text", text, "-q"]) == 2
        name = next(iter(other))
        assert f"controller.intrinsics.calibration: give a calibration or {name}, not both" \
            in capsys.readouterr().err


@pytest.mark.slow  # three calibrations and six arm runs on Dask
def test_the_calibration_to_servo_study_tabulates_calibration_against_pose_error(tmp_path,
                                                                                capsys):
    out = tmp_path / "study"
    assert main(["calibration-to-servo", "--views", "4", "--noise", "0", "--law", "ibvs",
                 "--law", "pbvs", "--workers", "1", "--out", str(out), "-q"]) == 0
    rows = json.loads((out / "calibration_to_servo.json").read_text())
    assert [(row["views"], row["noise_stddev"], row["law"]) for row in rows] == [
        (4, 0.0, "ibvs"), (4, 0.0, "pbvs")]
    ibvs, pbvs = rows
    assert ibvs["runs"] == ibvs["converged"] == pbvs["converged"] == 3  # the three seeds
    assert ibvs["focal_error_percent_max"] == pbvs["focal_error_percent_max"] > 0
    assert ibvs["final_position_error_mm_max"] < 0.02  # IBVS reaches the desired image
    assert pbvs["final_position_error_mm_median"] > 10 * ibvs["final_position_error_mm_max"]
    table = (out / "calibration_to_servo.md").read_text()
    assert table in capsys.readouterr().out and table.count("\n") == 4
    assert (out / "calibration_to_servo.png").stat().st_size > 10_000
    assert (out / "runs.csv").is_file()  # the sweep's own files beside


def test_the_study_refuses_resume_without_a_folder(capsys):
    assert main(["calibration-to-servo", "--resume"]) == 2
    assert "--resume: needs --out DIR" in capsys.readouterr().err


def test_charuco_corners_are_known_by_id_even_with_part_of_the_board_hidden():
    """Each ChArUco corner found is the true camera's projection of the corner its id names, to
    a third of a pixel; with the board's centre on the image's right edge the chessboard is
    not found at all and the ChArUco board still gives the corners in view."""
    from cameras.charuco import CharucoBoard
    from pydrake.math import RigidTransform, RollPitchYaw

    config = CameraConfig(kind="rendered", fx=600.0, fy=600.0, distortion=LENS)
    truth = true_intrinsics(config)

    def half_out(board) -> RigidTransform:  # facing the camera at 0.5 m, tilted 10 degrees
        lo, hi = board.extent()
        centre = np.array([*(lo + hi) / 2, 0.0])
        R = RollPitchYaw(np.radians([10.0, 0.0, 0.0])).ToRotationMatrix()
        return RigidTransform(R, [320.0 / 600.0 * 0.5, 0.0, 0.5] - R.matrix() @ centre)

    charuco = CharucoBoard()
    poses = view_poses(truth, charuco, 3, seed=7) + [half_out(charuco)]
    for X_CB, image in zip(poses, render_views(config, charuco, poses)):
        objects, corners = charuco.find_corners(image)
        expected, _ = cv2.projectPoints(objects, cv2.Rodrigues(X_CB.rotation().matrix())[0],
                                        X_CB.translation(), truth.K, truth.distortion)
        assert np.abs(corners - expected.reshape(-1, 2)).max() < 0.35
    every = len(charuco.object_points())
    assert 6 <= len(objects) <= every / 2 + 4  # about the half in view
    chessboard = Chessboard()
    assert chessboard.find_corners(render_views(config, chessboard,
                                                [half_out(chessboard)])[0]) is None


@pytest.mark.slow  # twenty rendered views
def test_twenty_views_of_a_charuco_board_calibrate_the_camera(tmp_path):
    out = tmp_path / "charuco"
    assert main(["calibrate-camera", "--views", "20", "--board", "charuco", "--out", str(out),
                 "-q", "--scenario-text", yaml.safe_dump({"camera": {"distortion": LENS}})]) == 0
    report = json.loads((out / "calibration.json").read_text())
    errors = report["estimate_vs_truth"]
    assert abs(errors["fx"]["error_percent"]) < 0.2 and abs(errors["fy"]["error_percent"]) < 0.2
    assert abs(errors["cx"]["error_px"]) < 1.0 and abs(errors["cy"]["error_px"]) < 1.0
    assert abs(errors["k1"]["error_percent"]) < 5.0
    assert report["board"]["kind"] == "charuco" and len(report["views_used"]) >= 18
    assert read_intrinsics(out / "camera.yaml", "file").size == (640, 480)


@pytest.mark.slow  # two arm runs
@pytest.mark.parametrize("law", ["ibvs", "pbvs"])
def test_a_wrong_hand_eye_mount_changes_the_path_not_the_endpoint(law):
    """Eye-in-hand, the believed mount X_FC only maps the camera twist to the joints: 1.4 cm
    and 3.7 degrees off, both laws still end at the desired pose (to 0.02 mm)."""
    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform, RollPitchYaw
    from diagrams.notebook import load_scenario, run_scenario

    scenario = load_scenario("eye-in-hand", {"camera.kind": "synthetic", "controller.law": law,
                                             "controller.tolerance": 1e-5,
                                             "controller.tolerance_px": 0.01})
    true_run = run_scenario(scenario)
    scenario.controller.camera_mount = Transform(scenario.resolve().X_FC @ RigidTransform(
        RollPitchYaw(np.radians([2.0, -1.0, 3.0])), [0.01, -0.005, 0.008]))
    wrong_run = run_scenario(scenario)
    assert wrong_run.metrics["status"] == "converged"
    assert wrong_run.metrics["final_position_error_m"] < 2e-5
    assert wrong_run.metrics["iterations"] != true_run.metrics["iterations"]  # another path


def test_a_cache_that_cannot_be_written_is_named_by_its_variable(tmp_path, monkeypatch, capsys):
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "a-file"))
    text = yaml.safe_dump({"controller": {"intrinsics": {"calibration": {"views": 4}}}})
    assert main(["free-camera", "--scenario-text", text, "-q", "--max-time", "0.1"]) == 2
    assert capsys.readouterr().err == (
        f"ibvs-sim: error: XDG_CACHE_HOME: cannot write the cache {tmp_path}/a-file/ibvs/"
        f"calibrations (Not a directory: {tmp_path}/a-file/ibvs/calibrations); give a writable folder (got "
        f"{tmp_path}/a-file)\n")
