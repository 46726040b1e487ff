"""The `ibvs-sim` command line.

Each command module in COMMAND_MODULES has ``add_commands(subparsers)``, which adds its
subcommands and sets ``run=callable(args) -> int`` on each. Bad input (a ValueError, a malformed
YAML file) prints one line and exits with status 2, never a traceback.
"""

from __future__ import annotations

import _thread
import argparse
import os
import re
import signal
import sys
import threading
import time
from contextlib import contextmanager

# Every command: the module that adds it (its ``add_commands(subparsers)`` adds all of that
# module's commands) and its one line in ``ibvs-sim --help``. The top-level help, --version and
# a command's parse read only this table and that one command's module: a module imports what
# its commands run (pydrake, numba's kernels), which `ibvs-sim --help` does not need.
COMMANDS = {name: (f"diagrams.cli.{module}_commands", summary) for name, module, summary in (
    ("eye-in-hand", "eye_in_hand",
     "the 6-DOF arm with a rendered camera on its flange (the default)"),
    ("free-camera", "free_camera", "free-flying camera servoing on 4 points"),
    ("example-7.1", "free_camera", "Example 7.1: rotation about the optical axis"),
    ("example-7.2", "free_camera", "Example 7.2: tilted and offset by D"),
    ("table-7-1", "free_camera",
     "Table 7.1: range and singular value vs angle (the built-in sweep table-7-1)"),
    ("joint-tracking", "tracking",
     "one chapter-6 tracking run (an arm, a torque controller, a desired trajectory)"),
    ("example-6.6", "tracking", "Example 6.6: exact computed torque, setpoint q_d = (1, 1, 1)"),
    ("example-6.7", "tracking", "Example 6.7: exact computed torque, sinusoidal tracking"),
    ("example-6.8", "tracking",
     "Example 6.8: PD with gravity compensation, setpoint q_d = (1, 1, 1)"),
    ("example-6.9", "tracking",
     "Example 6.9: sliding mode with a 20%% mass error, setpoint q_d = (1, 1, 1)"),
    ("example-6.10", "tracking", "Example 6.10: passivity-based tracking"),
    ("example-7.4", "tracking",
     "Example 7.4: task-space computed torque of the tip, x_d = 1 + 0.1 sin 2t"),
    ("example-7.5", "example_7_5",
     "Example 7.5: visual task-space computed torque of the spherical arm (u, v, Z)"),
    ("plot", "plot", "redraw the figures of a finished run"),
    ("report", "plot", "write a finished run's (or sweep's) page, report.html"),
    ("sweep", "sweep", "many runs of a scenario on Dask: cases, grid and random samples"),
    ("compare-laws", "compare_laws", "IBVS, PBVS and 2.5-D servoing on the classic cases"),
    ("calibrate-camera", "calibration", "calibrate the scenario's camera from rendered views "
     "of a chessboard (OpenCV), writing OpenCV and ROS calibration files"),
    ("calibrate-hand-eye", "calibration", "calibrate the camera's mount on the flange "
     "(eye-to-hand: its pose in the world) from arm postures (OpenCV's calibrateHandEye)"),
    ("station", "station", "an arm scenario's simulated world alone, in real time, behind "
     "Drake's LCM as a real arm and camera are (docs/hardware.md)"),
    ("replay", "replay", "the LCM log of a run beside an arm (station.log_file) as a run "
     "folder with its page: the joints, the camera's video"),
    ("calibration-to-servo", "calibration", "what calibration error does to IBVS, PBVS and "
     "2.5-D on the arm: the built-in sweep calibration-to-servo, tabulated"),
)}
DEFAULT_COMMAND = "eye-in-hand"
REINTERRUPT_DELAY_S = 0.01  # a dropped Ctrl-C is raised again this long after


class ArgumentError(Exception):
    """Bad command-line usage (unknown option or scenario)."""


# A value that starts with a minus is a value when it reads as numbers (``-1``, ``-1e3``,
# ``-1,4``: the lists that --gains and --q0 take), not an option; argparse's own rule knows
# only plain negative integers and decimals.
NEGATIVE_NUMBERS = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*$")


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS

    def error(self, message):
        raise ArgumentError(message)


