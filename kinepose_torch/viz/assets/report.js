// kinepose report: 3D playback (canvas 2D, perspective projection, drag to orbit), per-frame
// link error and joint-angle curves with ROM bands (SVG). No library, nothing fetched: the data
// are the JSON in <script id="kp-data">, arrays as base64 little-endian int16/int32 (step-scaled).
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("kp-data").textContent);
  var SVGNS = "http://www.w3.org/2000/svg";

  function decode(a) {
    if (!a) return null;
    var bin = atob(a.b64), n = bin.length, bytes = new Uint8Array(n);
    for (var i = 0; i < n; i++) bytes[i] = bin.charCodeAt(i);
    var raw = a.int32 ? new Int32Array(bytes.buffer) : new Int16Array(bytes.buffer);
    var nan = a.int32 ? -2147483648 : -32768, out = new Float64Array(raw.length);
    for (var k = 0; k < raw.length; k++) out[k] = raw[k] === nan ? NaN : raw[k] * a.step + (a.offset || 0);
    return { v: out, shape: a.shape };
  }
  var P = decode(D.positions), K = decode(D.keypoints), A = decode(D.params_deg);
  var E = decode(D.link_error_deg), JE = decode(D.joint_error_deg), RU = decode(D.rom_use);
  var T = D.frames, J = D.joint_names.length, NK = K ? K.shape[1] : 0, NP = A ? A.shape[1] : 0;
  var state = { frame: 0, playing: false, speed: 1, az: D.camera.azimuth, el: D.camera.elevation,
                colour: "side", last: null, acc: 0 };

  function pos(arr, width, t, j) { var o = (t * width + j) * 3; return [arr.v[o], arr.v[o + 1], arr.v[o + 2]]; }
  function errColour(x, lo, hi) {  // green (lo) -> yellow -> red (hi)
    if (!isFinite(x)) return "#999999";
    var u = Math.max(0, Math.min(1, (x - lo) / (hi - lo)));
    var r = Math.round(255 * Math.min(1, 2 * u)), g = Math.round(200 * Math.min(1, 2 - 2 * u));
    return "rgb(" + r + "," + g + ",40)";
  }

  // ------------------------------------------------------------------ 3D view
  var canvas = document.getElementById("view3d"), ctx = canvas.getContext("2d");
  function camera(t) {
    var root = pos(P, J, t, 0), c = D.camera;
    var tgt = [c.follow ? root[0] : c.target[0], c.follow ? root[1] : c.target[1], c.target[2]];
    var az = state.az * Math.PI / 180, el = state.el * Math.PI / 180;
    var d = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
    var eye = [tgt[0] + c.distance * d[0], tgt[1] + c.distance * d[1], tgt[2] + c.distance * d[2]];
    var f = [-d[0], -d[1], -d[2]];
    var r = [f[1], -f[0], 0], rn = Math.hypot(r[0], r[1]) || 1; r = [r[0] / rn, r[1] / rn, 0];
    var u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    return { eye: eye, f: f, r: r, u: u, tgt: tgt };
  }
  function projector(t) {
    var cam = camera(t), w = canvas.width, h = canvas.height, focal = 0.5 * h / Math.tan(D.camera.fov * Math.PI / 360);
    return function (p) {
      var q = [p[0] - cam.eye[0], p[1] - cam.eye[1], p[2] - cam.eye[2]];
      var z = q[0] * cam.f[0] + q[1] * cam.f[1] + q[2] * cam.f[2];
      if (!(z > 1e-3)) return null;
      var x = q[0] * cam.r[0] + q[1] * cam.r[1] + q[2] * cam.r[2];
      var y = q[0] * cam.u[0] + q[1] * cam.u[1] + q[2] * cam.u[2];
      return [w / 2 + focal * x / z, h / 2 - focal * y / z];
    };
  }
  function line(a, b, colour, width) {
    if (!a || !b || !isFinite(a[0] + a[1] + b[0] + b[1])) return;
    ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }
  function drawFloor(proj, cam) {
    var g = D.camera.grid, step = g / 5, cx = Math.round(cam.tgt[0] / step) * step, cy = Math.round(cam.tgt[1] / step) * step;
    for (var i = -5; i <= 5; i++) {
      line(proj([cx + i * step, cy - g, 0]), proj([cx + i * step, cy + g, 0]), "#dddddd", 1);
      line(proj([cx - g, cy + i * step, 0]), proj([cx + g, cy + i * step, 0]), "#dddddd", 1);
    }
  }
  function draw3d() {
    var t = state.frame, proj = projector(t), cam = camera(t);
    ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    drawFloor(proj, cam);
    var sp = [];
    for (var j = 0; j < J; j++) sp.push(proj(pos(P, J, t, j)));
    for (j = 0; j < J; j++) {
      var p = D.parents[j];
      if (p >= 0) line(sp[p], sp[j], D.colours[D.sides[j]], 4);
    }
    for (j = 0; j < J; j++) {
      if (!sp[j]) continue;
      var c = "#222222";
      if (state.colour === "error" && JE) c = errColour(JE.v[t * J + j], 0, D.error_scale);
      if (state.colour === "rom" && RU) c = errColour(RU.v[t * J + j], 0.5, 1.0);
      ctx.fillStyle = c; ctx.beginPath(); ctx.arc(sp[j][0], sp[j][1], 5, 0, 2 * Math.PI); ctx.fill();
    }
    if (K && document.getElementById("show-kp").checked) {
      var kp = [];
      for (var k = 0; k < NK; k++) kp.push(proj(pos(K, NK, t, k)));
      D.keypoint_links.forEach(function (l) { line(kp[l[0]], kp[l[1]], D.colours.keypoints, 1.5); });
      ctx.fillStyle = D.colours.keypoints;
      kp.forEach(function (p) { if (p && isFinite(p[0] + p[1])) ctx.fillRect(p[0] - 3, p[1] - 3, 6, 6); });
    }
    ctx.fillStyle = "#333333"; ctx.font = "13px sans-serif";
    ctx.fillText("frame " + t + " / " + (T - 1) + "   t = " + (t / D.fps).toFixed(2) + " s", 10, 18);
  }
  var drag = null;
  canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY, state.az, state.el]; });
  window.addEventListener("mouseup", function () { drag = null; });
  window.addEventListener("mousemove", function (e) {
    if (!drag) return;
    state.az = drag[2] - (e.clientX - drag[0]) * 0.5;
    state.el = Math.max(-85, Math.min(85, drag[3] + (e.clientY - drag[1]) * 0.5));
    draw3d();
  });

  // ------------------------------------------------------------------ curves (SVG)
  function el(name, attrs, parent) {
    var e = document.createElementNS(SVGNS, name);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  var cursors = [];
  function chart(container, title, series, lo, hi, band, unit, height, width) {
    var W = width || 300, H = height || 110, m = { l: 42, r: 6, t: 16, b: 16 };
    if (band && (band[0] === null || band[1] === null)) band = null;  // unbounded DOF
    var fin = series.filter(function (x) { return isFinite(x); });
    var ymin = Math.min.apply(null, fin.concat(band ? [band[0]] : [])), ymax = Math.max.apply(null, fin.concat(band ? [band[1]] : []));
    if (lo !== null) ymin = lo; if (hi !== null) ymax = hi;
    if (!isFinite(ymin) || !isFinite(ymax)) { ymin = 0; ymax = 1; }
    if (ymax - ymin < 1e-9) { ymin -= 1; ymax += 1; }
    var pad = 0.05 * (ymax - ymin); ymin -= pad; ymax += pad;
    var sx = function (t) { return m.l + (W - m.l - m.r) * t / Math.max(1, T - 1); };
    var sy = function (y) { return m.t + (H - m.t - m.b) * (1 - (y - ymin) / (ymax - ymin)); };
    var svg = el("svg", { width: W, height: H, viewBox: "0 0 " + W + " " + H, "class": "chart" }, container);
    el("text", { x: m.l, y: 11, "class": "title" }, svg).textContent = title;
    if (band) {
      el("rect", { x: m.l, y: sy(band[1]), width: W - m.l - m.r, height: Math.max(0, sy(band[0]) - sy(band[1])),
                   "class": "rom" }, svg);
    }
    el("rect", { x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b, "class": "frame" }, svg);
    [ymin + pad, ymax - pad].forEach(function (y) {
      el("text", { x: m.l - 3, y: sy(y) + 4, "class": "tick" }, svg).textContent = y.toFixed(Math.abs(y) < 10 ? 1 : 0) + unit;
    });
    var d = "", pen = false;
    for (var t = 0; t < T; t++) {
      var y = series[t];
      if (!isFinite(y)) { pen = false; continue; }
      d += (pen ? "L" : "M") + sx(t).toFixed(1) + " " + sy(y).toFixed(1); pen = true;
    }
    el("path", { d: d, "class": "curve" }, svg);
    var cur = el("line", { x1: sx(0), x2: sx(0), y1: m.t, y2: H - m.b, "class": "cursor" }, svg);
    cursors.push([cur, sx]);
    svg.addEventListener("click", function (e) {
      var b = svg.getBoundingClientRect(), x = (e.clientX - b.left) * W / b.width;
      setFrame(Math.round((x - m.l) / (W - m.l - m.r) * (T - 1)));
    });
    return svg;
  }
  if (E) chart(document.getElementById("error"), "mean link-direction error per frame (deg)", Array.from(E.v), 0, null, null, "\u00b0", 170, 1200);
  var angles = document.getElementById("angles");
  for (var q = 0; q < NP; q++) {
    var s = new Array(T);
    for (var t = 0; t < T; t++) s[t] = A.v[t * NP + q];
    chart(angles, D.param_names[q], s, null, null, [D.lower_deg[q], D.upper_deg[q]], "\u00b0");
  }

  // ------------------------------------------------------------------ playback
  var slider = document.getElementById("frame"), label = document.getElementById("frame-label");
  slider.max = T - 1;
  function setFrame(t) {
    state.frame = Math.max(0, Math.min(T - 1, t | 0));
    slider.value = state.frame; label.textContent = state.frame;
    cursors.forEach(function (c) { var x = c[1](state.frame); c[0].setAttribute("x1", x); c[0].setAttribute("x2", x); });
    draw3d();
  }
  slider.addEventListener("input", function () { setFrame(+slider.value); });
  document.getElementById("play").addEventListener("click", function () {
    state.playing = !state.playing; state.last = null;
    this.textContent = state.playing ? "pause" : "play";
    if (state.playing) requestAnimationFrame(tick);
  });
  document.getElementById("speed").addEventListener("change", function () { state.speed = +this.value; });
  document.getElementById("colour").addEventListener("change", function () { state.colour = this.value; draw3d(); });
  document.getElementById("show-kp").addEventListener("change", draw3d);
  function tick(now) {
    if (!state.playing) return;
    if (state.last !== null) {
      state.acc += (now - state.last) / 1000 * D.fps * state.speed;
      var step = Math.floor(state.acc);
      if (step > 0) { state.acc -= step; setFrame((state.frame + step) % T); }
    }
    state.last = now;
    requestAnimationFrame(tick);
  }
  setFrame(0);
  // for tests and scripts: the frame shown, a setter, and where each joint is drawn (canvas px)
  window.kinepose = {
    frames: T, setFrame: setFrame, frame: function () { return state.frame; },
    projectedJoints: function (t) { var pr = projector(t); var o = []; for (var j = 0; j < J; j++) o.push(pr(pos(P, J, t, j))); return o; },
    curves: function () { return document.querySelectorAll("#angles path.curve, #error path.curve").length; }
  };
  document.body.setAttribute("data-ready", "1");
})();
