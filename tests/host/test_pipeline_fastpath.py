"""The pipeline's steady-state paths (HostPipeline._steady_sweep, _steady_sweep_start, _steady_crossing) against
its general path.

The steady paths do for the common Sweep or Crossing what _message and the methods it calls do, in one
place; the general path is the independent implementation here: the same bytes fed through a pipeline
whose steady paths always decline must give the same poses (every field, every array bit for bit),
events, outgoing commands and stats. The streams carry what takes a message off the steady path: a late
DeviceInfo, sequence gaps, unseen and NO_FALL pulses, MULTIPLE pulses enough for the foreign-light
warning, a broadcast calibration, a board reset, a rotor period change, another station's sweeps, a
sweep of the wrong sensor count, a Status and unanswered commands.
"""
from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

import protocol
from host import native
from host.config import HostConfig
from host.filter import PoseEstimate, TrackFlags
from host.pipeline import HostPipeline, PoseOutput, _pose_output

PERIOD = 4_800_000
TICK_HZ = 72_000_000


def _points(constellation: protocol.Constellation, t: float) -> np.ndarray:
    """The sensors in the base frame at time t (board time, s): a slow turn and drift about 1.7 m in front of
    the station."""
    a = 1.2 + 0.3 * t
    c, s = math.cos(a), math.sin(a)
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return constellation.positions @ rotation.T + np.array([0.3 + 0.05 * t, 1.7, -0.2 + 0.02 * t])


def _events_of_interest(rng: random.Random, rev: int, axis: int) -> dict:
    """Which oddities this sweep carries (seeded)."""
    return {"drop": rng.random() < 0.02, "unseen": rng.random() < 0.03, "no_fall": rng.random() < 0.03,
            "multiple": rng.random() < 0.5 and 300 <= rev < 500}


def _stream(constellation: protocol.Constellation, revolutions: int, per_pulse: bool, seed: int) -> list[bytes]:
    """Frames of a board streaming a moving object, with the oddities listed in the module docstring."""
    rng = random.Random(seed)
    info = protocol.DeviceInfo((1, 2, 0), TICK_HZ, 0, 15000, 115200, tuple(range(constellation.size)))
    frames: list[bytes] = []
    seq = 1
    sync = 0

    def put(message) -> None:
        nonlocal seq
        frames.append(protocol.encode(dataclasses.replace(message, seq=seq & 0xFFFF)))
        seq += 1

    for rev in range(1, revolutions + 1):
        if rev == 3:
            put(info)                                   # late: the first sweeps are held
        if rev == 150:
            put(protocol.BaseStationInfo(0, 15000, (100, -200, 50), (-80, 120, 30), 400, -300))
        if rev == 200:
            sync -= 50 * PERIOD                         # a board reset: board time goes back
        period = PERIOD if rev < 600 else PERIOD + PERIOD // 20   # then a new rotor speed
        if rev % 97 == 0:
            put(protocol.Status(edges_captured=rev))
        for axis in (0, 1):
            sync += period // 2
            t = sync / TICK_HZ
            x, y, z = _points(constellation, t).T
            angles = np.arctan2(y, x) if axis == 0 else np.arctan2(y, z)
            odd = _events_of_interest(rng, rev, axis)
            station = 1 if rev % 211 == 0 else 0        # a station the host has no pose for
            pulses = []
            for i, angle in enumerate(angles):
                centre = round(angle / (2 * math.pi) * period) + rng.randint(-300, 300)
                if 250 <= rev < 253:    # garbage angles: every one gated, the track lost and started again
                    centre += rng.randint(-200_000, 200_000)
                flags = int(protocol.PulseFlags.SEEN)
                rise, fall = centre - 200, centre + 200
                if odd["unseen"] and i == 1:
                    pulses.append(protocol.SensorPulse(0, 0, 0))
                    continue
                if odd["no_fall"] and i == 2:
                    flags |= int(protocol.PulseFlags.NO_FALL)
                    fall = 0
                if odd["multiple"]:
                    flags |= int(protocol.PulseFlags.MULTIPLE)
                pulses.append(protocol.SensorPulse(rise, fall, flags))
            if rev == 400 and axis == 0:
                pulses = pulses[:-1]                    # the wrong sensor count
            index = 2 * rev + axis
            if odd["drop"]:
                seq += 1                                # a frame lost on the link: a sequence gap
                continue
            if not per_pulse:
                put(protocol.Sweep(axis, index, sync, period, tuple(pulses), base_station=station))
                continue
            put(protocol.SweepStart(axis, station, index, sync, period))
            for i, p in sorted(enumerate(pulses), key=lambda ip: ip[1].rise):
                if not p.flags:
                    continue
                width = 0 if p.flags & protocol.PulseFlags.NO_FALL else p.fall - p.rise
                put(protocol.Crossing(i, axis, station, p.flags, index & 0xFFFF, p.rise, width))
            if rev == 400 and axis == 0:                # a sensor the constellation does not have
                put(protocol.Crossing(constellation.size, axis, station, 1, index & 0xFFFF, 1000, 400))
    return frames


