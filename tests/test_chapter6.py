"""Examples 6.6 to 6.10 and 7.4 on the spherical arm, and their command line."""

import json
import re

import numpy as np
import pytest

from diagrams import studies
from diagrams.cli.main import main
from diagrams.studies import EXAMPLES
from diagrams.scenarios.joint_tracking import (JointTrackingScenario, analytic_error,
                                               build_joint_tracking)
from diagrams.scenarios.registry import load_scenario
from diagrams.systems.joint_control import sliding_mode_lyapunov_matrix


def run_example(name, gains=None, controller=None, model_scales=None, duration=None):
    """The example's study over its built-in scenario with these changes."""
    overrides = {"controller": controller, "max_time": duration}
    base = load_scenario(name, overrides={k: v for k, v in overrides.items() if v is not None})
    return studies.run_example(name, base, gains, model_scales)


def norms(series, key, i):
    return np.linalg.norm(series[f"run{i}_{key}"], axis=0)


def at(series, i, t):
    return int(np.searchsorted(series[f"run{i}_time"], t))


def test_analytic_error_solves_the_error_equation():
    t = np.linspace(0.0, 3.0, 3001)
    for g0, g1 in ((1.0, 1.0), (4.0, 4.0), (100.0, 100.0)):  # complex, double, real roots
        e = analytic_error(g0, g1, [0.5], [-1.0], t)[0]
        edot, eddot = np.gradient(e, t), np.gradient(np.gradient(e, t), t)
        residual = (eddot + g1 * edot + g0 * e)[5:-5]
        assert np.abs(residual).max() < 1e-2 * max(g0, g1)
        assert e[0] == pytest.approx(0.5) and edot[0] == pytest.approx(-1.0, abs=5e-2)


@pytest.mark.slow  # a few seconds: out of `make test-fast`
@pytest.mark.parametrize("name", ["example-6.6", "example-6.7"])
def test_exact_computed_torque_error_follows_the_analytic_solution(name):
    """Each joint obeys e'' + g1 e' + g0 e = 0 within 1e-4 for the book's four gain pairs
    (continuous plant, error-controlled integrator)."""
    runs, series = run_example(name, duration=4.0)
    assert [tuple(m["gains"]) for m in runs] == [(1, 1), (5, 5), (10, 10), (100, 100)]
    for i, metrics in enumerate(runs):
        assert metrics["time_step"] == 0.0
        assert metrics["analytic_deviation"] < 1e-4
        x0 = np.concatenate([series[f"run{i}_error"][:, 0], series[f"run{i}_error_rate"][:, 0]])
        assert np.abs(x0).max() > 0.5  # a real transient
    # Higher gains converge faster (the book's point): error at 4 s, (5, 5) vs (1, 1).
    assert runs[1]["final_error_norm"] < 0.2 * runs[0]["final_error_norm"]


def test_example_6_6_setpoint_keeps_d_qr_still_and_theta1_equal_theta2():
    runs, series = run_example("example-6.6", gains=[(10.0, 10.0)], duration=3.0)
    q = series["run0_q"]
    np.testing.assert_allclose(q[0], q[1], atol=1e-6)
    np.testing.assert_allclose(q[2], 1.0, atol=1e-6)


@pytest.mark.slow
def test_example_6_8_pd_gravity_converges_with_coupled_joints():
    runs, series = run_example("example-6.8", gains=[(10.0, 10.0), (100.0, 100.0)],
                               duration=20.0)
    for i, metrics in enumerate(runs):
        assert metrics["converged"]
        q = series[f"run{i}_q"]
        # Unlike Example 6.6: theta1 and theta2 differ, and d_qr leaves its target for a while.
        assert np.abs(q[0] - q[1]).max() > 0.05
        assert metrics["peak_error"][2] > 1e-3
    assert runs[1]["final_error_norm"] < runs[0]["final_error_norm"]


@pytest.mark.slow  # a few seconds: out of `make test-fast`
@pytest.mark.parametrize("controller", ["sliding-mode", "sliding-mode-regularized"])
def test_example_6_9_sliding_mode_reaches_the_surface_then_converges(controller):
    """With a 20% mass error either way: |B^T P x| drops by 20x within about 1 s, then the
    error keeps decreasing, slowly, along the surface (the book's Figures 6.18 and 6.19)."""
    runs, series = run_example("example-6.9", controller=controller, duration=6.0)
    assert [m["model_scale"] for m in runs] == [0.8, 1.2]
    P = sliding_mode_lyapunov_matrix(40 * np.eye(3), 4 * np.eye(3), np.eye(6))
    for i, metrics in enumerate(runs):
        t = series[f"run{i}_time"]
        x = np.vstack([series[f"run{i}_error"], series[f"run{i}_error_rate"]])
        s = np.linalg.norm(P[3:] @ x, axis=0)
        assert s[t > 1.0].max() < 0.05 * s.max()
        e = norms(series, "error", i)
        assert e[-1] < 0.7 * e[at(series, i, 1.5)]
        assert e[-1] < 0.07


