"""The base station's calibration reaches the host only through the light: the broadcast one bit per
sync, the board's BaseStationInfo, the host's model. Nothing else of the world reaches the host."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dualsweep.block
from dualsweep.rig import load_rig
from dualsweep.run import RigRun, RunOptions
from host.config import HostConfig
from host.measurement import Calibration
from host.pipeline import HostPipeline
from protocol import Constellation

DURATION_S = 12.0
# The broadcast frame is 224 bits, one per sync, two syncs a revolution at 15 Hz, starting with the
# first sync at first_sync_s = 1 ms: its last bit comes with sync 223, at 1 ms + 223 / 30 s.
LAST_BIT_S = 0.001 + 223 / 30


def run(rig, **listeners) -> RigRun:
    runner = RigRun(rig, RunOptions(duration_s=DURATION_S))
    for listener in listeners.get("bytes", []):
        runner.byte_listeners.append(listener)
    runner.run()
    return runner


@pytest.fixture(scope="module")
def paper():
    return load_rig(preset="paper")


@pytest.fixture(scope="module")
def broadcast_run(paper):
    received = []
    runner = run(paper, bytes=[lambda index, arrival_ps, data: received.append((arrival_ps, data))])
    return runner, received


def rmse(records) -> float:
    return float(np.sqrt(np.mean([r.position_error_m ** 2 for r in records])))


def test_host_objects_are_built_from_the_host_section_and_the_byte_stream_alone(paper, broadcast_run, monkeypatch):
    built = []

    class Spy(HostPipeline):
        def __init__(self, *args, **kwargs):
            built.append((args, kwargs))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(dualsweep.block, "HostPipeline", Spy)
    RigRun(paper, RunOptions(duration_s=0.1))
    (args, kwargs), = built
    # the object's constellation, as a user names it to `dualsweep track`, and the [host] section
    assert kwargs == {} and args[1] is paper.host
    named = Constellation.load(paper.world.objects[0].constellation.name)
    assert args[0].name == named.name and np.array_equal(args[0].positions, named.positions)
    assert np.array_equal(args[0].normals, named.normals)
    # a fresh host fed the run's bytes alone gives the run's poses, bit for bit
    runner, received = broadcast_run
    fresh = HostPipeline(Constellation.load("paper-triangle"), paper.host)
    fresh.connect(0.0)
    outputs = [out for arrival_ps, data in received for out in fresh.feed(data, arrival_ps * 1e-12)]
    assert len(outputs) == len(runner.evaluator.records) > 300
    assert [o.estimate.position.tolist() for o in outputs] == [list(r.position) for r in runner.evaluator.records]
    assert [o.calibrated for o in outputs] == [r.calibrated for r in runner.evaluator.records]


def test_paper_calibration_arrives_through_the_light_and_tracks_as_the_back_door_did(paper, broadcast_run):
    runner, _ = broadcast_run
    summary = runner.summary()
    # the broadcast's last bit, then its 51 bytes on the UART and at most the 16 ms USB latency timer
    assert LAST_BIT_S + 0.004 < summary.calibration_arrival_s < LAST_BIT_S + 0.03
    records = runner.evaluator.records
    first = next(i for i, r in enumerate(records) if r.calibrated)
    assert not any(r.calibrated for r in records[:first]) and all(r.calibrated for r in records[first:])
    assert records[first].time_s > LAST_BIT_S and first > 200 and len(records) - first > 100

    # the same rig with the world's own calibration handed to the host, as `dualsweep run` used to
    bs = paper.world.base_station
    truth = Calibration(offset_r1=bs.azimuth_rotor.axis_offset_m, offset_r2=bs.elevation_rotor.axis_offset_m,
                        tilt=(bs.azimuth_rotor.fan_tilt_rad, bs.elevation_rotor.fan_tilt_rad))
    assert truth.offset_r2 == (0.0, 0.0, -0.035) and truth.tilt == (0.001, -0.0015)  # not the ideal model
    back_door = run(dataclasses.replace(paper, host=dataclasses.replace(paper.host or HostConfig(),
                                                                        calibration=truth))).evaluator.records
    # and a board that does not forward the broadcast: the host never gets a calibration
    silent = run(dataclasses.replace(paper, board=dataclasses.replace(paper.board, forward_broadcast=False)))
    assert not any(r.calibrated for r in silent.evaluator.records)
    assert np.isnan(silent.summary().calibration_arrival_s)

    t0 = records[first].time_s
    after = rmse(records[first:])
    assert after <= 1.25 * rmse([r for r in back_door if r.time_s >= t0])
    assert after < 3e-3
    # before it: exactly the uncalibrated model's poses, centimetres off (R2's axis is 35 mm below R1's)
    uncalibrated = silent.evaluator.records[:first]
    strip = [dataclasses.replace(r, latency_s=0.0) for r in records[:first]]
    assert strip == [dataclasses.replace(r, latency_s=0.0) for r in uncalibrated]
    assert rmse(records[:first]) > 0.02 > 10 * rmse([r for r in back_door if r.time_s < t0])
