"""Golden vectors (tests/vectors/protocol_v1.json) against the encoder, the decoder and an independent
reference built from docs/protocol.md: a bitwise CRC-32, a byte-by-byte COBS and the field tables."""
import json
from pathlib import Path

import pytest

import protocol
from protocol import Decoder, DeviceInfo, SensorPulse, Sweep, encode

VECTORS = json.loads((Path(__file__).parent / "vectors" / "protocol_v1.json").read_text())


def crc32_reference(data: bytes) -> int:
    """CRC-32/ISO-HDLC bit by bit: reflected poly 0x04C11DB7 (0xEDB88320), init and xorout 0xFFFFFFFF."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def cobs_reference(data: bytes) -> bytes:
    """COBS as in Cheshire & Baker: each zero becomes the distance to the next zero; runs capped at 254."""
    out, group = bytearray(), bytearray()
    for byte in data:
        if byte == 0:
            out += bytes([len(group) + 1]) + group
            group.clear()
        else:
            group.append(byte)
            if len(group) == 254:
                out += b"\xff" + group
                group.clear()
    return bytes(out + bytes([len(group) + 1]) + group)


# Payload layouts, written from the tables of docs/protocol.md: (field, size in bytes), little-endian.
LAYOUT = {
    "DeviceInfo": [("fw_major", 1), ("fw_minor", 1), ("fw_patch", 1), ("protocol_version", 1),
                   ("timer_clock_hz", 4), ("prescaler", 4), ("rotor_rate_mhz", 4), ("uart_baud", 4), ("n", 1)],
    "Sweep": [("axis", 1), ("base_station", 1), ("n", 1), ("flags", 1), ("sweep_index", 4), ("sync_tick", 8),
              ("period_ticks", 4)],
    "Status": [("edges_captured", 4), ("captures_overwritten", 4), ("syncs_decoded", 4), ("syncs_rejected", 4),
               ("uart_overruns", 4), ("timer_wraps", 4), ("uptime_ticks", 8)],
    "Ping": [("token", 4)], "Pong": [("token", 4)], "GetInfo": [], "ResetCounters": [],
    "SetStream": [("sweeps", 1), ("status_interval_ms", 2)],
    "Ack": [("command_type", 1), ("command_seq", 2)],
    "Nack": [("command_type", 1), ("command_seq", 2), ("reason", 1)],
    # v1.2 (§3.9, §3.10); Crossing's axis and station share one byte, "where"
    "SweepStart": [("axis", 1), ("base_station", 1), ("sweep_index", 4), ("sync_tick", 8), ("period_ticks", 4)],
    "Crossing": [("sensor", 1), ("where", 1), ("flags", 1), ("sweep_index", 2), ("rise", 4), ("width", 2)],
}
TYPE_CODE = {"DeviceInfo": 0x01, "Sweep": 0x02, "Status": 0x03, "Pong": 0x04, "Ack": 0x05, "Nack": 0x06,
             "BaseStationInfo": 0x07, "SweepStart": 0x08, "Crossing": 0x09, "Ping": 0x81, "GetInfo": 0x82, "SetStream": 0x83, "ResetCounters": 0x84}
# v1.1's BaseStationInfo: u8 base_station, u32 rotor_rate_mhz, then signed i32 fields (§3.8)
SIGNED_I32 = ("r1_offset_um", "r2_offset_um", "r1_tilt_urad", "r2_tilt_urad")


def reference_frame(kind: str, fields: dict) -> bytes:
    values = dict(fields)
    if kind == "DeviceInfo":
        values.update(fw_major=fields["firmware_version"][0], fw_minor=fields["firmware_version"][1],
                      fw_patch=fields["firmware_version"][2], n=len(fields["channels"]))
    if kind == "Sweep":
        values["n"] = len(fields["pulses"])
    if kind == "Crossing":
        values["where"] = fields["axis"] + 2 * fields["base_station"]
    if kind == "BaseStationInfo":
        signed = [v for name in SIGNED_I32 for v in (fields[name] if isinstance(fields[name], list) else [fields[name]])]
        payload = bytes([fields["base_station"]]) + fields["rotor_rate_mhz"].to_bytes(4, "little") + \
            b"".join(v.to_bytes(4, "little", signed=True) for v in signed)
    else:
        payload = b"".join(values[name].to_bytes(size, "little") for name, size in LAYOUT[kind])
    if kind == "DeviceInfo":
        payload += bytes(fields["channels"])
    if kind == "Sweep":
        payload += b"".join(r.to_bytes(4, "little") + f.to_bytes(4, "little") + bytes([fl])
                            for r, f, fl in fields["pulses"])
    header = bytes([1, TYPE_CODE[kind]]) + fields["seq"].to_bytes(2, "little") + \
        fields["device"].to_bytes(2, "little") + len(payload).to_bytes(2, "little")
    body = header + payload
    return cobs_reference(body + crc32_reference(body).to_bytes(4, "little")) + b"\x00"


def message_of(vector: dict):
    cls = getattr(protocol, vector["type"])
    fields = dict(vector["fields"])
    if cls is Sweep:
        fields["pulses"] = tuple(SensorPulse(*p) for p in fields["pulses"])
    if cls is DeviceInfo:
        fields["firmware_version"] = tuple(fields["firmware_version"])
        fields["channels"] = tuple(fields["channels"])
    if cls is protocol.BaseStationInfo:
        fields["r1_offset_um"], fields["r2_offset_um"] = tuple(fields["r1_offset_um"]), tuple(fields["r2_offset_um"])
    return cls(**fields)


def test_references_match_their_published_check_values():
    assert crc32_reference(b"123456789") == 0xCBF43926  # the CRC catalogue's check value
    # Wikipedia's COBS examples (without the delimiter).
    assert cobs_reference(b"\x00") == bytes.fromhex("0101")
    assert cobs_reference(b"\x00\x00") == bytes.fromhex("010101")
    assert cobs_reference(bytes.fromhex("11220033")) == bytes.fromhex("0311220233")
    assert cobs_reference(bytes.fromhex("11223344")) == bytes.fromhex("0511223344")
    assert cobs_reference(bytes.fromhex("11000000")) == bytes.fromhex("0211010101")
    assert cobs_reference(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255)) + b"\x01"


def test_ping_vector_as_derived_by_hand_in_the_doc():
    # docs/protocol.md, "Worked example": header, payload, CRC and COBS groups written out by hand.
    body = bytes.fromhex("01 81 0200 0700 0400" "0100ED5E")
    assert crc32_reference(body) == 0x1C016D5A
    frame = bytes.fromhex("04 018102 02 07 02 04 02 01 07 ED5E5A6D011C 00")
    assert cobs_reference(body + bytes.fromhex("5A6D011C")) + b"\x00" == frame
    assert encode(protocol.Ping(0x5EED0001, seq=2, device=7)) == frame
    assert Decoder().feed(frame) == [protocol.Ping(0x5EED0001, seq=2, device=7)]
    assert VECTORS["messages"][0]["hex"] == frame.hex()


def test_crossing_vector_as_derived_by_hand_in_the_doc():
    # docs/protocol.md §3.10's worked example: the body's bytes written out by hand, the CRC by zlib's
    # published algorithm (the bit-wise reference), the COBS groups by hand.
    body = bytes.fromhex("01 09 0001 0700 0B00" "02 07 03 E903 C0270900 E001")
    assert crc32_reference(body) == 0x3F7BAB08
    frame = bytes.fromhex("03 0109 03 0107 02 0B 09 020703E903C02709 07 E00108AB7B3F 00")
    assert cobs_reference(body + bytes.fromhex("08AB7B3F")) + b"\x00" == frame
    crossing = protocol.Crossing(sensor=2, axis=1, base_station=3, flags=protocol.PulseFlags.SEEN | protocol.PulseFlags.MULTIPLE,
                                 sweep_index=1001, rise=600_000, width=480, seq=0x0100, device=7)
    assert encode(crossing) == frame and len(frame) == 25  # the doc's 25 bytes on the wire
    assert Decoder().feed(frame) == [crossing]
    start = bytes.fromhex("01 08 0101 0700 1200" "01 03 E9030000 9A78563412000000 003E4900")
    assert crc32_reference(start) == 0x1001BA23 and len(start) + 4 == 30
    assert encode(protocol.SweepStart(1, 3, 1001, 0x123456789A, 4_800_000, seq=0x0101, device=7)) == \
        cobs_reference(start + bytes.fromhex("23BA0110")) + b"\x00"


def test_v12_values_out_of_range_are_value_errors():
    def frame(kind, payload):
        header = bytes([1, kind, 1, 0, 7, 0, len(payload), 0])
        return cobs_reference(header + payload + crc32_reference(header + payload).to_bytes(4, "little")) + b"\x00"
    crossing = bytes([2, 0x08, 1, 0, 0, 1, 0, 0, 0, 5, 0])           # station bits say 4: bit 3 set
    start = bytes([2, 0]) + bytes(16)                                  # axis 2
    for data, cause in ((frame(0x09, crossing), "value"), (frame(0x08, start), "value"),
                        (frame(0x09, crossing[:10]), "payload"), (frame(0x08, start + b"\x00"), "payload")):
        (error,) = Decoder().feed(data)
        assert isinstance(error, protocol.DecodeError) and error.cause.value == cause, (data.hex(), error)


@pytest.mark.parametrize("vector", VECTORS["messages"], ids=lambda v: v["name"])
def test_message_vector(vector):
    frame = bytes.fromhex(vector["hex"])
    message = message_of(vector)
    assert reference_frame(vector["type"], vector["fields"]) == frame
    assert encode(message) == frame
    assert Decoder().feed(frame) == [message]


@pytest.mark.parametrize("vector", VECTORS["errors"], ids=lambda v: v["name"])
def test_error_vector(vector):
    (error,) = Decoder().feed(bytes.fromhex(vector["hex"]))
    assert isinstance(error, protocol.DecodeError)
    assert error.cause.value == vector["cause"]
    assert error.size == len(vector["hex"]) // 2


def test_every_message_type_has_a_vector():
    assert {v["type"] for v in VECTORS["messages"]} == set(TYPE_CODE)


def test_frames_quoted_in_the_doc_are_golden_vectors():
    import re
    doc = (Path(__file__).parents[2] / "docs" / "protocol.md").read_text()
    known = {v["hex"] for v in VECTORS["messages"] + VECTORS["errors"]}
    quoted = [m.replace(" ", "").lower() for m in re.findall(r"`((?:[0-9A-F]{2} ){12,}00)`", doc)]
    example = doc[doc.index("5. Append the delimiter"):doc.index("The test suite rebuilds")]
    sweep = doc[doc.index("wire     "):]
    sweep = sweep[:sweep.index("```")]
    quoted += ["".join(re.findall(r"\b[0-9A-F]{2}\b", text)).lower() for text in (example, sweep)]
    assert len(quoted) == 11 and set(quoted) <= known


def crc8_reference(data: bytes) -> int:
    """CRC-8 as docs/architecture.md gives it: polynomial x^8 + x^2 + x + 1 (0x07), init 0, MSB first, by long division."""
    register = 0
    for bit in [(byte >> (7 - i)) & 1 for byte in data for i in range(8)] + [0] * 8:
        register = (register << 1) | bit
        if register & 0x100:
            register ^= 0x107
    return register


@pytest.mark.parametrize("vector", VECTORS["broadcast"], ids=lambda v: v["name"])
def test_broadcast_vector(vector):
    from protocol import broadcast

    f = vector["fields"]
    payload = bytes.fromhex(vector["payload_hex"])
    # written from the broadcast table: big-endian, offsets in 20 um and tilts in 10 urad (i16)
    reference = bytes([1, f["station_id"]]) + round(f["rotor_rate_hz"] * 1000).to_bytes(4, "big") + b"".join(
        round(v / 20e-6).to_bytes(2, "big", signed=True) for v in f["offset_r1_m"] + f["offset_r2_m"]) + b"".join(
        round(v / 10e-6).to_bytes(2, "big", signed=True) for v in (f["tilt_r1_rad"], f["tilt_r2_rad"]))
    assert crc8_reference(b"123456789") == 0xF4  # the CRC catalogue's check value of CRC-8/SMBUS
    assert payload == reference + bytes([crc8_reference(reference)])
    assert broadcast.encode_payload(f["station_id"], f["rotor_rate_hz"], f["offset_r1_m"], f["offset_r2_m"],
                                    f["tilt_r1_rad"], f["tilt_r2_rad"]) == payload
    bits = [int(b) for b in vector["bits"]]
    assert bits == [0] * 16 + [1] + [b for byte in payload for b in [*map(int, f"{byte:08b}"), 1]]
    assert broadcast.frame_bits(payload) == bits and len(bits) == broadcast.FRAME_BITS
    forwarded = vector["forwarded"]
    assert broadcast.decode_payload(payload) == protocol.BaseStationInfo(
        forwarded["base_station"], forwarded["rotor_rate_mhz"], tuple(forwarded["r1_offset_um"]),
        tuple(forwarded["r2_offset_um"]), forwarded["r1_tilt_urad"], forwarded["r2_tilt_urad"])
    damaged = bytearray(payload)
    damaged[9] ^= 0x10
    assert broadcast.decode_payload(bytes(damaged)) is None  # the CRC-8 catches it
    version_2 = b"\x02" + payload[1:-1]
    assert broadcast.decode_payload(version_2 + bytes([crc8_reference(version_2)])) is None  # intact, unknown version


def test_the_broadcast_carries_the_world_configs_whole_range_and_refuses_more():
    from protocol import broadcast

    # the world config allows axis offsets of ±0.5 m and fan tilts of ±0.2 rad (emulator/config.py)
    payload = broadcast.encode_payload(3, 60.0, (0.5, -0.5, 0.0), (0.0, 0.0, -0.035), 0.2, -0.2)
    assert broadcast.decode_payload(payload) == protocol.BaseStationInfo(
        3, 60_000, (500_000, -500_000, 0), (0, 0, -35_000), 200_000, -200_000)
    with pytest.raises(ValueError, match="axis offset"):
        broadcast.encode_payload(0, 15.0, (0.7, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
