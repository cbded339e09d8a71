"""Clear command-line errors: the one way every `dualsweep` command reports bad input, and the argument
types they share, so that a bad value is refused before anything runs with a message naming it and what
is allowed, never a traceback.

Errors are printed as argparse prints its own, ``dualsweep COMMAND: error: MESSAGE``, and exit with 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
from pathlib import Path

from host.config import HostConfig, load_stations

from ..sweep.executors import ExecutorSpec

EXIT_USAGE = 2
SEED_LIMIT = 2**63  # seeds are [0, 2^63), as in a rig file (numpy's SeedSequence takes any, a TOML int not)


class CommandError(Exception):
    """Bad input or an unusable file or port, said in words; `dualsweep` prints it and exits 2."""


def fail(command: str, message: str, code: int = EXIT_USAGE) -> int:
    """Print ``dualsweep COMMAND: error: MESSAGE`` on stderr; returns ``code`` (2, bad input, by default)."""
    print(f"dualsweep {command}: error: {message}", file=sys.stderr, flush=True)
    return code


def integer(low: int, high: int | None = None, what: str = ""):
    """An argparse type: an integer in [low, high] (high None: no upper bound); ``what`` names the range."""
    allowed = what or (f"an integer from {low} to {high}" if high is not None else f"an integer >= {low}")

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed: {allowed}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{value}: allowed: {allowed}")
        return value
    return parse


def number(low: float = 0.0, high: float = math.inf, *, inclusive: bool = False, unit: str = ""):
    """An argparse type: a finite float above ``low`` (or at it, when inclusive) and at most ``high``."""
    bound = f">= {low:g}" if inclusive else f"> {low:g}"
    allowed = f"a finite number {bound}" + (f" and <= {high:g}" if math.isfinite(high) else "") + unit

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; allowed: {allowed}") from None
        if not (math.isfinite(value) and (value >= low if inclusive else value > low) and value <= high):
            raise argparse.ArgumentTypeError(f"{text}: allowed: {allowed}")
        return value
    return parse


seed = integer(0, SEED_LIMIT - 1, "an integer from 0 to 2^63 - 1")
seconds = number(unit=" of seconds")
tcp_port = integer(0, 65535, "a TCP port from 0 to 65535 (0: any free one)")
positive_int = integer(1)


def executor_spec(text: str) -> ExecutorSpec:
    """An argparse type: process, dask or dask:ADDRESS."""
    try:
        return ExecutorSpec.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_executor_options(parser) -> None:
    """--executor and --workers, for the commands that run many independent runs (sweep, experiments)."""
    parser.add_argument("--executor", type=executor_spec, default=ExecutorSpec("process"),
                        metavar="process|dask[:ADDRESS]",
                        help="where the runs execute: local processes (default); dask: a local Dask cluster of "
                             "--workers processes; dask:tcp://HOST:8786 (or DASK_SCHEDULER_ADDRESS set): a "
                             "running Dask scheduler's workers (pip install 'dualsweep[dask]')")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1, metavar="N",
                        help="processes to run on (default: the number of CPUs, %(default)s here)")


def add_output_option(parser) -> None:
    """--output URL, repeatable, for the commands that make poses (track, replay, run)."""
    parser.add_argument("--output", action="append", default=[], metavar="URL",
                        help="send or write the poses here too; repeatable: osc://HOST:PORT, lsl://NAME, "
                             "mavlink://udpout:HOST:PORT, mcap:FILE, jsonl:FILE, csv:FILE (docs/host-io.md)")


def add_stations_option(parser) -> None:
    """--stations FILE, for the commands that track (track, replay, run): the base stations' poses."""
    parser.add_argument("--stations", metavar="FILE", default=None,
                        help="a TOML with one [[host.stations]] per base station (id, position_m, orientation; as "
                             "`dualsweep calibrate` writes): replaces the config's [[host.stations]]")


def stations_file(path: str | Path):
    """The [[host.stations]] of a --stations file; CommandError naming the file, the key and what is allowed."""
    try:
        return load_stations(path)
    except ValueError as exc:
        raise CommandError(f"--stations {exc}") from None


def with_stations(config, stations):
    """``config`` (a HostConfig, or None for the defaults) with its stations replaced; CommandError
    when that contradicts the rest of it (station 0's calibration given twice)."""
    config = config or HostConfig()
    if config.calibration is not None and any(s.id == 0 and s.calibration is not None for s in stations):
        raise CommandError("--stations: station 0's calibration is set both there and in [host.calibration]; "
                           "allowed: one of them")
    return dataclasses.replace(config, stations=tuple(stations))


def add_firmware_option(parser) -> None:
    """--firmware, for the commands that run emulated boards (run, emulate): the rig's [board] firmware otherwise."""
    parser.add_argument("--firmware", metavar="model|arm|ELF", default=None,
                        help="the boards' firmware: model (the Python firmware), arm (firmware/'s LPC1313 image "
                             "executed instruction by instruction; needs gcc-arm-none-eabi and pip install "
                             "'dualsweep[arm]') or the path of an ELF image (default: the rig's [board] firmware)")


def writable_file(path: str | Path, option: str) -> None:
    """Raise CommandError unless ``path`` can be opened for writing (it is created, empty, if missing); for
    checking an output before a long run rather than failing after it."""
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise CommandError(f"{option} {path}: cannot write: {exc.strerror}") from None


def writable_dir(path: str | Path, option: str) -> None:
    """Raise CommandError unless ``path`` is, or can be made, a directory that takes new files."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise CommandError(f"{option} {path}: cannot write files there: {exc.strerror}") from None