def _pieces(frames: list[bytes], size: int = 64) -> list[bytes]:
    data = b"".join(frames)
    return [data[i:i + size] for i in range(0, len(data), size)]


def _exact(value):
    """A value with every float and array spelled exactly, for == comparison."""
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, float):
        return ("float", "nan" if math.isnan(value) else value.hex())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,) + tuple(_exact(getattr(value, f.name)) for f in dataclasses.fields(value))
    if isinstance(value, (tuple, list)):
        return (type(value).__name__,) + tuple(_exact(v) for v in value)
    if isinstance(value, dict):
        return ("dict",) + tuple((_exact(k), _exact(v)) for k, v in value.items())
    return (type(value).__name__, value)


def _run(pieces, config, constellation, *, steady: bool, connect: bool):
    """Everything the pipeline gives back, per feed and at the end; how often a steady path took a message; poses."""
    pipeline = HostPipeline(constellation, config)
    taken = [0]
    if steady:
        for name in ("_steady_frame", "_steady_sweep", "_steady_crossing", "_steady_sweep_start"):
            method = getattr(pipeline, name)

            def counted(*args, method=method):
                done = method(*args)
                taken[0] += done
                return done
            setattr(pipeline, name, counted)
    else:   # the general path only
        pipeline._steady_frame = pipeline._steady_sweep = pipeline._steady_crossing = lambda message, out: False
        pipeline._steady_sweep_start = lambda message: False
    record = []
    if connect:     # GetInfo and SetStream stay pending: this board never answers
        record.append(pipeline.connect(0.0, protocol.SetStream(protocol.StreamMode.PER_SWEEP, 1000)))
    poses = 0
    for i, piece in enumerate(pieces):
        out = pipeline.feed(piece, 0.5 + i * 1e-4)
        poses += len(out)
        record.append((_exact(out), _exact(pipeline.take_events()), pipeline.outgoing()))
    record.append(_exact(pipeline.stats))
    return record, taken[0], poses


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
@pytest.mark.parametrize("per_pulse", [False, True], ids=["per_sweep", "per_pulse"])
@pytest.mark.parametrize("timing", ["centre", "rising"])
def test_steady_paths_give_what_the_general_path_gives(monkeypatch, pure, per_pulse, timing):
    if pure:
        monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    elif native.library() is None:
        pytest.skip("host/native is not built")
    quad = protocol.Constellation.load("quad")
    pieces = _pieces(_stream(quad, 700, per_pulse, seed=7))
    config = HostConfig(timing=timing, stream="per_pulse" if per_pulse else None)
    general, taken_general, poses = _run(pieces, config, quad, steady=False, connect=True)
    steady, taken, _ = _run(pieces, config, quad, steady=True, connect=True)
    assert taken_general == 0
    assert poses > 1000                         # the stream is tracked, not dropped ...
    assert taken > 0.8 * poses                  # ... and most of it went the steady path
    assert len(steady) == len(general)
    for k, (a, b) in enumerate(zip(steady, general)):
        assert a == b, f"feed {k} differs"
    flags = [pose[7][-1][1] for feed in general[1:-1] for pose in feed[0][1:]]     # PoseEstimate.flags
    assert sum(f & TrackFlags.INITIALISING != 0 for f in flags) >= 3     # the track started again, and again
    assert sum(f & TrackFlags.GATED_OUTLIER != 0 for f in flags) >= 10   # the garbage angles were gated
    events = {e[3][1] for feed in general[1:-1] for e in feed[1][1:]}
    for code in ("device_info", "sequence_gap", "calibration", "tracker_restart", "foreign_light",
                 "sweep_dropped", "sensor_count_mismatch"):
        assert code in events, f"the stream raised no {code} event: the test would not see that case"


def test_steady_paths_with_three_sensors_and_several_hypotheses():
    """The paper's 3-sensor plate: P3P twins while still, pruning; the steady paths give the same poses."""
    triangle = protocol.Constellation.load("paper-triangle")
    for per_pulse in (False, True):
        pieces = _pieces(_stream(triangle, 500, per_pulse, seed=3))
        config = HostConfig(stream="per_pulse" if per_pulse else None)
        general, _, poses = _run(pieces, config, triangle, steady=False, connect=False)
        steady, taken, _ = _run(pieces, config, triangle, steady=True, connect=False)
        assert poses > 500 and taken > 0
        assert steady == general


def test_pose_output_built_directly_equals_the_dataclass():
    estimate = PoseEstimate(1.5, np.zeros(3), np.eye(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                            np.eye(6), 1e-6, False, 0)
    fields = (7, 1.5, 2.25, 65535, 123456, 1, estimate, (True, False, True), True, 0, (0,), 2)
    built, reference = _pose_output(*fields), PoseOutput(*fields)
    assert built == reference and repr(built) == repr(reference)
    with pytest.raises(dataclasses.FrozenInstanceError):
        built.seq = 1
