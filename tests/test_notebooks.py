"""Every notebook in notebooks/ executes from top to bottom without an error, so none can rot.

The notebooks run in a python3 kernel of this interpreter (jupyter_client starts the kernel spec's
`python` as `sys.executable`) with notebooks/ as the working directory. They are stored with
their outputs (`make notebook-outputs`), so that a forge shows their figures: every code cell
has run, in order, and none stored an error. The test executes a copy and does not write it back.
"""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient


NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 300


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOKS_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[path.name for path in NOTEBOOKS])
def test_notebook_is_stored_with_the_outputs_of_one_run_in_order(path):
    code = [cell for cell in nbformat.read(path, as_version=4).cells if cell.cell_type == "code"]
    assert [cell.execution_count for cell in code] == list(range(1, len(code) + 1)), \
        f"{path.name}: not stored as one run from the top; run make notebook-outputs"
    errors = [output for cell in code for output in cell.outputs if output.output_type == "error"]
    assert not errors, f"{path.name} is stored with an error: {errors[0].get('evalue')}"


def test_the_notebooks_show_figures():
    images = [path.name for path in NOTEBOOKS
              if any("image/png" in output.get("data", {})
                     for cell in nbformat.read(path, as_version=4).cells
                     for output in cell.get("outputs", []))]
    assert len(images) >= len(NOTEBOOKS) - 1, f"figures in only {images}"


@pytest.mark.slow  # renders or executes whole runs
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[path.name for path in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    # The kernel inherits the environment: the monocular notebook's calibration sweep on 2
    # initial poses per case, not 16 (the same code; two poses still make each case's
    # statistics and the pivot of poses against cases). That notebook took 263 s under the
    # suite, 97 s alone with 4; its sweep (12 arm runs on 2 workers) 24-40 s, with 2 14-18 s.
    monkeypatch.setenv("IBVS_MONOCULAR_SAMPLES", "2")
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(notebook, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS_DIR)}})
    client.execute()  # raises CellExecutionError naming the failing cell and its traceback
