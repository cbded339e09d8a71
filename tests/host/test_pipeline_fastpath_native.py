"""The compiled parts of the pipeline's steady per-sweep path against their Python counterparts.

- host/native/sweep.c (a Sweep frame's pulses to angles, times, SEEN mask and MULTIPLE count) against
  measurement.sweep_angles_times on the decoded Sweep, bit for bit, and one pulse worked by hand;
- the decoder's raw_sweeps mode against the plain decoder on a damaged stream: the same items, in order;
- ekf_prune against PoseTracker._prune_python on hypothesis sets with ties, merges and NaN scores;
- the pose buffers handed out in blocks: no estimate's arrays change after it is returned;
- the byte-level steady path (_steady_frame) takes the steady sweeps, with the general path's outputs
  (tests/host/test_pipeline_fastpath.py compares every output with the general path's; here: that this
  path is the one the steady sweeps take).
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

import protocol
from host import native
from host.config import HostConfig
from host.filter import PoseTracker
from host.measurement import sweep_angles_times
from host.native import hypothesis as nh
from host.pipeline import HostPipeline
from protocol import PulseFlags, SensorPulse, Sweep
from protocol.framing import Decoder

pytestmark = pytest.mark.skipif(native._ekf is None, reason="host.native._ekf is not built (no C compiler)")


@pytest.fixture(autouse=True)
def _compiled(monkeypatch):
    """These tests are of the compiled parts: they run them also where the environment asks for pure Python."""
    monkeypatch.delenv(native.PURE_PYTHON_VARIABLE, raising=False)
TICK_HZ = 72_000_000
PERIOD = 4_800_000
SEEN, MULTIPLE, NO_FALL = int(PulseFlags.SEEN), int(PulseFlags.MULTIPLE), int(PulseFlags.NO_FALL)


def _moving_stream(constellation: protocol.Constellation, revolutions: int, seed: int) -> list[bytes]:
    """64-byte pieces of a board's Sweep frames of a plate turning slowly 1.7 m in front of the station
    (its sensors facing it), timing noise of a few hundred ticks, a sensor unseen now and then."""
    rng = random.Random(seed)
    frames = [protocol.encode(protocol.DeviceInfo((1, 2, 0), TICK_HZ, 0, 15000, 115200,
                                                  tuple(range(constellation.size))))]
    for rev in range(1, revolutions + 1):
        for axis in (0, 1):
            sync = (2 * rev + axis) * PERIOD // 2
            a = 1.2 + 0.1 * math.sin(sync / TICK_HZ)
            c, s = math.cos(a), math.sin(a)
            points = constellation.positions @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T + [0.3, 1.7, -0.2]
            x, y, z = points.T
            angles = np.arctan2(y, x) if axis == 0 else np.arctan2(y, z)
            pulses = []
            for angle in angles:
                centre = round(angle / (2 * math.pi) * PERIOD) + rng.randint(-300, 300)
                seen = rng.random() > 0.02
                pulses.append(SensorPulse(centre - 200, centre + 200, SEEN) if seen else SensorPulse(0, 0, 0))
            frames.append(protocol.encode(Sweep(axis, 2 * rev + axis, sync, PERIOD, tuple(pulses),
                                                seq=(2 * rev + axis - 1) & 0xFFFF)))
    data = b"".join(frames)
    return [data[i:i + 64] for i in range(0, len(data), 64)]


def _centre_angles(sweep: Sweep, tick_hz: float):
    """The C's angles, times, counts and mask for one Sweep, through its encoded payload."""
    ffi, lib = native._ekf.ffi, native._ekf.lib
    n = len(sweep.pulses)
    z, times = ffi.new("double[]", max(n, 1)), ffi.new("double[]", max(n, 1))
    counts, mask = ffi.new("int[2]"), ffi.new("uint64_t[1]")
    code = lib.sweep_centre_angles(sweep.pack(), n, sweep.sync_tick, 2.0 * math.pi / sweep.period_ticks, tick_hz,
                                   z, times, counts, mask)
    return code, np.array(ffi.unpack(z, n)), np.array(ffi.unpack(times, n)), (counts[0], counts[1]), mask[0]


def _random_pulse(rng: random.Random) -> SensorPulse:
    kind = rng.random()
    rise = rng.choice([0, 1, rng.randrange(2**32), 2**32 - 1])
    fall = rng.choice([rise, rng.randrange(2**32), 2**32 - 1])
    if kind < 0.15:
        return SensorPulse(0, 0, 0)                                  # not seen
    if kind < 0.3:
        return SensorPulse(rise, 0, SEEN | NO_FALL)                  # no falling edge: no centre
    flags = SEEN | (MULTIPLE if rng.random() < 0.3 else 0) | rng.choice([0, 0x04, 0x10])
    if kind < 0.35:
        flags = rng.randrange(256) & ~SEEN                           # other bits, never SEEN
    return SensorPulse(rise, fall, flags)


