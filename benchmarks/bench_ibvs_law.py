"""Speed of the IBVS law and of the sampled free-camera loop, against Corke's MVTB in the same run.
Prints JSON.

The case is ViSP's tutorial-ibvs-4pts (the built-in scenario `visp-4pts`), run to |e| < 1e-12
(about 1330 samples):

- law_us: microseconds per `IbvsLaw.step` (current L, SVD pseudo-inverse) for 4, 16, 64 points.
- lines_law_us, moments_law_us: the same for `LineLaw.step` (`features: lines`) and
  `MomentLaw.step` (`features: moments`) on a polygon of 4, 16, 64 vertices.
- diagram_us_per_sample: one controller sample of the Drake diagram, its run monitor and
  loggers included (best of 5 runs); lines_ and moments_diagram_us_per_sample with
  `features: lines` and `features: moments` (moments on ViSP's quadrilateral of its
  servoMomentPolygon case, the tutorial's start and goal).
- mvtb: the same case with MVTB 2.4.1's `IBVS.step` (benchmarks/mvtb_ibvs_step.py), run by the
  Python of MVTB's own virtual environment (MVTB needs opencv-python, which clashes with the
  headless OpenCV here): `$MVTB_PYTHON`, or `.venv-mvtb/bin/python` (`make mvtb-venv` makes
  it). Left out, with a note, when that Python is missing.
- mvtb_over_diagram: how many times faster a diagram sample is than an MVTB step.
- pydrake_floor_us: what pydrake itself costs per sample, measured on Python systems that do
  nothing: ``per_system`` (one more periodic Python system: its update and one output read
  by the next) and ``one_system`` (a diagram of one, the Simulator's step included). Against
  diagram_us_per_sample, it says how much of a sample is our Python and how much pydrake's.
"""

import json
import os
import subprocess
import sys
import timeit
from pathlib import Path

import numpy as np

from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from ibvs.ibvs_law import IbvsLaw, IbvsSettings
from ibvs.lines import LineLaw
from ibvs.moments import MomentLaw

HERE = Path(__file__).resolve().parent
QUADRILATERAL = [[-0.1, -0.08, 0.0], [0.12, -0.1, 0.0], [0.09, 0.11, 0.0], [-0.11, 0.07, 0.0]]
MVTB_PYTHON = Path(os.environ.get("MVTB_PYTHON", HERE.parent / ".venv-mvtb" / "bin" / "python"))


def law_microseconds(num_points: int, law_class=IbvsLaw, repeats: int = 5000) -> float:
    rng = np.random.default_rng(0)
    angles = np.sort(rng.uniform(0, 2 * np.pi, num_points))  # a polygon, for lines
    s_desired = (0.2 * np.column_stack([np.cos(angles), np.sin(angles)])).reshape(-1)
    law = law_class(IbvsSettings(), s_desired, np.ones(num_points))
    s, Z = s_desired + rng.normal(0, 0.01, 2 * num_points), np.full(num_points, 1.1)
    visible = np.ones(num_points, bool)
    law.step(s, Z, visible)  # compiles the kernels (cached on disk after the first process)
    return min(timeit.repeat(lambda: law.step(s, Z, visible), number=repeats,
                             repeat=5)) / repeats * 1e6


def diagram_sample_microseconds(scenario) -> tuple[float, dict]:
    """Per controller sample (the samples simulated, t = 0 included), best of 5 runs."""
    run(scenario)  # warm-up: compiled kernels, first allocations
    metrics = min((run(scenario).metrics for _ in range(5)), key=lambda m: m["wall_time_s"])
    samples = round(metrics["sim_time_s"] / scenario.controller.period) + 1
    return metrics["wall_time_s"] / samples * 1e6, metrics


def pydrake_floor_us(samples: int = 2000, period: float = 0.04) -> dict:
    """Microseconds per sample of chains of 0 and 4 Python systems that do nothing but a
    periodic discrete update reading the previous system's output (pydrake's own cost)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

    class Idle(LeafSystem):
        def __init__(self, chained: bool):
            super().__init__()
            self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareVectorOutputPort("y", 6, self._output)
            self.input = self.DeclareVectorInputPort("u", 6) if chained else None

        def _update(self, context, state):
            if self.input is not None:
                state.set_value(0, self.input.Eval(context))

        def _output(self, context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state_vector().value())

    def per_sample(count: int) -> float:
        builder = DiagramBuilder()
        systems = [builder.AddSystem(Idle(chained=i > 0)) for i in range(max(count, 1))]
        for first, second in zip(systems, systems[1:]):
            builder.Connect(first.get_output_port(), second.input)
        simulator = Simulator(builder.Build())
        simulator.Initialize()
        start = timeit.default_timer()
        simulator.AdvanceTo(samples * period)
        return (timeit.default_timer() - start) / samples * 1e6

    one, five = per_sample(1), per_sample(5)
    return {"per_system": round((five - one) / 4, 2), "one_system": round(one, 2)}


def mvtb() -> dict:
    if not MVTB_PYTHON.exists():
        return {"note": f"no MVTB Python at {MVTB_PYTHON}: run `make mvtb-venv`"}
    result = subprocess.run([str(MVTB_PYTHON), str(HERE / "mvtb_ibvs_step.py")], check=True,
                            capture_output=True, text=True, env={**os.environ,
                                                                 "MPLBACKEND": "Agg"})
    return json.loads(result.stdout)


def main():
    scenario = load_scenario("visp-4pts")
    diagram_us, metrics = diagram_sample_microseconds(scenario)
    lines_us, lines_metrics = diagram_sample_microseconds(
        load_scenario("visp-4pts", overrides={"features": "lines"}))
    moments_us, moments_metrics = diagram_sample_microseconds(load_scenario(
        "visp-4pts", overrides={"features": "moments", "target_points": QUADRILATERAL}))
    peer = mvtb()
    result = {
        "case": "visp-4pts",
        "law_us": {str(n): round(law_microseconds(n), 2) for n in (4, 16, 64)},
        "lines_law_us": {str(n): round(law_microseconds(n, LineLaw), 2) for n in (4, 16, 64)},
        "diagram_us_per_sample": round(diagram_us, 2),
        "lines_diagram_us_per_sample": round(lines_us, 2),
        "lines_diagram_iterations": lines_metrics["iterations"],
        "moments_law_us": {str(n): round(law_microseconds(n, MomentLaw), 2)
                           for n in (4, 16, 64)},
        "moments_diagram_us_per_sample": round(moments_us, 2),
        "moments_diagram_iterations": moments_metrics["iterations"],
        "diagram_iterations": metrics["iterations"],
        "diagram_final_error_norm": metrics["final_error_norm"],
        "mvtb": peer,
        "pydrake_floor_us": pydrake_floor_us(),
    }
    if "us_per_step" in peer:
        result["mvtb_over_diagram"] = round(peer["us_per_step"] / diagram_us, 2)
    json.dump(result, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
