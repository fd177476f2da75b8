"""The ``deburr-lab`` command line (argparse only): one module per command.

Each command module has ``add_parser(subparsers)`` and ``run(args) -> exit code``; :data:`COMMANDS`
lists them. :func:`main` turns every error into one line on stderr: exit 2 for bad input or
usage (``deburr-lab: error: FILE: what is wrong``), 1 for an internal error, never a traceback.
"""
from __future__ import annotations

import os
import sys

from deburr_lab import __version__
from deburr_lab.cli import batch, export, inspect, profile, report, scan
from deburr_lab.cli.options import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    PROG,
    Parser,
    UsageError,
    check_outputs,
    output_kinds,
)
from deburr_lab.errors import DeburrLabError

__all__ = ['main', 'build_parser', 'COMMANDS']


#: Subcommands: name -> module with ``add_parser(subparsers)`` and ``run(args) -> exit code``.
COMMANDS = {"profile": profile, "scan": scan, "report": report, "export": export,
            "batch": batch, "inspect": inspect}


def build_parser():
    parser = Parser(prog=PROG, description="Burr detection and cutter paths from laser line "
                                            "profiles (RANSAC boundary fits, Applied Sciences 2022, 12, 4852).")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name, command in COMMANDS.items():
        _OUTPUT_KINDS[name] = output_kinds(command.add_parser(sub))
    return parser

# name -> output_kinds() of its parser, filled by build_parser
_OUTPUT_KINDS = {}

def _input_of(args):
    return getattr(args, "input", None)

def _os_error(err, where):
    """One line for an OSError: the file it is about (the output, if that is where it happened)
    and the reason in words, never a raw errno."""
    name = err.filename or where
    reason = err.strerror or str(err)
    if isinstance(err, FileNotFoundError):
        reason = "no such file or folder" if err.filename else str(err)
    elif isinstance(err, IsADirectoryError):
        reason = "is a folder, not a file"
    elif isinstance(err, PermissionError):
        reason = "permission denied"
    return f"{name}: {reason}" if name else reason

def _one_line(text):
    return " ".join(str(text).split())

def _fail(message):
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT

def main(argv=None):
    """Entry point; returns the exit code (0 ok, 2 bad input or usage, 1 internal error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as err:
        return _fail(err)
    where = _input_of(args)
    try:
        check_outputs(args, _OUTPUT_KINDS.get(args.command, {}))
        return COMMANDS[args.command].run(args)
    except DeburrLabError as err:
        path = getattr(err, "path", None) or where
        message = getattr(err, "message", None) or str(err)
        return _fail(f"{path}: {message}" if path else message)
    except OSError as err:
        return _fail(_os_error(err, where))
    except (ValueError, UnicodeError) as err:
        return _fail(f"{where}: {err}")
    except Exception as err:       # a bug, not bad input: still one line, but say so
        if os.environ.get("DEBURR_LAB_DEBUG"):
            raise
        print(f"{PROG}: internal error: {where}: {type(err).__name__}: {_one_line(err)} "
              f"(set DEBURR_LAB_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL

if __name__ == "__main__":
    sys.exit(main())
