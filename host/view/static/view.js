// dualsweep live view: canvas 2D with a hand-written perspective camera, fed by Server-Sent Events.
// Room frame: x right, y forward, z up, metres (one station at the identity: its own frame). Poses: R
// object->room from a w-first quaternion, p. Each base station: its pose station->room, the same way.
"use strict";
(function () {
  const COLOR = {
    background: "#11151a", grid: "rgba(60,170,90,0.42)", gridMetre: "rgba(80,200,110,0.75)",
    estimate: "#40c4ff", estimateFill: "rgba(64,196,255,0.28)", trail: "rgba(64,196,255,0.55)",
    truth: "#ff4fd8", truthTrail: "rgba(255,79,216,0.5)", seen: "#ffd23f", unseen: "#4a5059",
    unseenEdge: "#8a929c", base: "#c9d1db", x: "#ff5a5a", y: "#5ad25a", z: "#5a8cff",
    drop: "rgba(200,210,220,0.25)", label: "#aab4c0",
  };
  // One colour per base station (by id), for its box, its field of view and the lines to what it sees.
  const STATION_COLORS = ["#ff8c42", "#a98bff", "#5ee0c0", "#e8e8e8"];
  const stationColor = (id) => STATION_COLORS[id % STATION_COLORS.length];
  const FOV_ALPHA = 0.07;       // the field of view's surfaces: faint, so objects behind stay visible
  const SEEN_BY_ALPHA = 0.75;
  const ARC_STEPS = 24;
  const NEAR = 0.01;            // metres: geometry closer to the eye than this is clipped
  const MAX_GRID_HALF = 25;     // metres: the grid never grows past this
  const LABELS_UP_TO = 16;      // objects: beyond this, names would only clutter
  const PANEL_PERIOD_MS = 250;  // DOM updates are slow; the canvas redraws on every frame

  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const view = {
    scene: null, objects: new Map(), stats: {}, connected: false, frames: 0, dirty: true,
    poseCount: 0, rate: {poses: 0, frames: 0, t0: performance.now(), poses0: 0, frames0: 0},
    grid: null, lastPanel: 0, width: 0, height: 0, drawnStations: [],
  };
  const cam = {yaw: -60 * Math.PI / 180, pitch: 25 * Math.PI / 180, distance: 4, target: [0, 1.5, -0.5],
               fovY: 50 * Math.PI / 180, userMoved: false, fittedToPoses: false};

  // ---------------------------------------------------------------- maths
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => scale(a, 1 / Math.hypot(a[0], a[1], a[2]));

  function rotation(q) {  // w-first unit quaternion -> 3x3 rows
    const [w, x, y, z] = q;
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]];
  }
  const transform = (R, p, s) => [dot(R[0], s) + p[0], dot(R[1], s) + p[1], dot(R[2], s) + p[2]];

  // The camera orbits its target; `basis` is recomputed once per frame.
  let basis = null;
  function updateBasis() {
    const cp = Math.cos(cam.pitch);
    const eye = add(cam.target, scale([cp * Math.cos(cam.yaw), cp * Math.sin(cam.yaw), Math.sin(cam.pitch)],
                                      cam.distance));
    const f = unit(sub(cam.target, eye));
    const r = unit(cross(f, [0, 0, 1]));
    const u = cross(r, f);
    basis = {eye, f, r, u, focal: (view.height / 2) / Math.tan(cam.fovY / 2)};
  }
  function toCamera(P) {
    const d = sub(P, basis.eye);
    return [dot(d, basis.r), dot(d, basis.u), dot(d, basis.f)];
  }
  function toScreen(c) {
    return [view.width / 2 + basis.focal * c[0] / c[2], view.height / 2 - basis.focal * c[1] / c[2]];
  }
  function project(P) {  // world point -> CSS pixels on the canvas, or null behind the eye
    const c = toCamera(P);
    return c[2] > NEAR ? toScreen(c) : null;
  }
  function segment(A, B) {  // world segment -> screen segment, clipped at the near plane
    let a = toCamera(A), b = toCamera(B);
    if (a[2] <= NEAR && b[2] <= NEAR) return null;
    if (a[2] <= NEAR || b[2] <= NEAR) {
      const t = (NEAR - a[2]) / (b[2] - a[2]);
      const m = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), NEAR];
      if (a[2] <= NEAR) a = m; else b = m;
    }
    return [toScreen(a), toScreen(b)];
  }
  function strokePolyline(points) {
    let open = false;
    for (let i = 1; i < points.length; i++) {
      const s = segment(points[i - 1], points[i]);
      if (!s) { open = false; continue; }
      if (!open) ctx.moveTo(s[0][0], s[0][1]);
      ctx.lineTo(s[1][0], s[1][1]);
      open = true;
    }
  }

  // ---------------------------------------------------------------- data from the host
  function applyScene(scene) {
    view.scene = scene;   // null: the host has no scene (yet)
    const defs = scene ? scene.objects : [];
    view.objects = new Map(defs.map((o) => [o.id, {def: o, pose: null, trail: [], truthTrail: [], drawn: null}]));
    view.grid = null;
    if (scene) document.getElementById("seen-window").textContent = String(scene.seen_window_s);
    cam.fittedToPoses = false;
    if (!cam.userMoved) fit();
    view.dirty = true;
  }

  function applyPoses(msg) {
    const limit = view.scene ? view.scene.trail_points : 0;
    if (msg.full) {
      for (const obj of view.objects.values()) { obj.pose = null; obj.trail = []; obj.truthTrail = []; }
    }
    for (const pose of msg.objects) {
      const obj = view.objects.get(pose.id);
      if (!obj) continue;
      obj.pose = pose;
      obj.trail.push(...pose.trail);
      obj.truthTrail.push(...pose.truth_trail);
      if (obj.trail.length > limit) obj.trail.splice(0, obj.trail.length - limit);
      if (obj.truthTrail.length > limit) obj.truthTrail.splice(0, obj.truthTrail.length - limit);
    }
    view.poseCount += msg.objects.length;
    if (!cam.userMoved && !cam.fittedToPoses && msg.objects.length) { fit(); cam.fittedToPoses = true; }
    view.dirty = true;
  }

  function connect() {
    const events = new EventSource("/events");
    events.onopen = () => { view.connected = true; showStatus(); };
    // EventSource retries by itself after a network error; only a refused stream closes it for good.
    events.onerror = () => {
      view.connected = false; showStatus();
      if (events.readyState === EventSource.CLOSED) setTimeout(connect, 1000);
    };
    events.addEventListener("scene", (e) => applyScene(JSON.parse(e.data)));
    events.addEventListener("poses", (e) => applyPoses(JSON.parse(e.data)));
    events.addEventListener("stats", (e) => { view.stats = JSON.parse(e.data); view.lastPanel = 0; });
  }

  // ---------------------------------------------------------------- camera control
  function points() {  // what the camera should see: base stations and the objects' latest positions
    const pts = [];
    if (view.scene) for (const b of view.scene.base_stations) pts.push(b.position);
    for (const obj of view.objects.values()) if (obj.pose) pts.push(obj.pose.position);
    if (pts.length < 2) pts.push([0, 1.5, 0]);  // no object yet: the first metres of the scan volume
    return pts;
  }
  function fit() {
    const pts = points();
    const lo = [0, 1, 2].map((k) => Math.min(...pts.map((p) => p[k])));
    const hi = [0, 1, 2].map((k) => Math.max(...pts.map((p) => p[k])));
    cam.target = lo.map((v, k) => (v + hi[k]) / 2);
    const radius = Math.max(0.3, Math.hypot(...sub(hi, lo)) / 2);
    cam.distance = 1.25 * radius / Math.sin(cam.fovY / 2);
    view.dirty = true;
  }

  let drag = null;
  canvas.addEventListener("pointerdown", (e) => {
    drag = {x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey};
    canvas.setPointerCapture(e.pointerId);
    canvas.classList.add("dragging");
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {  // move the target in the view plane, one pixel per pixel at the target's depth
      const k = cam.distance / basis.focal;
      cam.target = add(cam.target, add(scale(basis.r, -dx * k), scale(basis.u, dy * k)));
    } else {
      cam.yaw -= dx * 0.008;
      cam.pitch = Math.max(-1.55, Math.min(1.55, cam.pitch + dy * 0.008));
    }
    cam.userMoved = true; view.dirty = true;
  });
  const endDrag = () => { drag = null; canvas.classList.remove("dragging"); };
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    cam.distance = Math.max(0.05, Math.min(200, cam.distance * Math.exp(e.deltaY * 0.001)));
    cam.userMoved = true; view.dirty = true;
  }, {passive: false});
  canvas.addEventListener("dblclick", () => { cam.userMoved = false; fit(); });
  window.addEventListener("keydown", (e) => { if (e.key === "f") { cam.userMoved = false; fit(); } });
  window.addEventListener("resize", () => { view.dirty = true; });

  // ---------------------------------------------------------------- drawing
  function resize() {
    const dpr = window.devicePixelRatio || 1;
    view.width = canvas.clientWidth; view.height = canvas.clientHeight;
    const w = Math.round(view.width * dpr), h = Math.round(view.height * dpr);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }

  function gridBounds() {  // grows to cover everything seen since the scene came, in 20 cm steps
    const step = view.scene.grid_m;
    const pts = points();
    for (const obj of view.objects.values()) if (obj.truthTrail.length) pts.push(obj.truthTrail.at(-1));
    const snap = (v, dir) => Math.max(-MAX_GRID_HALF, Math.min(MAX_GRID_HALF,
                                      (dir < 0 ? Math.floor : Math.ceil)((v + dir * 0.4) / step) * step));
    const g = {x0: snap(Math.min(...pts.map((p) => p[0])), -1), x1: snap(Math.max(...pts.map((p) => p[0])), 1),
               y0: snap(Math.min(...pts.map((p) => p[1])), -1), y1: snap(Math.max(...pts.map((p) => p[1])), 1)};
    if (view.grid) {
      g.x0 = Math.min(g.x0, view.grid.x0); g.x1 = Math.max(g.x1, view.grid.x1);
      g.y0 = Math.min(g.y0, view.grid.y0); g.y1 = Math.max(g.y1, view.grid.y1);
    }
    return (view.grid = g);
  }

  function drawGrid() {
    const g = gridBounds(), step = view.scene.grid_m, z = view.scene.floor_z;
    for (const metre of [false, true]) {
      ctx.beginPath();
      for (let i = Math.round(g.x0 / step); i <= Math.round(g.x1 / step); i++) {
        if ((i % 5 === 0) !== metre) continue;
        const s = segment([i * step, g.y0, z], [i * step, g.y1, z]);
        if (s) { ctx.moveTo(...s[0]); ctx.lineTo(...s[1]); }
      }
      for (let j = Math.round(g.y0 / step); j <= Math.round(g.y1 / step); j++) {
        if ((j % 5 === 0) !== metre) continue;
        const s = segment([g.x0, j * step, z], [g.x1, j * step, z]);
        if (s) { ctx.moveTo(...s[0]); ctx.lineTo(...s[1]); }
      }
      ctx.strokeStyle = metre ? COLOR.gridMetre : COLOR.grid;
      ctx.lineWidth = 1;
      ctx.stroke();
    }
  }

  function drawLine(A, B, color, width) {
    const s = segment(A, B);
    if (!s) return null;
    ctx.beginPath(); ctx.moveTo(...s[0]); ctx.lineTo(...s[1]);
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.stroke();
    return s[1];
  }

  // The fan's reach in the station's frame: azimuth 0..pi (in front, +y), elevation within +- the fan's
  // half angle, out to reach_m. Outlines: the top and bottom cones' far arcs, three far meridians
  // (azimuth 0, pi/2, pi) and the rays from the station to the corners; surfaces: the two cones.
  function fovGeometry(b) {
    const R = rotation(b.quaternion), h = b.fan_half_angle_rad, r = b.reach_m;
    const at = (az, el) => transform(R, b.position, [r * Math.cos(el) * Math.cos(az), r * Math.cos(el) * Math.sin(az),
                                                     r * Math.sin(el)]);
    const arc = (el) => Array.from({length: ARC_STEPS + 1}, (_, i) => at(Math.PI * i / ARC_STEPS, el));
    const meridian = (az) => Array.from({length: ARC_STEPS / 2 + 1}, (_, i) => at(az, -h + 2 * h * i / (ARC_STEPS / 2)));
    const top = arc(h), bottom = arc(-h);
    const corners = [top[0], top[ARC_STEPS], bottom[0], bottom[ARC_STEPS]];
    return {top, bottom, corners, front: at(Math.PI / 2, 0), meridians: [0, Math.PI / 2, Math.PI].map(meridian),
            rays: [...corners, top[ARC_STEPS / 2], bottom[ARC_STEPS / 2]]};
  }

  function fillFan(apex, arc, color) {
    const screen = [apex, ...arc].map(project);
    if (screen.some((s) => !s)) return;   // partly behind the eye: the outline (clipped) is enough
    ctx.beginPath(); ctx.moveTo(...screen[0]);
    for (const s of screen.slice(1)) ctx.lineTo(...s);
    ctx.closePath();
    ctx.globalAlpha = FOV_ALPHA; ctx.fillStyle = color; ctx.fill(); ctx.globalAlpha = 1;
  }

  function drawFieldOfView(b, color) {
    const g = fovGeometry(b);
    fillFan(b.position, g.top, color);
    fillFan(b.position, g.bottom, color);
    ctx.beginPath();
    for (const line of [g.top, g.bottom, ...g.meridians]) strokePolyline(line);
    for (const tip of g.rays) strokePolyline([b.position, tip]);
    ctx.globalAlpha = 0.45; ctx.strokeStyle = color; ctx.lineWidth = 1; ctx.stroke(); ctx.globalAlpha = 1;
    return g;
  }

  function drawBaseStation(b) {
    const color = stationColor(b.id);
    const fov = drawFieldOfView(b, color);
    const R = rotation(b.quaternion), h = 0.05;
    const corner = (i) => transform(R, b.position, [(i & 1 ? h : -h), (i & 2 ? h : -h), (i & 4 ? h : -h)]);
    ctx.beginPath();
    for (const [i, j] of [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5],
                          [2, 6], [3, 7]]) {
      const s = segment(corner(i), corner(j));
      if (s) { ctx.moveTo(...s[0]); ctx.lineTo(...s[1]); }
    }
    ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.stroke();
    ctx.font = "12px system-ui, sans-serif";
    for (const [k, name] of [[0, "x"], [1, "y"], [2, "z"]]) {
      const axis = [0, 0, 0]; axis[k] = 0.4;
      const tip = drawLine(b.position, transform(R, b.position, axis), COLOR[name], 2.5);
      if (tip) { ctx.fillStyle = COLOR[name]; ctx.fillText(name, tip[0] + 4, tip[1] + 4); }
    }
    const at = project(transform(R, b.position, [0, 0, -h]));
    if (at) { ctx.fillStyle = color; ctx.fillText(b.name, at[0] + 8, at[1] + 16); }
    view.drawnStations.push({id: b.id, name: b.name, color, position: b.position, quaternion: b.quaternion,
                             fan_half_angle_rad: b.fan_half_angle_rad, reach_m: b.reach_m,
                             screen: project(b.position), fov_corners_world: fov.corners, fov_front_world: fov.front,
                             fov_corners_screen: fov.corners.map(project)});
  }

  // A thin line from each sensor to every station that saw it lately (the host's seen_by), in the
  // station's colour; drawn under the constellation so the sensor dots stay on top.
  function drawSeenBy(pose, world) {
    const lines = [];
    if (!pose.seen_by) return lines;
    const stations = new Map(view.scene.base_stations.map((b) => [b.id, b]));
    ctx.lineWidth = 1.5; ctx.globalAlpha = SEEN_BY_ALPHA;
    pose.seen_by.forEach((ids, i) => {
      for (const id of ids) {
        const b = stations.get(id);
        if (!b) continue;
        const s = segment(world[i], b.position);
        lines.push({sensor: i, station: id, from: world[i], to: b.position, from_screen: s && s[0],
                    to_screen: s && s[1]});
        if (!s) continue;
        ctx.beginPath(); ctx.moveTo(...s[0]); ctx.lineTo(...s[1]);
        ctx.strokeStyle = stationColor(id); ctx.stroke();
      }
    });
    ctx.globalAlpha = 1;
    return lines;
  }

  function drawConstellation(world, outline, stroke, fill, dashed) {
    const screen = world.map(project);
    const ring = outline.map((i) => screen[i]);
    if (ring.length < 2 || ring.some((s) => !s)) return screen;
    ctx.beginPath();
    ctx.moveTo(...ring[0]);
    for (const s of ring.slice(1)) ctx.lineTo(...s);
    if (ring.length > 2) ctx.closePath();
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    ctx.setLineDash(dashed ? [5, 4] : []);
    ctx.strokeStyle = stroke; ctx.lineWidth = 2; ctx.stroke();
    ctx.setLineDash([]);
    return screen;
  }

  function drawObject(obj, labelled) {
    const {def, pose} = obj;
    const z = view.scene.floor_z;
    if (obj.trail.length > 1) {
      ctx.beginPath(); strokePolyline(obj.trail);
      ctx.strokeStyle = COLOR.trail; ctx.lineWidth = 1.5; ctx.stroke();
    }
    let truth = null;
    if (pose.truth) {
      if (obj.truthTrail.length > 1) {
        ctx.beginPath(); strokePolyline(obj.truthTrail);
        ctx.setLineDash([4, 4]); ctx.strokeStyle = COLOR.truthTrail; ctx.lineWidth = 1.2; ctx.stroke();
        ctx.setLineDash([]);
      }
      const Rt = rotation(pose.truth.quaternion);
      const world = def.sensors.map((s) => transform(Rt, pose.truth.position, s));
      const screen = drawConstellation(world, def.outline, COLOR.truth, null, true);
      ctx.fillStyle = COLOR.truth;
      for (const s of screen) if (s) ctx.fillRect(s[0] - 2.5, s[1] - 2.5, 5, 5);
      truth = {position: pose.truth.position, quaternion: pose.truth.quaternion,
               screen: project(pose.truth.position), sensors_screen: screen};
    }
    const p = pose.position;
    drawLine(p, [p[0], p[1], z], COLOR.drop, 1);   // a drop line to the floor gives the eye depth
    const R = rotation(pose.quaternion);
    const world = def.sensors.map((s) => transform(R, p, s));
    const seenBy = drawSeenBy(pose, world);
    const screen = drawConstellation(world, def.outline, COLOR.estimate, COLOR.estimateFill, false);
    // Sensor dots are about 1.5 cm across, within 2..5 px, so far objects keep their outline visible.
    const depth = toCamera(p)[2];
    const radius = Math.max(2, Math.min(5, basis.focal * 0.0075 / Math.max(depth, NEAR)));
    screen.forEach((s, i) => {
      if (!s) return;
      ctx.beginPath(); ctx.arc(s[0], s[1], pose.seen[i] ? radius : radius * 0.8, 0, 2 * Math.PI);
      ctx.fillStyle = pose.seen[i] ? COLOR.seen : COLOR.unseen; ctx.fill();
      ctx.strokeStyle = pose.seen[i] ? "#3a2f00" : COLOR.unseenEdge; ctx.lineWidth = 1; ctx.stroke();
    });
    const at = project(p);
    if (labelled && at) {
      ctx.font = "12px system-ui, sans-serif"; ctx.fillStyle = COLOR.label;
      ctx.fillText(def.name, at[0] + 10, at[1] - 10);
    }
    obj.drawn = {id: def.id, name: def.name, time_s: pose.time_s, position: p, quaternion: pose.quaternion,
                 seen: pose.seen, screen: at, sensors_world: world, sensors_screen: screen, truth,
                 trail_length: obj.trail.length, station: pose.station ?? null, stations: pose.stations ?? null,
                 seen_by: pose.seen_by ?? null, seen_by_lines: seenBy};
  }

  function draw() {
    resize();
    updateBasis();
    ctx.fillStyle = COLOR.background;
    ctx.fillRect(0, 0, view.width, view.height);
    if (view.scene) {
      drawGrid();
      view.drawnStations = [];
      for (const b of view.scene.base_stations) drawBaseStation(b);
      const live = [...view.objects.values()].filter((o) => o.pose);
      for (const o of view.objects.values()) if (!o.pose) o.drawn = null;
      live.sort((a, b) => toCamera(b.pose.position)[2] - toCamera(a.pose.position)[2]);  // far first
      for (const obj of live) drawObject(obj, live.length <= LABELS_UP_TO);
    } else {
      ctx.fillStyle = COLOR.label; ctx.font = "15px system-ui, sans-serif";
      ctx.fillText(view.connected ? "waiting for the tracker's scene…" : "waiting for the host…", 24, 36);
    }
    view.frames++;
  }

  // ---------------------------------------------------------------- side panel
  // Name suffixes give the SI unit; the panel shows each in a unit people read (seconds below 1 as ms).
  const UNITS = [["_hz", () => [1, "Hz"]], ["_s", (v) => (Math.abs(v) < 1 ? [1e3, "ms"] : [1, "s"])],
                 ["_rad", () => [1e6, "µrad"]], ["_m", () => [1e3, "mm"]]];
  function figure(key, value) {  // SI in, display units out: latency_p50_s -> "latency p50", "1.20 ms"
    const found = UNITS.find(([suffix]) => key.endsWith(suffix));
    const label = found ? key.slice(0, -found[0].length) : key;
    let text;
    if (value === null || value === undefined) text = "—";
    else if (typeof value === "number") {
      const [factor, symbol] = found ? found[1](value) : [1, ""];
      const v = value * factor;
      const plain = Math.abs(v) >= 1000 || (!found && Number.isInteger(v));   // counters stay integers
      text = (plain ? v.toFixed(0) : v.toPrecision(3)) + (symbol ? " " + symbol : "");
    } else text = String(value);
    return [label.replaceAll("_", " "), text];
  }
  function rows(table, pairs) {
    table.replaceChildren(...pairs.map(([k, v]) => {
      const tr = document.createElement("tr");
      const a = document.createElement("td"), b = document.createElement("td");
      a.textContent = k; b.textContent = v; b.className = "v";
      tr.append(a, b);
      return tr;
    }));
  }
  function showStatus() {
    const el = document.getElementById("status");
    el.textContent = view.connected ? "live" : "reconnecting…";
    el.className = "status " + (view.connected ? "up" : "down");
  }
  function updatePanel(now) {
    const r = view.rate, dt = (now - r.t0) / 1000;
    if (dt >= 1) {
      r.poses = (view.poseCount - r.poses0) / dt; r.frames = (view.frames - r.frames0) / dt;
      r.t0 = now; r.poses0 = view.poseCount; r.frames0 = view.frames;
    }
    const entries = Object.entries(view.stats);
    rows(document.getElementById("stats"), entries.length ? entries.map(([k, v]) => figure(k, v))
                                                          : [["no figures yet", ""]]);
    const live = [...view.objects.values()].filter((o) => o.pose);
    rows(document.getElementById("page"), [["objects drawn", `${live.length} / ${view.objects.size}`],
      ["updates received", `${r.poses.toFixed(0)} /s`], ["frames drawn", `${r.frames.toFixed(0)} /s`]]);
    const mm = (v) => (v * 1000).toFixed(0);
    const list = live.slice(0, 12).map((o) => {
      const p = o.pose.position, seen = o.pose.seen.filter(Boolean).length;
      let text = `${mm(p[0])}, ${mm(p[1])}, ${mm(p[2])} mm · ${seen}/${o.pose.seen.length}`;
      if (o.pose.truth) text += ` · err ${mm(Math.hypot(...sub(p, o.pose.truth.position)))} mm`;
      if (o.pose.stations) text += ` · stations: ${o.pose.stations.length ? o.pose.stations.join(", ") : "none"}`;
      return [`${o.def.id} · ${o.def.name}`, text];
    });
    if (live.length > 12) list.push([`+ ${live.length - 12} more`, ""]);
    rows(document.getElementById("objects"), list);
    const bases = view.scene ? view.scene.base_stations : [];
    rows(document.getElementById("stations"), bases.map((b) => [`${b.id} · ${b.name}`,
      `${b.position.map(mm).join(", ")} mm`]));
    document.querySelectorAll("#stations tr").forEach((tr, i) => { tr.cells[0].style.color = stationColor(bases[i].id); });
  }

  function tick(now) {
    if (view.dirty) { view.dirty = false; draw(); }
    if (now - view.lastPanel >= PANEL_PERIOD_MS) { view.lastPanel = now; updatePanel(now); }
    requestAnimationFrame(tick);
  }

  // A small hook for tests and for poking at the view from the browser console.
  window.dualsweepView = {
    state() {
      return {
        frames: view.frames, connected: view.connected, stats: view.stats,
        scene_objects: view.scene ? view.scene.objects.length : 0,
        stations: view.scene ? view.drawnStations : [],
        camera: basis && {eye: basis.eye, target: cam.target, up: [0, 0, 1], fov_y: cam.fovY,
                          width: view.width, height: view.height},
        objects: [...view.objects.values()].filter((o) => o.drawn).map((o) => o.drawn),
      };
    },
    pixel(x, y) {  // RGBA of the canvas at CSS pixel (x, y)
      const dpr = window.devicePixelRatio || 1;
      return [...ctx.getImageData(Math.round(x * dpr), Math.round(y * dpr), 1, 1).data];
    },
  };

  showStatus();
  connect();
  requestAnimationFrame(tick);
})();
