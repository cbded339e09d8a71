"""Host commands over the emulated link: each gets exactly one answer, malformed ones a Nack."""
import struct
import zlib

from cobs import cobs

from protocol import (Ack, DeviceInfo, GetInfo, Nack, NackReason, Ping, Pong, ResetCounters, SetStream,
                      Status, StreamMode, Sweep, encode)
from protocol.framing import HEADER

from tests.helpers.firmware import board, messages, ps, run
from tests.helpers.firmware import HALF, T0, revolution_edges

REPLIES = (Pong, Ack, Nack, DeviceInfo)


def raw_frame(version, mtype, seq, payload, length=None, bad_crc=False):
    """A frame built by hand, so it can be wrong in exactly one way."""
    body = HEADER.pack(version, mtype, seq, 0, len(payload) if length is None else length) + payload
    crc = zlib.crc32(body) ^ (1 if bad_crc else 0)
    return cobs.encode(body + struct.pack("<I", crc)) + b"\x00"


def ask(frames, edges_revs=4, sensors=4):
    """Write ``frames`` to a streaming board at 0.2 s, run it to 0.6 s; (replies, everything)."""
    b = board(sensors=sensors)
    items = revolution_edges(edges_revs)
    packets = run(b, items, 14_400_000)          # 0.2 s
    for i, f in enumerate(frames):
        b.write(b.now_ps + i * 10**9, f)
    packets += run(b, [], 43_200_000)           # 0.6 s
    msgs = messages(packets)
    return [m for m in msgs if isinstance(m, REPLIES)], msgs, b


