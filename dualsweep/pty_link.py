"""`dualsweep run --pty`: a board's bytes cross a real pseudo-terminal into the host's SerialLink.

The board side writes to the pty's master; the host opens the slave by path exactly as it opens
/dev/ttyUSB0, so the kernel's tty layer and the host's reader thread are in the loop.
"""
from __future__ import annotations

import os
import pty
import tty

from host.link import Chunk, SerialLink


class PtyLink:
    """One board's end of a pseudo-terminal, and the host's SerialLink on the other end."""

    def __init__(self) -> None:
        self.master, self._slave = pty.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: bytes pass as they are
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self.link = SerialLink(self.path).start()

    def to_host(self, data: bytes) -> None:
        """Bytes from the board (the USB bridge's packet) into the pty."""
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.master, view):]
            except BlockingIOError:  # the host is behind: the tty buffer is full, wait for it
                os.set_blocking(self.master, True)
                view = view[os.write(self.master, view):]
                os.set_blocking(self.master, False)

    def from_host(self) -> bytes:
        """Bytes the host wrote (commands) since the last call."""
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    def received(self) -> list[Chunk]:
        """Chunks the host's link has read so far, with their wall-clock arrival stamps."""
        return [item for item in self.link.drain() if isinstance(item, Chunk)]

    def close(self) -> None:
        """Stop the host's reader and close both ends."""
        self.link.close()
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
