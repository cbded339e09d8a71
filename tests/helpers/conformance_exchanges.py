"""Hand-built conformance exchanges: what a correct board answers to each probe of the plan, with a stream of
Sweeps and Status across the u16 seq wrap; tests change one thing and see which checks fail."""
import dataclasses

from protocol import (Ack, Crossing, DecodeError, DeviceInfo, Nack, Pong, PulseFlags, SensorPulse, Status, Sweep,
                      SweepStart, NOT_SEEN)
from protocol.conformance import Exchange, Received, Sent, plan

INFO = DeviceInfo((1, 0, 0), 72_000_000, 0, 15_000, 115_200, (0, 1, 2, 3))  # nominal period 4,800,000 ticks
PERIOD = 4_800_000
SEEN = PulseFlags.SEEN


def sweep(index, axis=None, period=PERIOD, pulses=None):
    """Sweep number ``index`` of a correct board (axes alternate, half a period apart)."""
    pulses = pulses or (SensorPulse(1_000_000, 1_000_400, SEEN),) * 3 + (NOT_SEEN,)
    return Sweep(index % 2 if axis is None else axis, index, 10_000_000 + index * PERIOD // 2, period, pulses)


def per_pulse_stream(first=6, windows=3):
    """A correct board's per-pulse stream: windows ``first``.. each with its SweepStart, then three sensors'
    Crossings (sensor 1 twice: a reflection, MULTIPLE)."""
    items = []
    for index in range(first, first + windows):
        start = sweep(index)
        items.append(SweepStart(start.axis, 0, index, start.sync_tick, PERIOD))
        for s in (0, 1, 2):
            items.append(Crossing(s, start.axis, 0, SEEN, index & 0xFFFF, 1_000_000 + 900 * s, 400))
        items.append(Crossing(1, start.axis, 0, SEEN | PulseFlags.MULTIPLE, index & 0xFFFF, 1_200_000, 300))
    return items


def reply_to(probe):
    """What a correct board answers to one probe."""
    if probe.name == "get_info":
        return INFO
    if probe.name == "ping":
        return Pong(probe.token)
    if probe.reason is not None:
        return Nack(probe.command_type, probe.command_seq, probe.reason)
    return Ack(probe.command_type, probe.command_seq)


def exchange(*, stream=None, answer=reply_to, delay=0.01, statuses=None, per_pulse=None, after_per_pulse=None):
    """A correct board's exchange; ``stream`` (messages) is sent after SetStream's Ack, ``per_pulse`` after
    SetStream(PER_PULSE)'s, ``after_per_pulse`` after the SetStream(PER_SWEEP) that ends it."""
    t, sent, received = 0.0, [], []
    for probe in plan(1.0):
        sent.append(Sent(probe, t, len(received)))
        reply = answer(probe)
        if reply is not None:
            received.append(Received(reply, t + delay))
        if probe.name == "set_stream":
            stream_items = stream if stream is not None else [sweep(i) for i in range(6)]
            for item in stream_items + (statuses or [Status(10, uptime_ticks=1), Status(20, uptime_ticks=2)]):
                received.append(Received(item, t + delay))
        if probe.name == "reset_counters":
            received.append(Received(Status(0, uptime_ticks=3), t + delay))
        if probe.name == "per_pulse":
            received += [Received(item, t + delay) for item in (per_pulse_stream() if per_pulse is None else per_pulse)]
        if probe.name == "per_sweep_again":
            # after a custom stream, none by default: the Sweep checks see only that stream
            default = [sweep(i) for i in (9, 10)] if stream is None else []
            items = default if after_per_pulse is None else after_per_pulse
            received += [Received(item, t + delay) for item in items]
        t += 0.1
    seq = iter(range(65520, 70000))  # crosses the u16 wrap
    received = [dataclasses.replace(r, item=r.item if isinstance(r.item, DecodeError) else
                                    dataclasses.replace(r.item, seq=next(seq) & 0xFFFF)) for r in received]
    return Exchange(tuple(sent), tuple(received), 0.5)
