"""HostPipeline.quiet: whether the host may still send its boards something (the run loop's step follows it)."""
from __future__ import annotations

import protocol
from host.config import HostConfig
from host.pipeline import HostPipeline
from protocol import GetInfo, SetStream, StreamMode
from protocol.session import BoardSession
from tests.helpers.scripted_board import TRUE_POSITION, TRUE_ROTATION, device_info, sweep_for


def _sweep(constellation, revolution: int, axis: int = 0):
    return sweep_for(constellation.positions @ TRUE_ROTATION.T + TRUE_POSITION, axis, revolution)


def _commands(data: bytes) -> list:
    return protocol.Decoder().feed(data)


def test_quiet_once_every_board_has_answered_and_not_when_a_new_one_speaks():
    quad = protocol.Constellation.load("quad")
    pipeline = HostPipeline(quad, HostConfig())
    assert not pipeline.quiet                    # it has heard from no board yet
    assert [type(m) for m in _commands(pipeline.connect(0.0))] == [GetInfo]
    board = BoardSession(device=7)
    pipeline.feed(board.send(_sweep(quad, 0)), 0.01)
    assert not pipeline.quiet                    # its GetInfo still waits for the DeviceInfo
    # a sweep from a board without DeviceInfo: the host asks that board by its id too
    assert [(type(m), m.device) for m in _commands(pipeline.outgoing())] == [(GetInfo, 7)]
    pipeline.feed(board.send(device_info(4, device=7)), 0.02)
    assert not pipeline.quiet                    # one of its two GetInfos answered
    pipeline.feed(board.send(device_info(4, device=7)), 0.02)
    pipeline.feed(board.send(_sweep(quad, 1)), 0.03)
    assert pipeline.quiet and pipeline.outgoing() == b""
    other = BoardSession(device=8)               # a second board on the link, no DeviceInfo from it
    pipeline.feed(other.send(_sweep(quad, 1)), 0.04)
    assert not pipeline.quiet
    assert [(type(m), m.device) for m in _commands(pipeline.outgoing())] == [(GetInfo, 8)]
    assert not pipeline.quiet                    # sent, and waiting for the reply
    pipeline.feed(other.send(device_info(4, device=8)), 0.05)
    assert pipeline.quiet


def test_an_unanswered_set_stream_keeps_the_host_waiting():
    quad = protocol.Constellation.load("quad")
    pipeline = HostPipeline(quad, HostConfig())
    pipeline.connect(0.0, stream=SetStream(StreamMode.PER_PULSE, 1000))
    board = BoardSession(device=1)
    pipeline.feed(board.send(device_info(4, device=1)), 0.01)
    assert not pipeline.quiet                    # the SetStream's Ack has not come
    pipeline.feed(board.send(protocol.Ack(SetStream.TYPE, 2)), 0.02)   # seq 2: after the GetInfo's 1
    assert pipeline.quiet
