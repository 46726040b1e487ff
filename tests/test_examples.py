"""The two small programs of examples/ run as a user runs them, and agree with the built-in
scenario they spell out (visp-4pts, ViSP's tutorial-ibvs-4pts) to the iteration."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

import diagrams

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def builtin_iterations():
    result = diagrams.run_scenario("visp-4pts")
    assert result.status == "converged"
    return result.metrics["iterations"]


@pytest.mark.slow
@pytest.mark.parametrize("program", ["ibvs_loop.py", "ibvs_diagram.py"])
def test_an_example_converges_as_the_builtin_scenario(program, builtin_iterations, tmp_path):
    done = subprocess.run([sys.executable, str(EXAMPLES / program)], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    found = re.fullmatch(r"converged after (\d+) iterations; camera at \[([-\d. ]+)\] m\n",
                         done.stdout)
    assert found, done.stdout
    assert int(found[1]) == builtin_iterations
    assert [float(x) for x in found[2].split()] == [0.0, 0.0, -0.75]


def test_the_law_loop_is_short():
    code = [line for line in (EXAMPLES / "ibvs_loop.py").read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    assert len(code) <= 30
