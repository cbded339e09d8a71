"""The live view's HTTP server: static page, scene as JSON, and poses pushed as Server-Sent Events.

The host thread only ever updates a small shared state (latest pose per object, a bounded trail,
the stats) under a lock and returns. Each browser connection has its own thread that wakes when the
state changed and sends what changed since its last message, so a slow or stalled browser gets
fewer, larger messages and never holds up the host or the other browsers.
"""
from __future__ import annotations

import errno
import json
import socket
import sys
import threading
from collections import deque
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from .scene import normalise_pose, normalise_scene, normalise_stats

from .host_check import allowed_host

STATIC_DIR = Path(__file__).parent / "static"
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".png": "image/png", ".svg": "image/svg+xml"}
RECONNECT_MS = 1000     # EventSource retry delay the page is told to use
KEEPALIVE_S = 10.0      # a comment line this often lets both ends notice a dead connection
SEND_TIMEOUT_S = 10.0   # a browser that accepts nothing for this long is dropped
# Loopback send buffers grow to megabytes: seconds of stale poses queued for a slow tab. A small one
# makes the writer wait instead, and what arrives meanwhile is merged into the next message.
SEND_BUFFER_BYTES = 64 * 1024


class ViewPortInUseError(OSError):
    """The view's port is already taken by another program."""


class ViewServer:
    """Serves the live 3D view on host:port (loopback by default); port 0 picks a free port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, *, trail_points: int = 300,
                 max_event_rate_hz: float = 60.0, seen_window_s: float = 0.5) -> None:
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"view port {port!r}: must be an integer 0..65535 (0 picks a free port)")
        if not isinstance(trail_points, int) or trail_points < 0:
            raise ValueError(f"trail_points {trail_points!r}: must be an integer >= 0")
        if not max_event_rate_hz > 0:
            raise ValueError(f"max_event_rate_hz {max_event_rate_hz!r}: must be > 0")
        if not seen_window_s >= 0:
            raise ValueError(f"seen_window_s {seen_window_s!r}: must be a number of seconds >= 0")
        self.host, self.port = host, port
        self._state = _SharedState(trail_points, seen_window_s)
        self._min_interval_s = 1.0 / max_event_rate_hz
        self._httpd: _HTTPServer | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> ViewServer:
        """Bind and serve in a background thread; raises ViewPortInUseError if the port is taken."""
        if self._httpd is not None:
            raise RuntimeError("view server already started")
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        try:
            httpd = _HTTPServer(family, (self.host, self.port), _Handler)
        except OSError as e:
            where = f"{self.host}:{self.port}"
            if e.errno == errno.EADDRINUSE:
                raise ViewPortInUseError(e.errno, f"cannot serve the live view on {where}: the port is "
                                         f"already in use; choose another port, or 0 to pick a free one"
                                         ) from None
            raise OSError(e.errno, f"cannot serve the live view on {where}: {e.strerror}") from None
        httpd.state, httpd.min_interval_s = self._state, self._min_interval_s
        self._state.reopen()
        self._httpd = httpd
        self.port = httpd.server_address[1]
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name=f"view-server:{self.port}", daemon=True)
        self._thread.start()
        return self

    @property
    def url(self) -> str:
        """The page's address, e.g. http://127.0.0.1:8765/ (the real port once started)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def set_scene(self, scene: dict) -> None:
        """Replace what is drawn: base stations, floor height and objects (see normalise_scene)."""
        self._state.set_scene(normalise_scene(scene))

    def publish(self, poses: list[dict]) -> None:
        """Post the newest poses (see normalise_pose for the keys); never waits for a browser."""
        self._state.publish(poses)

    def set_stats(self, stats: dict) -> None:
        """Replace the side panel's figures: names to numbers, strings, booleans or None."""
        self._state.set_stats(normalise_stats(stats))

    def snapshot(self) -> dict:
        """What a browser connecting now would receive: scene, latest pose per object, stats."""
        return self._state.changes_since(-1)

    def stop(self) -> None:
        """Close every browser connection and the listening socket; the page will keep retrying."""
        if self._httpd is None:
            return
        self._state.close()
        self._httpd.shutdown()
        self._httpd.close_clients()
        self._httpd.server_close()
        self._thread.join()
        self._httpd = self._thread = None

    def __enter__(self) -> ViewServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ---------------------------------------------------------------- shared state

