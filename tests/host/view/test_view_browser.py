"""The live view in a real browser: headless Chromium driven by Selenium through /usr/bin/chromedriver.

Skipped, with the reason, when Chromium, its driver or selenium is missing; CI installs all three
(Debian packages chromium and chromium-driver, PyPI selenium), so there they run.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
import threading
import time

import numpy as np
import pytest

from host.view import ViewServer, scene_for
from protocol.constellation import Constellation

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1280,800"]
QUAD = Constellation.load("quad")
TRIANGLE = Constellation.load("paper-triangle")
SEEN_RGB = (0xFF, 0xD2, 0x3F)     # the page's colours for a sensor that sees the base and one that does not
UNSEEN_RGB = (0x4A, 0x50, 0x59)


@pytest.fixture(scope="module")
def browser():
    # Locally a missing browser skips; in CI (.ci/run installs it) it is a failure, never a silent skip.
    missing = pytest.fail if os.environ.get("CI") else pytest.skip
    try:
        from selenium import webdriver
    except ImportError:
        missing("selenium is not installed (pip install selenium)")
    for path, package in ((CHROMIUM, "chromium"), (CHROMEDRIVER, "chromium-driver")):
        if not os.access(path, os.X_OK):
            missing(f"{path} not found: install the Debian package {package}")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    options = Options()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="dualsweep-view-chromium-")
    for flag in FLAGS + [f"--user-data-dir={profile}"]:
        options.add_argument(flag)
    # With the driver's path given, selenium uses it and never runs Selenium Manager (no download).
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_script_timeout(10)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def wait_for(driver, condition, what: str, timeout: float = 20.0):
    """Poll the page's debug hook until condition(state) is truthy; fail saying what never happened."""
    deadline = time.monotonic() + timeout
    while True:
        state = driver.execute_script("return window.dualsweepView && window.dualsweepView.state()")
        if state and condition(state):
            return state
        if time.monotonic() > deadline:
            pytest.fail(f"the page never showed {what}; its last state: {state}")
        time.sleep(0.05)


def drawn(state, oid):
    return next((o for o in state["objects"] if o["id"] == oid), None)


def at(state, oid, position, tol=1e-6):
    obj = drawn(state, oid)
    return obj is not None and np.allclose(obj["position"], position, atol=tol)


def pinhole(camera, point):
    """Screen position (CSS px) of a world point seen by a look-at camera: independent of the page's code."""
    eye, target, up = (np.array(camera[k], float) for k in ("eye", "target", "up"))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    d = np.asarray(point, float) - eye
    focal = camera["height"] / 2 / math.tan(camera["fov_y"] / 2)
    depth = d @ forward
    return np.array([camera["width"] / 2 + focal * (d @ right) / depth,
                     camera["height"] / 2 - focal * (d @ true_up) / depth])


def pose(oid, position, quaternion=(1, 0, 0, 0), seen=(True,) * 4, t=0.0, truth=None):
    out = {"id": oid, "time_s": t, "position": list(position), "quaternion": list(quaternion),
           "seen": list(seen)}
    if truth:
        out["truth"] = truth
    return out


@pytest.fixture
def server():
    srv = ViewServer(port=0).start()
    yield srv
    srv.stop()


