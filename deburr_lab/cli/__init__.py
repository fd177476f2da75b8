"""The ``deburr-lab`` command line (argparse only): one module per command.

Each command module has ``add_parser(subparsers)`` and ``run(args) -> exit code``; :data:`COMMANDS`
lists them. :func:`main` turns every error into one line on stderr: exit 2 for bad input or
usage (``deburr-lab: error: FILE: what is wrong``), 1 for an internal error, never a traceback.
"""
from __future__ import annotations

import os
import sys

from deburr_lab import __version__
from deburr_lab.cli import export, profile, report, scan
from deburr_lab.cli.options import EXIT_BAD_INPUT, EXIT_INTERNAL, PROG, Parser, UsageError
from deburr_lab.errors import DeburrLabError
from deburr_lab.inspect import cli as inspect_cli

__all__ = ['main', 'build_parser', 'COMMANDS']


#: Subcommands: name -> module with ``add_parser(subparsers)`` and ``run(args) -> exit code``.
COMMANDS = {"profile": profile, "scan": scan, "report": report, "export": export,
            "inspect": inspect_cli}


def build_parser():
    parser = Parser(prog=PROG, description="Burr detection and cutter paths from laser line "
                                            "profiles (RANSAC boundary fits, Applied Sciences 2022, 12, 4852).")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for command in COMMANDS.values():
        command.add_parser(sub)
    return parser

def _input_of(args):
    return getattr(args, "input", None)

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
        return COMMANDS[args.command].run(args)
    except DeburrLabError as err:
        path = getattr(err, "path", None) or where
        message = getattr(err, "message", None) or str(err)
        return _fail(f"{path}: {message}" if path else message)
    except FileNotFoundError as err:
        name = err.filename or where
        return _fail(f"{name}: no such file" if err.filename else f"{where}: {err}")
    except IsADirectoryError as err:
        return _fail(f"{err.filename or where}: is a directory, not a file")
    except (OSError, ValueError, UnicodeError) as err:
        return _fail(f"{where}: {err}")
    except Exception as err:       # a bug, not bad input: still one line, but say so
        if os.environ.get("DEBURR_LAB_DEBUG"):
            raise
        print(f"{PROG}: internal error: {where}: {type(err).__name__}: {_one_line(err)} "
              f"(set DEBURR_LAB_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL

if __name__ == "__main__":
    sys.exit(main())
