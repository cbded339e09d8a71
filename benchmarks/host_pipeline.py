"""Host pipeline benchmark: sweeps per second through HostPipeline.feed, beside the decoder alone.

    python benchmarks/host_pipeline.py [--runs 5] [--revolutions 500]

A 4-sensor board streams a static pose (quad constellation at 1.7 m); the bytes are fed in 64-byte
pieces, as a USB-serial bridge delivers them. Each stage is timed on the same bytes: decoding only,
the whole pipeline with the tracking filter, the same per pulse (SweepStart and Crossing frames, one
filter update per crossing), and with filter = false (one solve per revolution), plus writing the
recording and JSON lines; and the filter on the paper's 3-sensor plate at the same pose (still: two
P3P hypotheses live, pruned each sweep, the case of `dualsweep run`'s paper preset). Each pipeline
stage runs twice per round, interleaved: with the compiled tracker (host/native) and with
DUALSWEEP_PURE_PYTHON=1, the numpy reference; the last column is the speed-up. Figures are medians of --runs rounds; "× decode" is against the decoder alone. Live rates
needed: 30 sweeps/s per object at 15 Hz.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import protocol  # noqa: E402
from host import native  # noqa: E402
from host.config import HostConfig  # noqa: E402
from host.outputs import PoseWriter  # noqa: E402
from host.pipeline import HostPipeline  # noqa: E402
from host.recording import Recorder, RecordingReader  # noqa: E402

PERIOD = 4_800_000
PIECE = 64


def _stream(revolutions: int, constellation: str = "quad") -> bytes:
    plate = protocol.Constellation.load(constellation)
    c, s = math.cos(1.2), math.sin(1.2)
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    points = plate.positions @ rotation.T + np.array([0.3, 1.7, -0.2])
    frames = [protocol.encode(protocol.DeviceInfo((1, 0, 0), 72_000_000, 0, 15000, 115200,
                                                  tuple(range(plate.size))))]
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


def _per_pulse_stream(revolutions: int) -> bytes:
    """The same pose per pulse: each window's SweepStart, then its crossings in time order."""
    quad = protocol.Constellation.load("quad")
    c, s = math.cos(1.2), math.sin(1.2)
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    points = quad.positions @ rotation.T + np.array([0.3, 1.7, -0.2])
    frames = [protocol.encode(protocol.DeviceInfo((1, 2, 0), 72_000_000, 0, 15000, 115200, (0, 1, 2, 3)))]
    seq = 1
    for rev in range(1, revolutions + 1):
        for axis in (0, 1):
            x, y, z = points.T
            angles = np.arctan2(y, x) if axis == 0 else np.arctan2(y, z)
            index = 2 * rev + axis
            messages = [protocol.SweepStart(axis, 0, index, rev * PERIOD + axis * PERIOD // 2, PERIOD)]
            centres = sorted((round(a / (2 * math.pi) * PERIOD), i) for i, a in enumerate(angles))
            messages += [protocol.Crossing(i, axis, 0, int(protocol.PulseFlags.SEEN), index & 0xFFFF, centre - 200, 400)
                         for centre, i in centres]
            for m in messages:
                fields = {f: getattr(m, f) for f in m.__dataclass_fields__}
                frames.append(protocol.encode(type(m)(**{**fields, "seq": seq & 0xFFFF})))
                seq += 1
    return b"".join(frames)


def _pieces(data: bytes) -> list[bytes]:
    return [data[i:i + PIECE] for i in range(0, len(data), PIECE)]


def _timed_once(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _pure_python(fn, pure: bool):
    """fn with the tracker's numpy reference (DUALSWEEP_PURE_PYTHON=1, read when a tracker is made)
    or its compiled code."""
    def run():
        previous = os.environ.pop(native.PURE_PYTHON_VARIABLE, None)
        if pure:
            os.environ[native.PURE_PYTHON_VARIABLE] = "1"
        try:
            fn()
        finally:
            os.environ.pop(native.PURE_PYTHON_VARIABLE, None)
            if previous is not None:
                os.environ[native.PURE_PYTHON_VARIABLE] = previous
    return run


def rows(runs: int = 5, revolutions: int = 500) -> list[dict]:
    """One row per stage: sweeps/s (median of ``runs``), the ratio to decoding alone and, for the
    pipeline stages, sweeps/s of the pure-Python tracker timed in the same rounds."""
    pieces = _pieces(_stream(revolutions))
    pulse_pieces = _pieces(_per_pulse_stream(revolutions))
    triangle_pieces = _pieces(_stream(revolutions, "paper-triangle"))
    sweeps = 2 * revolutions
    quad = protocol.Constellation.load("quad")
    triangle = protocol.Constellation.load("paper-triangle")

    def decode():
        decoder = protocol.Decoder()
        for p in pieces:
            decoder.feed(p)

    def pipeline(config, data=pieces, constellation=quad):
        def run():
            pl = HostPipeline(constellation, config)
            for i, p in enumerate(data):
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

    stages = [("pipeline, filter", pipeline(HostConfig())),
              ("pipeline, filter, 3 sensors", pipeline(HostConfig(), triangle_pieces, triangle)),
              ("pipeline, filter, per pulse", pipeline(HostConfig(stream="per_pulse"), pulse_pieces)),
              ("pipeline, filter = false", pipeline(HostConfig(filter=False))),
              ("pipeline + record + JSONL", record_and_write)]
    compiled = native.library() is not None
    times: dict[str, list[float]] = {name: [] for name, _ in stages}
    pure_times: dict[str, list[float]] = {name: [] for name, _ in stages}
    base_times = []
    for _ in range(runs):       # interleaved: decode, then each stage compiled and pure, per round
        base_times.append(_timed_once(decode))
        for name, fn in stages:
            times[name].append(_timed_once(_pure_python(fn, pure=not compiled)))
            pure_times[name].append(_timed_once(_pure_python(fn, pure=True)))
    base = statistics.median(base_times)
    out = [{"stage": "decode only (baseline)", "sweeps_per_s": sweeps / base, "us_per_sweep": base / sweeps * 1e6,
            "ratio_to_decode": 1.0, "pure_sweeps_per_s": math.nan}]
    for name, _ in stages:
        t, tp = statistics.median(times[name]), statistics.median(pure_times[name])
        out.append({"stage": name, "sweeps_per_s": sweeps / t, "us_per_sweep": t / sweeps * 1e6,
                    "ratio_to_decode": t / base, "pure_sweeps_per_s": sweeps / tp})
    record_and_write()
    t = statistics.median(_timed_once(read_back) for _ in range(runs))
    out.append({"stage": "read recording", "sweeps_per_s": sweeps / t, "us_per_sweep": t / sweeps * 1e6,
                "ratio_to_decode": t / base, "pure_sweeps_per_s": math.nan})
    return out


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--revolutions", type=int, default=500)
    args = parser.parse_args()
    table = rows(args.runs, args.revolutions)
    tracker = "compiled tracker (host/native)" if native.library() is not None else "pure Python: host/native not built"
    print(f"host pipeline, {2 * args.revolutions} sweeps of 4 sensors, median of {args.runs} runs; {tracker}")
    print(f"{'stage':30} {'sweeps/s':>12} {'µs/sweep':>10} {'× decode':>9} {'pure Python':>12} {'speed-up':>9}")
    for r in table:
        pure = r["pure_sweeps_per_s"]
        extra = "" if math.isnan(pure) else f" {pure:12,.0f} {r['sweeps_per_s'] / pure:8.1f}×"
        print(f"{r['stage']:30} {r['sweeps_per_s']:12,.0f} {r['us_per_sweep']:10.1f} {r['ratio_to_decode']:9.1f}{extra}")


if __name__ == "__main__":
    main()
