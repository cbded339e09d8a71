"""A rig: one TOML file whose sections belong to the stages that read them.

Top level: `seed`; `[board]` goes to firmware_model, `[host]` to host, every other table to the
emulator. Presets are per-package fragments (`<package>/presets/<name>.toml`) joined in that order.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from emulator.config import WorldConfig
from firmware_model.config import BoardConfig
from host.config import HostConfig
from protocol.config_reader import ConfigError, Reader

FRAGMENT_PACKAGES = ("emulator", "firmware_model", "host")
DEFAULT_SEED = 1


class RigError(ValueError):
    """A rig file or preset that cannot be used; the message names the key, value and what is allowed."""


@dataclass(frozen=True)
class Rig:
    """A validated rig: each stage's own config, and the seed they all derive their randomness from."""

    seed: int
    world: WorldConfig
    board: BoardConfig
    host: HostConfig | None  # None when the host keeps its defaults
    source: str  # where it came from, for messages


def preset_names() -> list[str]:
    """Names of the shipped presets (those the emulator has a fragment for)."""
    folder = resources.files("emulator") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_text(name: str, seed: int = DEFAULT_SEED) -> str:
    """The complete, commented TOML of preset ``name``."""
    if name not in preset_names():
        raise RigError(f"unknown preset {name!r}; allowed: {', '.join(preset_names())}")
    parts = [f"# dualsweep rig, preset {name!r}. Load it with --config FILE.\n"
             f"seed = {seed}  # every random draw of the run derives from this\n"]
    for package in FRAGMENT_PACKAGES:
        fragment = resources.files(package) / "presets" / f"{name}.toml"
        if fragment.is_file():
            parts.append(fragment.read_text())
    return "\n".join(parts)


def load_rig(*, path: str | Path | None = None, preset: str | None = None, seed: int | None = None) -> Rig:
    """Read and validate a rig from a TOML file or a preset; ``seed`` overrides the file's."""
    if (path is None) == (preset is None):
        raise RigError("give exactly one of a config file or a preset")
    if path is not None:
        source = str(path)
        try:
            text = Path(path).read_bytes().decode("utf-8")
        except OSError as exc:
            raise RigError(f"{source}: cannot read config: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise RigError(f"{source}: not UTF-8 text (byte {exc.start} is 0x{exc.object[exc.start]:02x}); "
                           f"a rig is a TOML file in UTF-8 (see `dualsweep config`)") from None
    else:
        source, text = f"preset {preset!r}", preset_text(preset)
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{source}: not valid TOML: {exc}") from None
    return rig_from_table(table, source, seed)


def rig_from_table(table: dict, source: str = "rig", seed: int | None = None) -> Rig:
    """Validate a parsed rig table, handing each section to its owner; raises RigError naming the key."""
    try:
        r = Reader(table, "")
        file_seed = r.integer("seed", DEFAULT_SEED, 0, 2**63 - 1)
        world = WorldConfig.read(r)
        board = BoardConfig.read(r.sub("board"))
        host = None
        if r.has("host"):
            host_reader = r.sub("host")
            host = HostConfig.read(host_reader)
            host_reader.done()  # an unknown [host] key is refused, as every other table's
        r.done()  # one list of what is allowed at the top level: the world's tables, seed, board, host
    except ConfigError as exc:
        raise RigError(f"{source}: {exc}") from None
    if not world.objects:
        raise RigError(f"{source}: no [[objects]]: nothing to track; add at least one (see `dualsweep config`)")
    return Rig(file_seed if seed is None else seed, world, board, host, source)


def with_board(rig: Rig, **changes) -> Rig:
    """The rig with some ``[board]`` keys changed (a command-line override), checked as a rig file's are."""
    board = dataclasses.replace(rig.board, **changes)
    try:
        board = BoardConfig.from_table(dataclasses.asdict(board))
    except ConfigError as exc:
        raise RigError(f"{rig.source}: {exc}") from None
    return dataclasses.replace(rig, board=board)


def with_object_count(rig: Rig, count: int, spacing_m: float = 0.25) -> Rig:
    """The rig with ``count`` objects: copies of its own, each shifted on a grid in the x–z plane."""
    if not rig.world.objects:
        raise RigError(f"{rig.source}: has no [[objects]] to copy")
    side = math.ceil(math.sqrt(count))
    objects = []
    for i in range(count):
        template = rig.world.objects[i % len(rig.world.objects)]
        copy = i // len(rig.world.objects)
        # Copy 0 keeps its place; the others fill a grid centred on it, spacing_m apart.
        col, row = copy % side, copy // side
        offset = ((col - (side - 1) / 2) * spacing_m, 0.0, (row - (side - 1) / 2) * spacing_m) if copy else (0.0,) * 3
        trajectory = _shifted(template.trajectory, offset)
        objects.append(dataclasses.replace(template, trajectory=trajectory))
    return dataclasses.replace(rig, world=dataclasses.replace(rig.world, objects=tuple(objects)))


def _shifted(trajectory, offset):
    def add(p):
        return tuple(a + b for a, b in zip(p, offset))

    fields = {f.name for f in dataclasses.fields(trajectory)}
    if "position_m" in fields:
        return dataclasses.replace(trajectory, position_m=add(trajectory.position_m))
    if "center_m" in fields:
        return dataclasses.replace(trajectory, center_m=add(trajectory.center_m))
    if "positions_m" in fields:
        return dataclasses.replace(trajectory, positions_m=tuple(add(p) for p in trajectory.positions_m))
    raise RigError(f"cannot copy an object whose trajectory is a {type(trajectory).__name__}")
