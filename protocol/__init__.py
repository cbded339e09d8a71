"""Wire protocol v1 between a tracked object's board and the host, sans-I/O (docs/protocol.md)."""
from .framing import MAX_PAYLOAD, Decoder, DecodeError, ErrorCause, decode_frame, encode
from .constellation import Constellation
from .messages import (NOT_SEEN, PROTOCOL_VERSION, Ack, Axis, Channel, DeviceInfo, GetInfo, Message,
                       MessageType, Nack, NackReason, Ping, Pong, PulseFlags, ResetCounters, SensorPulse,
                       SetStream, Status, StreamMode, Sweep)

__all__ = [
    "Constellation", "MAX_PAYLOAD", "Decoder", "DecodeError", "ErrorCause", "decode_frame", "encode",
    "NOT_SEEN", "PROTOCOL_VERSION", "Ack", "Axis", "Channel", "DeviceInfo", "GetInfo", "Message",
    "MessageType", "Nack", "NackReason", "Ping", "Pong", "PulseFlags", "ResetCounters", "SensorPulse",
    "SetStream", "Status", "StreamMode", "Sweep",
]
