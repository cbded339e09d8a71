"""The USB-serial bridge (an FTDI FT232R-like chip): UART bytes in, USB bulk packets to the host out.

A packet leaves when it is full (usb_packet_bytes, two of which are the bridge's modem-status bytes)
or when the latency timer expires with data waiting; the timer restarts at every packet, and with no
data it sends a status-only packet that carries no bytes to the host. Time is emulated picoseconds.
"""
from __future__ import annotations

from bisect import bisect_right
from collections import deque

STATUS_BYTES = 2


class UsbBridge:
    """Buffers the board's UART bytes and releases them to the host as a real bridge would."""

    def __init__(self, latency_timer_ms: int, packet_bytes: int) -> None:
        self.latency_ps = latency_timer_ms * 10**9
        self.payload = packet_bytes - STATUS_BYTES
        self.incoming: deque[list] = deque()  # [arrival ps of each byte, bytes, next index]
        self.buf = bytearray()
        self.last_packet_ps = 0

    def push(self, arrival_ps: list[int], data: bytes) -> None:
        """Bytes whose stop bits reach the bridge at ``arrival_ps`` (non-decreasing, after earlier pushes)."""
        if data:
            self.incoming.append([arrival_ps, data, 0])

    def release(self, until_ps: int) -> list[tuple[int, bytes]]:
        """Packets that reach the host before ``until_ps``: (arrival ps, data)."""
        out: list[tuple[int, bytes]] = []
        incoming, buf, payload = self.incoming, self.buf, self.payload
        while incoming:
            chunk = incoming[0]
            times, data, i = chunk
            n = len(data)
            while i < n:
                t = times[i]
                if t >= until_ps:
                    chunk[2] = i
                    self._timer(until_ps, out)
                    return out
                if t > self.last_packet_ps + self.latency_ps:
                    self._timer(t, out)
                # bytes that arrive before the next timer expiry and fit the packet go in at once
                bound = min(until_ps - 1, self.last_packet_ps + self.latency_ps)
                k = bisect_right(times, bound, i, min(n, i + payload - len(buf)))
                buf += data[i:k]
                i = k
                if len(buf) == payload:
                    self.last_packet_ps = times[k - 1]
                    out.append((self.last_packet_ps, bytes(buf)))
                    buf.clear()
            incoming.popleft()
        self._timer(until_ps, out)
        return out

    def _timer(self, before_ps: int, out: list) -> None:
        """Latency-timer expiries strictly before ``before_ps``."""
        latency = self.latency_ps
        expiry = self.last_packet_ps + latency
        if expiry >= before_ps:
            return
        if self.buf:
            out.append((expiry, bytes(self.buf)))
            self.buf.clear()
            self.last_packet_ps = expiry
        # idle: status-only packets keep restarting the timer
        self.last_packet_ps += (before_ps - 1 - self.last_packet_ps) // latency * latency
