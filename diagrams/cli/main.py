"""The `ibvs-sim` command line.

Each command module in COMMAND_MODULES has ``add_commands(subparsers)``, which adds its
subcommands and sets ``run=callable(args) -> int`` on each. Bad input (a ValueError, a malformed
YAML file) prints one line and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from diagrams.outputs.console import configure_logging

COMMAND_MODULES = (
    "diagrams.cli.eye_in_hand_commands",
    "diagrams.cli.free_camera_commands",
    "diagrams.cli.tracking_commands",
    "diagrams.cli.example_7_5_commands",
    "diagrams.cli.plot_commands",
    "diagrams.cli.sweep_commands",
    "diagrams.cli.compare_laws_commands",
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


def build_parser() -> Parser:
    parser = Parser(prog="ibvs-sim", description="Image-based visual servoing on Drake.")
    subparsers = parser.add_subparsers(dest="command", metavar="SCENARIO", parser_class=Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    for command in subparsers.choices.values():
        add_verbosity_options(command)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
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
    except KeyboardInterrupt:  # outside a run (a run ends `interrupted` and writes its files)
        print("ibvs-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
