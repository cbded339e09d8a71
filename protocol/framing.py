"""Protocol v1 framing, sans-I/O: messages to frames, and a decoder from bytes to messages.

A frame on the wire is COBS(header + payload + CRC-32) followed by one 0x00 delimiter.
The header is version u8, type u8, seq u16, device u16, payload length u16, little-endian;
the CRC is CRC-32/ISO-HDLC (zlib.crc32) over header and payload, little-endian (docs/protocol.md).
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from enum import Enum

from cobs import cobs

from .messages import (COMMAND_FLAG, MESSAGE_CLASSES, PROTOCOL_VERSION, PULSE_SIZE, SWEEP_HEAD_SIZE, Axis,
                       Message, MessageType, Nack, NackReason, PayloadError, PayloadValueError)

HEADER = struct.Struct("<BBHHH")
CRC = struct.Struct("<I")
MAX_PAYLOAD = 1024
MAX_FRAME = HEADER.size + MAX_PAYLOAD + CRC.size           # decoded bytes
MAX_ENCODED = MAX_FRAME + MAX_FRAME // 254 + 1             # COBS worst case, without delimiter
MIN_FRAME = HEADER.size + CRC.size
# A board needs to hold only commands: a longer frame (COBS bytes before the delimiter) is BAD_FRAME.
# The longest v1 command, a Ping, is 17; the rest is room for commands of later revisions.
MAX_COMMAND_FRAME = 64
# zlib.crc32 over data followed by its own little-endian CRC-32 is always this constant, so one call
# checks a frame without slicing off its CRC.
CRC_RESIDUE = 0x2144DF1C
_VERSION_BYTE = bytes([PROTOCOL_VERSION])
_SWEEP_TYPE = int(MessageType.SWEEP)


def encode(message: Message) -> bytes:
    """One complete frame for ``message``, delimiter included; ``seq`` is taken modulo 2**16."""
    try:
        payload = message.pack()
        if len(payload) > MAX_PAYLOAD:
            raise ValueError(f"{type(message).__name__} payload is {len(payload)} bytes, "
                             f"at most {MAX_PAYLOAD} allowed")
        body = HEADER.pack(PROTOCOL_VERSION, message.TYPE, message.seq & 0xFFFF, message.device, len(payload))
    except struct.error as exc:
        raise ValueError(f"{type(message).__name__} has a field out of its wire range: {exc} "
                         f"(see docs/protocol.md for each field's type)") from None
    body += payload
    return cobs.encode(body + CRC.pack(zlib.crc32(body))) + b"\x00"


class ErrorCause(Enum):
    """Why the decoder dropped a frame."""

    COBS = "cobs"                  # the bytes between delimiters are not valid COBS
    TOO_SHORT = "too_short"        # fewer bytes than a header and a CRC
    CRC = "crc"                    # CRC-32 mismatch: damaged in transit
    LENGTH = "length"              # header's payload length disagrees with the frame
    VERSION = "version"            # a protocol version this decoder does not speak
    UNKNOWN_TYPE = "unknown_type"  # an intact frame of a type this version does not define
    PAYLOAD = "payload"            # an intact frame whose payload length does not fit its type
    OVERSIZE = "oversize"          # no delimiter within MAX_ENCODED bytes
    VALUE = "value"                # an intact payload of the right length with a value its field forbids


@dataclass(frozen=True, slots=True)
class DecodeError:
    """A dropped frame: its cause, how many wire bytes were dropped, and a human-readable detail."""

    cause: ErrorCause
    size: int
    detail: str = ""
    type: int | None = None  # the header's type, when the header was intact
    seq: int | None = None


class Decoder:
    """Bytes in, messages and DecodeError events out; never raises, never blocks.

    ``raw_sweeps``: each Sweep frame comes out undecoded, as a tuple ``(payload, seq, device)`` whose
    payload has passed every check Sweep.unpack makes (its length for its pulse count, the axis), for a
    caller that reads the pulses itself (the host pipeline's steady path) and ``Sweep.unpack(*it)`` else.
    Everything else (other types, damaged frames, their order) is as without it.
    """

    def __init__(self, *, raw_sweeps: bool = False) -> None:
        self._tail = b""   # the unfinished frame's last bytes, at most MAX_ENCODED
        self._dropped = 0  # bytes of the unfinished frame dropped to keep the buffer bounded
        self.raw_sweeps = raw_sweeps

    def feed(self, data: bytes) -> list[Message | DecodeError]:
        """Decode every frame completed by ``data``, in order; keep the unfinished tail."""
        chunks = (self._tail + bytes(data)).split(b"\x00")
        tail = chunks.pop()
        dropped = self._dropped
        out: list[Message | DecodeError] = []
        # The loop is the hot path: a valid frame is decoded inline; anything else goes to _reject.
        classes = MESSAGE_CLASSES
        cobs_decode = cobs.decode
        crc32 = zlib.crc32
        header = HEADER.unpack_from
        append = out.append
        raw = _SWEEP_TYPE if self.raw_sweeps else -1
        for chunk in chunks:
            if dropped:
                out += _reject(chunk, dropped)
                dropped = 0
                continue
            if not chunk:
                continue  # runs of zeros are only delimiters
            if len(chunk) > MAX_ENCODED:
                out += _reject(chunk)
                continue
            try:
                body = cobs_decode(chunk)
            except cobs.DecodeError:
                out += _reject(chunk)
                continue
            if len(body) >= MIN_FRAME and crc32(body) == CRC_RESIDUE:
                version, mtype, seq, device, length = header(body)
                cls = classes.get(mtype)
                if version == PROTOCOL_VERSION and length == len(body) - MIN_FRAME and cls is not None:
                    # Sweep.unpack's checks: the head, the length for the pulse count (body[10]), the axis (body[8])
                    if mtype == raw and length >= SWEEP_HEAD_SIZE and length == SWEEP_HEAD_SIZE + \
                            PULSE_SIZE * body[10] and body[8] <= Axis.ELEVATION:
                        append((body[8:-4], seq, device))
                        continue
                    try:
                        append(cls.unpack(body[8:-4], seq, device))
                        continue
                    except PayloadError:
                        pass
            out += _reject(chunk)
        if len(tail) > MAX_ENCODED:  # bound the buffer, keeping the bytes a frame could still start in
            dropped += len(tail) - MAX_ENCODED
            tail = tail[-MAX_ENCODED:]
        self._tail, self._dropped = tail, dropped
        return out

    @property
    def unfinished_bytes(self) -> int:
        """Bytes received since the last delimiter (the frame in progress), those dropped to bound it included;
        more than MAX_ENCODED means that frame is already known to be oversize."""
        return len(self._tail) + self._dropped


def _oversize(size: int) -> DecodeError:
    return DecodeError(ErrorCause.OVERSIZE, size, f"frame of {size} bytes exceeds the {MAX_ENCODED}-byte limit")


def _reject(chunk: bytes, dropped: int = 0) -> list[Message | DecodeError]:
    """The events for one chunk that is not a valid frame, recovering an intact frame at its end.

    When a delimiter is lost, a damaged frame and the intact one after it arrive as one chunk; the
    intact frame is then a suffix that starts with a COBS code byte followed by the version byte.
    ``dropped`` counts bytes of the chunk already discarded before it (an oversize frame).
    """
    if dropped or len(chunk) > MAX_ENCODED:
        error = _oversize(dropped + len(chunk) + 1)
        first = max(0 if dropped else 1, len(chunk) - MAX_ENCODED)
    else:
        error = decode_frame(chunk)
        if error.cause not in (ErrorCause.COBS, ErrorCause.CRC):
            return [error]
        first = 1
    start = chunk.find(_VERSION_BYTE, first + 1)
    while start > 0 and len(chunk) - start >= MIN_FRAME:
        recovered = decode_frame(chunk[start - 1:])
        if not isinstance(recovered, DecodeError):
            skipped = dropped + start - 1
            return [DecodeError(error.cause, skipped, f"{error.detail}; the {skipped} bytes before an intact "
                                                      f"frame in the same chunk were dropped"), recovered]
        start = chunk.find(_VERSION_BYTE, start + 1)
    return [error]


def decode_frame(raw: bytes) -> Message | DecodeError:
    """Decode one frame's COBS bytes (without delimiter) into a message or a DecodeError.

    Checks run in the order of docs/protocol.md: COBS, size, CRC, version, length, type, payload.
    """
    size = len(raw) + 1
    if size - 1 > MAX_ENCODED:
        return _oversize(size)
    try:
        body = cobs.decode(raw)
    except cobs.DecodeError as exc:
        return DecodeError(ErrorCause.COBS, size, f"invalid COBS: {exc}")
    if len(body) < MIN_FRAME:
        return DecodeError(ErrorCause.TOO_SHORT, size, f"{len(body)} bytes, at least {MIN_FRAME} needed")
    if zlib.crc32(body) != CRC_RESIDUE:
        return DecodeError(ErrorCause.CRC, size, "CRC-32 mismatch")
    version, mtype, seq, device, length = HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        return DecodeError(ErrorCause.VERSION, size,
                           f"protocol version {version}, this decoder speaks {PROTOCOL_VERSION}", mtype, seq)
    if length != len(body) - MIN_FRAME:
        return DecodeError(ErrorCause.LENGTH, size,
                           f"header says {length} payload bytes, frame holds {len(body) - MIN_FRAME}", mtype, seq)
    cls = MESSAGE_CLASSES.get(mtype)
    if cls is None:
        return DecodeError(ErrorCause.UNKNOWN_TYPE, size, f"unknown message type 0x{mtype:02x}", mtype, seq)
    try:
        return cls.unpack(body[HEADER.size:-4], seq, device)
    except PayloadValueError as exc:
        return DecodeError(ErrorCause.VALUE, size, str(exc), mtype, seq)
    except PayloadError as exc:
        return DecodeError(ErrorCause.PAYLOAD, size, str(exc), mtype, seq)


_NACK_REASON = {
    ErrorCause.VERSION: NackReason.UNSUPPORTED_VERSION,
    ErrorCause.LENGTH: NackReason.BAD_LENGTH,
    ErrorCause.PAYLOAD: NackReason.BAD_LENGTH,
    ErrorCause.UNKNOWN_TYPE: NackReason.UNKNOWN_TYPE,
    ErrorCause.VALUE: NackReason.BAD_VALUE,
}


_TYPE_CHECKS = (ErrorCause.UNKNOWN_TYPE, ErrorCause.PAYLOAD, ErrorCause.VALUE)  # checks 7-9 of §4, after the type


def nack_for(error: DecodeError, *, seq: int = 0, device: int = 0) -> Nack:
    """The Nack a board sends for a command it could not decode (``seq``/``device``: the board's own)."""
    reason = _NACK_REASON.get(error.cause)
    if reason is None or error.type is None or error.size - 1 > MAX_COMMAND_FRAME:
        # damaged, nothing in it can be trusted; or longer than any command a board holds
        return Nack(0, 0, NackReason.BAD_FRAME, seq=seq, device=device)
    if error.cause in _TYPE_CHECKS and not error.type & COMMAND_FLAG:
        # a board knows only commands: a board-to-host type is unknown to it, whatever its payload
        reason = NackReason.UNKNOWN_TYPE
    return Nack(error.type, error.seq, reason, seq=seq, device=device)


def is_command(message: Message) -> bool:
    """True for host-to-board messages; a board answers any other decoded type with Nack UNKNOWN_TYPE."""
    return bool(message.TYPE & COMMAND_FLAG)


def seq_gap(previous: int, current: int) -> int:
    """Frames missing between two consecutively received sequence numbers (u16, wrapping)."""
    return (current - previous - 1) & 0xFFFF


__all__ = ["HEADER", "CRC", "MAX_PAYLOAD", "MAX_FRAME", "MAX_ENCODED", "MIN_FRAME", "MAX_COMMAND_FRAME", "CRC_RESIDUE",
           "encode",
           "ErrorCause", "DecodeError", "Decoder", "decode_frame", "nack_for", "is_command", "seq_gap"]