def one_line_error(error: Exception) -> str:
    """The error on one line: bad input reads ``<field>: <what is wrong> (got <value>)``."""
    return " ".join(str(error).split())


def add_verbosity_options(parser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="store_true",
                       help="more messages (Drake's debug messages too)")
    group.add_argument("-q", "--quiet", action="store_true",
                       help="only warnings and errors; no progress")


# One example for each command's help (``ibvs-sim COMMAND --help``).
COMMAND_EXAMPLES = {
    "eye-in-hand": "ibvs-sim eye-in-hand --camera synthetic --gain 1.0",
    "free-camera": "ibvs-sim free-camera --camera rendered --max-time 20",
    "example-7.1": "ibvs-sim example-7.1 --angle-deg 178.2 --period 0.04 --interaction mean",
    "example-7.2": "ibvs-sim example-7.2 --distance 8",
    "table-7-1": "ibvs-sim table-7-1 --period 0.1 --max-time 30",
    "example-7.5": "ibvs-sim example-7.5 --case 1 --camera synthetic",
    "joint-tracking": "ibvs-sim joint-tracking --max-time 5",
    "plot": "ibvs-sim plot results/free-camera-20261220-120000",
    "report": "ibvs-sim report results/free-camera-20261220-120000",
    "sweep": "ibvs-sim sweep basin-rotation --workers 2",
    "compare-laws": "ibvs-sim compare-laws --case rotation-170 --law ibvs --law pbvs",
    "calibrate-camera": "ibvs-sim calibrate-camera --views 20 --out calibration",
    "calibrate-hand-eye": "ibvs-sim calibrate-hand-eye --poses 15 --method park",
    "station": "ibvs-sim station panda-eye-in-hand --protocol panda",
    "replay": "ibvs-sim replay run.lcmlog --out replayed",
}
# The built-in scenario a command's overrides apply to, where it is not the command's name.
COMMAND_SCENARIOS = {"table-7-1": "example-7.1", "station": "eye-in-hand"}
OVERRIDE = re.compile(r"override ([A-Za-z_][\w.]*)")


def add_command(subparsers, name: str, **options):
    """The parser of command ``name``, listed with its line in COMMANDS (``options``:
    argparse's ``add_parser``'s)."""
    return subparsers.add_parser(name, help=COMMANDS[name][1], **options)


def build_parser(command: str | None = None) -> Parser:
    """The command line's parser, with ``command``'s options (every command's when it is
    None); the other commands are listed with their line, their modules left unimported."""
    import importlib
    parser = Parser(prog="ibvs-sim", description="Image-based visual servoing on Drake.")
    parser.add_argument("--version", action=VersionAction)
    subparsers = parser.add_subparsers(dest="command", metavar="SCENARIO", parser_class=Parser)
    modules = {module for name, (module, _) in COMMANDS.items() if command in (None, name)}
    for module in sorted(modules):
        importlib.import_module(module).add_commands(subparsers)
    loaded = dict(subparsers.choices)
    for name in COMMANDS:
        if name not in loaded:
            add_command(subparsers, name)
    for name, command in loaded.items():
        add_verbosity_options(command)
        show_defaults(command, COMMAND_SCENARIOS.get(name, name))
        example = COMMAND_EXAMPLES.get(name, f"ibvs-sim {name}")
        command.epilog = f"example: {example}"
    return parser