def test_object_appears_and_moves_as_published(browser, server, tmp_path):
    server.set_scene(scene_for({4: QUAD}))
    server.set_stats({"pose_rate_hz": 30.0, "residual_rad": 3.9e-4, "link": "ok",
                      "latency_p50_s": 0.021, "latency_p99_s": 0.034, "frames_bad": 2,
                      "duration_s": 12.5, "position_rmse_m": float("nan")})
    browser.get(server.url)
    # A quarter turn about z: the object's x axis points along base y. Sensor 0 at (-0.05, -0.05, 0)
    # goes to (0.05, -0.05, 0) + p; sensor 1 at (0.05, -0.05, 0) to (0.05, 0.05, 0) + p.
    c = math.sqrt(0.5)
    a = (0.0, 1.0, 0.0)
    truth = {"position": [0.02, 1.0, 0.0], "quaternion": [c, 0, 0, c]}
    server.publish([pose(4, a, (c, 0, 0, c), seen=(True, False, True, False), t=1.0, truth=truth)])
    state = wait_for(browser, lambda s: at(s, 4, a), "the object at its first pose")
    obj, camera = drawn(state, 4), state["camera"]
    assert obj["seen"] == [True, False, True, False]
    # A pose naming no station (as before several stations) draws no seen-by line; the scene's default
    # station sits at the origin, its 60 degree fan's corners 3 m out at (+-1.5, 0, +-2.598).
    assert obj["station"] is None and obj["seen_by_lines"] == []
    [base] = state["stations"]
    assert np.allclose(base["fov_corners_world"], [(1.5, 0, 2.598076), (-1.5, 0, 2.598076), (1.5, 0, -2.598076),
                                                   (-1.5, 0, -2.598076)], atol=1e-6)
    assert np.allclose(obj["sensors_world"][0], (0.05, 0.95, 0.0), atol=1e-6)
    assert np.allclose(obj["sensors_world"][1], (0.05, 1.05, 0.0), atol=1e-6)
    assert np.allclose(obj["sensors_world"][3], (-0.05, 0.95, 0.03), atol=1e-6)
    assert np.allclose(obj["screen"], pinhole(camera, a), atol=0.5)
    for world, screen in zip(obj["sensors_world"], obj["sensors_screen"]):
        assert np.allclose(screen, pinhole(camera, world), atol=0.5)
    assert np.allclose(obj["truth"]["screen"], pinhole(camera, truth["position"]), atol=0.5)
    # What is on the canvas at each sensor: the highlight where the sensor sees the base, grey where not.
    for i, seen in enumerate(obj["seen"]):
        rgba = browser.execute_script("return window.dualsweepView.pixel(arguments[0], arguments[1])",
                                      *obj["sensors_screen"][i])
        expected = SEEN_RGB if seen else UNSEEN_RGB
        assert np.abs(np.array(rgba[:3]) - expected).max() <= 12, f"sensor {i}: pixel {rgba}"

    # Moving along +x moves it right on the screen, along +z up: the camera looks from behind the base.
    frames = state["frames"]
    b = (0.3, 1.0, 0.0)
    server.publish([pose(4, b, (c, 0, 0, c), t=1.1)])
    state = wait_for(browser, lambda s: at(s, 4, b), "the object moved along +x")
    moved = drawn(state, 4)
    assert moved["screen"][0] > obj["screen"][0] + 20
    assert np.allclose(moved["screen"], pinhole(state["camera"], b), atol=0.5)
    assert moved["trail_length"] == 2 and moved["truth"] is None
    assert state["frames"] > frames
    up = (0.3, 1.0, 0.3)
    server.publish([pose(4, up, (c, 0, 0, c), t=1.2)])
    state = wait_for(browser, lambda s: at(s, 4, up), "the object moved along +z")
    assert drawn(state, 4)["screen"][1] < moved["screen"][1] - 20

    # The side panel shows the tracker's figures in display units.
    expected = ("pose rate 30.0 Hz", "residual 390 µrad", "link ok", "latency p50 21.0 ms",
                "latency p99 34.0 ms", "frames bad 2", "duration 12.5 s")
    wait_for(browser, lambda s: all(t in browser.find_element("id", "stats").text for t in expected),
             f"the tracker's figures {expected} in the side panel")
    assert "position rmse —" in browser.find_element("id", "stats").text
    shot = tmp_path / "view-one-object.png"
    browser.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    print(f"screenshot: {shot}")
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors


