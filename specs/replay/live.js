// qpstack's live page: the robot as its controller runs, drawn by the
// shared scene (scene.js) from the frames streamed over the WebSocket
// `/ws` (specs/src/viewer/message.rs: one `scene`, then `frame`s). Each
// target is a ring that can be dragged; each task has sliders for its
// weight and gain. The last WINDOW frames are kept for the plot.
(function () {
  "use strict";

  const WINDOW = 600;
  const status = { ready: false, errors: [], frames: 0, refused: [], connected: false, closed: false };
  window.addEventListener("error", (e) => status.errors.push(String(e.message)));
  const consoleError = console.error.bind(console);
  console.error = (...args) => {
    status.errors.push(args.map(String).join(" "));
    consoleError(...args);
  };
  window.qpLive = { status };

  const $ = (id) => document.getElementById(id);
  const info = $("info"), warn = $("warn"), plot = $("plot"), canvas = $("scene");
  const seriesSelect = $("series"), phaseSelect = $("phase"), speedSelect = $("speed");
  const socket = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  const send = (message) => { if (socket.readyState === 1) socket.send(JSON.stringify(message)); };
  window.qpLive.send = send;

  let D = null, view = null, hello = null, latest = null;
  let dragging = null; // { index, at: [x, y, z], z, x, y, sent }

  function onScene(h) {
    hello = h;
    D = {
      links: h.links, parents: h.parents, grasp: h.grasp, tools: h.tools,
      obstacles: h.obstacles, heights: h.heights, solids: h.solids, poses: [], t: [], positions: [],
      targets: h.targets.map((name) => [name, []]),
      series: h.series.map((name) => [name, []]),
    };
    view = window.QpScene(canvas, D, { grab, decorate });
    h.series.forEach((name, i) => {
      const o = document.createElement("option");
      o.value = String(i);
      o.textContent = name;
      seriesSelect.appendChild(o);
    });
    const first = h.series.findIndex((n) => h.targets.some((t) => n === t + "/residual"));
    seriesSelect.value = String(Math.max(0, first));
    phaseSelect.parentElement.hidden = !h.phases.length;
    h.phases.forEach((p) => {
      const o = document.createElement("option");
      o.value = p;
      o.textContent = p;
      phaseSelect.appendChild(o);
    });
    for (const id of ["pause", "reset", "speed"]) $(id).disabled = !h.clock;
    tasksPanel(h);
    status.ready = true;
  }

  // One fieldset per task: its weight (soft tasks) and gain on log sliders,
  // and a release button for a target.
  function tasksPanel(h) {
    const panel = $("tasks");
    h.tasks.forEach((task, i) => {
      const set = document.createElement("fieldset");
      const legend = document.createElement("legend");
      legend.textContent = task.name;
      set.appendChild(legend);
      const slider = (what, value, min, max) => {
        const label = document.createElement("label");
        label.textContent = what;
        const input = document.createElement("input");
        input.type = "range";
        input.min = String(Math.log10(min));
        input.max = String(Math.log10(max));
        input.step = "0.01";
        input.value = String(Math.log10(Math.min(max, Math.max(min, value))));
        input.dataset.task = task.name;
        input.dataset.what = what;
        input.id = what + "-" + i;
        const out = document.createElement("output");
        out.textContent = value.toPrecision(3);
        input.addEventListener("input", () => {
          const v = Math.pow(10, Number(input.value));
          out.textContent = v.toPrecision(3);
          send({ type: what, task: task.name, value: v });
        });
        label.append(input, out);
        set.appendChild(label);
      };
      if (task.weight !== null) slider("weight", task.weight, 1e-4, 1e4);
      if (task.gain > 0) slider("gain", task.gain, 1e-2, 1e3);
      if (task.target) {
        const b = document.createElement("button");
        b.type = "button";
        b.textContent = "release target";
        b.addEventListener("click", () => send({ type: "release", task: task.name }));
        set.appendChild(b);
      }
      panel.appendChild(set);
    });
  }

  function onFrame(f) {
    latest = f;
    D.t.push(f.t);
    D.positions.push(f.positions);
    D.poses.push(f.poses);
    D.targets.forEach((entry, i) => entry[1].push(f.targets[i]));
    D.series.forEach((entry, i) => entry[1].push(f.series[i]));
    if (D.t.length > WINDOW) {
      D.t.shift();
      D.positions.shift();
      D.poses.shift();
      D.targets.forEach((entry) => entry[1].shift());
      D.series.forEach((entry) => entry[1].shift());
    }
    status.frames += 1;
    status.t = f.t;
    status.tick = f.tick;
    if (status.frames === 1) { view.fit(); view.resetCamera(); }
    // A loop that keeps its own clock has no pause or speed to show.
    const clock = hello.clock ? (f.paused ? " (paused)" : "") + ", " + f.speed + "×" : "";
    info.textContent = "t = " + f.t.toFixed(2) + " s, tick " + f.tick + (f.phase ? ", phase " + f.phase : "") +
      clock + ", " + f.clients + (f.clients === 1 ? " page" : " pages");
    warn.textContent = f.failed ? "this tick failed: the robot is stopped" : (f.notice || "");
    $("pause").textContent = f.paused ? "resume" : "pause";
    if (f.phase && document.activeElement !== phaseSelect) phaseSelect.value = f.phase;
    // The sliders show what the controller holds (another page may set it).
    hello.tasks.forEach((task, i) => {
      for (const [what, value] of [["weight", f.weights[i]], ["gain", f.gains[i]]]) {
        const input = $(what + "-" + i);
        if (!input || value == null || document.activeElement === input || !(value > 0)) continue;
        input.value = String(Math.log10(value));
        input.nextSibling.textContent = value.toPrecision(3);
      }
    });
    render();
  }

  const SCALE = 1e4;
  function targetAt(i) {
    if (dragging && dragging.index === i) return dragging.at;
    const at = latest && latest.targets[i];
    return at ? [at[0] / SCALE, at[1] / SCALE, at[2] / SCALE] : null;
  }

  // The rings: one per target, filled while held where it was dropped.
  function decorate(f, draw) {
    if (!latest) return;
    hello.targets.forEach((name, i) => {
      const p = targetAt(i);
      if (!p) return;
      const colour = view.TOOL_COLOURS[(i + hello.tools.length) % view.TOOL_COLOURS.length];
      draw.handle(p, 9, latest.held[i] || (dragging && dragging.index === i) ? colour : colour + "88");
      draw.handle(p, 4, "#fff");
    });
  }

  // For the browser test: a target ring's place on the page, the last frame.
  window.qpLive.ring = (i) => {
    const p = targetAt(i);
    if (!p || !view) return null;
    const s = view.screen(p), r = canvas.getBoundingClientRect();
    return [r.left + s[0], r.top + s[1]];
  };
  window.qpLive.latest = () => latest;

  function render() {
    if (!view || !D.t.length) return;
    const f = D.t.length - 1;
    view.draw(f);
    view.plot(plot, D.series[Number(seriesSelect.value)], f);
  }

  // A press within 14 px of a ring takes it; the scene orbits otherwise.
  function grab(e) {
    if (!hello) return false;
    const r = canvas.getBoundingClientRect();
    const x = e.clientX - r.left, y = e.clientY - r.top;
    let best = null;
    hello.targets.forEach((_, i) => {
      const p = targetAt(i);
      if (!p) return;
      const s = view.screen(p);
      const d = Math.hypot(s[0] - x, s[1] - y);
      if (s[2] > 0 && d < 14 && (!best || d < best.d)) best = { i, d, z: s[2] };
    });
    if (!best) return false;
    dragging = { index: best.i, at: targetAt(best.i).slice(), z: best.z, x: e.clientX, y: e.clientY, sent: 0 };
    canvas.setPointerCapture(e.pointerId);
    return true;
  }

  function sendDrag(force) {
    const now = performance.now();
    if (!force && now - dragging.sent < 50) return;
    dragging.sent = now;
    const message = { type: "target", task: hello.targets[dragging.index], position: dragging.at };
    status.dropped = message;
    send(message);
  }

  canvas.addEventListener("pointermove", (e) => {
    if (!dragging) return;
    const { right, up } = view.basis();
    const k = view.pixel(dragging.z);
    const dx = e.clientX - dragging.x, dy = e.clientY - dragging.y;
    dragging.x = e.clientX;
    dragging.y = e.clientY;
    dragging.at = view.add(dragging.at, view.add(view.mul(right, dx * k), view.mul(up, -dy * k)));
    sendDrag(false);
    render();
  });
  canvas.addEventListener("pointerup", () => {
    if (!dragging) return;
    sendDrag(true);
    dragging = null;
  });

  $("pause").addEventListener("click", () => send({ type: latest && latest.paused ? "resume" : "pause" }));
  $("reset").addEventListener("click", () => send({ type: "reset" }));
  speedSelect.addEventListener("change", () => send({ type: "speed", value: Number(speedSelect.value) }));
  phaseSelect.addEventListener("change", () => send({ type: "phase", to: phaseSelect.value }));
  seriesSelect.addEventListener("change", render);
  $("camera").addEventListener("click", () => { if (view) { view.resetCamera(); render(); } });
  window.addEventListener("resize", render);

  socket.addEventListener("open", () => { status.connected = true; });
  socket.addEventListener("close", () => {
    status.closed = true;
    info.textContent = "the run has ended or the connection was lost";
  });
  socket.addEventListener("message", (event) => {
    const m = JSON.parse(event.data);
    if (m.type === "scene") onScene(m);
    else if (m.type === "frame" && D) onFrame(m);
    else if (m.type === "refused") { status.refused.push(m.reason); warn.textContent = "refused: " + m.reason; }
    $("live-status").textContent = JSON.stringify(status);
  });
})();