def test_ping_getinfo_setstream_reset_each_answered_once():
    replies, msgs, b = ask([encode(Ping(0xDEADBEEF, seq=10)), encode(GetInfo(seq=11)),
                            encode(SetStream(StreamMode.PER_REVOLUTION, 250, seq=12)),
                            encode(ResetCounters(seq=13))])
    assert [type(m) for m in replies] == [Pong, DeviceInfo, Ack, Ack]
    pong, info, ack1, ack2 = replies
    assert pong.token == 0xDEADBEEF
    assert info.timer_clock_hz == 72_000_000 and info.prescaler == 0 and info.uart_baud == 115_200
    assert info.channels == (0, 1, 2, 3) and info.rotor_rate_mhz == 15_000
    assert info.firmware_version == (1, 0, 0) and info.protocol_version == 1
    assert (ack1.command_type, ack1.command_seq) == (0x83, 12)
    assert (ack2.command_type, ack2.command_seq) == (0x84, 13)
    assert b.firmware.stream == StreamMode.PER_REVOLUTION
    # board-to-host sequence numbers run on without a gap
    seqs = [m.seq for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_gpio_channels_in_device_info():
    replies, _, _ = ask([encode(GetInfo(seq=1))], sensors=6)
    assert replies[0].channels == (0, 1, 2, 3, 0x10, 0x11)


def test_malformed_commands_get_the_right_nack():
    frames = [
        raw_frame(1, 0x81, 5, b"\x01\x02\x03\x04", bad_crc=True),    # damaged: type and seq unknown
        raw_frame(1, 0x99, 6, b""),                                   # unknown type
        raw_frame(1, 0x81, 7, b"\x01\x02"),                           # Ping with 2 payload bytes
        raw_frame(2, 0x81, 8, b"\x01\x02\x03\x04"),                   # protocol version 2
        raw_frame(1, 0x83, 9, b"\x07\xe8\x03"),                       # SetStream sweeps = 7
        raw_frame(1, 0x03, 10, bytes(36)),                            # a Status (of a bad length) ...
        raw_frame(1, 0x03, 12, bytes(32)),                            # ... or a good one, sent to the board
        raw_frame(1, 0x82, 11, b"", length=3),                        # header length disagrees
        b"\x55" * 100 + b"\x00",                                      # garbage longer than any command
    ]
    replies, _, _ = ask(frames)
    assert all(isinstance(m, Nack) for m in replies)
    got = [(m.command_type, m.command_seq, m.reason) for m in replies]
    assert got == [
        (0, 0, NackReason.BAD_FRAME),
        (0x99, 6, NackReason.UNKNOWN_TYPE),
        (0x81, 7, NackReason.BAD_LENGTH),
        (0x81, 8, NackReason.UNSUPPORTED_VERSION),
        (0x83, 9, NackReason.BAD_VALUE),
        (0x03, 10, NackReason.UNKNOWN_TYPE),
        (0x03, 12, NackReason.UNKNOWN_TYPE),
        (0x82, 11, NackReason.BAD_LENGTH),
        (0, 0, NackReason.BAD_FRAME),
    ]


def test_set_stream_off_stops_sweeps_and_status():
    b = board()
    edges = revolution_edges(40)  # 2.7 s of syncs and laser pulses
    packets = run(b, [e for e in edges if e[0] < 14_400_000], 14_400_000)
    b.write(b.now_ps, encode(SetStream(StreamMode.OFF, 0, seq=1)))
    packets += run(b, [e for e in edges if e[0] >= 14_400_000], T0 + 80 * HALF)
    msgs = messages(packets)
    ack = next(i for i, m in enumerate(msgs) if isinstance(m, Ack))
    assert any(isinstance(m, Sweep) for m in msgs[:ack])
    # at most the window already closing when the command landed; then silence for 2.5 s
    assert len(msgs[ack + 1:]) <= 1 and not [m for m in msgs[ack + 1:] if isinstance(m, Status)]
    assert b.firmware.locked  # it still decodes, it just does not send


def test_streaming_is_on_by_default_for_a_host_that_only_listens():
    b = board()
    msgs = messages(run(b, revolution_edges(20), ps(0) + 10 + 80_000_000))
    assert any(isinstance(m, Sweep) for m in msgs) and any(isinstance(m, Status) for m in msgs)


def test_reset_counters_zeroes_all_but_uptime():
    b = board()
    packets = run(b, revolution_edges(40), 80_000_000)
    b.write(b.now_ps, encode(ResetCounters(seq=3)))
    packets += run(b, [], 82_000_000)
    fw = b.firmware
    assert (fw.edges, fw.overwritten, fw.syncs_ok, fw.syncs_rejected, fw.uart_overruns) == (0,) * 5
    packets += run(b, [], 160_000_000)
    msgs = messages(packets)
    ack = next(i for i, m in enumerate(msgs) if isinstance(m, Ack))
    before = [m for m in msgs[:ack] if isinstance(m, Status)][-1]
    after = [m for m in msgs[ack:] if isinstance(m, Status)][0]
    assert before.edges_captured > 0 and before.timer_wraps > 2000
    assert after.edges_captured == 0 and after.syncs_decoded == 0
    assert after.timer_wraps < before.timer_wraps and after.uptime_ticks > before.uptime_ticks


def test_bytes_before_boot_are_ignored_and_later_commands_answered():
    import dataclasses
    from tests.helpers.firmware import quiet_config
    b = board(dataclasses.replace(quiet_config(), usb_out_latency_us=0))
    b.write(0, encode(Ping(1, seq=1)))        # arrives while the chip is still in reset
    packets = run(b, [], 720_000)
    b.write(b.now_ps, encode(Ping(2, seq=2)))
    packets += run(b, [], 7_200_000)
    assert [m.token for m in messages(packets) if isinstance(m, Pong)] == [2]


def test_per_revolution_streaming_sends_both_axes_together():
    b = board()
    packets = run(b, revolution_edges(3), 14_400_000)
    b.write(b.now_ps, encode(SetStream(StreamMode.PER_REVOLUTION, 0, seq=1)))
    items = [e for e in revolution_edges(12) if e[0] > 14_400_000]
    packets += run(b, items, T0 + 24 * HALF)
    msgs = messages(packets)
    ack = next(i for i, m in enumerate(msgs) if isinstance(m, Ack))
    later = [m for m in msgs[ack + 1:] if isinstance(m, Sweep)]
    if later[0].axis == 1:  # the switch came mid-revolution: that elevation sweep goes alone
        later = later[1:]
    assert len(later) >= 8 and len(later) % 2 == 0
    for az, el in zip(later[::2], later[1::2]):
        assert (az.axis, el.axis) == (0, 1) and el.sweep_index == az.sweep_index + 1 and el.seq == az.seq + 1


# The Nack every malformed command kind gets, written from docs/protocol.md §4–§5 (not from the code):
# frame-level damage first (BAD_FRAME, nothing trusted), then version, header length, then whether the
# type is a command this board knows, then its payload length and values.
COMMANDS = {0x81: bytes(4), 0x82: b"", 0x83: b"\x01\x00\x00", 0x84: b""}   # command type: a valid payload
BOARD_TYPES = {0x01: bytes(20) + b"\x01\x00", 0x02: bytes(20), 0x03: bytes(32), 0x04: bytes(4),
               0x05: bytes(3), 0x06: bytes(4), 0x07: bytes(37)}           # board-to-host type: a valid payload


def spec_nack(kind, mtype, seq):
    if kind in ("crc", "cobs", "short", "long"):
        return (0, 0, NackReason.BAD_FRAME)
    reason = {"version": NackReason.UNSUPPORTED_VERSION, "header_length": NackReason.BAD_LENGTH}.get(kind)
    if reason is None:
        if mtype not in COMMANDS:
            reason = NackReason.UNKNOWN_TYPE
        else:
            reason = {"payload": NackReason.BAD_LENGTH, "value": NackReason.BAD_VALUE}[kind]
    return (mtype, seq, reason)


def malformed_kinds():
    """(kind, type, seq, frame) for every way a command can be malformed, for every type it can carry."""
    seq = iter(range(100, 1000))
    cases = [("crc", 0x81, next(seq), raw_frame(1, 0x81, 0, b"\x01\x02\x03\x04", bad_crc=True)),
             ("cobs", 0x82, next(seq), b"\x05\x01\x82\x00"),                   # a code byte past the end
             ("short", 0x82, next(seq), cobs.encode(b"\x01\x82\x01\x00\x00") + b"\x00"),
             ("long", 0x83, next(seq), raw_frame(1, 0x83, 0, bytes(80)))]     # longer than any command
    for mtype, payload in [*COMMANDS.items(), *BOARD_TYPES.items(), (0x99, b""), (0x3F, b"")]:
        variants = [("version", 2, payload, None), ("header_length", 1, payload, len(payload) + 1),
                    ("payload", 1, payload + b"\x00", None)]
        if payload:
            variants.append(("payload", 1, payload[:-1], None))
        if mtype not in COMMANDS:  # a whole valid frame of a type that is no command
            variants.append(("payload", 1, payload, None))
        for kind, version, body, length in variants:
            s = next(seq)
            cases.append((kind, mtype, s, raw_frame(version, mtype, s, body, length=length)))
    s = next(seq)
    cases.append(("value", 0x83, s, raw_frame(1, 0x83, s, b"\x04\x00\x00")))      # SetStream sweeps = 4 (3 is per pulse)
    s = next(seq)
    cases.append(("value", 0x02, s, raw_frame(1, 0x02, s, b"\x02" + bytes(19))))  # a Sweep with axis 2
    return cases


def test_every_malformed_command_gets_the_nack_of_the_spec_from_firmware_and_nack_for():
    from protocol.framing import nack_for, decode_frame, DecodeError
    from protocol.session import BoardSession

    cases = malformed_kinds()
    want = [spec_nack(kind, mtype, seq) for kind, mtype, seq, _ in cases]
    replies = []
    for start in range(0, len(cases), 4):  # the board queues 4 commands; write them in batches
        got, _, _ = ask([frame for *_, frame in cases[start:start + 4]])
        replies += [(m.command_type, m.command_seq, m.reason) for m in got]
    assert replies == want
    for (kind, mtype, seq, frame), expected in zip(cases, want):
        raw = frame[:-1]
        error = decode_frame(raw)
        if isinstance(error, DecodeError):
            decoded = nack_for(error)
            assert (decoded.command_type, decoded.command_seq, decoded.reason) == expected, (kind, mtype)
        nack = BoardSession.receive(raw)
        assert (nack.command_type, nack.command_seq, nack.reason) == expected, (kind, mtype)
    assert len(cases) > 40 and {k for k, *_ in cases} == {"crc", "cobs", "short", "long", "version",
                                                          "header_length", "payload", "value"}


def test_a_held_azimuth_sweep_that_is_never_sent_takes_no_seq():
    # per revolution, the azimuth Sweep waits for the elevation one; when it is dropped unsent (its
    # elevation sync missed, or a SetStream while it waits) it must not leave a gap in the seqs, which the
    # host counts as frames lost on the link
    b = board()
    packets = run(b, revolution_edges(3), 14_400_000)
    b.write(b.now_ps, encode(SetStream(StreamMode.PER_REVOLUTION, 0, seq=1)))
    items = [e for e in revolution_edges(16, skip=(9,)) if e[0] > 14_400_000]  # elevation sync 9 missed
    switch = T0 + 13 * HALF + HALF // 2   # azimuth 12's frame is waiting for elevation 13
    packets += run(b, [e for e in items if e[0] < switch], switch)
    b.write(b.now_ps, encode(SetStream(StreamMode.PER_SWEEP, 0, seq=2)))
    packets += run(b, [e for e in items if e[0] >= switch], T0 + 32 * HALF)
    msgs = messages(packets)
    assert sum(isinstance(m, Ack) for m in msgs) == 2
    seqs = [m.seq for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    azimuth = [m.sweep_index for m in msgs if isinstance(m, Sweep) and m.axis == 0]
    unsent = set(range(azimuth[0], azimuth[-1], 2)) - set(azimuth)
    assert len(unsent) == 2  # the one before the missed elevation sync, the one waiting at the SetStream
