// qpstack's 3-D scene, shared by the replay and live pages: a small canvas
// renderer. Perspective projection of segments, points and polygons, sorted
// by depth (far first); orbit, pan and zoom with the mouse; and the plot of
// one series with a cursor. `D` holds the robot's drawn links and, per
// frame, their positions (see specs/src/replay.rs, ReplayData; the live page
// keeps the same fields over a rolling window).
window.QpScene = function (scene, D, opts) {
  "use strict";
  opts = opts || {};
  const SCALE = 1e4; // positions are integers in 0.1 mm
  const nLinks = D.links.length;
  const root = Math.max(0, D.parents.indexOf(null));
  const FOV = (45 * Math.PI) / 360;

  // ---- small vector helpers ----
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => Math.sqrt(dot(a, a));
  const unit = (a) => { const n = norm(a); return n > 1e-12 ? mul(a, 1 / n) : [0, 0, 0]; };

  function pos(f, i) {
    const a = D.positions[f];
    return [a[3 * i] / SCALE, a[3 * i + 1] / SCALE, a[3 * i + 2] / SCALE];
  }

  // ---- the scene's extent, for the camera and the floor ----
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  let centre = [0, 0, 0.5], radius = 1;
  const widen = (p) => { for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); } };
  function fit() {
    lo.fill(Infinity);
    hi.fill(-Infinity);
    const frames = D.t.length;
    for (let f = 0; f < frames; f += Math.max(1, Math.floor(frames / 50))) {
      for (let i = 0; i < nLinks; i++) widen(pos(f, i));
    }
    if (frames > 0) for (let i = 0; i < nLinks; i++) widen(pos(frames - 1, i));
    for (const o of D.obstacles) {
      widen(add(o.position, [o.radius, o.radius, 0]));
      widen(sub(o.position, [o.radius, o.radius, 0]));
    }
    widen([lo[0], lo[1], 0]);
    if (!isFinite(lo[0])) { lo.splice(0, 3, -1, -1, 0); hi.splice(0, 3, 1, 1, 1); }
    centre = mul(add(lo, hi), 0.5);
    radius = Math.max(0.3, 0.5 * norm(sub(hi, lo)));
  }

  // ---- camera: orbit about a target ----
  const camera = {};
  function resetCamera() {
    camera.target = centre.slice();
    camera.yaw = -2.2;
    camera.pitch = 0.45;
    camera.distance = 2.6 * radius;
  }
  fit();
  resetCamera();

  const ctx = scene.getContext("2d");
  const BACKGROUND = "#fbfbfa";
  let last = 0;

  function basis() {
    const c = Math.cos(camera.pitch);
    const eye = add(camera.target, mul([c * Math.cos(camera.yaw), c * Math.sin(camera.yaw), Math.sin(camera.pitch)], camera.distance));
    const forward = unit(sub(camera.target, eye));
    const right = unit(cross(forward, [0, 0, 1]));
    const up = cross(right, forward);
    return { eye, forward, right, up };
  }

  // The screen point (CSS pixels) and depth of world point `p`, and the
  // world length of one CSS pixel at depth `z`.
  function screen(p) {
    const { eye, forward, right, up } = basis();
    const w = scene.clientWidth, h = scene.clientHeight;
    const focal = (0.5 * h) / Math.tan(FOV);
    const v = sub(p, eye);
    const z = dot(v, forward);
    return [0.5 * w + (focal * dot(v, right)) / z, 0.5 * h - (focal * dot(v, up)) / z, z];
  }
  const pixel = (z) => (z * Math.tan(FOV)) / (0.5 * scene.clientHeight);

  // ---- primitives: collected each frame, sorted by depth, drawn ----
  let prims = [];
  const seg = (a, b, color, width) => prims.push({ k: 0, pts: [a, b], color, width });
  const point = (p, r, color) => prims.push({ k: 1, pts: [p], r, color });
  const poly = (pts, fill, stroke) => prims.push({ k: 2, pts, fill, stroke });
  const label = (p, text, color) => prims.push({ k: 3, pts: [p], text, color });
  // A point drawn over everything, whatever its depth (a handle to drag).
  const handle = (p, r, color) => prims.push({ k: 1, pts: [p], r, color, top: true });

  function polyline(points, color, width) {
    for (let i = 1; i < points.length; i++) seg(points[i - 1], points[i], color, width);
  }

  function circle(c, r, axisA, axisB, n) {
    const pts = [];
    for (let i = 0; i <= n; i++) {
      const a = (2 * Math.PI * i) / n;
      pts.push(add(c, add(mul(axisA, r * Math.cos(a)), mul(axisB, r * Math.sin(a)))));
    }
    return pts;
  }

  // ---- solids: collision shapes, world bodies, visual meshes ----
  const QSCALE = 1e4; // quaternions are integers scaled by 1e4
  const COLOURS = { robot: [138, 155, 176], obstacle: [214, 39, 40], marker: [44, 160, 44], visual: [184, 188, 196] };
  const ALPHA = { robot: 1, obstacle: 0.45, marker: 0.45, visual: 1 };
  const LIGHT = unit([0.35, 0.5, 0.8]);
  const rotate = (q, v) => {
    const u = [q[1], q[2], q[3]], w = q[0];
    const t = mul(cross(u, v), 2);
    return add(add(v, mul(t, w)), cross(u, t));
  };
  const qmul = (a, b) => [
    a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
  ];
  const poseOf = (a, k) => ({
    t: [a[k] / SCALE, a[k + 1] / SCALE, a[k + 2] / SCALE],
    q: [a[k + 3] / QSCALE, a[k + 4] / QSCALE, a[k + 5] / QSCALE, a[k + 6] / QSCALE],
  });
  const compose = (a, b) => ({ t: add(a.t, rotate(a.q, b.t)), q: qmul(a.q, b.q) });
  const apply = (g, v) => add(g.t, rotate(g.q, v));
  const shade = (rgb, alpha, n) => {
    const k = 0.55 + 0.45 * Math.abs(dot(n, LIGHT));
    return "rgba(" + rgb.map((c) => Math.round(c * k)).join(",") + "," + alpha + ")";
  };
  const rgba = (rgb, alpha, k) => "rgba(" + rgb.map((c) => Math.round(Math.min(255, c * k))).join(",") + "," + alpha + ")";
  const BOX_FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];

  // With the URDF's meshes drawn, the collision shapes are a faint overlay.
  if ((D.solids || []).some((s) => s.role === "visual")) ALPHA.robot = 0.25;

  function solids(f) {
    if (!D.solids || !D.solids.length) return;
    const poses = D.poses && D.poses[f];
    for (const s of D.solids) {
      const own = poseOf(s.pose, 0);
      const g = s.carrier === null ? own : (poses ? compose(poseOf(poses, 7 * s.carrier), own) : null);
      if (!g) continue;
      const rgb = COLOURS[s.role] || COLOURS.robot, alpha = ALPHA[s.role] || 1;
      const sh = s.shape;
      if (sh.sphere) {
        prims.push({ k: 5, pts: [apply(g, sh.sphere.centre)], r: sh.sphere.radius, fill: rgba(rgb, alpha, 1), light: rgba(rgb, alpha, 1.35) });
      } else if (sh.capsule) {
        prims.push({ k: 4, pts: [apply(g, sh.capsule.a), apply(g, sh.capsule.b)], r: sh.capsule.radius,
          fill: rgba(rgb, alpha, 0.9), light: rgba(rgb, alpha, 1.15) });
      } else if (sh.box) {
        const h = sh.box.half_extents, corners = [];
        for (let c = 0; c < 8; c++) corners.push(apply(g, [c & 4 ? h[0] : -h[0], c & 2 ? h[1] : -h[1], c & 1 ? h[2] : -h[2]]));
        for (const face of BOX_FACES) facet(face.map((i) => corners[i]), rgb, alpha);
      } else if (sh.mesh) {
        const v = sh.mesh.vertices, t = sh.mesh.triangles;
        const at = (i) => apply(g, [v[3 * i] / SCALE, v[3 * i + 1] / SCALE, v[3 * i + 2] / SCALE]);
        for (let i = 0; i + 2 < t.length; i += 3) facet([at(t[i]), at(t[i + 1]), at(t[i + 2])], rgb, alpha);
      }
    }
  }

  // A flat face, shaded by its normal, drawn only when it faces the eye.
  function facet(pts, rgb, alpha) {
    const n = unit(cross(sub(pts[1], pts[0]), sub(pts[2], pts[0])));
    prims.push({ k: 6, pts, n, fill: shade(rgb, alpha, n) });
  }

  const TOOL_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#17becf"];

  function build(f) {
    prims = [];
    const frames = D.t.length;
    // Floor grid at z = 0, 0.5 m apart.
    const g0 = [Math.floor(lo[0] - 0.5), Math.floor(lo[1] - 0.5)];
    const g1 = [Math.ceil(hi[0] + 0.5), Math.ceil(hi[1] + 0.5)];
    for (let x = g0[0]; x <= g1[0] + 1e-9; x += 0.5) seg([x, g0[1], 0], [x, g1[1], 0], "#dcdcd8", 1);
    for (let y = g0[1]; y <= g1[1] + 1e-9; y += 0.5) seg([g0[0], y, 0], [g1[0], y, 0], "#dcdcd8", 1);
    // World axes.
    seg([0, 0, 0], [0.25, 0, 0], "#d62728", 2);
    seg([0, 0, 0], [0, 0.25, 0], "#2ca02c", 2);
    seg([0, 0, 0], [0, 0, 0.25], "#1f77b4", 2);
    // Obstacles: a keep-out cylinder (planar) or sphere.
    for (const o of D.obstacles) {
      const c = o.position;
      if (o.planar) {
        const top = Math.max(hi[2], 0.5);
        const base = circle([c[0], c[1], 0], o.radius, [1, 0, 0], [0, 1, 0], 32);
        poly(base, "rgba(214,39,40,0.15)", "rgba(214,39,40,0.8)");
        polyline(circle([c[0], c[1], top], o.radius, [1, 0, 0], [0, 1, 0], 32), "rgba(214,39,40,0.5)", 1);
        for (let i = 0; i < 8; i++) {
          const a = (Math.PI * i) / 4;
          const p = [c[0] + o.radius * Math.cos(a), c[1] + o.radius * Math.sin(a)];
          seg([p[0], p[1], 0], [p[0], p[1], top], "rgba(214,39,40,0.35)", 1);
        }
        label([c[0], c[1], top], o.name + " (r " + o.radius + " m)", "#b22");
      } else {
        polyline(circle(c, o.radius, [1, 0, 0], [0, 1, 0], 32), "rgba(214,39,40,0.6)", 1);
        polyline(circle(c, o.radius, [1, 0, 0], [0, 0, 1], 32), "rgba(214,39,40,0.6)", 1);
        polyline(circle(c, o.radius, [0, 1, 0], [0, 0, 1], 32), "rgba(214,39,40,0.6)", 1);
        label(c, o.name, "#b22");
      }
    }
    // Height limits: a square at z = max under the frame's first position.
    for (const h of D.heights) {
      const p = frames > 0 ? pos(0, h.frame) : [0, 0, 0];
      const s = 0.25;
      const z = h.max;
      poly([[p[0] - s, p[1] - s, z], [p[0] + s, p[1] - s, z], [p[0] + s, p[1] + s, z], [p[0] - s, p[1] + s, z]],
        "rgba(255,127,14,0.12)", "rgba(255,127,14,0.8)");
      label([p[0] + s, p[1] + s, z], h.name + " ≤ " + z + " m", "#c60");
    }
    if (frames === 0) return;
    const pathStep = Math.max(1, Math.floor(frames / 400));
    // Tool paths: the whole run faint, up to now strong.
    D.tools.forEach(([name, i], n) => {
      const colour = TOOL_COLOURS[n % TOOL_COLOURS.length];
      const past = [], future = [];
      for (let k = 0; k < frames; k += pathStep) (k <= f ? past : future).push(pos(k, i));
      past.push(pos(f, i));
      future.unshift(pos(f, i));
      polyline(future, colour + "40", 1);
      polyline(past, colour, 1.5);
      point(pos(f, i), 4, colour);
      label(pos(f, i), name, colour);
    });
    // Targets of the tracking tasks: a cross now, their path faint.
    (D.targets || []).forEach(([name, at], n) => {
      const colour = TOOL_COLOURS[(n + D.tools.length) % TOOL_COLOURS.length];
      const p = (k) => at[k] && [at[k][0] / SCALE, at[k][1] / SCALE, at[k][2] / SCALE];
      const path = [];
      for (let k = 0; k < frames; k += pathStep) if (at[k]) path.push(p(k));
      polyline(path, colour + "30", 1);
      const now = p(f);
      if (now) {
        const s = 0.02;
        seg(sub(now, [s, 0, 0]), add(now, [s, 0, 0]), colour, 2);
        seg(sub(now, [0, s, 0]), add(now, [0, s, 0]), colour, 2);
        seg(sub(now, [0, 0, s]), add(now, [0, 0, s]), colour, 2);
        label(now, name + " target", colour);
      }
    });
    // The grasped table: from the grippers away from the robot's root.
    if (D.grasp) {
      const a = pos(f, D.grasp[0]), b = pos(f, D.grasp[1]);
      const d = unit(sub(b, a));
      let w = sub(mul(add(a, b), 0.5), pos(f, root));
      w[2] = 0;
      w = unit(sub(w, mul(d, dot(w, d))));
      const depth = 0.6;
      poly([a, b, add(b, mul(w, depth)), add(a, mul(w, depth))], "rgba(140,86,75,0.35)", "rgba(110,60,50,0.9)");
      seg(a, b, "#6e3c32", 4);
    }
    solids(f);
    // The robot: each drawn link from its parent's origin (thin over solids).
    const bone = D.solids && D.solids.length ? 1.5 : 4;
    for (let i = 0; i < nLinks; i++) {
      const p = D.parents[i];
      if (p === null) continue;
      seg(pos(f, p), pos(f, i), "#3a3f47", bone);
    }
    for (let i = 0; i < nLinks; i++) point(pos(f, i), 2.5, "#111");
    if (opts.decorate) opts.decorate(f, { seg, point, poly, label, pos, handle });
  }

  function draw(f) {
    last = f;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(scene.clientWidth * dpr));
    const h = Math.max(1, Math.round(scene.clientHeight * dpr));
    if (scene.width !== w || scene.height !== h) { scene.width = w; scene.height = h; }
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(0, 0, w, h);
    build(f);
    const { eye, forward, right, up } = basis();
    const focal = (0.5 * h) / Math.tan(FOV);
    const near = 0.02;
    const project = (p) => {
      const v = sub(p, eye);
      const z = dot(v, forward);
      return [0.5 * w + (focal * dot(v, right)) / z, 0.5 * h - (focal * dot(v, up)) / z, z];
    };
    const items = [];
    for (const q of prims) {
      if (q.k === 6 && dot(q.n, sub(q.pts[0], eye)) > 0) continue; // a back face
      const s = q.pts.map(project);
      if (s.some((p) => p[2] < near)) continue;
      items.push({ q, s, depth: s.reduce((acc, p) => acc + p[2], 0) / s.length });
    }
    items.sort((a, b) => (a.q.top ? 1 : 0) - (b.q.top ? 1 : 0) || b.depth - a.depth);
    ctx.lineCap = "round";
    ctx.lineJoin = "round";
    for (const { q, s } of items) {
      if (q.k === 0) {
        ctx.strokeStyle = q.color;
        ctx.lineWidth = q.width * dpr;
        ctx.beginPath();
        ctx.moveTo(s[0][0], s[0][1]);
        ctx.lineTo(s[1][0], s[1][1]);
        ctx.stroke();
      } else if (q.k === 1) {
        ctx.fillStyle = q.color;
        ctx.beginPath();
        ctx.arc(s[0][0], s[0][1], q.r * dpr, 0, 2 * Math.PI);
        ctx.fill();
      } else if (q.k === 4 || q.k === 5) {
        // A capsule: a round-capped stroke as wide as it is, a highlight
        // along it; a sphere: a disc with a highlight.
        const z = s.reduce((acc, p) => acc + p[2], 0) / s.length;
        const r = (q.r * focal) / z;
        const a = s[0], b = s[s.length - 1];
        ctx.strokeStyle = q.fill;
        ctx.lineWidth = 2 * r;
        ctx.beginPath();
        ctx.moveTo(a[0], a[1]);
        ctx.lineTo(b[0] + 0.01, b[1]);
        ctx.stroke();
        ctx.strokeStyle = q.light;
        ctx.lineWidth = 0.55 * r;
        ctx.beginPath();
        ctx.moveTo(a[0] - 0.3 * r, a[1] - 0.3 * r);
        ctx.lineTo(b[0] - 0.3 * r + 0.01, b[1] - 0.3 * r);
        ctx.stroke();
      } else if (q.k === 2 || q.k === 6) {
        // A polygon; a solid's facet (6) has no outline.
        ctx.beginPath();
        s.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
        ctx.closePath();
        ctx.fillStyle = q.fill;
        ctx.fill();
        if (q.k === 2) {
          ctx.strokeStyle = q.stroke;
          ctx.lineWidth = dpr;
          ctx.stroke();
        }
      } else {
        ctx.fillStyle = q.color;
        ctx.font = 12 * dpr + "px system-ui, sans-serif";
        ctx.fillText(q.text, s[0][0] + 6 * dpr, s[0][1] - 6 * dpr);
      }
    }
  }

  // ---- the plot of one series `[name, values]`, a cursor at frame `f` ----
  function plot(canvas, entry, f) {
    const pctx = canvas.getContext("2d");
    const frames = D.t.length;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    pctx.setTransform(1, 0, 0, 1, 0, 0);
    pctx.fillStyle = "#fff";
    pctx.fillRect(0, 0, w, h);
    if (!entry || frames === 0) return;
    const [name, values] = entry;
    const finite = values.filter((v) => v !== null && isFinite(v));
    let vmin = Math.min(...finite), vmax = Math.max(...finite);
    if (!finite.length) { vmin = 0; vmax = 1; }
    if (vmax - vmin < 1e-12) { vmin -= 0.5 * (Math.abs(vmin) + 1e-9); vmax += 0.5 * (Math.abs(vmax) + 1e-9); }
    const left = 70 * dpr, rightPad = 12 * dpr, top = 20 * dpr, bottom = 22 * dpr;
    const t0 = D.t[0], t1 = D.t[frames - 1] > t0 ? D.t[frames - 1] : t0 + 1;
    const X = (t) => left + ((t - t0) / (t1 - t0)) * (w - left - rightPad);
    const Y = (v) => h - bottom - ((v - vmin) / (vmax - vmin)) * (h - top - bottom);
    pctx.strokeStyle = "#ccc";
    pctx.lineWidth = dpr;
    pctx.strokeRect(left, top, w - left - rightPad, h - top - bottom);
    pctx.fillStyle = "#444";
    pctx.font = 11 * dpr + "px system-ui, sans-serif";
    pctx.fillText(vmax.toPrecision(3), 4 * dpr, top + 8 * dpr);
    pctx.fillText(vmin.toPrecision(3), 4 * dpr, h - bottom);
    pctx.fillText(t0.toFixed(1) + " s", left, h - 6 * dpr);
    pctx.fillText(t1.toFixed(1) + " s", w - rightPad - 40 * dpr, h - 6 * dpr);
    pctx.fillText(name, left + 6 * dpr, 14 * dpr);
    pctx.strokeStyle = "#1f77b4";
    pctx.lineWidth = 1.5 * dpr;
    pctx.beginPath();
    let pen = false;
    for (let k = 0; k < frames; k++) {
      const v = values[k];
      if (v == null) { pen = false; continue; }
      if (pen) pctx.lineTo(X(D.t[k]), Y(v)); else pctx.moveTo(X(D.t[k]), Y(v));
      pen = true;
    }
    pctx.stroke();
    const x = X(D.t[f]);
    pctx.strokeStyle = "#d62728";
    pctx.beginPath();
    pctx.moveTo(x, top);
    pctx.lineTo(x, h - bottom);
    pctx.stroke();
    const v = values[f];
    pctx.fillStyle = "#d62728";
    pctx.fillText(v == null ? "no data" : v.toPrecision(4), Math.min(x + 4 * dpr, w - 80 * dpr), top + 12 * dpr);
  }

  // ---- mouse: orbit, pan, zoom (`opts.grab(e)` may take a press first) ----
  let drag = null;
  scene.addEventListener("contextmenu", (e) => e.preventDefault());
  scene.addEventListener("pointerdown", (e) => {
    if (opts.grab && opts.grab(e)) return;
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 };
    scene.setPointerCapture(e.pointerId);
  });
  scene.addEventListener("pointerup", () => { drag = null; });
  scene.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX;
    drag.y = e.clientY;
    if (drag.pan) {
      const { right, up } = basis();
      const k = (camera.distance * 1.5) / Math.max(200, scene.clientHeight);
      camera.target = add(camera.target, add(mul(right, -dx * k), mul(up, dy * k)));
    } else {
      camera.yaw -= dx * 0.008;
      camera.pitch = Math.max(-1.5, Math.min(1.5, camera.pitch + dy * 0.008));
    }
    draw(last);
  });
  scene.addEventListener("wheel", (e) => {
    e.preventDefault();
    camera.distance = Math.max(0.05, camera.distance * Math.exp(e.deltaY * 0.001));
    draw(last);
  }, { passive: false });

  return { draw, plot, fit, resetCamera, basis, screen, pixel, pos, add, mul, TOOL_COLOURS, camera };
};
