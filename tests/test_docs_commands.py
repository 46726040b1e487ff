"""Every command block of the README and docs/ runs, as a user pastes it: each page's blocks
in order, in a fresh folder that holds what a checkout holds (so `results/latest` is what the
page's earlier commands made), with the venv's programs on the PATH. A run gets a small
`--max-time` (`--duration` for the chapter-6 studies), a sweep its first runs (`--limit`); a
command ends 0, or 1 where a run
stopped at that `--max-time`, never with a usage error or a traceback. The commands that are
the suite itself or start a server are listed with why, and nothing else is left out.

A page's plain `ibvs-sim` commands (no shell syntax, no Dask cluster of their own) run one
after another in one Python process of the page, through the console script's function
(`diagrams.cli.main.main`, its argv the line's words), each with its own stdout and stderr
(file descriptors 1 and 2): a process for each paid its imports and numba's cache load again,
2-3 s of a 4-6 s command. That process must itself end 0 and print no traceback (an error at
exit). The others (`make`, `python`, `dask`, a sweep and calibration-to-servo, which start
and stop a cluster of worker processes, a block with a background job) run in bash, as before.
"""

import json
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
# The ibvs-sim commands run in bash, not in the page's process: each starts and stops a Dask
# cluster of worker processes, and its process's end (the cluster's shutdown) is checked too.
OWN_PROCESS = {"sweep", "calibration-to-servo"}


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


def in_process_argv(line: str, checkout: Path, environment: dict) -> list[str] | None:
    """The argv after `ibvs-sim` when the (shortened) command ``line`` runs in the page's
    Python process: an `ibvs-sim` command with no shell syntax (operators, substitutions,
    assignments), that starts no cluster of its own, and whose words bash expands (braces,
    globs, quotes) to what they say. None: it runs in bash."""
    if "$" in line or "`" in line:
        return None
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    words = list(lexer)
    if (len(words) < 2 or words[0] != "ibvs-sim" or words[1] in OWN_PROCESS
            or any(set(word) <= set("();<>|&") for word in words)):
        return None
    expanded = subprocess.run(["bash", "-c", f"printf '%s\\0' {line}"], cwd=checkout,
                              env=environment, capture_output=True, text=True, check=True)
    argv = expanded.stdout.split("\0")[:-1]
    return argv[1:] if argv == shlex.split(line) else None


def run_steps(steps_file: str) -> int:
    """The page's process: runs each step of ``steps_file`` (JSON: its line, its argv or None
    for bash, the files of its stdout and stderr) in order, writing `@@ <status> <key>` on
    stdout after each, as `echo "@@ $?"` after each line of a bash script."""
    import traceback
    from diagrams.cli.main import main
    saved = os.dup(1), os.dup(2)
    for step in json.loads(Path(steps_file).read_text()):
        with open(step["out"], "w") as out, open(step["err"], "w") as err:
            if step["argv"] is None:
                status = subprocess.run(["bash", "-c", step["line"]], stdout=out,
                                        stderr=err).returncode
            else:
                os.dup2(out.fileno(), 1)
                os.dup2(err.fileno(), 2)
                sys.argv = ["ibvs-sim", *step["argv"]]
                try:  # the console script is sys.exit(main()); the status is Python's
                    status = main(step["argv"])
                except SystemExit as exit_:
                    status = exit_.code
                    if status is None:
                        status = 0
                    elif not isinstance(status, int):
                        print(status, file=sys.stderr)
                        status = 1
                except BaseException:  # Python prints its traceback and ends 1
                    traceback.print_exc()
                    status = 1
                finally:
                    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
                        try:
                            stream.flush()
                        except (OSError, ValueError):
                            pass
                    sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__
                    os.dup2(saved[0], 1)
                    os.dup2(saved[1], 2)
        os.write(saved[0], f"@@ {status} {step['key']}\n".encode())
    return 0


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
    failures, steps, expected = [], [], {}
    for number, block in enumerate(blocks):
        expected[number] = [command for command in block if command not in NOT_RUN
                            and not command.endswith("&")]
        errors = checkout / ".errors" / f"{page.stem}-{number}"
        errors.mkdir(parents=True)
        for command in block:
            if command in NOT_RUN:
                continue
            if command.startswith("make") and not installed.is_file():
                pytest.fail(f"{page.name}: {command} needs a venv made by make ({installed})")
        if any(command.endswith("&") for command in block):  # a background job: bash's
            run_steps_in_process(page, steps, checkout, environment, expected, failures)
            steps = []  # the blocks before it have run
            run_block_in_bash(page, block, errors, checkout, environment, expected[number],
                              failures)
            continue
        for index, command in enumerate(expected[number]):
            line = shortened(command)
            steps.append({"key": f"{number}:{index}", "line": line,
                          "argv": in_process_argv(line, checkout, environment),
                          "out": str(errors / f"{index}.out"), "err": str(errors / str(index))})
    run_steps_in_process(page, steps, checkout, environment, expected, failures)
    assert not failures, "\n".join(failures)


def run_steps_in_process(page, steps, checkout, environment, expected, failures):
    """Runs ``steps`` (of one or more blocks, in order) in one Python process of the page, and
    checks each command's status and stderr, and the process's own (an error at its exit)."""
    if not steps:
        return
    steps_file = checkout / ".errors" / f"{page.stem}-{steps[0]['key'].split(':')[0]}.json"
    steps_file.write_text(json.dumps(steps))
    done = subprocess.run([sys.executable, __file__, str(steps_file)], cwd=checkout,
                          env=environment, capture_output=True, text=True, timeout=900)
    statuses = re.findall(r"^@@ (-?\d+) (\d+):(\d+)$", done.stdout, flags=re.M)
    ran = {(int(number), int(index)): int(status) for status, number, index in statuses}
    for number in sorted({int(step["key"].split(":")[0]) for step in steps}):
        if any((number, index) not in ran for index in range(len(expected[number]))):
            failures.append(f"{page.name}: block {number} stopped early:\n{done.stderr[-2000:]}")
            continue
        for index, command in enumerate(expected[number]):
            stderr = (checkout / ".errors" / f"{page.stem}-{number}" / str(index)).read_text()
            status = ran[number, index]
            if status not in allowed_statuses(command, stderr) or "Traceback" in stderr:
                failures.append(f"{page.name}: `{command}` exited {status}:\n{stderr[-1500:]}")
    if done.returncode != 0 or "Traceback" in done.stderr:
        failures.append(f"{page.name}: the page's process ended {done.returncode}:\n"
                        f"{done.stderr[-2000:]}")


def run_block_in_bash(page, block, errors, checkout, environment, expected, failures):
    """Runs a block in one bash script, its background jobs killed when it ends."""
    script = ["trap 'kill $(jobs -p) 2>/dev/null' EXIT"]
    for command in block:
        if command in NOT_RUN:
            continue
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
        return
    for status, index in statuses:
        command, stderr = expected[int(index)], (errors / index).read_text()
        if int(status) not in allowed_statuses(command, stderr) or "Traceback" in stderr:
            failures.append(f"{page.name}: `{command}` exited {status}:\n{stderr[-1500:]}")


if __name__ == "__main__":  # the page's process (run_steps_in_process)
    sys.exit(run_steps(sys.argv[1]))
