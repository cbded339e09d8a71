"""The live view's server without a browser: endpoints, the event stream, coalescing, binding, errors."""
from __future__ import annotations

import json
import math
import re
import socket
import threading
import time
import urllib.error
import urllib.request

import pytest

from host.view import ViewPortInUseError, ViewServer, scene_for
from protocol.constellation import Constellation

QUAD = Constellation.load("quad")
TRIANGLE = Constellation.load("paper-triangle")


@pytest.fixture
def server():
    srv = ViewServer(port=0).start()
    yield srv
    srv.stop()


def get(url: str):
    with urllib.request.urlopen(url, timeout=5) as r:
        return r.status, r.headers.get("Content-Type"), r.read()


class EventStream:
    """A minimal SSE client over a raw socket, so the test sees the bytes exactly as sent."""

    def __init__(self, srv: ViewServer, rcvbuf: int | None = None) -> None:
        self.sock = socket.socket()
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(10)
        self.sock.connect(("127.0.0.1", srv.port))
        self.sock.sendall(b"GET /events HTTP/1.1\r\nHost: localhost\r\nAccept: text/event-stream\r\n\r\n")
        self.file = self.sock.makefile("rb")
        self.status = self.file.readline().decode()
        self.headers = {}
        while (line := self.file.readline().decode().strip()):
            key, value = line.split(":", 1)
            self.headers[key.lower()] = value.strip()

    def message(self) -> dict:
        """The next SSE message as {field: value}; comment lines are collected under ':'."""
        fields: dict = {}
        while True:
            line = self.file.readline()
            if not line:
                raise EOFError("stream closed")
            line = line.decode().rstrip("\n")
            if line == "":
                if fields:
                    return fields
                continue
            key, _, value = line.partition(":")
            fields[key or ":"] = value[1:] if value.startswith(" ") else value

    def event(self, name: str) -> dict:
        """The data of the next message of type `name`, skipping others."""
        while True:
            msg = self.message()
            if msg.get("event") == name:
                return json.loads(msg["data"])

    def close(self) -> None:
        self.file.close()
        self.sock.close()


def pose(oid: int, position, quaternion=(1, 0, 0, 0), seen=(True, True, True, True), t=0.0, truth=None):
    out = {"id": oid, "time_s": t, "position": list(position), "quaternion": list(quaternion),
           "seen": list(seen)}
    if truth is not None:
        out["truth"] = truth
    return out


def test_event_stream_format_and_content(server):
    server.set_scene(scene_for({3: QUAD}))
    stream = EventStream(server)
    try:
        assert stream.status.startswith("HTTP/1.0 200")
        assert stream.headers["content-type"] == "text/event-stream"
        assert stream.headers["cache-control"] == "no-cache"
        assert stream.message() == {"retry": "1000"}     # the page's reconnect delay, in ms
        scene = stream.event("scene")
        assert [o["id"] for o in scene["objects"]] == [3]
        first = stream.event("poses")
        assert first == {"full": True, "objects": []}
        # A quaternion of norm 2 is sent normalised; seen is sent as booleans.
        server.publish([pose(3, (0.1, 1.2, -0.3), (0, 0, 0, 2), (1, 0, 1, 0), t=1.5,
                             truth={"position": [0.1, 1.21, -0.3], "quaternion": [1, 0, 0, 0]})])
        update = stream.event("poses")
        assert update["full"] is False
        [obj] = update["objects"]
        assert obj["id"] == 3 and obj["time_s"] == 1.5
        assert obj["position"] == [0.1, 1.2, -0.3]
        assert obj["quaternion"] == [0.0, 0.0, 0.0, 1.0]
        assert obj["seen"] == [True, False, True, False]
        assert obj["truth"] == {"position": [0.1, 1.21, -0.3], "quaternion": [1.0, 0.0, 0.0, 0.0]}
        assert obj["trail"] == [[0.1, 1.2, -0.3]] and obj["truth_trail"] == [[0.1, 1.21, -0.3]]
        state = json.loads(get(server.url + "state")[2])
        assert [(o["id"], o["position"]) for o in state["objects"]] == [(3, [0.1, 1.2, -0.3])]
        server.set_stats({"pose_rate_hz": 30.0, "latency_p99_s": float("nan"), "link": "ok"})
        assert stream.event("stats") == {"pose_rate_hz": 30.0, "latency_p99_s": None, "link": "ok"}
    finally:
        stream.close()


def test_before_any_scene_the_stream_says_so(server):
    stream = EventStream(server)
    try:
        assert stream.event("scene") is None
        assert stream.event("poses") == {"full": True, "objects": []}
    finally:
        stream.close()


def test_new_scene_resets_the_page_state(server):
    server.set_scene(scene_for({0: QUAD}))
    server.publish([pose(0, (0, 1, 0))])
    stream = EventStream(server)
    try:
        assert stream.event("poses")["objects"][0]["position"] == [0.0, 1.0, 0.0]
        server.set_scene(scene_for({7: TRIANGLE}))
        assert [o["name"] for o in stream.event("scene")["objects"]] == ["paper-triangle"]
        assert stream.event("poses") == {"full": True, "objects": []}
    finally:
        stream.close()


