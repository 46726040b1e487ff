"""Every command block of the README and docs/ runs, as a user pastes it: each page's blocks
in order, in a fresh folder that holds what a checkout holds (so `results/latest` is what the
page's earlier commands made), with the venv's programs on the PATH. A run gets a small
`--max-time` (`--duration` for the chapter-6 studies), a sweep its first runs (`--limit`); a
command ends 0, or 1 where a run
stopped at that `--max-time`, never with a usage error or a traceback. The commands that are
the suite itself or start a server are listed with why, and nothing else is left out.
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every documented command: a few minutes

REPOSITORY = Path(__file__).resolve().parents[1]
PAGES = [REPOSITORY / "README.md", *sorted((REPOSITORY / "docs").glob("*.md"))]
CHECKOUT = ("Makefile", "pyproject.toml", "constraints.txt", "diagrams", "cameras", "ibvs",
            "examples", "notebooks", "docs", "benchmarks", "tests")
NOT_RUN = {
    "make test": "the suite itself (CI runs it)",
    "make test-fast": "the suite itself (CI runs it)",
    "make notebooks": "starts JupyterLab, a server (CI installs the extra and asks its version)",
}
RUN_COMMANDS = {"eye-in-hand", "free-camera", "example-7.1", "example-7.2", "example-7.5",
                "joint-tracking", "table-7-1"}
DURATION_COMMANDS = {"example-6.6", "example-6.7", "example-6.8", "example-6.9", "example-6.10",
                     "example-7.4"}
SHORT = "0.5"
SWEEP_RUNS = 2


def command_blocks(page: Path) -> list[list[str]]:
    """The commands of each ```sh block of ``page``, comments removed."""
    blocks = re.findall(r"^```sh\n(.*?)^```", page.read_text(), flags=re.M | re.S)
    return [[line for line in (re.sub(r"\s+#\s.*$", "", raw).strip()
                               for raw in block.splitlines()) if line and not line.startswith("#")]
            for block in blocks]


def shortened(command: str) -> str:
    """The command with a small --max-time (or --duration) when it is a run."""
    words = shlex.split(command.rstrip("&").strip())
    if words[:2] == ["make", "run"]:
        return f'{command} ARGS="--max-time {SHORT}"'
    if not words or words[0] != "ibvs-sim" or "--print-scenario" in words:
        return command
    sub = words[1] if len(words) > 1 and not words[1].startswith("-") else "eye-in-hand"
    if sub in RUN_COMMANDS and "--max-time" not in words:
        return f"{command} --max-time {SHORT}"
    if sub in DURATION_COMMANDS and "--duration" not in words:
        return f"{command} --duration {SHORT}"
    if sub == "sweep" and "--limit" not in words:
        return f"{command} --limit {SWEEP_RUNS}"
    if sub == "calibration-to-servo" and "--limit" not in words:  # one calibration, two runs
        return f"{command} --views 4 --noise 0 --limit {SWEEP_RUNS}"
    return command


def allowed_statuses(command: str, stderr: str) -> set[int]:
    """0, and for a run 1 (it stopped at its short --max-time): make says 2 when its recipe
    ended 1 ("Error 1"), or 2 itself ("Error 2": a usage error)."""
    words = shlex.split(command)
    if words[:2] == ["make", "run"]:
        return {0, 2} if "Error 2" not in stderr else {0}
    if words[:1] == ["ibvs-sim"] and (len(words) == 1 or words[1].startswith("-")
                                      or words[1] in RUN_COMMANDS):
        return {0, 1}
    return {0}


def test_every_page_has_commands_and_each_is_run_or_said_why_not():
    commands = [command for page in PAGES for block in command_blocks(page) for command in block]
    assert len(commands) >= 20
    assert {"make run", "make test"} <= set(commands)
    assert all(command in commands for command in NOT_RUN), "NOT_RUN names a command no page has"


@pytest.fixture(scope="module")
def checkout(tmp_path_factory):
    """A folder that looks like a user's checkout of the repository (its results apart)."""
    folder = tmp_path_factory.mktemp("checkout")
    for name in CHECKOUT:
        (folder / name).symlink_to(REPOSITORY / name)
    (folder / ".venv").symlink_to(Path(sys.prefix))
    return folder


@pytest.mark.parametrize("page", PAGES, ids=[page.name for page in PAGES])
def test_the_commands_of_a_page_run(page, checkout):
    blocks = command_blocks(page)
    if not blocks:
        pytest.skip(f"{page.name} has no command block")
    installed = Path(sys.prefix) / "bin" / ".installed"
    environment = {**os.environ, "PATH": f"{Path(sys.prefix) / 'bin'}:{os.environ['PATH']}",
                   "VENV": str(Path(sys.prefix))}
    failures = []
    for number, block in enumerate(blocks):
        expected = [command for command in block if command not in NOT_RUN
                    and not command.endswith("&")]
        errors = checkout / ".errors" / f"{page.stem}-{number}"
        errors.mkdir(parents=True)
        script = ["trap 'kill $(jobs -p) 2>/dev/null' EXIT"]
        for command in block:
            if command in NOT_RUN:
                continue
            if command.startswith("make") and not installed.is_file():
                pytest.fail(f"{page.name}: {command} needs a venv made by make ({installed})")
            line = shortened(command)
            if line.endswith("&"):
                script.append(f"{line[:-1]} 2>/dev/null &")
                continue
            index = expected.index(command)
            script.append(f'{line} 2>{errors / str(index)}\necho "@@ $? {index}"')
        done = subprocess.run(["bash", "-c", "\n".join(script)], cwd=checkout, env=environment,
                              capture_output=True, text=True, timeout=900)
        statuses = re.findall(r"^@@ (\d+) (\d+)$", done.stdout, flags=re.M)
        if len(statuses) != len(expected):
            failures.append(f"{page.name}: the block stopped early:\n{done.stderr[-2000:]}")
            continue
        for status, index in statuses:
            command, stderr = expected[int(index)], (errors / index).read_text()
            if int(status) not in allowed_statuses(command, stderr) or "Traceback" in stderr:
                failures.append(f"{page.name}: `{command}` exited {status}:\n{stderr[-1500:]}")
    assert not failures, "\n".join(failures)