def test_one_pulse_by_hand():
    # rise 1000, fall 1400: centre 1200 ticks after the sync; 2^63 + 1 ticks rounds to 2^63 as a double
    sweep = Sweep(0, 5, 2**63 + 1, 4_800_000, (SensorPulse(1000, 1400, SEEN), SensorPulse(0, 0, 0)))
    code, z, times, counts, mask = _centre_angles(sweep, TICK_HZ)
    assert code == 0
    assert z[0] == 1200 * (2 * math.pi / 4_800_000)
    assert times[0] == (2.0**63 + 1200.0) / TICK_HZ
    assert math.isnan(z[1]) and math.isnan(times[1])
    assert counts == (1, 0) and mask == 0b01


@pytest.mark.parametrize("n", [1, 3, 4, 17, 64])
def test_pulses_as_sweep_angles_times_computes_them(n):
    rng = random.Random(n)
    for _ in range(200):
        pulses = tuple(_random_pulse(rng) for _ in range(n))
        sync = rng.choice([0, rng.randrange(2**40), rng.randrange(2**53, 2**64), 2**64 - 1])
        period = rng.choice([1, 4_800_000, rng.randrange(1, 2**32)])
        tick_hz = rng.choice([72e6, 12e6, 1.0, 72e6 / 7])
        sweep = Sweep(rng.randrange(2), rng.randrange(2**32), sync, period, pulses)
        code, z, times, counts, mask = _centre_angles(sweep, tick_hz)
        angles, when = sweep_angles_times(sweep, tick_hz, timing="centre")
        assert code == 0
        assert z.tobytes() == angles.tobytes() and times.tobytes() == when.tobytes()
        seen = [bool(p.flags & SEEN) for p in pulses]
        assert counts == (sum(seen), sum(bool(p.flags & SEEN and p.flags & MULTIPLE) for p in pulses))
        assert mask == sum(1 << i for i, s in enumerate(seen) if s)


def test_more_pulses_than_the_mask_holds_are_refused():
    sweep = Sweep(0, 1, 0, 4_800_000, (SensorPulse(1, 2, SEEN),) * 65)
    assert _centre_angles(sweep, TICK_HZ)[0] == native._ekf.lib.SWEEP_TOO_MANY


def _damaged_stream(rng: random.Random) -> bytes:
    """Sweeps (some of a bad axis or a wrong length for their pulse count), other messages, flipped bytes,
    lost delimiters and an oversize run."""
    frames = []
    for k in range(300):
        pulses = tuple(_random_pulse(rng) for _ in range(rng.choice([0, 3, 4])))
        frame = protocol.encode(Sweep(k % 2, k, rng.randrange(2**64), 4_800_000, pulses, seq=k))
        body = bytearray(frame)
        roll = rng.random()
        if roll < 0.05:
            body[rng.randrange(len(body) - 1)] ^= 1 << rng.randrange(8)       # damaged in transit
        elif roll < 0.08:
            body = body[:-1]                                                 # delimiter lost
        frames.append(bytes(body))
        if k % 7 == 0:
            frames.append(protocol.encode(protocol.Status(edges_captured=k, seq=k)))
        if k % 50 == 0:
            frames.append(protocol.encode(protocol.Crossing(1, 0, 0, SEEN, k, 1000, 400, seq=k)))
    # payloads Sweep.unpack refuses, in intact frames: axis 2, and a pulse count the length does not fit
    for payload in (bytes([2, 0, 0, 0]) + bytes(16), bytes([0, 0, 2, 0]) + bytes(16 + 9)):
        header = protocol.framing.HEADER.pack(protocol.PROTOCOL_VERSION, 0x02, 9, 0, len(payload)) + payload
        frames.append(protocol.framing.cobs.encode(header + protocol.framing.CRC.pack(
            protocol.framing.zlib.crc32(header))) + b"\x00")
    frames.append(b"\x55" * (protocol.MAX_ENCODED + 10))
    return b"".join(frames)


def test_raw_sweeps_decoder_gives_the_plain_decoders_items():
    rng = random.Random(11)
    data = _damaged_stream(rng)
    plain, raw = Decoder(), Decoder(raw_sweeps=True)
    got_plain, got_raw = [], []
    for i in range(0, len(data), 61):
        got_plain += plain.feed(data[i:i + 61])
        got_raw += raw.feed(data[i:i + 61])
        assert raw.unfinished_bytes == plain.unfinished_bytes
    as_messages = [Sweep.unpack(*item) if type(item) is tuple else item for item in got_raw]
    assert as_messages == got_plain
    assert sum(type(item) is tuple for item in got_raw) > 200           # the sweeps came out raw ...
    assert sum(isinstance(item, protocol.DecodeError) for item in got_plain) > 10   # ... among damaged frames
    causes = {item.cause for item in got_plain if isinstance(item, protocol.DecodeError)}
    assert {protocol.ErrorCause.VALUE, protocol.ErrorCause.PAYLOAD} <= causes


