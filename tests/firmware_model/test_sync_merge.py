"""One sync flash seen by capture and GPIO sensors is one sync, however long the capture handlers take.

A GPIO sensor's timestamp is taken in software, after the capture handlers of the same flash (same
priority, lower IRQ number first). On the ARM image those take ~180 cycles each (docs/firmware.md), so
with four capture sensors the GPIO copy of a sync comes ~11 µs late; a merge window of 10 µs split it
into a second, rejected sync and lost the sweeps. Distinct syncs are half a revolution apart, so the
window can be far wider than any handler chain.
"""
import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

from dualsweep.rig import load_rig
from emulator import World, WorldConfig
from firmware_model import Board
from firmware_model import firmware as firmware_module
from protocol import Decoder, Status, Sweep

SIX = Path(__file__).parent / "golden" / "hex6.toml"  # 6 sensors: 4 timer captures + 2 GPIO pins
STEP_PS = 20 * 10**9
DURATION_PS = 3 * 10**12


def _messages(capture_handler_cycles: int) -> list:
    rig = load_rig(preset="paper")
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    table["objects"] = [dict(table["objects"][0], constellation=str(SIX))]
    world_config = WorldConfig.from_table(table)
    world = World(world_config, rig.seed)
    config = dataclasses.replace(rig.board, capture_handler_cycles=capture_handler_cycles, status_interval_ms=500)
    # the Python firmware: test_a_10_us_window_did_split_it changes its MERGE_US
    board = Board(config, sensor_count=6, device_id=0, seed=rig.seed, nominal_rotor_hz=world_config.rotor_rate_hz,
                  native=False)
    decoder, out = Decoder(), []
    for until in range(STEP_PS, DURATION_PS + 1, STEP_PS):
        for _, data in board.advance(until, world.advance(until)):
            out += decoder.feed(data)
    return out


def _counts(messages) -> tuple[int, int]:
    status = [m for m in messages if isinstance(m, Status)][-1]
    return sum(isinstance(m, Sweep) for m in messages), status.syncs_rejected


def test_slow_capture_handlers_do_not_split_a_sync():
    sweeps, rejected = _counts(_messages(capture_handler_cycles=250))  # 4 x 250 cycles: 14 us
    reference, _ = _counts(_messages(capture_handler_cycles=60))
    assert rejected == 0
    assert sweeps == reference > 80  # 3 s at 15 Hz: ~90 windows once locked


def test_a_10_us_window_did_split_it(monkeypatch):
    monkeypatch.setattr(firmware_module, "MERGE_US", 10)
    sweeps, rejected = _counts(_messages(capture_handler_cycles=250))
    assert rejected > 0 and sweeps < 80
