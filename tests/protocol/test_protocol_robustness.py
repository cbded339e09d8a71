"""Bad input: the decoder never raises, never invents a message, names each cause, and loses only
the frames that were damaged."""
import dataclasses
import struct

import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

import protocol
from protocol import DecodeError, Decoder, ErrorCause, Nack, NackReason, Ping, Status, encode, nack_for, seq_gap
from protocol.conformance import raw_frame
from protocol.framing import MAX_ENCODED, MAX_PAYLOAD
from tests.helpers.protocol_strategies import any_message, small_message

PING = Ping(0x5EED0001, seq=2, device=7)


def messages_of(items):
    return [item for item in items if not isinstance(item, DecodeError)]


def errors_of(items):
    return [item for item in items if isinstance(item, DecodeError)]


corruption = st.lists(st.tuples(st.sampled_from(["flip", "drop", "insert"]), st.floats(0, 1, exclude_max=True),
                                st.integers(1, 255)), min_size=1, max_size=6)


@given(st.lists(small_message, min_size=1, max_size=12), corruption, st.integers(1, 64))
@settings(max_examples=300, deadline=None)
def test_corruption_never_yields_a_false_message_and_loses_only_damaged_frames(messages, ops, feed_size):
    messages = [dataclasses.replace(m, seq=i) for i, m in enumerate(messages)]  # seq tells them apart
    frames = [encode(m) for m in messages]
    stream = [(byte, i) for i, frame in enumerate(frames) for byte in frame]  # (byte, frame it belongs to)
    damaged = set()
    for op, where, value in ops:
        pos = int(where * len(stream))
        damaged.add(stream[pos][1])
        if op == "flip":
            stream[pos] = (stream[pos][0] ^ value, stream[pos][1])
        elif op == "drop":
            del stream[pos]
        else:
            stream.insert(pos, (value - 1, stream[pos][1]))  # value - 1: zeros are inserted too
        if not stream:
            break
    data = bytes(byte for byte, _ in stream)
    decoder, out = Decoder(), []
    for start in range(0, len(data), feed_size):
        out += decoder.feed(data[start:start + feed_size])
    decoded = messages_of(out)
    # No false message: each decoded message is one that was sent, in the order sent.
    assert all(m == messages[m.seq] for m in decoded)
    assert [m.seq for m in decoded] == sorted({m.seq for m in decoded})
    # Only damaged frames are lost: every frame none of whose bytes (delimiter included) was touched
    # comes out, even when the frame before it lost its delimiter.
    assert {m.seq for m in decoded} >= set(range(len(messages))) - damaged


@given(st.binary(max_size=3000), st.integers(1, 500))
@settings(max_examples=200, deadline=None)
def test_garbage_never_raises_and_resynchronises(garbage, feed_size):
    decoder, out = Decoder(), []
    data = garbage + b"\x00" + encode(PING)
    for start in range(0, len(data), feed_size):
        out += decoder.feed(data[start:start + feed_size])
    assert out[-1] == PING
    assert all(isinstance(e, DecodeError) and e.detail for e in out[:-1] if e != PING)


def single(data: bytes) -> DecodeError:
    (item,) = Decoder().feed(data)
    assert isinstance(item, DecodeError)
    return item


def test_bad_crc_is_named_and_sized():
    frame = raw_frame(0x81, 2, struct.pack("<I", 1), crc_xor=1)
    error = single(frame)
    assert (error.cause, error.size, error.type, error.seq) == (ErrorCause.CRC, len(frame), None, None)


def test_truncated_frame_is_too_short_or_crc():
    frame = encode(PING)
    assert single(cobs.encode(bytes(11)) + b"\x00").cause is ErrorCause.TOO_SHORT
    for cut in range(1, len(frame) - 1):  # a COBS group cut short, or a body whose CRC no longer holds
        assert single(frame[:cut] + b"\x00").cause in (ErrorCause.COBS, ErrorCause.TOO_SHORT, ErrorCause.CRC)


def test_wrong_length_field_names_both_lengths():
    error = single(raw_frame(0x81, 9, struct.pack("<I", 1), length=3))
    assert error.cause is ErrorCause.LENGTH and (error.type, error.seq) == (0x81, 9)
    assert "3" in error.detail and "4" in error.detail


def test_unknown_type_and_newer_version_keep_type_and_seq():
    error = single(raw_frame(0x7E, 3, b"xyz"))
    assert (error.cause, error.type, error.seq) == (ErrorCause.UNKNOWN_TYPE, 0x7E, 3) and "0x7e" in error.detail
    # A newer version is reported as such even when its payload layout differs from v1's.
    error = single(raw_frame(0x81, 4, b"\x01\x02\x03\x04\x05\x06", version=2))
    assert (error.cause, error.type, error.seq) == (ErrorCause.VERSION, 0x81, 4) and "version 2" in error.detail