def test_hundred_objects_at_pose_rate(browser, server, tmp_path):
    n, rate_hz, batches = 100, 30.0, 60
    server.set_scene(scene_for({i: TRIANGLE for i in range(n)}))
    browser.get(server.url)
    wait_for(browser, lambda s: s["connected"] and s["scene_objects"] == n, "the 100-object scene")

    def position(i, k):   # a 10 x 10 block 2 m ahead, every object circling at its own phase
        phase = 2 * math.pi * k / batches + i
        return (-1.0 + 0.2 * (i % 10) + 0.05 * math.cos(phase), 1.5 + 0.2 * (i // 10) + 0.05 * math.sin(phase),
                -0.5 + 0.01 * i)

    def host():
        for k in range(batches):
            server.publish([pose(i, position(i, k), seen=(True, True, k % 2 == 0), t=k / rate_hz)
                            for i in range(n)])
            time.sleep(1 / rate_hz)

    thread = threading.Thread(target=host, daemon=True)
    thread.start()
    thread.join(timeout=60)
    assert not thread.is_alive()
    final = {i: position(i, batches - 1) for i in range(n)}
    state = wait_for(browser, lambda s: len(s["objects"]) == n and all(at(s, i, p) for i, p in final.items()),
                     "all 100 objects at their last poses")
    assert all(o["seen"] == [True, True, False] for o in state["objects"])
    assert all(o["trail_length"] >= 2 for o in state["objects"])
    frames = state["frames"]
    server.publish([pose(0, (0.0, 1.0, 0.0), seen=(True, True, True), t=5.0)])
    state = wait_for(browser, lambda s: at(s, 0, (0.0, 1.0, 0.0)), "object 0 moved after the burst")
    assert state["frames"] > frames
    row = "0 · paper-triangle 0, 1000, 0 mm · 3/3"
    wait_for(browser, lambda s: row in browser.find_element("id", "objects").text,
             "object 0's new position in the side panel")
    shot = tmp_path / "view-100-objects.png"
    browser.save_screenshot(str(shot))
    print(f"screenshot: {shot}")


def test_page_recovers_by_itself_when_the_host_restarts(browser):
    first = ViewServer(port=0).start()
    port = first.port
    try:
        first.set_scene(scene_for({1: QUAD}))
        first.publish([pose(1, (0.0, 1.0, 0.0))])
        browser.get(first.url)
        wait_for(browser, lambda s: at(s, 1, (0.0, 1.0, 0.0)), "the first host's object")
        browser.execute_script("window.notReloaded = true")
    finally:
        first.stop()
    wait_for(browser, lambda s: not s["connected"], "that the host went away")

    second = ViewServer(port=port).start()
    try:
        second.set_scene(scene_for({2: TRIANGLE}))
        second.publish([pose(2, (0.2, 1.5, 0.1), seen=(True, True, True))])
        state = wait_for(browser, lambda s: s["connected"] and at(s, 2, (0.2, 1.5, 0.1)) and not drawn(s, 1),
                         "the restarted host's new scene and object")
        assert drawn(state, 2)["name"] == "paper-triangle"
        assert browser.execute_script("return window.notReloaded") is True   # recovered without a reload
        assert "live" in browser.find_element("id", "status").text
    finally:
        second.stop()


def test_mouse_orbits_and_zooms_the_camera(browser, server):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
    server.set_scene(scene_for({0: QUAD}))
    server.publish([pose(0, (0.2, 1.2, 0.1))])
    browser.get(server.url)
    before = wait_for(browser, lambda s: at(s, 0, (0.2, 1.2, 0.1)), "the object")
    canvas = browser.find_element("id", "view")

    def distance(camera):
        return np.linalg.norm(np.subtract(camera["eye"], camera["target"]))

    ActionChains(browser).move_to_element(canvas).click_and_hold().move_by_offset(120, 40).release().perform()
    orbited = wait_for(browser, lambda s: not np.allclose(s["camera"]["eye"], before["camera"]["eye"]),
                       "the camera orbiting after a drag")
    # An orbit turns the eye about the target: same target, same distance, the object drawn elsewhere.
    assert np.allclose(orbited["camera"]["target"], before["camera"]["target"])
    assert distance(orbited["camera"]) == pytest.approx(distance(before["camera"]))
    obj = drawn(orbited, 0)
    assert np.allclose(obj["position"], (0.2, 1.2, 0.1))
    assert np.allclose(obj["screen"], pinhole(orbited["camera"], obj["position"]), atol=0.5)
    assert not np.allclose(obj["screen"], drawn(before, 0)["screen"], atol=5)

    ActionChains(browser).scroll_from_origin(ScrollOrigin.from_element(canvas), 0, 300).perform()
    zoomed = wait_for(browser, lambda s: distance(s["camera"]) > distance(orbited["camera"]) * 1.1,
                      "the camera moving away after scrolling down")
    assert np.allclose(zoomed["camera"]["target"], orbited["camera"]["target"])


STATION_RGB = {0: (0xFF, 0x8C, 0x42), 1: (0xA9, 0x8B, 0xFF)}   # the page's colours for stations 0 and 1


def lines_of(obj):
    return sorted((line["sensor"], line["station"]) for line in obj["seen_by_lines"])


def block(browser, centre, half=3):
    """The canvas' RGB over a (2 half + 1)^2 pixel square about a CSS pixel."""
    return browser.execute_script(
        "const [x, y, h] = arguments, out = [];"
        "for (let dy = -h; dy <= h; dy++) for (let dx = -h; dx <= h; dx++)"
        "  out.push(window.dualsweepView.pixel(x + dx, y + dy).slice(0, 3));"
        "return out;", float(centre[0]), float(centre[1]), half)


def violet(rgb):   # station 1's colour, alone or blended over the background; not the estimate's blue
    r, g, b = rgb
    return b > 120 and b > r + 30 and r > g


def test_two_stations_their_fields_of_view_and_which_sees_each_sensor(browser, server, tmp_path):
    # Station 0 at (-1, -1, 1) with the identity orientation (looks along +y), the default fan (60
    # degrees, drawn 3 m out); station 1 at (1, 2, 1) turned half a turn about z (looks along -y;
    # its x is room -x), a 45 degree fan drawn 2 m out.
    server.set_scene(scene_for({7: QUAD}, floor_z=0.0, base_stations=[
        {"id": 0, "position": [-1, -1, 1]},
        {"id": 1, "position": [1, 2, 1], "quaternion": [0, 0, 0, 1], "fan_half_angle_rad": math.pi / 4,
         "reach_m": 2.0}]))
    browser.get(server.url)
    state = wait_for(browser, lambda s: len(s["stations"]) == 2, "both base stations")
    st0, st1 = sorted(state["stations"], key=lambda b: b["id"])
    # Field-of-view corners, in the page's order (top at azimuth 0, top at pi, bottom at 0, bottom at
    # pi): station point r (cos el cos az, cos el sin az, sin el), turned and moved into the room.
    s60, c60, s45 = math.sin(math.pi / 3), 0.5, math.sqrt(0.5)
    assert np.allclose(st0["fov_corners_world"], [(-1 + 3 * c60, -1, 1 + 3 * s60), (-1 - 3 * c60, -1, 1 + 3 * s60),
                                                  (-1 + 3 * c60, -1, 1 - 3 * s60), (-1 - 3 * c60, -1, 1 - 3 * s60)],
                       atol=1e-9)
    assert np.allclose(st1["fov_corners_world"], [(1 - 2 * s45, 2, 1 + 2 * s45), (1 + 2 * s45, 2, 1 + 2 * s45),
                                                  (1 - 2 * s45, 2, 1 - 2 * s45), (1 + 2 * s45, 2, 1 - 2 * s45)],
                       atol=1e-9)
    # The fan's central ray at reach: in front of each station, i.e. along its +y.
    assert np.allclose(st0["fov_front_world"], (-1, 2, 1)) and np.allclose(st1["fov_front_world"], (1, 0, 1))
    for st in (st0, st1):
        assert np.allclose(st["screen"], pinhole(state["camera"], st["position"]), atol=0.5)
        for world, screen in zip(st["fov_corners_world"], st["fov_corners_screen"]):
            assert screen is not None and np.allclose(screen, pinhole(state["camera"], world), atol=0.5)
    assert st0["color"] != st1["color"]
    wait_for(browser, lambda s: all(t in browser.find_element("id", "stations").text
                                    for t in ("0 · base station 0", "-1000, -1000, 1000 mm",
                                              "1 · base station 1", "1000, 2000, 1000 mm")),
             "both stations in the side panel")

    # Three sweeps published back to back (the page may get only the last pose): station 0 sees
    # sensors 0, 1; station 1 sees 1, 2; station 0 sees 0 again. So, within the 0.5 s window: sensor 0
    # by station 0, sensor 1 by both, sensor 2 by station 1 only, sensor 3 by none: four lines.
    p = (0.0, 0.5, 1.0)
    sensors = np.array(p) + QUAD.positions     # identity orientation
    server.publish([{**pose(7, p, seen=(True, True, False, False), t=2.0), "station": 0, "stations": [0]}])
    server.publish([{**pose(7, p, seen=(False, True, True, False), t=2.1), "station": 1, "stations": [0, 1]}])
    server.publish([{**pose(7, p, seen=(True, False, False, False), t=2.2), "station": 0, "stations": [0, 1]}])
    state = wait_for(browser, lambda s: drawn(s, 7) and drawn(s, 7)["time_s"] == 2.2, "the third sweep's pose")
    obj = drawn(state, 7)
    assert lines_of(obj) == [(0, 0), (1, 0), (1, 1), (2, 1)]
    [only] = [line for line in obj["seen_by_lines"] if line["sensor"] == 2]
    assert only["station"] == 1 and np.allclose(only["to"], (1, 2, 1)) and np.allclose(only["from"], sensors[2])
    for line in obj["seen_by_lines"]:
        assert np.allclose(line["from"], sensors[line["sensor"]], atol=1e-6)
        assert np.allclose(line["to"], [(-1, -1, 1), (1, 2, 1)][line["station"]])
        assert np.allclose(line["from_screen"], pinhole(state["camera"], line["from"]), atol=0.5)
        assert np.allclose(line["to_screen"], pinhole(state["camera"], line["to"]), atol=0.5)
    assert obj["stations"] == [0, 1]
    wait_for(browser, lambda s: "stations: 0, 1" in browser.find_element("id", "objects").text,
             "the stations the estimate used in the side panel")
    # On the canvas: station 1's colour halfway along sensor 2's line.
    halfway = (np.array(only["from_screen"]) + np.array(only["to_screen"])) / 2
    assert any(violet(rgb) for rgb in block(browser, halfway)), block(browser, halfway)
    shot = tmp_path / "view-two-stations.png"
    browser.save_screenshot(str(shot))
    print(f"screenshot: {shot}")

    # 0.45 s later station 0 sees sensor 3 only: the window (from 2.15 s) keeps station 0's sweep of
    # 2.2 s (sensor 0) and drops those of 2.0 and 2.1 s. Two lines, both to station 0; station 1's are gone.
    server.publish([{**pose(7, p, seen=(False, False, False, True), t=2.65), "station": 0, "stations": [0]}])
    state = wait_for(browser, lambda s: drawn(s, 7)["time_s"] == 2.65, "the fourth sweep's pose")
    assert lines_of(drawn(state, 7)) == [(0, 0), (3, 0)]
    assert not any(violet(rgb) for rgb in block(browser, halfway)), block(browser, halfway)
    wait_for(browser, lambda s: "stations: 0" in browser.find_element("id", "objects").text
             and "stations: 0, 1" not in browser.find_element("id", "objects").text,
             "the estimate's stations updated in the side panel")
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
