"""Protocol v1 benchmark: encode/decode throughput of 4-sensor Sweep frames, and robustness to damage.

    python benchmarks/protocol.py [--runs 5] [--frames 1000000] [--baseline DIR]

Throughput is frames/s on one core, the median of --runs runs. Robustness encodes --frames Sweeps,
drops or flips 1 % of the bytes at random (seeded), decodes, and counts false accepts (a decoded
message that was not sent) and the share of undamaged frames recovered.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

if "protocol" not in sys.modules:  # --baseline imports an older protocol package first
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol import Decoder, DecodeError, PulseFlags, SensorPulse, Sweep, decode_frame, encode  # noqa: E402

THROUGHPUT_FRAMES = 100_000
READ_SIZE = 4096  # bytes per feed, as a serial read would hand them over
SEED = 20261213


def sweep_for(i: int) -> Sweep:
    """The i-th benchmark Sweep: 4 sensors, plausible ticks, every field a pure function of i."""
    h = (i * 2654435761) & 0xFFFFFFFF
    pulses = tuple(SensorPulse(600_000 + (h >> k) % 1_800_000, 600_400 + (h >> k) % 1_800_000 + k, PulseFlags.SEEN)
                   for k in range(4))
    return Sweep(i % 2, i, 10_000_000 + i * 2_400_000, 4_800_000 + h % 64 - 32, pulses, seq=i & 0xFFFF, device=7)


def _rate(run, frames: int) -> float:
    start = time.perf_counter()
    run()
    return frames / (time.perf_counter() - start)


def throughput_once(frames: int = THROUGHPUT_FRAMES) -> dict[str, float]:
    """One run of each throughput measurement: name -> frames/s."""
    messages = [sweep_for(i) for i in range(frames)]
    stream = b"".join(encode(m) for m in messages)
    reads = [stream[i:i + READ_SIZE] for i in range(0, len(stream), READ_SIZE)]
    chunks = stream.split(b"\x00")[:-1]

    def encode_all():
        for m in messages:
            encode(m)

    def decode_streaming():  # results consumed as they come, as the host does
        decoder = Decoder()
        for data in reads:
            decoder.feed(data)

    def decode_bulk():  # every message kept alive: the garbage collector's cost shows
        return Decoder().feed(stream)

    def decode_per_frame():  # the public one-frame API, without the feed loop's fast path
        for chunk in chunks:
            decode_frame(chunk)

    frame = len(stream) // frames
    return {f"encode ({frame}-byte frames)": _rate(encode_all, frames),
            "decode, 4 KiB reads": _rate(decode_streaming, frames),
            f"decode, one {len(stream) / 1e6:.0f} MB feed, all kept": _rate(decode_bulk, frames),
            "decode_frame per frame": _rate(decode_per_frame, frames)}


def baseline_once(path: str) -> dict[str, float]:
    """throughput_once() with the ``protocol`` package found in directory ``path``, in a subprocess."""
    code = (f"import sys; sys.path.insert(0, {path!r}); import protocol, json, runpy; "
            f"mod = runpy.run_path({__file__!r}); print(json.dumps(mod['throughput_once']()))")
    env = dict(os.environ, PYTHONPATH="")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return json.loads(result.stdout.splitlines()[-1])


def throughput(runs: int, baseline: str | None = None) -> list[dict]:
    """Median encode and decode rates of 4-sensor Sweep frames, beside the baseline's when given.

    Runs of ours and of the baseline alternate, so load from other work on the machine hits both alike.
    """
    ours, theirs = [], []
    for _ in range(runs):
        ours.append(throughput_once())
        if baseline:
            theirs.append(baseline_once(baseline))
    out = []
    for name in ours[0]:
        row = {"benchmark": name, "value": statistics.median(r[name] for r in ours), "unit": "frames/s",
               "goal": ">= 100000"}
        if theirs:
            row["baseline"] = statistics.median(r[name] for r in theirs)
            row["ratio"] = row["value"] / row["baseline"]
        out.append(row)
    return out


def robustness(frames: int, error_rate: float = 0.01, seed: int = SEED) -> list[dict]:
    """False accepts and recovered share when ``error_rate`` of the bytes are dropped or flipped."""
    rng = np.random.default_rng(seed)
    encoded = [encode(sweep_for(i)) for i in range(frames)]
    sizes = np.fromiter((len(f) for f in encoded), dtype=np.int64, count=frames)
    wire = np.frombuffer(b"".join(encoded), dtype=np.uint8)
    del encoded
    owner = np.repeat(np.arange(frames), sizes)
    hit = rng.random(wire.size) < error_rate
    drop = hit & (rng.random(wire.size) < 0.5)
    flip = hit & ~drop
    damaged = np.zeros(frames, dtype=bool)
    damaged[owner[hit]] = True
    wire = wire.copy()
    wire[flip] ^= rng.integers(1, 256, size=int(flip.sum()), dtype=np.uint8)
    data = wire[~drop].tobytes()
    del wire, owner, hit, drop, flip

    decoder = Decoder()
    false_accepts = errors = 0
    recovered = np.zeros(frames, dtype=bool)
    start = time.perf_counter()
    for offset in range(0, len(data), 1 << 16):
        for item in decoder.feed(data[offset:offset + (1 << 16)]):
            if isinstance(item, DecodeError):
                errors += 1
            elif isinstance(item, Sweep) and item.sweep_index < frames and item == sweep_for(item.sweep_index):
                recovered[item.sweep_index] = True
            else:
                false_accepts += 1
    elapsed = time.perf_counter() - start
    undamaged = ~damaged
    share = recovered[undamaged].sum() / max(1, undamaged.sum())
    label = f"{frames:,} frames, {error_rate:.0%} of bytes dropped or flipped"
    return [
        {"benchmark": f"robustness: false accepts ({label})", "value": false_accepts, "unit": "messages", "goal": "0"},
        {"benchmark": f"robustness: undamaged frames recovered ({int(undamaged.sum()):,} undamaged)",
         "value": 100 * share, "unit": "%", "goal": ">= 99"},
        {"benchmark": "robustness: damaged frames", "value": 100 * damaged.mean(), "unit": "% of frames",
         "goal": ""},
        {"benchmark": "robustness: DecodeError events", "value": errors, "unit": "events", "goal": ""},
        {"benchmark": "robustness: decode rate of the damaged stream", "value": frames / elapsed,
         "unit": "frames/s", "goal": ""},
    ]


def rows(runs: int = 5, frames: int = 100_000, baseline: str | None = None) -> list[dict]:
    """Every row of the protocol benchmark table (robustness over ``frames`` frames).

    With ``baseline`` (a directory holding an older ``protocol`` package), its throughput is measured
    in a subprocess, alternating with ours, and each throughput row gets its ratio against it.
    """
    return throughput(runs, baseline) + robustness(frames)


def _print(table: list[dict]) -> None:
    width = max(len(r["benchmark"]) for r in table)
    print(f"{'benchmark':<{width}}  {'value':>14}  {'unit':<12} {'baseline':>10} {'ratio':>6}  goal")
    for r in table:
        value = r["value"]
        text = f"{value:,.0f}" if isinstance(value, int) or value >= 1000 else f"{value:.3f}"
        base = f"{r['baseline']:,.0f}" if "baseline" in r else ""
        ratio = f"{r['ratio']:.2f}x" if "ratio" in r else ""
        print(f"{r['benchmark']:<{width}}  {text:>14}  {r['unit']:<12} {base:>10} {ratio:>6}  {r['goal']}")


def main(argv: list[str] | None = None) -> int:
    """Print the benchmark table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per throughput figure (median)")
    parser.add_argument("--frames", type=int, default=100_000,
                        help="frames in the robustness run (the issue's figure is 1000000)")
    parser.add_argument("--baseline", metavar="DIR",
                        help="directory holding an older protocol package to compare throughput against, e.g. "
                             "from `git worktree add /tmp/base HEAD`")
    args = parser.parse_args(argv)
    _print(rows(args.runs, args.frames, args.baseline))
    return 0


if __name__ == "__main__":
    sys.exit(main())
