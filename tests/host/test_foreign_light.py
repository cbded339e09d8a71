"""A station whose sweep windows hold another light's pulses is named, once: the board cannot tell its own."""
from __future__ import annotations

import dataclasses

import protocol
from host.pipeline import EventCode, HostPipeline
from protocol import PulseFlags

from tests.helpers.scripted_board import device_info, sweep_for

MULTIPLE = PulseFlags.SEEN | PulseFlags.MULTIPLE


def frames(points, revolutions: int, multiple_every: int | None) -> list[bytes]:
    """DeviceInfo, then both sweeps of each revolution; every ``multiple_every``-th pulse flagged MULTIPLE."""
    out = [protocol.encode(device_info(len(points), seq=0))]
    k = 0
    for rev in range(revolutions):
        for axis in (0, 1):
            sweep = sweep_for(points, axis, rev)
            pulses = []
            for p in sweep.pulses:
                k += 1
                flagged = multiple_every is not None and k % multiple_every == 0
                pulses.append(dataclasses.replace(p, flags=MULTIPLE) if flagged else p)
            out.append(protocol.encode(dataclasses.replace(sweep, pulses=tuple(pulses), seq=len(out))))
    return out


def feed(pipeline, data):
    for i, frame in enumerate(data):
        pipeline.feed(frame, 1.0 + i * 0.033)
    return [e for e in pipeline.take_events() if e.code is EventCode.FOREIGN_LIGHT]


def test_windows_full_of_another_stations_pulses_are_named_once(quad, truth_points):
    # 4 sensors x 2 sweeps x 150 revolutions = 1200 pulses, every one with a second pulse: three checks, one event
    events = feed(HostPipeline(quad), frames(truth_points, 150, multiple_every=1))
    assert len(events) == 1
    assert "base station 0: 100% of the pulses" in events[0].message and "time division" in events[0].message


def test_wall_reflections_are_not_foreign_light(quad, truth_points):
    # one pulse in a hundred with a reflection (the paper room's 1 %), and one in five: both below the limit
    assert feed(HostPipeline(quad), frames(truth_points, 150, multiple_every=100)) == []
    assert feed(HostPipeline(quad), frames(truth_points, 150, multiple_every=5)) == []
