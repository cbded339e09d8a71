"""Per-pulse streaming at the host: SweepStart and Crossing frames in, one filter update and one pose
per crossing out; start-up from gathered sweeps; the [host] stream option.

The byte streams are built here from the geometry alone (docs/architecture.md): azimuth = atan2(y, x),
elevation = atan2(y, z), the pulse centre at angle / 2π · period ticks after its axis' sync; for a
moving object each crossing's time is found by iterating time → position → angle → time, with no
host code involved.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import protocol
from host.config import HostConfig
from host.filter import PoseTracker
from host.pipeline import EventCode, HostPipeline, crossing_ticks
from protocol import Crossing, PulseFlags, SetStream, StreamMode, SweepStart
from protocol.config_reader import ConfigError

from tests.helpers.scripted_board import PERIOD, PULSE_TICKS, TICK_HZ, TRUE_POSITION, TRUE_ROTATION, device_info

SEEN = int(PulseFlags.SEEN)


def _angle(point, axis):
    return math.atan2(point[1], point[0]) if axis == 0 else math.atan2(point[1], point[2])


def per_pulse_messages(constellation, revolutions, velocity=(0.0, 0.0, 0.0), first=1):
    """[(message, true crossing time s, true position of the object then)] of an ideal board in per-pulse
    mode, the object at TRUE_POSITION + velocity · t, turned by TRUE_ROTATION; each window's SweepStart,
    then its crossings in time order."""
    body = constellation.positions
    v = np.asarray(velocity, float)
    out = []
    for k in range(first, first + revolutions):
        for axis in (0, 1):
            sync = k * PERIOD + (PERIOD // 2 if axis else 0)
            index = 2 * k + axis
            out.append((SweepStart(axis, 0, index, sync, PERIOD), math.nan, None))
            crossings = []
            for i, s in enumerate(body):
                t = sync / TICK_HZ
                for _ in range(8):  # the fan meets the moving sensor: fixed point of t = sync + angle(p(t)) / ω
                    point = TRUE_ROTATION @ s + TRUE_POSITION + v * t
                    t = (sync + _angle(point, axis) / (2 * math.pi) * PERIOD) / TICK_HZ
                centre = round(t * TICK_HZ) - sync
                crossings.append((centre, i, (sync + centre) / TICK_HZ))
            for centre, i, t in sorted(crossings):
                msg = Crossing(i, axis, 0, SEEN, index & 0xFFFF, centre - PULSE_TICKS // 2, PULSE_TICKS)
                out.append((msg, t, TRUE_POSITION + v * t))
    return out


def encode_all(messages, seq0=1):
    return [protocol.encode(m.__class__(**{**{f: getattr(m, f) for f in m.__dataclass_fields__}, "seq": (seq0 + n) & 0xFFFF}))
            for n, m in enumerate(messages)]


def feed(pipeline, frames, t0=100.0, dt=0.001):
    out = []
    for n, frame in enumerate(frames):
        out += pipeline.feed(frame, t0 + n * dt)
    return out


def test_crossing_ticks_centre_and_rising_and_unusable():
    c = Crossing(2, 1, 0, SEEN, 7, 1000, 401)
    assert crossing_ticks(c) == 1200.5                      # rise + width / 2
    assert crossing_ticks(c, timing="rising") == 1000.0
    no_fall = Crossing(2, 1, 0, SEEN | int(PulseFlags.NO_FALL), 7, 1000, 0)
    assert crossing_ticks(no_fall) is None                   # no centre without the falling edge
    assert crossing_ticks(no_fall, timing="rising") == 1000.0
    assert crossing_ticks(Crossing(2, 1, 0, SEEN, 7, 1000, 0xFFFF)) is None   # saturated: the fall is unknown
    assert crossing_ticks(Crossing(2, 1, 0, 0, 7, 1000, 400)) is None         # not SEEN


def test_static_object_one_pose_per_crossing_after_start_up(quad):
    items = per_pulse_messages(quad, 10)
    pipeline = HostPipeline(quad)
    frames = [protocol.encode(device_info(4))] + encode_all([m for m, _, _ in items])
    outs = feed(pipeline, frames)
    crossings = [(m, t) for m, t, _ in items if isinstance(m, Crossing)]
    assert pipeline.stats.crossings == len(crossings) == 10 * 2 * 4
    assert pipeline.stats.sweep_starts == 20
    # start-up: revolution 1's azimuth and elevation are gathered; the elevation's goes in (and the
    # tracker starts) when the next window opens, so revolution 2's azimuth crossings are used one by one
    assert pipeline.stats.crossings_gathered == 8
    per_crossing = [o for o in outs if o.sensor is not None]
    assert len(per_crossing) == pipeline.stats.crossings_used == len(crossings) - 8
    assert len(outs) == len(per_crossing) + 1 and outs[0].sensor is None   # the start-up pose of the pair
    for o in per_crossing:
        assert np.linalg.norm(o.estimate.position - TRUE_POSITION) < 1e-4    # quantisation: µm
        assert o.seen == tuple(i == o.sensor for i in range(4))
    # each pose is as of its own crossing (board time), in the order they came
    times = {(m.sweep_index, m.sensor): t for m, t in crossings}
    for o in per_crossing:
        assert o.time_s == pytest.approx(times[o.sweep_index & 0xFFFF, o.sensor], abs=1e-9)
    assert [o.time_s for o in per_crossing] == sorted(o.time_s for o in per_crossing)


def test_moving_object_per_crossing_poses_follow_it(quad):
    v = (0.4, -0.3, 0.2)  # m/s
    items = per_pulse_messages(quad, 30, velocity=v)
    pipeline = HostPipeline(quad)
    outs = feed(pipeline, [protocol.encode(device_info(4))] + encode_all([m for m, _, _ in items]))
    truth = {(m.sweep_index, m.sensor): p for m, _, p in items if isinstance(m, Crossing)}
    per_crossing = [o for o in outs if o.sensor is not None]
    late = per_crossing[len(per_crossing) // 2:]   # once the velocity is learnt
    errors = [np.linalg.norm(o.estimate.position - truth[o.sweep_index & 0xFFFF, o.sensor]) for o in late]
    # 0.5 m/s: one sweep (33 ms) is 17 mm of motion; each pose is where the object is at its crossing
    assert max(errors) < 1e-3
    assert np.allclose(late[-1].estimate.velocity, v, atol=0.02)


def test_filter_false_gathers_crossings_into_sweeps(quad):
    items = per_pulse_messages(quad, 6)
    pipeline = HostPipeline(quad, HostConfig(filter=False))
    outs = feed(pipeline, [protocol.encode(device_info(4))] + encode_all([m for m, _, _ in items]))
    # a revolution is solved when its elevation sweep is flushed, at the next azimuth's SweepStart
    assert len(outs) == 5 and all(o.sensor is None and o.axis == 1 for o in outs)
    assert pipeline.stats.crossings_gathered == 6 * 8 and pipeline.stats.crossings_used == 0
    for o in outs:
        assert np.linalg.norm(o.estimate.position - TRUE_POSITION) < 1e-4


def test_crossings_wait_for_device_info_then_are_used(quad):
    items = per_pulse_messages(quad, 4)
    pipeline = HostPipeline(quad)
    frames = encode_all([m for m, _, _ in items])
    assert feed(pipeline, frames) == []
    assert pipeline.stats.sweeps_held == len(frames)
    outs = pipeline.feed(protocol.encode(device_info(4, seq=len(frames) + 1)), 100.5)
    assert pipeline.stats.sweeps_held == 0
    assert len([o for o in outs if o.sensor is not None]) == 4 * 8 - 8


def test_a_crossing_without_its_sweep_start_is_dropped_with_an_event(quad):
    items = per_pulse_messages(quad, 4)
    msgs = [m for m, _, _ in items]
    lost = [k for k, m in enumerate(msgs) if isinstance(m, SweepStart)][5]   # revolution 3's elevation
    pipeline = HostPipeline(quad)
    outs = feed(pipeline, [protocol.encode(device_info(4))] + encode_all(msgs[:lost] + msgs[lost + 1:]))
    assert pipeline.stats.crossings_dropped == 4
    assert EventCode.SWEEP_DROPPED in [e.code for e in pipeline.take_events()]
    assert len([o for o in outs if o.sensor is not None]) == 4 * 8 - 8 - 4


def test_crossings_of_an_unknown_sensor_are_a_mismatch(quad):
    pipeline = HostPipeline(quad)
    frames = [protocol.encode(device_info(4)), protocol.encode(SweepStart(0, 0, 2, PERIOD, PERIOD, seq=1)),
              protocol.encode(Crossing(4, 0, 0, SEEN, 2, 1000, 400, seq=2))]
    assert feed(pipeline, frames) == []
    assert pipeline.stats.crossings_dropped == 1 and pipeline.stats.sensor_count_mismatches == 1
    assert EventCode.SENSOR_COUNT_MISMATCH in [e.code for e in pipeline.take_events()]


def test_crossings_of_a_station_without_a_pose_are_dropped(quad):
    pipeline = HostPipeline(quad)
    frames = [protocol.encode(device_info(4)), protocol.encode(SweepStart(0, 2, 2, PERIOD, PERIOD, seq=1)),
              protocol.encode(Crossing(1, 0, 2, SEEN, 2, 1000, 400, seq=2))]
    assert feed(pipeline, frames) == []
    assert pipeline.stats.sweeps_dropped == 1 and pipeline.stats.crossings_dropped == 1


def test_host_stream_option_asks_the_board_on_connecting(quad):
    config = HostConfig.from_table({"stream": "per_pulse"})
    assert config.stream_mode is StreamMode.PER_PULSE
    sent = list(protocol.Decoder().feed(HostPipeline(quad, config).connect(0.0)))
    assert [type(m).__name__ for m in sent] == ["GetInfo", "SetStream"]
    assert sent[1].sweeps == 3 and sent[1].status_interval_ms == 1000
    # not set: nothing beyond GetInfo (run leaves the board in its [board] stream); track's default
    plain = HostPipeline(quad)
    assert [type(m).__name__ for m in protocol.Decoder().feed(plain.connect(0.0))] == ["GetInfo"]
    assert plain.stream_request(StreamMode.PER_SWEEP) == SetStream(StreamMode.PER_SWEEP, 1000)
    assert HostConfig.from_table(config.to_table()) == config
    with pytest.raises(ConfigError, match="per_pulse"):
        HostConfig.from_table({"stream": "per_crossing"})


def test_update_crossing_refuses_bad_input_and_waits_for_a_track(quad):
    tracker = PoseTracker(quad)
    assert tracker.update_crossing(0, 0, 1, 1.0, 0.1) is None   # no track yet
    for args, word in (((0, 2, 1, 1.0, 0.1), "axis"), ((1, 0, 1, 1.0, 0.1), "station"),
                       ((0, 0, 4, 1.0, 0.1), "sensor"), ((0, 0, -1, 1.0, 0.1), "sensor"),
                       ((0, 0, 1, math.nan, 0.1), "finite")):
        with pytest.raises(ValueError, match=word):
            tracker.update_crossing(*args)


def test_a_reflection_in_one_crossing_is_gated_and_the_track_goes_on(quad):
    # the process noise closes by 0.8 a sweep while the object is still: after 40 revolutions the
    # filter is sure of the pose to micrometres, and a 26 mrad jump cannot be the object
    items = per_pulse_messages(quad, 44)
    msgs = [m for m, _, _ in items]
    k = [n for n, m in enumerate(msgs) if isinstance(m, Crossing)][40 * 8 + 1]
    bad = msgs[k]
    msgs[k] = Crossing(bad.sensor, bad.axis, 0, SEEN, bad.sweep_index, bad.rise + 20_000, PULSE_TICKS)  # 26 mrad off
    pipeline = HostPipeline(quad)
    outs = feed(pipeline, [protocol.encode(device_info(4))] + encode_all(msgs))
    flagged = [o for o in outs if o.estimate.flags & 0x02]
    assert len(flagged) == 1 and flagged[0].sensor == bad.sensor
    assert np.linalg.norm(outs[-1].estimate.position - TRUE_POSITION) < 1e-4


def test_modelling_the_sweeps_common_angle_error_keeps_single_crossings_from_pulling_the_pose(quad):
    """A rotor error shared by every sensor of a sweep (here ±300 ticks, random per sweep) moves each
    angle alike: the whole object seems turned about the station, and a single sensor's angle alone
    cannot say so. With the share modelled (one error per sweep), the per-crossing poses stay nearer
    the truth than when each angle's error is taken as its own."""
    rng = np.random.default_rng(5)
    msgs = []
    for m, _, _ in per_pulse_messages(quad, 60):
        if isinstance(m, SweepStart):
            common = int(rng.integers(-300, 301))
        else:
            m = Crossing(m.sensor, m.axis, 0, SEEN, m.sweep_index, m.rise + common, m.width)
        msgs.append(m)
    frames = [protocol.encode(device_info(4))] + encode_all(msgs)
    rmse = {}
    for share in (0.0, 0.95):
        pipeline = HostPipeline(quad, HostConfig(angle_noise_ticks=300, angle_noise_common=share))
        outs = [o for o in feed(pipeline, frames) if o.sensor is not None][200:]
        rmse[share] = math.sqrt(np.mean([np.sum((o.estimate.position - TRUE_POSITION) ** 2) for o in outs]))
    assert rmse[0.95] < 0.7 * rmse[0.0], rmse
    with pytest.raises(ConfigError, match="angle_noise_common"):
        HostConfig.from_table({"angle_noise_common": 1.0})
