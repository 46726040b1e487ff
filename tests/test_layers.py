"""Arrows point down: each module imports only its own layer or those below it, and the tests
and notebooks use the library (of the command line, only its ``main``). A new upward import
fails here, naming the module and what it imports."""

import ast
import json
from pathlib import Path

import pytest

REPOSITORY = Path(__file__).resolve().parent.parent
# The layers, lowest first; a module is in the layer of the longest prefix that names it.
LAYERS = (
    ("ibvs",),  # the math: no Drake, no OpenCV
    ("cameras",),  # sensing
    ("diagrams.systems", "diagrams.plants"),  # the controller systems, the robots
    ("diagrams.scenarios.loop",),  # what a built scenario offers a run
    ("diagrams.scenarios",),  # the scenario kinds, resolved once, and their builders
    ("diagrams.outputs",),  # files, the keys, figures, video, Meshcat, pages, the console
    ("diagrams.run",),  # the monitor, the one runner, the result
    ("diagrams.sweep",),  # many runs: the file, the engines, Dask
    ("diagrams.studies",),  # the studies: the book's, the comparison, calibration's, as sweeps
    ("diagrams.notebook", "diagrams"),  # the facade
    ("diagrams.cli",),  # the command line
)
PROJECT = ("ibvs", "cameras", "diagrams")


def layer(module: str) -> int:
    best, found = -1, None
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, found = len(prefix), index
    return found


def imports(source: str) -> set[str]:
    """The project modules the Python ``source`` imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {name for name in found if name.split(".")[0] in PROJECT and layer(name) is not None}


def module_name(path: Path) -> str:
    parts = path.relative_to(REPOSITORY).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


LIBRARY = sorted(path for top in PROJECT for path in (REPOSITORY / top).rglob("*.py"))


def test_every_module_has_a_layer():
    assert [module_name(path) for path in LIBRARY if layer(module_name(path)) is None] == []


@pytest.mark.parametrize("path", LIBRARY, ids=lambda path: module_name(path))
def test_no_module_imports_a_layer_above_its_own(path):
    own = layer(module_name(path))
    upward = sorted(name for name in imports(path.read_text()) if layer(name) > own)
    assert upward == [], f"{module_name(path)} (layer {own}) imports {upward}"


def client_imports() -> dict[str, set[str]]:
    """The project modules each test file and notebook imports."""
    found = {str(path.relative_to(REPOSITORY)): imports(path.read_text())
             for path in (REPOSITORY / "tests").rglob("*.py")}
    for path in sorted((REPOSITORY / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        code = "\n".join("".join(cell["source"]) for cell in cells if cell["cell_type"] == "code")
        code = "\n".join(line for line in code.splitlines() if not line.startswith(("%", "!")))
        found[str(path.relative_to(REPOSITORY))] = imports(code)
    return found


def test_tests_and_notebooks_call_only_main_of_the_command_line():
    used = {name: sorted(module for module in modules if module.startswith("diagrams.cli")
                         and module not in ("diagrams.cli.main", "diagrams.cli.main.main"))
            for name, modules in client_imports().items()}
    assert {name: modules for name, modules in used.items() if modules} == {}


FILE_SECTIONS = ("camera.", "controller.", "extractor.", "target_board.", "marker_board.",
                 "simulator.")
FIELD_CALLS = ("FieldError", "require_finite", "require_positive", "require_non_negative",
               "require_choice", "require_at_most")


@pytest.mark.parametrize("top", ["ibvs", "cameras"])
def test_the_math_and_the_cameras_name_fields_in_their_own_terms(top):
    """No YAML path of a scenario file in ibvs/ or cameras/: they name their own parameters
    (``fx``), and the scenario layer says where a file has them (``camera.fx``)."""
    found = []
    for path in sorted((REPOSITORY / top).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) in FIELD_CALLS \
                    and node.args:
                first = node.args[0]
                text = first.value if isinstance(first, ast.Constant) else ast.unparse(first)
                if isinstance(text, str) and text.lstrip("f\"'").startswith(FILE_SECTIONS):
                    found.append(f"{path.name}:{node.lineno} {text}")
    assert found == []


@pytest.mark.parametrize("top", ["ibvs", "cameras"])
def test_a_packages_index_names_each_of_its_modules(top):
    index = ast.get_docstring(ast.parse((REPOSITORY / top / "__init__.py").read_text()))
    modules = [path.stem for path in (REPOSITORY / top).glob("*.py") if path.stem != "__init__"]
    assert [name for name in modules if f"{top}.{name}`" not in index] == []