@pytest.mark.slow
def test_example_6_9_discontinuous_law_chatters_and_the_regularized_one_does_not():
    def torque_variation(controller):
        _, series = run_example("example-6.9", controller=controller, model_scales=[1.2],
                                duration=3.0)
        late = series["run0_time"] > 1.0
        return np.abs(np.diff(series["run0_torque"][:, late], axis=1)).sum()

    assert torque_variation("sliding-mode") > 100 * torque_variation("sliding-mode-regularized")


@pytest.mark.slow
def test_example_6_10_passivity_tracks_the_sinusoids():
    runs, series = run_example("example-6.10", duration=8.0)
    assert [tuple(m["gains"]) for m in runs] == [(1, 10), (2, 10), (4, 10), (20, 100)]
    finals = [m["final_error_norm"] for m in runs]
    assert all(final < 5e-3 for final in finals)
    assert finals == sorted(finals, reverse=True)  # larger lambda converges faster
    assert runs[3]["final_error_norm"] < 1e-6
    for i in range(4):
        assert norms(series, "error", i).max() > 0.02  # starts at rest on a moving target


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_example_7_4_task_error_decays_exponentially():
    runs, series = run_example("example-7.4", gains=[(5.0, 5.0), (100.0, 100.0)], duration=5.0)
    for i, metrics in enumerate(runs):
        e = series[f"run{i}_error"]
        np.testing.assert_allclose(e[:, 0], [-0.9, 0.0, -0.9], atol=1e-12)  # x(0) = (0.1, 1, 0.1)
        assert metrics["analytic_deviation"] < 1e-4
    # (5, 5): slowest pole -(5 - sqrt 5)/2 = -1.38 per s.
    e = norms(series, "error", 0)
    t = series["run0_time"]
    late = (t > 2.0)
    rate = -np.polyfit(t[late], np.log(e[late]), 1)[0]
    assert rate == pytest.approx((5 - np.sqrt(5)) / 2, rel=0.05)


def test_bad_runs_are_rejected_at_build_time_naming_the_field():
    def build(**fields):
        return build_joint_tracking(JointTrackingScenario(**fields))

    with pytest.raises(ValueError, match="desired_trajectory.amplitude: must be 3 finite"):
        build(desired_amplitude=[0.1, 0.1])
    with pytest.raises(ValueError, match="desired_task_trajectory.offset: must be 3 finite"):
        build(controller="task-computed-torque", desired_offset=[1.0] * 6)
    with pytest.raises(ValueError, match="controller: must be one of"):
        build(controller="lqr")
    with pytest.raises(ValueError, match="arm: must be one of"):
        build(arm="scara")
    with pytest.raises(ValueError, match="gains.lam: must be > 0"):
        build(controller="passivity", gains=[-1.0, 10.0])
    with pytest.raises(ValueError, match=r"q0\[2\]: must be within the position limits"):
        build(q0=[0.0, 0.0, 0.0])


@pytest.mark.parametrize("argv, message", [
    (["example-6.6", "--gains", "1,0"], "--gains: g1 of 1,0 must be > 0"),
    (["example-6.9", "--gains", "2,1e280"], r"--gains: g1 of 2,1e280 must be at most 1e\+08"),
    (["example-6.6", "--gains", "-1,4"], "--gains: g0 of -1,4 must be > 0"),
    (["example-6.7", "--gains", "1,2,3"], "--gains: must be 2 comma-separated numbers"),
    (["example-6.10", "--controller", "bang-bang"], "--controller: invalid choice"),
    (["example-7.4", "--controller", "passivity"], "--controller: invalid choice"),
    (["example-6.8", "--q0", "0,4,1"], r"q0\[1\]: must be within the position limits"),
    (["example-6.9", "--model-scale", "0"], "model_scale: must be > 0"),
    (["example-6.9", "--time-step", "0"], "time_step: must be > 0 for the discontinuous"),
])
def test_command_line_bad_input_exits_2_naming_the_field(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("ibvs-sim: error:") and err.count("\n") == 1
    assert re.search(message, err)


@pytest.mark.slow
def test_command_line_writes_metrics_and_series(tmp_path, capsys):
    json_path, npz_path = tmp_path / "m.json", tmp_path / "s.npz"
    status = main(["example-6.6", "--gains", "100,100", "--duration", "8", "--json",
                   str(json_path), "--npz", str(npz_path)])
    assert status == 0
    result = json.loads(json_path.read_text())
    assert result["scenario"] == "example-6.6"
    (metrics,) = result["runs"]
    assert metrics["analytic_deviation"] < 1e-4 and metrics["converged"]
    assert len(metrics["peak_torque"]) == 3 and len(metrics["final_error"]) == 3
    # At t = 0: tau2 = M21 v1 + M22 v2 = 1 * 100 + 10 * 100.
    assert metrics["peak_torque"][1] == pytest.approx(1100.0, rel=1e-6)
    series = np.load(npz_path)
    assert {"run0_time", "run0_q", "run0_torque", "run0_analytic_error"} <= set(series.files)
    assert "example-6.6" in EXAMPLES and "deviation" in capsys.readouterr().out