def _tracker_with(hyp_specs, rng) -> PoseTracker:
    """A compiled tracker holding native hypotheses of the given (score, offset) pairs: nearby states
    (offset in metres from a common pose) so that some merge."""
    tracker = PoseTracker(protocol.Constellation.load("paper-triangle"))
    assert tracker._native is not None
    hyps = []
    for score, offset in hyp_specs:
        P = np.eye(12) * 1e-4
        h = nh.NativeHypothesis(tracker._native, np.eye(3), np.array([0.2, 1.5, 0.1]) + offset, P, 1.0)
        h.score = score
        h.v = tuple(rng.normal(size=3) * 1e-4)
        hyps.append(h)
    tracker._hyps = hyps
    return tracker


def test_prune_in_c_chooses_as_the_python():
    rng = np.random.default_rng(5)
    checked = merged = pruned = 0
    for _ in range(400):
        count = int(rng.integers(2, 7))
        scores = rng.choice([0.0, 1.0, 29.9, 30.0, 45.0, -3.0, math.inf], size=count).tolist()
        if rng.random() < 0.5:
            scores = (rng.normal(size=count) * 20).tolist()
        offsets = [rng.normal(size=3) * rng.choice([0.0, 1e-4, 1e-3, 0.3]) for _ in range(count)]
        tracker = _tracker_with(list(zip(scores, offsets)), rng)
        hyps = list(tracker._hyps)
        for merge in (False, True):
            for cap in (2, count):
                native_kept = tracker._prune_native(hyps, merge, cap)
                python_kept = tracker._prune_python(hyps, merge, cap)
                assert native_kept is not None
                assert [hyps.index(h) for h in native_kept] == [hyps.index(h) for h in python_kept]
                checked += 1
                merged += merge and cap == count and len(python_kept) < sum(s - min(scores) < 30 for s in scores)
                pruned += len(python_kept) < count
    assert checked == 1600 and merged > 20 and pruned > 200    # the sets exercised both tests


def test_prune_leaves_nan_scores_to_the_python():
    tracker = _tracker_with([(1.0, 0.0), (math.nan, 0.5), (0.5, 1.0)], np.random.default_rng(1))
    assert tracker._prune_native(list(tracker._hyps), False, 3) is None
    tracker._hyps[0].age = 40
    tracker._prune()    # the Python's choice, whatever sorted() makes of the NaN
    assert len(tracker._hyps) >= 1


@pytest.mark.parametrize("constellation", ["quad", "paper-triangle"])
def test_returned_estimates_never_change(constellation):
    """Each estimate's arrays are views of a row of a pose block: no later pose may write into them."""
    c = protocol.Constellation.load(constellation)
    pipeline = HostPipeline(c, HostConfig())
    kept = []
    for i, piece in enumerate(_moving_stream(c, 300, seed=2)):
        for pose in pipeline.feed(piece, 0.5 + i * 1e-4):
            e = pose.estimate
            kept.append((e, [a.copy() for a in (e.position, e.rotation, e.quaternion, e.velocity,
                                                 e.angular_velocity, e.covariance)]))
    assert len(kept) > 3 * 64      # several blocks
    for e, arrays in kept:
        now = (e.position, e.rotation, e.quaternion, e.velocity, e.angular_velocity, e.covariance)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(now, arrays))
    shapes = [(a.shape, a.dtype) for a in (e.position, e.rotation, e.quaternion, e.covariance)]
    assert shapes == [((3,), np.float64), ((3, 3), np.float64), ((4,), np.float64), ((6, 6), np.float64)]


@pytest.mark.parametrize("constellation", ["quad", "paper-triangle"])
def test_steady_sweeps_go_the_byte_level_path(constellation):
    c = protocol.Constellation.load(constellation)
    pipeline = HostPipeline(c, HostConfig())
    taken = [0, 0]
    frame, sweep = pipeline._steady_frame, pipeline._steady_sweep

    def counted_frame(item, out):
        done = frame(item, out)
        taken[0] += done
        return done

    def counted_sweep(item, out):
        done = sweep(item, out)
        taken[1] += done
        return done
    pipeline._steady_frame, pipeline._steady_sweep = counted_frame, counted_sweep
    for i, piece in enumerate(_moving_stream(c, 300, seed=4)):
        pipeline.feed(piece, 0.5 + i * 1e-4)
    assert taken[0] > 0.8 * pipeline.stats.sweeps
    assert taken[1] < 0.05 * pipeline.stats.sweeps   # decoded: where the tracker cannot take bytes (start-ups)


def test_rising_timing_and_pure_python_decode_sweeps(monkeypatch):
    c = protocol.Constellation.load("quad")
    assert not HostPipeline(c, HostConfig(timing="rising"))._decoder.raw_sweeps
    monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    assert not HostPipeline(c, HostConfig())._decoder.raw_sweeps