def test_scene_endpoint_serves_the_checked_scene(server):
    assert get(server.url + "scene")[2] == b"null"    # nothing set yet
    square_and_centre = Constellation.from_table({"sensors": [
        {"position": p, "normal": [0, 0, 1]}
        for p in ([0, 0, 0], [0.1, 0, 0], [0.05, 0.05, 0], [0.1, 0.1, 0], [0, 0.1, 0])]}, "square")
    server.set_scene(scene_for({0: TRIANGLE, 1: QUAD, 2: square_and_centre}, floor_z=-1.4))
    status, ctype, body = get(server.url + "scene")
    assert status == 200 and ctype == "application/json"
    scene = json.loads(body)
    assert scene["floor_z"] == -1.4 and scene["grid_m"] == 0.2 and scene["trail_points"] == 300
    # No base_stations: one at the origin, its fan's half angle the paper's 60 degrees, drawn 3 m out.
    assert scene["base_stations"] == [{"id": 0, "name": "base station 0", "position": [0.0, 0.0, 0.0],
                                       "quaternion": [1.0, 0.0, 0.0, 0.0],
                                       "fan_half_angle_rad": pytest.approx(math.pi / 3), "reach_m": 3.0}]
    assert scene["seen_window_s"] == 0.5
    tri, quad, square = scene["objects"]
    assert tri["sensors"] == [[-0.06, -0.035, 0.0], [0.06, -0.035, 0.0], [0.0, 0.07, 0.0]]
    assert tri["normals"] == [[0.0, 0.0, 1.0]] * 3
    assert sorted(tri["outline"]) == [0, 1, 2]

    def cyclic(order, ring):   # same ring, either direction, any start
        doubled = ring + ring
        return any(doubled[i:i + len(ring)] in (order, order[::-1]) for i in range(len(ring)))
    # The quad's corners go round as listed (0 -> 1 -> 2 -> 3), so the outline has no crossing diagonal.
    assert cyclic(quad["outline"], [0, 1, 2, 3])
    # The square's centre (index 2) is inside the polygon, not on it.
    assert cyclic(square["outline"], [0, 1, 3, 4])


def test_page_and_its_files_are_served_and_need_nothing_from_outside(server):
    status, ctype, html = get(server.url)
    assert status == 200 and ctype.startswith("text/html")
    refs = re.findall(rb'(?:src|href)="([^"]+)"', html)
    assert b"/static/view.js" in refs and b"/static/view.css" in refs
    bodies = [html]
    for ref in refs:
        status, ctype, body = get(server.url.rstrip("/") + ref.decode())
        assert status == 200
        assert ctype.startswith({"js": "text/javascript", "css": "text/css"}[ref.decode().rsplit(".", 1)[1]])
        bodies.append(body)
    for body in bodies:   # offline: no address outside this server anywhere in the page
        assert not re.search(rb"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}", body, re.I), body[:200]


@pytest.mark.parametrize("path", ["/static/../server.py", "/static/../../view/server.py", "/nothing"])
def test_nothing_outside_the_static_folder_is_served(server, path):
    with pytest.raises(urllib.error.HTTPError) as e:
        get(server.url.rstrip("/") + path)
    assert e.value.code == 404


def test_binds_loopback_only_by_default(server):
    assert server.url == f"http://127.0.0.1:{server.port}/" and server.port > 0
    assert get(server.url)[0] == 200
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(("192.0.2.1", 9))    # no packet is sent: this only picks the outgoing interface
        own = probe.getsockname()[0]
    except OSError:
        own = "0.0.0.0"
    finally:
        probe.close()
    if own.startswith("127.") or own == "0.0.0.0":
        pytest.skip("this machine has no non-loopback address to try")
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection((own, server.port), timeout=5).close()


def test_port_taken_is_a_clear_error():
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    port = blocker.getsockname()[1]
    try:
        with pytest.raises(ViewPortInUseError, match=rf"127\.0\.0\.1:{port}: the port is already in use"):
            ViewServer(port=port).start()
    finally:
        blocker.close()
    with pytest.raises(ValueError, match="0..65535"):
        ViewServer(port=70000)


def test_restart_on_the_same_port_and_stop_ends_open_streams():
    first = ViewServer(port=0).start()
    port = first.port
    first.set_scene(scene_for({0: QUAD}))
    stream = EventStream(first)
    stream.event("poses")
    first.stop()
    with pytest.raises(EOFError):
        while True:
            stream.message()
    stream.close()
    second = ViewServer(port=port).start()
    try:
        second.set_scene(scene_for({5: TRIANGLE}))
        assert [o["id"] for o in json.loads(get(second.url + "scene")[2])["objects"]] == [5]
    finally:
        second.stop()


