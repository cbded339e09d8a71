"""The `dualsweep` command: dispatches to the subcommands in dualsweep/commands/."""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

from .commands.cli_errors import CommandError, fail

# Each module has register(subparsers), adding subcommands whose handler is set with set_defaults(func=...).
# A handler takes the parsed args and returns the exit code.
COMMAND_MODULES = (
    "dualsweep.commands.run",
    "dualsweep.commands.experiment",
    "dualsweep.commands.edges",
    "dualsweep.commands.emulate",
    "dualsweep.commands.track",
    "dualsweep.commands.conformance",
    "dualsweep.commands.sweep",
    "dualsweep.commands.calibrate",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="dualsweep",
        description="Emulate a rotary-laser tracking rig (base station, optics, LPC1313 board) "
                    "and track its objects, or a real board on a serial port.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt  # SIGTERM stops a command the way Ctrl-C does: its files closed, its summary shown


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    main_thread = threading.current_thread() is threading.main_thread()  # where handlers can be set
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        return fail(args.command, str(exc))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `dualsweep ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