def test_payload_that_does_not_fit_its_type():
    assert single(raw_frame(0x83, 1, b"\x01\x02")).cause is ErrorCause.PAYLOAD
    assert single(raw_frame(0x03, 1, bytes(39))).cause is ErrorCause.PAYLOAD  # Status is 40 bytes
    sweep = struct.pack("<BBBBIQI", 0, 0, 2, 0, 1, 2, 3) + bytes(9)  # says 2 pulses, holds 1
    assert single(raw_frame(0x02, 1, sweep)).cause is ErrorCause.PAYLOAD
    error = single(raw_frame(0x83, 1, struct.pack("<BH", 4, 10)))
    assert error.cause is ErrorCause.VALUE and "sweeps is 4" in error.detail
    assert single(raw_frame(0x02, 1, struct.pack("<BBBBIQI", 2, 0, 0, 0, 1, 2, 3))).cause is ErrorCause.VALUE


def test_oversize_is_bounded_and_followed_by_the_next_frame():
    decoder = Decoder()
    out = []
    for _ in range(100):  # 100 kB without a delimiter, fed in pieces
        out += decoder.feed(b"\x07" * 1000)
        assert len(decoder._tail) <= MAX_ENCODED
    out += decoder.feed(b"\x00" + encode(PING))
    assert [e.cause for e in errors_of(out)] == [ErrorCause.OVERSIZE] and out[0].size == 100_001
    assert out[-1] == PING


def test_intact_frame_at_the_end_of_an_oversize_run_is_recovered():
    out = Decoder().feed(b"\x07" * 5000 + encode(PING))
    assert [type(i) for i in out] == [DecodeError, Ping] and out[0].cause is ErrorCause.OVERSIZE
    assert out[0].size == 5000


def test_long_runs_of_zeros_are_only_delimiters():
    assert Decoder().feed(b"\x00" * 100_000 + encode(PING) + b"\x00" * 1000) == [PING]


def test_lost_delimiter_loses_only_the_damaged_frame():
    first = bytearray(encode(Status(1, seq=1)))
    first[4] ^= 0x40
    out = Decoder().feed(bytes(first[:-1]) + encode(PING))  # damaged and without its delimiter
    assert messages_of(out) == [PING]
    (error,) = errors_of(out)
    assert error.cause in (ErrorCause.CRC, ErrorCause.COBS) and error.size == len(first) - 1


def test_decoder_never_raises_on_any_byte_value():
    assert all(isinstance(i, DecodeError) for i in Decoder().feed(bytes(range(256)) * 4 + b"\x00"))


@given(any_message)
@settings(max_examples=50, deadline=None)
def test_one_bit_flip_anywhere_is_never_accepted(message):
    frame = encode(message)
    for bit in range(0, len(frame) * 8, 7):
        damaged = bytearray(frame)
        damaged[bit // 8] ^= 1 << (bit % 8)
        assert message not in messages_of(Decoder().feed(bytes(damaged) + b"\x00")) or damaged == frame


def test_encode_rejects_out_of_range_fields_with_a_clear_error():
    with pytest.raises(ValueError, match="Status has a field out of its wire range"):
        encode(Status(-1))
    with pytest.raises(ValueError, match="Ping has a field out of its wire range"):
        encode(Ping(1, device=70_000))
    too_many = protocol.Sweep(0, 0, 0, 0, (protocol.NOT_SEEN,) * 112)
    with pytest.raises(ValueError, match=f"at most {MAX_PAYLOAD}"):
        encode(too_many)


@pytest.mark.parametrize("frame, reason, echoed", [
    (raw_frame(0x81, 5, b"\x00\x00\x00\x00", crc_xor=1), NackReason.BAD_FRAME, (0, 0)),
    (b"\x03\x01", NackReason.BAD_FRAME, (0, 0)),
    (raw_frame(0x83, 5, b"\x00\x00"), NackReason.BAD_LENGTH, (0x83, 5)),
    (raw_frame(0x81, 5, b"\x00\x00\x00\x00", length=2), NackReason.BAD_LENGTH, (0x81, 5)),
    (raw_frame(0x83, 5, b"\x09\x00\x00"), NackReason.BAD_VALUE, (0x83, 5)),
    (raw_frame(0xBF, 5, b""), NackReason.UNKNOWN_TYPE, (0xBF, 5)),
    (raw_frame(0x82, 5, b"", version=3), NackReason.UNSUPPORTED_VERSION, (0x82, 5)),
])
def test_nack_for_each_kind_of_bad_command(frame, reason, echoed):
    (error,) = Decoder().feed(frame if frame.endswith(b"\x00") else frame + b"\x00")
    assert nack_for(error, seq=9, device=7) == Nack(*echoed, reason, seq=9, device=7)


def test_seq_gap_wraps():
    assert seq_gap(4, 5) == 0 and seq_gap(65535, 0) == 0 and seq_gap(65534, 1) == 2 and seq_gap(3, 3) == 0xFFFF


def test_is_command():
    assert protocol.is_command(Ping(1)) and not protocol.is_command(protocol.Pong(1))


def test_a_frame_over_the_payload_limit_is_refused_even_with_a_valid_crc():
    pulses = struct.pack("<IIB", 1, 2, 1) * 200  # 200 sensors: 1820 payload bytes > MAX_PAYLOAD
    frame = raw_frame(0x02, 1, struct.pack("<BBBBIQI", 0, 0, 200, 0, 1, 2, 3) + pulses)
    (error,) = Decoder().feed(frame)
    assert error.cause is ErrorCause.OVERSIZE and error.size == len(frame)
