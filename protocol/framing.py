"""Protocol v1 framing, sans-I/O: messages to frames, and a decoder from bytes to messages.

A frame on the wire is COBS(header + payload + CRC-32) followed by one 0x00 delimiter.
The header is version u8, type u8, seq u16, device u16, payload length u16, little-endian;
the CRC is CRC-32/ISO-HDLC (zlib.crc32) over header and payload, little-endian.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from enum import Enum

from cobs import cobs

from .messages import MESSAGE_CLASSES, PROTOCOL_VERSION, Message, PayloadError

HEADER = struct.Struct("<BBHHH")
CRC = struct.Struct("<I")
MAX_PAYLOAD = 1024
MAX_FRAME = HEADER.size + MAX_PAYLOAD + CRC.size           # decoded bytes
MAX_ENCODED = MAX_FRAME + MAX_FRAME // 254 + 1             # COBS worst case, without delimiter
MIN_FRAME = HEADER.size + CRC.size


def encode(message: Message) -> bytes:
    """One complete frame for ``message``, delimiter included."""
    payload = message.pack()
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"{type(message).__name__} payload is {len(payload)} bytes, at most {MAX_PAYLOAD} allowed")
    body = HEADER.pack(PROTOCOL_VERSION, message.TYPE, message.seq & 0xFFFF, message.device & 0xFFFF,
                       len(payload)) + payload
    return cobs.encode(body + CRC.pack(zlib.crc32(body))) + b"\x00"


class ErrorCause(Enum):
    """Why the decoder dropped a frame."""

    COBS = "cobs"                  # the bytes between delimiters are not valid COBS
    TOO_SHORT = "too_short"        # fewer bytes than a header and a CRC
    CRC = "crc"                    # CRC-32 mismatch: damaged in transit
    LENGTH = "length"              # header's payload length disagrees with the frame
    VERSION = "version"            # a protocol version this decoder does not speak
    UNKNOWN_TYPE = "unknown_type"  # an intact frame of a type this version does not define
    PAYLOAD = "payload"            # an intact frame whose payload does not fit its type
    OVERSIZE = "oversize"          # no delimiter within MAX_ENCODED bytes


@dataclass(frozen=True, slots=True)
class DecodeError:
    """A dropped frame: its cause, how many wire bytes were dropped, and a human-readable detail."""

    cause: ErrorCause
    size: int
    detail: str = ""
    type: int | None = None  # the header's type, when the header was intact
    seq: int | None = None


class Decoder:
    """Bytes in, messages and DecodeError events out; never raises, never blocks."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._discarding = 0  # bytes dropped so far of an oversize frame

    def feed(self, data: bytes) -> list[Message | DecodeError]:
        """Decode every frame completed by ``data``, in order; keep the unfinished tail."""
        out: list[Message | DecodeError] = []
        buffer = self._buffer
        buffer += data
        start = 0
        while True:
            end = buffer.find(0, start)
            if end < 0:
                break
            if self._discarding:
                size = self._discarding + end - start + 1
                out.append(DecodeError(ErrorCause.OVERSIZE, size,
                                       f"frame of {size} bytes exceeds the {MAX_ENCODED}-byte limit"))
                self._discarding = 0
            elif end - start > MAX_ENCODED:
                size = end - start + 1
                out.append(DecodeError(ErrorCause.OVERSIZE, size,
                                       f"frame of {size} bytes exceeds the {MAX_ENCODED}-byte limit"))
            elif end > start:  # empty frames (runs of zeros) are only delimiters
                out.append(decode_frame(bytes(buffer[start:end])))
            start = end + 1
        del buffer[:start]
        if len(buffer) > MAX_ENCODED:  # bound the buffer: drop the oversize frame as it streams in
            self._discarding += len(buffer)
            buffer.clear()
        return out


def decode_frame(raw: bytes) -> Message | DecodeError:
    """Decode one frame's COBS bytes (without delimiter) into a message or a DecodeError."""
    try:
        body = cobs.decode(raw)
    except cobs.DecodeError as exc:
        return DecodeError(ErrorCause.COBS, len(raw) + 1, str(exc))
    if len(body) < MIN_FRAME:
        return DecodeError(ErrorCause.TOO_SHORT, len(raw) + 1,
                           f"{len(body)} bytes, at least {MIN_FRAME} needed")
    if zlib.crc32(memoryview(body)[:-4]) != CRC.unpack_from(body, len(body) - 4)[0]:
        return DecodeError(ErrorCause.CRC, len(raw) + 1, "CRC-32 mismatch")
    version, mtype, seq, device, length = HEADER.unpack_from(body)
    if length != len(body) - MIN_FRAME:
        return DecodeError(ErrorCause.LENGTH, len(raw) + 1,
                           f"header says {length} payload bytes, frame holds {len(body) - MIN_FRAME}",
                           mtype, seq)
    if version != PROTOCOL_VERSION:
        return DecodeError(ErrorCause.VERSION, len(raw) + 1,
                           f"protocol version {version}, this decoder speaks {PROTOCOL_VERSION}", mtype, seq)
    cls = MESSAGE_CLASSES.get(mtype)
    if cls is None:
        return DecodeError(ErrorCause.UNKNOWN_TYPE, len(raw) + 1, f"unknown message type 0x{mtype:02x}",
                           mtype, seq)
    try:
        return cls.unpack(body[HEADER.size:-4], seq, device)
    except PayloadError as exc:
        return DecodeError(ErrorCause.PAYLOAD, len(raw) + 1, str(exc), mtype, seq)
