"""The firmware model's exact output is frozen: a 10 s paper-preset run of two objects (3 sensors, and
6 with two on GPIO) with host commands gives the recorded (arrival ps, bytes) stream and frame trace.

The golden file was written by the model before it was optimised; any change to a byte or a time fails
here. Regenerate (only for an intended behaviour change) with
``python tests/firmware_model/test_golden_stream.py --write``.
"""
from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from importlib import resources
from pathlib import Path

import protocol
from dualsweep.rig import load_rig
from emulator import World, WorldConfig
from firmware_model import Board

GOLDEN = Path(__file__).parent / "golden" / "paper_2objects_10s.json"
SIX = Path(__file__).parent / "golden" / "hex6.toml"
DURATION_PS = 10 * 10**12
STEP_PS = 20 * 10**9  # dualsweep run's step
# host -> board commands: (time ps, object, message); exercises RX, answers, per-revolution mode, reset
COMMANDS = [(0, 0, protocol.GetInfo(seq=1)), (0, 1, protocol.GetInfo(seq=1)),
            (3 * 10**12 + 12_345, 0, protocol.Ping(0xDEADBEEF, seq=2)),
            (4 * 10**12, 1, protocol.SetStream(protocol.StreamMode.PER_REVOLUTION, 250, seq=2)),
            (7 * 10**12 + 1, 0, protocol.ResetCounters(seq=3)),
            (7 * 10**12 + 1, 1, protocol.SetStream(protocol.StreamMode.PER_SWEEP, 100, seq=3))]


def record() -> dict:
    """Run the rig and summarise each board's full output: SHA-256 of packets and of the trace, and the start."""
    rig = load_rig(preset="paper")
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    second = dict(table["objects"][0], constellation=str(SIX))
    second["trajectory"] = dict(second["trajectory"], center_m=[0.3, 1.5, 0.1])
    table["objects"] = [table["objects"][0], second]
    world_config = WorldConfig.from_table(table)
    world = World(world_config, rig.seed)
    boards = [Board(rig.board, sensor_count=o.constellation.size, device_id=i, seed=rig.seed,
                    nominal_rotor_hz=world_config.rotor_rate_hz, trace=True) for i, o in enumerate(world.objects)]
    packets = [[] for _ in boards]
    traces = [[] for _ in boards]
    pending = sorted(COMMANDS, key=lambda c: c[0])
    for until in range(STEP_PS, DURATION_PS + 1, STEP_PS):
        while pending and pending[0][0] < until:
            t, i, message = pending.pop(0)
            boards[i].write(t, protocol.encode(message))
        edges = world.advance(until)
        for i, b in enumerate(boards):
            packets[i] += b.advance(until, [e for e in edges if e.object_id == i])
            traces[i] += [tuple(f.__dict__.values()) for f in b.take_frame_trace()]
    out = []
    for i, b in enumerate(boards):
        stream = hashlib.sha256()
        for arrival, data in packets[i]:
            stream.update(b"%d:%s;" % (arrival, data.hex().encode()))
        trace = hashlib.sha256(repr(traces[i]).encode())
        out.append({"packets": len(packets[i]), "bytes": sum(len(d) for _, d in packets[i]),
                    "stream_sha256": stream.hexdigest(), "frames": len(traces[i]),
                    "trace_sha256": trace.hexdigest(), "handler_cycles": b.handler_cycles,
                    "first_packets": [[t, d.hex()] for t, d in packets[i][:3]],
                    "first_frames": [list(f) for f in traces[i][:3]]})
    return {"objects": out}


def test_stream_and_trace_match_the_recording():
    got = record()
    want = json.loads(GOLDEN.read_text())
    for g, w in zip(got["objects"], want["objects"]):
        assert g["first_packets"] == w["first_packets"]
        assert g["first_frames"] == w["first_frames"]
        assert g == w
    assert len(got["objects"]) == len(want["objects"]) == 2
    # the run means something: data reached the host and the GPIO board streamed frames
    assert all(o["bytes"] > 10_000 and o["frames"] > 200 for o in got["objects"])


if __name__ == "__main__" and "--write" in sys.argv:
    GOLDEN.write_text(json.dumps(record(), indent=1) + "\n")
    print(f"wrote {GOLDEN}")
