"""What the conformance runner sends, what answers it, and the record of one exchange with a board.

Pure data and functions: the runner in ``host.conformance`` writes each probe's bytes, waits for the
item that ``answers`` it, and hands the recorded ``Exchange`` to the checks.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from cobs import cobs

from ..framing import CRC, HEADER, DecodeError
from ..messages import (PROTOCOL_VERSION, REPLY_TYPE, GetInfo, Message, MessageType, NackReason, Ping, ResetCounters,
                        SetStream, StreamMode)
from ..session import HostSession
from ..session import answers as _answers

STATUS_INTERVAL_MS = 200  # asked of the board while streaming, so a short run sees several Status
UNKNOWN_COMMAND_TYPE = 0xBF  # a command type code protocol v1 does not define


@dataclass(frozen=True, slots=True)
class Probe:
    """One thing the runner writes and the reply it expects."""

    name: str                # check-facing id, e.g. "ping", "bad_crc"
    description: str         # what was sent, for the evidence
    data: bytes              # the exact bytes written, delimiter included
    reply: MessageType       # the type of the expected reply
    command_type: int        # what an Ack/Nack answering it carries
    command_seq: int
    token: int | None = None          # a Ping's token
    reason: NackReason | None = None  # the expected Nack reason
    listen_s: float = 0.0             # keep recording this long after the reply (streaming phases)


@dataclass(frozen=True, slots=True)
class Sent:
    """A probe as written: when, and how many items had been received before it."""

    probe: Probe
    time: float
    received_before: int


@dataclass(frozen=True, slots=True)
class Received:
    """One decoded message or DecodeError with its arrival time (seconds since the run started)."""

    item: Message | DecodeError
    time: float


@dataclass(frozen=True, slots=True)
class Exchange:
    """Everything a conformance run sent and received, in order."""

    sent: tuple[Sent, ...]
    received: tuple[Received, ...]
    timeout_s: float
    discarded: int = 0  # bytes skipped before the first delimiter (joined the stream mid-frame)

    def probes(self, name: str) -> list[Sent]:
        """Every probe called ``name``, in the order sent."""
        return [sent for sent in self.sent if sent.probe.name == name]

    def first_reply(self, sent: Sent) -> tuple[int, Received] | None:
        """The index and record of the first received item that answers ``sent``; None when unanswered."""
        for index in range(sent.received_before, len(self.received)):
            if answers(sent.probe, self.received[index].item):
                return index, self.received[index]
        return None


def answers(probe: Probe, item: Message | DecodeError) -> bool:
    """True when ``item`` is the board's reply to ``probe`` (its typed reply, or an Ack/Nack naming it)."""
    return _answers(probe.command_type, probe.command_seq, probe.token, item)


def raw_frame(mtype: int, seq: int, payload: bytes = b"", *, version: int = PROTOCOL_VERSION, device: int = 0,
              length: int | None = None, crc_xor: int = 0) -> bytes:
    """A frame built field by field, so it can be wrong on purpose (length, version, CRC)."""
    body = HEADER.pack(version, mtype, seq & 0xFFFF, device, len(payload) if length is None else length) + payload
    return cobs.encode(body + CRC.pack(zlib.crc32(body) ^ crc_xor)) + b"\x00"


def plan(duration_s: float, *, first_seq: int = 1) -> list[Probe]:
    """The probes of one conformance run, in order; ``duration_s`` of streaming is split around a reset."""
    session = HostSession(first_seq)

    def command(name: str, description: str, message: Message, **extra) -> Probe:
        data = session.send(message)
        return Probe(name, description, data, REPLY_TYPE[message.TYPE], message.TYPE,
                     session.pending[-1].command.seq, **extra)

    def malformed(name: str, description: str, mtype: int, payload: bytes, reason: NackReason, **frame) -> Probe:
        seq = session.take_seq()
        damaged = bool(frame.get("crc_xor"))  # a board cannot trust a damaged frame's type and seq: 0, 0
        return Probe(name, description, raw_frame(mtype, seq, payload, **frame), MessageType.NACK,
                     0 if damaged else mtype, 0 if damaged else seq & 0xFFFF, reason=reason)

    half = duration_s / 2
    return [
        command("get_info", "GetInfo", GetInfo()),
        command("ping", "Ping token 0x5eed0001", Ping(0x5EED0001), token=0x5EED0001),
        command("set_stream", f"SetStream(PER_SWEEP, status every {STATUS_INTERVAL_MS} ms)",
                SetStream(StreamMode.PER_SWEEP, STATUS_INTERVAL_MS), listen_s=half),
        command("reset_counters", "ResetCounters", ResetCounters(), listen_s=half),
        # 1.2: a quarter of the duration per pulse, then an eighth per sweep again
        command("per_pulse", f"SetStream(PER_PULSE, status every {STATUS_INTERVAL_MS} ms)",
                SetStream(StreamMode.PER_PULSE, STATUS_INTERVAL_MS), listen_s=duration_s / 4),
        command("per_sweep_again", f"SetStream(PER_SWEEP, status every {STATUS_INTERVAL_MS} ms) after per pulse",
                SetStream(StreamMode.PER_SWEEP, STATUS_INTERVAL_MS), listen_s=duration_s / 8),
        malformed("bad_length", "SetStream with a 2-byte payload (3 required)", MessageType.SET_STREAM,
                  struct.pack("<H", STATUS_INTERVAL_MS), NackReason.BAD_LENGTH),
        malformed("bad_header_length", "Ping whose header claims 5 payload bytes for 4", MessageType.PING,
                  struct.pack("<I", 0x5EED00FF), NackReason.BAD_LENGTH, length=5),
        malformed("bad_value", "SetStream with sweeps = 7 (allowed 0, 1, 2, 3)", MessageType.SET_STREAM,
                  struct.pack("<BH", 7, STATUS_INTERVAL_MS), NackReason.BAD_VALUE),
        malformed("unknown_type", f"command of unknown type 0x{UNKNOWN_COMMAND_TYPE:02x}", UNKNOWN_COMMAND_TYPE,
                  b"", NackReason.UNKNOWN_TYPE),
        malformed("not_a_command", "a Status (board-to-host type) with a 3-byte payload", MessageType.STATUS,
                  b"\x01\x02\x03", NackReason.UNKNOWN_TYPE),
        malformed("bad_version", "GetInfo in protocol version 2", MessageType.GET_INFO, b"",
                  NackReason.UNSUPPORTED_VERSION, version=2),
        malformed("bad_crc", "Ping with a damaged CRC", MessageType.PING, struct.pack("<I", 0x5EED00EE),
                  NackReason.BAD_FRAME, crc_xor=0x00010000),
        command("ping", "Ping token 0x5eed0002 after the malformed commands", Ping(0x5EED0002),
                token=0x5EED0002),
        command("stream_off", "SetStream(OFF, no Status)", SetStream(StreamMode.OFF, 0)),
    ]


MALFORMED = ("bad_length", "bad_header_length", "bad_value", "unknown_type", "not_a_command", "bad_version",
             "bad_crc")
ACKED = ("set_stream", "reset_counters", "per_sweep_again", "stream_off")