class VersionAction(argparse.Action):
    """``--version``: prints the installed package's version (its metadata read only then)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        import importlib.metadata
        print(f"ibvs-sim {importlib.metadata.version('ibvs-drake')}")
        parser.exit()


def show_defaults(command, scenario_name: str) -> None:
    """Each option's help says its default: an option that overrides a field of the command's
    built-in scenario, that field's value there; any other, argparse's default."""
    if not any(action.help and OVERRIDE.search(action.help) for action in command._actions):
        scenario = None  # no option of this command sets a scenario's field
    else:
        from diagrams.scenarios.dotted import value_at
        from diagrams.scenarios.registry import builtin_scenarios, load_scenario
        scenario = (load_scenario(scenario_name, validate=False)
                    if scenario_name in builtin_scenarios() else None)
    for action in command._actions:
        if not action.help or action.help == argparse.SUPPRESS or "default" in action.help:
            continue
        field = OVERRIDE.search(action.help)
        if field and scenario is not None:
            try:
                value = value_at(scenario, field.group(1))
            except ValueError:  # not a field of this scenario: no default to show
                value = None
            if value is not None and not hasattr(value, "GetDeterministicValue"):
                action.help += f" (default: {value})"
        elif action.default not in (None, False, argparse.SUPPRESS) and action.option_strings:
            action.help += f" (default: {action.default})"


def main(argv: list[str] | None = None) -> int:
    # This module imports little at its top, so that a Ctrl-C an instant after the command
    # starts lands here, in the try, and not in an import before it (a traceback).
    argv = list(sys.argv[1:] if argv is None else argv)
    sys.unraisablehook = interrupts_kept(sys.unraisablehook)
    ctrl_c = CtrlC()
    try:
        with ctrl_c.held():  # the imports of compiled modules (pydrake's, numpy's)
            from diagrams.outputs.console import configure_logging
            if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help",
                                                                       "--version"):
                argv.insert(0, DEFAULT_COMMAND)
            args = build_parser(argv[0]).parse_args(argv)
        configure_logging(args.verbose, args.quiet)
        status = int(args.run(args))
        sys.stdout.flush()  # a stdout that cannot be written fails here, not at exit
        if ctrl_c.pressed and status in (0, 1):  # a library swallowed it: said late
            print("ibvs-sim: interrupted", file=sys.stderr)
            return 130
        return status
    except ArgumentError as error:
        print(f"ibvs-sim: error: {error}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError) as error:
        print(f"ibvs-sim: error: {one_line_error(error)}", file=sys.stderr)
        return 2
    except OSError as error:  # a file or stdout that cannot be written
        print(f"ibvs-sim: error: {error.filename or 'stdout'}: {error.strerror or error}",
              file=sys.stderr)
        sys.stdout = open(os.devnull, "w")  # what could not be written is dropped at exit
        return 2
    except (KeyboardInterrupt, ImportError) as error:
        # Outside a run (a run ends `interrupted` and writes its files); a Ctrl-C while a
        # compiled module (pydrake) initializes reaches here as an ImportError it caused.
        if not (interrupted(error) or ctrl_c.pressed):
            raise
        print("ibvs-sim: interrupted", file=sys.stderr)
        return 130
    finally:
        ctrl_c.restore()


class CtrlC:
    """Each Ctrl-C from its making on (in the main thread), counted in ``pressed`` and raised
    as KeyboardInterrupt at once, or, while `held`, as the hold ends: a Ctrl-C inside the
    import of a compiled module leaves it half made, with tracebacks of its own printed."""

    def __init__(self):
        self.pressed, self.holding, self.previous = 0, False, None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._on_sigint)

    def _on_sigint(self, signum, frame) -> None:
        self.pressed += 1
        if not self.holding:
            signal.default_int_handler(signum, frame)

    @contextmanager
    def held(self):
        """Ctrl-C held for the block, raised at its end if pressed meanwhile."""
        self.holding = True
        try:
            yield
        finally:
            self.holding = False
        if self.pressed:
            raise KeyboardInterrupt

    def restore(self) -> None:
        """The SIGINT handler as it was before."""
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def interrupts_kept(hook):
    """``sys.unraisablehook`` that re-raises a Ctrl-C which Python had to drop because it landed
    in a C callback (llvmlite's, while numba loads its cache: "Exception ignored"), so that it
    interrupts the command once back in Python; other unraisables go to ``hook``."""
    if getattr(hook, "keeps_interrupts", False):
        return hook

    def keep(unraisable):
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type,
                                                           KeyboardInterrupt):
            # Later, from another thread: raised in the hook, Python would drop it again.
            _thread.start_new_thread(interrupt_soon, ())
        else:
            hook(unraisable)

    keep.keeps_interrupts = True
    return keep


def interrupt_soon() -> None:
    """A Ctrl-C for the main thread, once its unraisable hook has returned."""
    time.sleep(REINTERRUPT_DELAY_S)
    _thread.interrupt_main(signal.SIGINT)


def interrupted(error: BaseException | None) -> bool:
    """Whether ``error`` is a KeyboardInterrupt or was caused by one (through any chain)."""
    while error is not None:
        if isinstance(error, KeyboardInterrupt):
            return True
        error = error.__cause__ or error.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())