@pytest.mark.parametrize("bad, message", [
    (pose(9, (0, 1, 0)), r"pose.id = 9: not an object of the scene; scene object ids: 0"),
    (pose(0, (0, 1, 0), seen=(True, True)), r"pose.seen .* must be 4 booleans"),
    (pose(0, (0, math.nan, 0)), r"pose.position .* must be 3 finite numbers"),
    (pose(0, (0, 1)), r"pose.position .* must be 3 finite numbers"),
    (pose(0, (0, 1, 0), quaternion=(0, 0, 0, 0)), r"pose.quaternion .* must not be zero"),
    ({**pose(0, (0, 1, 0)), "colour": "red"}, r"unknown key\(s\) \['colour'\].*allowed: id, position"),
    ({"id": 0, "position": [0, 1, 0]}, r"missing key\(s\) \['quaternion', 'seen', 'time_s'\]"),
    (pose(0, (0, 1, 0), truth={"position": [0, 1, 0]}), r"pose.truth: .*missing key\(s\) \['quaternion'\]"),
    (pose(-1, (0, 1, 0)), r"pose.id = -1: must be an integer >= 0"),
])
def test_bad_poses_are_refused_by_name_and_change_nothing(server, bad, message):
    server.set_scene(scene_for({0: QUAD}))
    good = pose(0, (0, 1, 0))
    with pytest.raises(ValueError, match=message):
        server.publish([good, bad])
    assert server.snapshot()["objects"] == []    # the good pose of the refused batch is not half-applied


def test_poses_before_a_scene_say_what_to_do(server):
    with pytest.raises(ValueError, match=r"call set_scene first"):
        server.publish([pose(0, (0, 1, 0))])


@pytest.mark.parametrize("scene, message", [
    ({}, r"scene: .*missing key\(s\) \['objects'\]"),
    ({"objects": [], "floor": 0}, r"unknown key\(s\) \['floor'\]"),
    ({"objects": [{"id": 1, "sensors": [[0, 0, 0]], "normals": [[0, 0, 1]]}] * 2}, r"id = 1: used twice"),
    ({"objects": [{"id": 1, "sensors": [[0, 0, 0]], "normals": []}]}, r"normals: must list at least one"),
    ({"objects": [{"id": 1, "sensors": [[0, 0, 0], [1, 0, 0]], "normals": [[0, 0, 1]]}]},
     r"1 normals for 2 sensors"),
    ({"objects": [], "floor_z": "low"}, r"floor_z = 'low': must be a finite number"),
])
def test_bad_scenes_are_refused_by_name(server, scene, message):
    with pytest.raises(ValueError, match=message):
        server.set_scene(scene)


def test_bad_stats_are_refused_by_name(server):
    with pytest.raises(ValueError, match=r"stats\['residual'\] = \[1\]: must be a number"):
        server.set_stats({"residual": [1]})


def test_many_objects_at_pose_rate_never_wait_for_a_stalled_browser_and_stay_current():
    """100 objects at 30 Hz for 2 s with a browser that reads nothing: the host never blocks, the state
    stays bounded (latest pose + a fixed trail per object), and the browser, once it reads again,
    gets the latest poses and the whole recent trail, not a backlog of every pose."""
    n_objects, rate_hz, batches, trail_points = 100, 30.0, 60, 40
    srv = ViewServer(port=0, trail_points=trail_points).start()
    try:
        srv.set_scene(scene_for({i: QUAD for i in range(n_objects)}))

        def position(i, k):
            return (0.01 * i, 1.0 + 0.001 * k, 0.0)

        stalled = EventStream(srv, rcvbuf=4096)   # a tiny receive buffer and no reading: a stuck tab
        stalled.event("poses")
        done = threading.Event()

        def host():
            for k in range(batches):
                srv.publish([pose(i, position(i, k), t=k / rate_hz) for i in range(n_objects)])
                time.sleep(1 / rate_hz)
            done.set()

        thread = threading.Thread(target=host, daemon=True)
        thread.start()
        thread.join(timeout=60)
        assert done.is_set(), "publish blocked on a browser that does not read"

        snap = srv.snapshot()
        assert len(snap["objects"]) == n_objects
        for obj in snap["objects"]:
            i = obj["id"]
            assert obj["position"] == pytest.approx(position(i, batches - 1), abs=1e-6)
            assert len(obj["trail"]) == trail_points    # bounded however many poses came
            assert obj["trail"][-1] == obj["position"]

        # Read again: the stalled browser becomes current, with the recent trail complete, after the
        # few messages that were already in the socket buffers, not after one message per publish.
        trails: dict[int, list] = {i: [] for i in range(n_objects)}
        latest: dict[int, list] = {}
        messages = 0
        while any(latest.get(i) != pytest.approx(list(position(i, batches - 1)), abs=1e-6)
                  for i in range(n_objects)):
            update = stalled.event("poses")
            messages += 1
            for obj in update["objects"]:
                latest[obj["id"]] = obj["position"]
                trails[obj["id"]] = (trails[obj["id"]] + obj["trail"])[-trail_points:]
        print(f"stalled browser: {messages} messages to catch up after {batches} publishes")
        assert messages < batches // 2, "the stalled browser was sent a backlog instead of the latest state"
        for i in (0, n_objects - 1):
            assert trails[i] == [pytest.approx(list(position(i, k)), abs=1e-6)
                                 for k in range(batches - trail_points, batches)]
        stalled.close()
    finally:
        srv.stop()