class _Track:
    """One object's latest pose and its recent trail, each trail point tagged with its update number, and
    per sensor the board time each base station last saw it."""

    __slots__ = ("sensors", "pose", "seq", "trail", "last_seen")

    def __init__(self, sensors: int, trail_points: int) -> None:
        self.sensors = sensors
        self.pose: dict | None = None
        self.seq = 0
        self.trail: deque = deque(maxlen=trail_points)
        self.last_seen: list[dict[int, float]] = [{} for _ in range(sensors)]

    def seen_by(self, pose: dict, window_s: float) -> list[list[int]]:
        """Note which sensors pose's station saw; per sensor the stations that saw it within window_s
        of this pose's time. Each pose sees one station's sweep, so the accumulation happens here, on
        every pose, not in a browser that may only get the latest one."""
        now, station = pose["time_s"], pose["station"]
        out = []
        for last, seen in zip(self.last_seen, pose["seen"]):
            if station is not None and seen:
                last[station] = now
            for s in [s for s, t in last.items() if not now - window_s <= t <= now]:
                del last[s]   # too old, or "later" than now: the board's clock restarted
            out.append(sorted(last))
        return out


class _SharedState:
    """The state the host writes and the browser connections read, with one lock and one condition."""

    def __init__(self, trail_points: int, seen_window_s: float) -> None:
        self.trail_points = trail_points
        self.seen_window_s = seen_window_s
        self.cond = threading.Condition()
        self.seq = 0          # bumped on every change; a connection sends what is newer than it saw
        self.scene: dict | None = None
        self.scene_seq = 0
        self.tracks: dict[int, _Track] = {}
        self.stats: dict = {}
        self.stats_seq = 0
        self.closed = False

    def reopen(self) -> None:
        with self.cond:
            self.closed = False

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()

    def set_scene(self, scene: dict) -> None:
        with self.cond:
            self.seq += 1
            self.scene, self.scene_seq = ({**scene, "trail_points": self.trail_points,
                                           "seen_window_s": self.seen_window_s}, self.seq)
            self.tracks = {o["id"]: _Track(len(o["sensors"]), self.trail_points) for o in scene["objects"]}
            self.cond.notify_all()

    def publish(self, poses: list[dict]) -> None:
        if isinstance(poses, dict):
            raise ValueError("publish takes a list of poses, got a single dict: wrap it in a list")
        # Check everything before changing anything: a bad pose leaves the state as it was.
        with self.cond:
            counts = {o["id"]: len(o["sensors"]) for o in self.scene["objects"]} if self.scene else {}
            stations = {b["id"] for b in self.scene["base_stations"]} if self.scene else set()
        checked = [normalise_pose(p, counts, stations) for p in poses]
        with self.cond:
            for pose in checked:
                track = self.tracks.get(pose["id"])
                if track is None or track.sensors != len(pose["seen"]):   # the scene was replaced meanwhile
                    continue
                self.seq += 1
                pose["seen_by"] = track.seen_by(pose, self.seen_window_s)
                track.pose, track.seq = pose, self.seq
                truth = pose["truth"]["position"] if pose["truth"] else None
                track.trail.append((self.seq, pose["position"], truth))
            self.cond.notify_all()

    def set_stats(self, stats: dict) -> None:
        with self.cond:
            self.seq += 1
            self.stats, self.stats_seq = stats, self.seq
            self.cond.notify_all()

    def changes_since(self, seen_seq: int) -> dict:
        """Everything newer than update number seen_seq (all of it for -1 or after a new scene)."""
        with self.cond:
            full = seen_seq < 0 or self.scene_seq > seen_seq
            objects = []
            for track in self.tracks.values():
                if track.pose is None or (not full and track.seq <= seen_seq):
                    continue
                trail = list(track.trail) if full else _newer(track.trail, seen_seq)
                objects.append({**track.pose, "trail": [p for _, p, _ in trail],
                                "truth_trail": [t for _, _, t in trail if t is not None]})
            return {"seq": self.seq, "full": full, "scene": self.scene if full else None,
                    "objects": objects, "stats": self.stats if full or self.stats_seq > seen_seq else None}


def _newer(trail: deque, seen_seq: int) -> list:
    out = []
    for item in reversed(trail):
        if item[0] <= seen_seq:
            break
        out.append(item)
    return out[::-1]


# ---------------------------------------------------------------- HTTP

