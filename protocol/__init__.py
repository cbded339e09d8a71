"""Wire protocol v1 (v1.1: BaseStationInfo; v1.2: SweepStart, Crossing) between a tracked object's board and the host, sans-I/O (docs/protocol.md)."""
from .framing import (MAX_ENCODED, MAX_PAYLOAD, Decoder, DecodeError, ErrorCause, decode_frame, encode, is_command,
                      nack_for, seq_gap)
from .constellation import Constellation
from .messages import (NOT_SEEN, PROTOCOL_VERSION, REPLY_TYPE, Ack, Axis, BaseStationInfo, Channel, DeviceInfo, GetInfo, Message,
                       MessageType, Nack, NackReason, Ping, Pong, PulseFlags, ResetCounters, SensorPulse,
                       SetStream, Status, StreamMode, Sweep, SweepStart, Crossing)

__all__ = [
    "Constellation", "MAX_ENCODED", "MAX_PAYLOAD", "Decoder", "DecodeError", "ErrorCause", "decode_frame", "encode",
    "is_command", "nack_for", "seq_gap",
    "NOT_SEEN", "PROTOCOL_VERSION", "REPLY_TYPE", "Ack", "Axis", "BaseStationInfo", "Channel", "DeviceInfo", "GetInfo", "Message",
    "MessageType", "Nack", "NackReason", "Ping", "Pong", "PulseFlags", "ResetCounters", "SensorPulse",
    "SetStream", "Status", "StreamMode", "Sweep", "SweepStart", "Crossing",
]
