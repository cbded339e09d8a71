"""Host pipeline benchmark: sweeps per second through HostPipeline.feed, beside the decoder alone.

    python benchmarks/host_pipeline.py [--runs 5] [--revolutions 500]

A 4-sensor board streams a static pose (quad constellation at 1.7 m); the bytes are fed in 64-byte
pieces, as a USB-serial bridge delivers them. Each stage is timed on the same bytes: decoding only,
the whole pipeline with the tracking filter, and with filter = false (one solve per revolution),
plus writing the recording and JSON lines. Figures are medians of --runs runs; the ratio column is
against the decoder alone. Live rates needed: 30 sweeps/s per object at 15 Hz.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import protocol  # noqa: E402
from host.config import HostConfig  # noqa: E402
from host.outputs import PoseWriter  # noqa: E402
from host.pipeline import HostPipeline  # noqa: E402
from host.recording import Recorder, RecordingReader  # noqa: E402

PERIOD = 4_800_000
PIECE = 64


def _stream(revolutions: int) -> bytes:
    quad = protocol.Constellation.load("quad")
    c, s = math.cos(1.2), math.sin(1.2)
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    points = quad.positions @ rotation.T + np.array([0.3, 1.7, -0.2])
    frames = [protocol.encode(protocol.DeviceInfo((1, 0, 0), 72_000_000, 0, 15000, 115200, (0, 1, 2, 3)))]
    seq = 1
    for rev in range(1, revolutions + 1):
        for axis in (0, 1):
            x, y, z = points.T
            angles = np.arctan2(y, x) if axis == 0 else np.arctan2(y, z)
            pulses = tuple(protocol.SensorPulse(round(a / (2 * math.pi) * PERIOD) - 200,
                                                round(a / (2 * math.pi) * PERIOD) + 200, protocol.PulseFlags.SEEN)
                           for a in angles)
            sweep = protocol.Sweep(axis, 2 * rev + axis, rev * PERIOD + axis * PERIOD // 2, PERIOD, pulses, seq=seq)
            frames.append(protocol.encode(sweep))
            seq += 1
    return b"".join(frames)


def _pieces(data: bytes) -> list[bytes]:
    return [data[i:i + PIECE] for i in range(0, len(data), PIECE)]


def _time(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def rows(runs: int = 5, revolutions: int = 500) -> list[dict]:
    """One row per stage: sweeps/s (median of ``runs``) and the ratio to decoding alone."""
    pieces = _pieces(_stream(revolutions))
    sweeps = 2 * revolutions
    quad = protocol.Constellation.load("quad")

    def decode():
        decoder = protocol.Decoder()
        for p in pieces:
            decoder.feed(p)

    def pipeline(config):
        def run():
            pl = HostPipeline(quad, config)
            for i, p in enumerate(pieces):
                pl.feed(p, i * 1e-4)
        return run

    tmp = Path(tempfile.mkdtemp())

    def record_and_write():
        pl = HostPipeline(quad)
        with Recorder(tmp / "raw.bin") as rec, PoseWriter(tmp / "poses.jsonl") as out:
            for i, p in enumerate(pieces):
                rec.rx(p, i)
                out.write(pl.feed(p, i * 1e-4))

    def read_back():
        with RecordingReader(tmp / "raw.bin") as reader:
            for _ in reader:
                pass

    stages = [("decode only (baseline)", decode), ("pipeline, filter", pipeline(HostConfig())),
              ("pipeline, filter = false", pipeline(HostConfig(filter=False))),
              ("pipeline + record + JSONL", record_and_write)]
    base = _time(decode, runs)
    out = []
    for name, fn in stages:
        t = base if fn is decode else _time(fn, runs)
        out.append({"stage": name, "sweeps_per_s": sweeps / t, "us_per_sweep": t / sweeps * 1e6,
                    "ratio_to_decode": t / base})
    record_and_write()
    t = _time(read_back, runs)
    out.append({"stage": "read recording", "sweeps_per_s": sweeps / t, "us_per_sweep": t / sweeps * 1e6,
                "ratio_to_decode": t / base})
    return out


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--revolutions", type=int, default=500)
    args = parser.parse_args()
    table = rows(args.runs, args.revolutions)
    print(f"host pipeline, {2 * args.revolutions} sweeps of 4 sensors, median of {args.runs} runs")
    print(f"{'stage':28} {'sweeps/s':>12} {'µs/sweep':>10} {'× decode':>9}")
    for r in table:
        print(f"{r['stage']:28} {r['sweeps_per_s']:12,.0f} {r['us_per_sweep']:10.1f} {r['ratio_to_decode']:9.1f}")


if __name__ == "__main__":
    main()
