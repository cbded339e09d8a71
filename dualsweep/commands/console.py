"""What the commands share: a stop flag for Ctrl-C, a live status line, and starting the live view."""
from __future__ import annotations

import shutil
import signal
import sys
import time

from .cli_errors import CommandError


class StopFlag:
    """While entered, SIGINT and SIGTERM set a flag instead of raising, so a loop ends at a step and no write
    is cut in half; ``count`` says how many came (a second one can mean: stop even faster)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.count = 0
        self._previous = {}

    def __enter__(self) -> StopFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.signal = signum
        self.count += 1

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def __bool__(self) -> bool:
        return self.signal is not None

    def __call__(self) -> bool:
        """Whether a stop was asked for (so the flag itself can be a loop's ``stop`` callable)."""
        return self.signal is not None


class Console:
    """Messages and the live status line on stderr: rewritten in place on a terminal, periodic lines otherwise."""

    def __init__(self, stream=None, *, tty_interval_s: float = 0.25, pipe_interval_s: float = 5.0) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.interval_s = tty_interval_s if self.tty else pipe_interval_s
        self._next = time.monotonic() + self.interval_s
        self._shown = False

    def say(self, text: str) -> None:
        """A message on its own line."""
        self._clear()
        print(text, file=self.stream, flush=True)

    def status(self, text: str, force: bool = False) -> None:
        """The status line, at most every interval_s unless ``force``."""
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self.interval_s
        if self.tty:  # cut to the terminal's width: a wrapped line cannot be rewritten in place
            self.stream.write("\r\x1b[K" + text[:shutil.get_terminal_size().columns - 1])
            self._shown = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def _clear(self) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
            self._shown = False

    def done(self, keep: bool = False) -> None:
        """End the status line: leave its last text on screen with ``keep``, else erase it."""
        if keep and self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
        self._clear()


def view_stations(stations: dict) -> list:
    """The live view's base stations: those the host has a pose for ({id: StationPose}, room frame;
    a HostPipeline's ``stations``)."""
    from host.view import scene_stations

    return scene_stations([{"id": k, "position_m": v.position, "orientation": v.orientation}
                           for k, v in sorted(stations.items())])


def start_view(port: int, constellations: dict, base_stations: list | None = None):
    """Serve the live view on 127.0.0.1:port for these {object id: Constellation} and base stations (the
    scene's list, host.view.scene_stations); prints its address (a port that cannot be bound is a CommandError)."""
    from host.view import ViewServer, scene_for

    try:
        view = ViewServer(port=port).start()
    except OSError as exc:  # the port taken, or not ours to bind
        raise CommandError(exc.strerror or str(exc)) from None
    print(f"live view: {view.url}", file=sys.stderr)
    view.set_scene(scene_for(constellations, base_stations=base_stations))
    return view
