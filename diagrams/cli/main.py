"""The `ibvs-sim` command line.

Each command module in COMMAND_MODULES has ``add_commands(subparsers)``, which adds its
subcommands and sets ``run=callable(args) -> int`` on each. Bad input (a ValueError, a malformed
YAML file) prints one line and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

COMMAND_MODULES = (
    "diagrams.cli.eye_in_hand_commands",
    "diagrams.cli.free_camera_commands",
    "diagrams.cli.tracking_commands",
    "diagrams.cli.example_7_5_commands",
    "diagrams.cli.plot_commands",
    "diagrams.cli.sweep_commands",
    "diagrams.cli.compare_laws_commands",
    "diagrams.cli.calibration_commands",
)
DEFAULT_COMMAND = "eye-in-hand"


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
}
# The built-in scenario a command's overrides apply to, where it is not the command's name.
COMMAND_SCENARIOS = {"table-7-1": "example-7.1"}
OVERRIDE = re.compile(r"override ([A-Za-z_][\w.]*)")


def build_parser() -> Parser:
    import importlib.metadata  # here, not at the top: see `main`
    parser = Parser(prog="ibvs-sim", description="Image-based visual servoing on Drake.")
    parser.add_argument("--version", action="version",
                        version=f"ibvs-sim {importlib.metadata.version('ibvs-drake')}")
    subparsers = parser.add_subparsers(dest="command", metavar="SCENARIO", parser_class=Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    for name, command in subparsers.choices.items():
        add_verbosity_options(command)
        show_defaults(command, COMMAND_SCENARIOS.get(name, name))
        example = COMMAND_EXAMPLES.get(name, f"ibvs-sim {name}")
        command.epilog = f"example: {example}"
    return parser


def show_defaults(command, scenario_name: str) -> None:
    """Each option's help says its default: an option that overrides a field of the command's
    built-in scenario, that field's value there; any other, argparse's default."""
    from diagrams.scenarios.registry import builtin_scenarios, load_scenario
    scenario = (load_scenario(scenario_name, validate=False)
                if scenario_name in builtin_scenarios() else None)
    for action in command._actions:
        if not action.help or action.help == argparse.SUPPRESS or "default" in action.help:
            continue
        field = OVERRIDE.search(action.help)
        if field and scenario is not None:
            value = scenario
            for part in field.group(1).split("."):
                value = getattr(value, part, None)
            if value is not None and not hasattr(value, "GetDeterministicValue"):
                action.help += f" (default: {value})"
        elif action.default not in (None, False, argparse.SUPPRESS) and action.option_strings:
            action.help += f" (default: {action.default})"


def main(argv: list[str] | None = None) -> int:
    # This module imports little at its top, so that a Ctrl-C an instant after the command
    # starts lands here, in the try, and not in an import before it (a traceback).
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        from diagrams.outputs.console import configure_logging
        parser = build_parser()
        if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version"):
            argv.insert(0, DEFAULT_COMMAND)
        args = parser.parse_args(argv)
        configure_logging(args.verbose, args.quiet)
        status = int(args.run(args))
        sys.stdout.flush()  # a stdout that cannot be written fails here, not at exit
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
        if not interrupted(error):
            raise
        print("ibvs-sim: interrupted", file=sys.stderr)
        return 130


def interrupted(error: BaseException | None) -> bool:
    """Whether ``error`` is a KeyboardInterrupt or was caused by one (through any chain)."""
    while error is not None:
        if isinstance(error, KeyboardInterrupt):
            return True
        error = error.__cause__ or error.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())
