"""The GL engine (`camera.renderer: gl`) against VTK, run by test_rendering.py in a pytest
process of its own: a process that has made a GL engine draws VTK through GLX, which the rest
of the suite does not. The half-pixel offset in both engines, their images and dot centroids
of one scene, marker corners, and the main job's run."""

from dataclasses import replace

import numpy as np
import pytest

from cameras.feature_extractor import ExtractorStatus
from cameras.marker_extractor import MarkerStatus
from diagrams.run.runner import run as run_eye_in_hand
from diagrams.scenarios.eye_in_hand import EyeInHandScenario
from test_eye_in_hand import check_converged
from test_markers import BOARD, CAMERA, FRONTO, TILTED, Frames, points_C, render
from test_markers import RENDERED as MARKER_CAMERA
from test_markers import rms as corner_rms
from test_rendering import RENDERED, Scene, assert_centroid_offset, centroid_errors, orbit


@pytest.fixture(scope="module")
def scenes():
    """test_rendering's scene in each engine."""
    return {name: Scene(replace(RENDERED, renderer=name)) for name in ("gl", "vtk")}


@pytest.mark.parametrize("renderer", ["gl", "vtk"])
def test_the_half_pixel_offset_is_still_what_we_correct_for(renderer, scenes):
    """The rendered centroids sit at CENTROID_OFFSET_PX from the projection through the K the
    engine was given, in both engines (VTK through GLX here)."""
    assert_centroid_offset(scenes[renderer])


@pytest.mark.parametrize("tilt_deg, roll_deg", [(0.0, 7.0), (30.0, -20.0), (50.0, 110.0)])
def test_gl_and_vtk_draw_the_same_image(scenes, tilt_deg, roll_deg):
    """The two engines' images of one scene: under one grey level apart on average, and the
    dot centroids the extractor finds in each within 0.05 px of each other."""
    X_TC = orbit(tilt_deg, roll_deg, offset=(0.02, -0.01))
    gl, vtk = (scenes[name].color(X_TC).data[:, :, :3].astype(float) for name in ("gl", "vtk"))
    assert np.abs(gl - vtk).mean() < 1.0
    (gl_status, gl_errors, _), (vtk_status, vtk_errors, _) = (
        centroid_errors(scenes[name], X_TC) for name in ("gl", "vtk"))
    assert gl_status == vtk_status == ExtractorStatus.OK
    np.testing.assert_allclose(gl_errors, vtk_errors, atol=0.05)


@pytest.mark.parametrize("name, X_TC", [("fronto-parallel", FRONTO), ("tilted 45 deg", TILTED)])
def test_gl_corners_are_near_vtk_s_but_vtk_is_nearer_the_projection(name, X_TC):
    """GL's corners of one board are within 0.2 px of VTK's, but VTK's anti-aliased edges put
    them 3-5x nearer the projection (measured: RMS 0.01-0.02 px against GL's 0.05-0.08)."""
    exact = CAMERA.project(points_C(BOARD, X_TC))
    corners, errors = {}, {}
    for renderer in ("gl", "vtk"):
        run = Frames(BOARD).frame(render(BOARD, X_TC, replace(MARKER_CAMERA, renderer=renderer)))
        assert run.status == MarkerStatus.OK, renderer
        corners[renderer], errors[renderer] = run.px, corner_rms(run.px - exact)
    print(f"\n{name}: corner RMS {errors}, GL - VTK max "
          f"{np.abs(corners['gl'] - corners['vtk']).max():.3f} px")
    np.testing.assert_allclose(corners["gl"], corners["vtk"], atol=0.2)
    assert errors["vtk"] < 0.03 and 2 * errors["vtk"] < errors["gl"]


@pytest.mark.slow
def test_the_main_job_ends_alike_in_gl_and_vtk():
    """The main job on GL, on VTK and on the exact projection: each converged, at the same
    final camera pose (1 mm); GL's samples within 3 of VTK's and both within 5 of the exact
    run's (measured: GL 198, VTK 201, exact 196; detection errors 0.046 and 0.057 px)."""
    results = {}
    for renderer in ("gl", "vtk", "exact"):
        scenario = EyeInHandScenario()
        if renderer == "exact":
            scenario.camera.kind = "synthetic"
        else:
            scenario.camera.renderer = renderer
        result = run_eye_in_hand(scenario)
        check_converged(result.metrics, result.series)
        results[renderer] = result.metrics
    iterations = {name: metrics["iterations"] for name, metrics in results.items()}
    print(f"\niterations: {iterations}")
    assert abs(iterations["gl"] - iterations["vtk"]) <= 3
    assert all(abs(iterations[name] - iterations["exact"]) <= 5 for name in ("gl", "vtk"))
    np.testing.assert_allclose(results["gl"]["camera_pose_final"]["translation"],
                               results["vtk"]["camera_pose_final"]["translation"], atol=1e-3)