class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = 128  # socketserver's 5 left a page's burst of connections waiting for SYN retries
    state: _SharedState
    min_interval_s: float

    def __init__(self, family: socket.AddressFamily, *args) -> None:
        self.address_family = family
        self.clients: set[socket.socket] = set()
        self.clients_lock = threading.Lock()
        super().__init__(*args)

    def handle_error(self, request, client_address) -> None:
        """A browser that hangs up mid-answer is not an error worth a traceback on the user's terminal."""
        if isinstance(sys.exc_info()[1], (ConnectionResetError, BrokenPipeError, ConnectionAbortedError)):
            return
        super().handle_error(request, client_address)

    def close_clients(self) -> None:
        """Break open event streams, including ones blocked writing to a stalled browser."""
        with self.clients_lock:
            for sock in self.clients:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


class _Handler(BaseHTTPRequestHandler):
    server: _HTTPServer
    timeout = SEND_TIMEOUT_S
    server_version = "dualsweep-view"

    def log_message(self, format, *args) -> None:
        pass    # the host's terminal shows the tracker's status line, not an access log

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        host = self.headers.get("Host")
        if not allowed_host(host, self.server.server_address[0]):
            self._send(HTTPStatus.FORBIDDEN, "text/plain; charset=utf-8",
                       f"Host {host!r} refused: the live view answers to localhost, a loopback address or "
                       f"{self.server.server_address[0]} only\n".encode())
        elif path == "/events":
            self._events()
        elif path == "/scene":
            self._send(HTTPStatus.OK, "application/json", _dumps(self.server.state.changes_since(-1)["scene"]))
        elif path == "/state":
            self._send(HTTPStatus.OK, "application/json", _dumps(self.server.state.changes_since(-1)))
        elif path in ("/", "/index.html"):
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/"):])
        elif path == "/favicon.ico":
            self.send_response(HTTPStatus.NO_CONTENT)
            self.end_headers()
        else:
            self._send(HTTPStatus.NOT_FOUND, "text/plain; charset=utf-8", b"not found\n")

    def _send(self, status: HTTPStatus, content_type: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-cache")
        self.end_headers()
        self.wfile.write(body)

    def _static(self, name: str) -> None:
        root = STATIC_DIR.resolve()
        file = (root / name).resolve()
        if root not in file.parents or not file.is_file():
            self._send(HTTPStatus.NOT_FOUND, "text/plain; charset=utf-8", b"not found\n")
            return
        self._send(HTTPStatus.OK, CONTENT_TYPES.get(file.suffix, "application/octet-stream"), file.read_bytes())

    def _events(self) -> None:
        state, server = self.server.state, self.server
        self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-cache")
        self.end_headers()
        with server.clients_lock:
            server.clients.add(self.connection)
        try:
            self.wfile.write(f"retry: {RECONNECT_MS}\n\n".encode())
            sent = -1     # nothing yet: the first message is the whole state
            while True:
                with state.cond:
                    state.cond.wait_for(lambda: state.closed or state.seq != sent, timeout=KEEPALIVE_S)
                    if state.closed:
                        return
                    changed = state.seq != sent
                if not changed:
                    self.wfile.write(b": keep-alive\n\n")
                    continue
                changes = state.changes_since(sent)
                self.wfile.write(_event_bytes(changes))
                sent = changes["seq"]
                with state.cond:    # at most max_event_rate_hz messages; what arrives meanwhile is merged
                    state.cond.wait_for(lambda: state.closed, timeout=server.min_interval_s)
        except OSError:
            pass    # the browser went away or stalled: its thread ends, the host never noticed
        finally:
            with server.clients_lock:
                server.clients.discard(self.connection)


def _dumps(obj) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _event_bytes(changes: dict) -> bytes:
    """SSE messages for one batch of changes: scene (if new), poses (if any), stats (if new)."""
    out = []
    if changes["full"]:     # null when the host has no scene yet: the page then clears what it drew
        out.append(b"event: scene\ndata: " + _dumps(changes["scene"]) + b"\n\n")
    if changes["objects"] or changes["full"]:
        # One object at a time: the host thread gets the GIL back between them, even for a first
        # message of 100 objects with full trails (about 1 MB).
        objects = b",".join(_dumps(obj) for obj in changes["objects"])
        out.append(b'event: poses\ndata: {"full":' + _dumps(changes["full"]) + b',"objects":[' + objects
                   + b"]}\n\n")
    if changes["stats"] is not None:
        out.append(b"event: stats\ndata: " + _dumps(changes["stats"]) + b"\n\n")
    return b"".join(out)
