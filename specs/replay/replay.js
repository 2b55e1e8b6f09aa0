// qpstack's replay page: one run, drawn by the shared scene (scene.js),
// with a time slider, play, pause and speed, and a plot of one series with
// a cursor at the current time. The data (see specs/src/replay.rs,
// ReplayData) is embedded in the page.
(function () {
  "use strict";

  const status = { ready: false, errors: [], frame: -1, nonblank: 0, frames: 0 };
  window.addEventListener("error", (e) => status.errors.push(String(e.message)));
  const consoleError = console.error.bind(console);
  console.error = (...args) => {
    status.errors.push(args.map(String).join(" "));
    consoleError(...args);
  };

  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const frames = D.t.length;
  status.frames = frames;
  status.phases = (D.phases || []).length;
  const scene = document.getElementById("scene");
  const plot = document.getElementById("plot");
  const view = window.QpScene(scene, D);
  const draw = view.draw;
  const ctx = scene.getContext("2d");

  // ---- the plot under the scene ----
  const seriesSelect = document.getElementById("series");
  D.series.forEach(([name], i) => {
    const o = document.createElement("option");
    o.value = String(i);
    o.textContent = name;
    seriesSelect.appendChild(o);
  });
  const preferred = ["dual_arm_manipulability", "arm/tool/residual"];
  let chosen = D.series.findIndex(([n]) => preferred.includes(n));
  if (chosen < 0) chosen = D.series.findIndex(([n, v]) => n.endsWith("/residual") && v.some((x) => x));
  if (chosen < 0) chosen = 0;
  seriesSelect.value = String(chosen);

  function drawPlot(f) {
    view.plot(plot, D.series[Number(seriesSelect.value)], f);
  }

  // ---- time, playback and the page's text ----
  const slider = document.getElementById("time");
  const clock = document.getElementById("clock");
  const playButton = document.getElementById("play");
  const speed = document.getElementById("speed");
  slider.max = String(Math.max(0, frames - 1));
  let frame = 0, playing = false, simTime = frames ? D.t[0] : 0, last = null;
  const info = document.getElementById("info");
  const hz = D.dt > 0 ? 1 / D.dt : 0;
  info.textContent = D.ticks + " ticks at " + hz.toFixed(0) + " Hz" +
    (D.step > 1 ? "; decimated: 1 tick in " + D.step + " is shown (" + (hz / D.step).toFixed(1) + " frames per second of run)" : "; every tick shown");
  if ((D.not_drawn || []).length) {
    const skipped = document.createElement("span");
    skipped.textContent = "; " + D.not_drawn.length + " of the URDF's visuals not drawn";
    skipped.title = D.not_drawn.join("\n");
    info.appendChild(skipped);
  }
  const warn = document.getElementById("warn");
  const failedTicks = D.failed.filter((x) => x).length;

  function show(f) {
    frame = Math.max(0, Math.min(frames - 1, f));
    slider.value = String(frame);
    const t = frames ? D.t[frame] : 0;
    const phase = frames && D.phase ? D.phases[D.phase[frame]] : undefined;
    clock.textContent = "t = " + t.toFixed(2) + " s (tick " + (frames ? D.tick[frame] : 0) + ")" +
      (phase === undefined ? "" : ", phase " + phase);
    status.phase = phase;
    warn.textContent = frames && D.failed[frame] ? "this tick failed: the robot was stopped" :
      (failedTicks ? failedTicks + " shown ticks failed" : "");
    draw(frame);
    drawPlot(frame);
  }

  function frameAt(t) {
    let a = 0, b = frames - 1;
    while (a < b) { const m = (a + b + 1) >> 1; if (D.t[m] <= t) a = m; else b = m - 1; }
    return a;
  }

  function tick(now) {
    if (!playing) return;
    if (last !== null) simTime += ((now - last) / 1000) * Number(speed.value);
    last = now;
    if (simTime >= D.t[frames - 1]) { simTime = D.t[frames - 1]; setPlaying(false); }
    show(frameAt(simTime));
    if (playing) requestAnimationFrame(tick);
  }

  function setPlaying(on) {
    playing = on && frames > 1;
    playButton.textContent = playing ? "pause" : "play";
    if (playing) {
      if (frame >= frames - 1) simTime = D.t[0]; else simTime = D.t[frame];
      last = null;
      requestAnimationFrame(tick);
    }
  }

  playButton.addEventListener("click", () => setPlaying(!playing));
  slider.addEventListener("input", () => { setPlaying(false); show(Number(slider.value)); });
  seriesSelect.addEventListener("change", () => drawPlot(frame));
  document.getElementById("reset").addEventListener("click", () => { view.resetCamera(); draw(frame); });
  window.addEventListener("resize", () => show(frame));
  window.addEventListener("keydown", (e) => {
    if (e.target instanceof HTMLSelectElement) return;
    if (e.key === " ") { e.preventDefault(); setPlaying(!playing); }
    if (e.key === "ArrowRight") show(frame + 1);
    if (e.key === "ArrowLeft") show(frame - 1);
  });

  // ---- start: `#t=0`, `#t=end` or `#t=SECONDS` picks the time shown ----
  function fromHash() {
    const m = /t=([^&]+)/.exec(location.hash);
    if (!m || frames === 0) return 0;
    if (m[1] === "end") return frames - 1;
    const t = Number(m[1]);
    return isFinite(t) ? frameAt(t) : 0;
  }

  function selfCheck() {
    // How many pixels of the scene differ from the background (a blank
    // canvas has none): the browser test reads this from the page.
    const img = ctx.getImageData(0, 0, scene.width, scene.height).data;
    let n = 0;
    for (let i = 0; i < img.length; i += 4) {
      if (Math.abs(img[i] - 0xfb) + Math.abs(img[i + 1] - 0xfb) + Math.abs(img[i + 2] - 0xfa) > 24) n++;
    }
    status.nonblank = n;
    status.frame = frame;
    status.ready = true;
    const out = document.getElementById("replay-status");
    out.textContent = JSON.stringify(status);
  }

  window.addEventListener("hashchange", () => { show(fromHash()); selfCheck(); });
  window.qpReplay = { show, frames: () => frames, status, check: selfCheck };
  show(fromHash());
  selfCheck();
})();
