"""HTML, CSS and the plain-JavaScript canvas renderer of :func:`pbds.viz.web.scene_page`.

The renderer needs no WebGL and no library: it transforms the triangles of every body,
sorts them back to front (painter's algorithm) and fills them on a 2-D canvas with
Lambert shading. That is enough for a few tens of thousands of triangles at interactive
rates and works in every browser, including headless ones without a GPU.

Page status for automated checks: ``<html data-pbds-status="...">`` becomes ``"ok"`` after
the first frame has been drawn, or ``"error: <message>"`` on any uncaught error or
``console.error``.
"""

from __future__ import annotations

# Installed before the data and the renderer, so it also catches their syntax errors.
STATUS_JS = r"""
(function () {
  var root = document.documentElement;
  function fail(msg) { root.setAttribute("data-pbds-status", "error: " + msg); }
  window.addEventListener("error", function (e) {
    fail((e && e.message) ? e.message : String(e));
  });
  window.addEventListener("unhandledrejection", function (e) {
    fail("unhandled rejection: " + (e && e.reason));
  });
  var orig = console.error;
  console.error = function () {
    fail(Array.prototype.join.call(arguments, " "));
    return orig.apply(console, arguments);
  };
  root.setAttribute("data-pbds-status", "loading");
})();
"""

CSS = r"""
html, body { margin: 0; height: 100%; overflow: hidden; background: #eef1f5;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2733; }
#view { position: absolute; left: 0; top: 0; right: 0; bottom: 44px; }
#cv { width: 100%; height: 100%; display: block; cursor: grab; touch-action: none; }
#cv.drag { cursor: grabbing; }
#hud { position: absolute; left: 12px; top: 10px; pointer-events: none; }
#hud h1 { font-size: 15px; margin: 0 0 2px 0; font-weight: 600; }
#hud .help { color: #5b6776; font-size: 11px; }
#legend { position: absolute; right: 12px; top: 10px; background: rgba(255,255,255,.85);
  border: 1px solid #cfd6de; border-radius: 6px; padding: 6px 9px; font-size: 12px;
  max-height: 60%; overflow: auto; }
#legend:empty { display: none; }
#legend div { white-space: nowrap; }
#legend span.sw { display: inline-block; width: 12px; height: 12px; border-radius: 2px;
  margin-right: 6px; vertical-align: -2px; border: 1px solid rgba(0,0,0,.3); }
#bar { position: absolute; left: 0; right: 0; bottom: 0; height: 44px; display: flex;
  align-items: center; gap: 10px; padding: 0 12px; box-sizing: border-box;
  background: #ffffff; border-top: 1px solid #cfd6de; }
#bar button { font: inherit; min-width: 74px; height: 28px; border-radius: 5px;
  border: 1px solid #9aa6b2; background: #f7f9fb; cursor: pointer; }
#bar button:hover { background: #e8edf2; }
#slider { flex: 1; min-width: 80px; }
#tlabel { font-variant-numeric: tabular-nums; min-width: 150px; text-align: right; }
#bar select { font: inherit; height: 28px; }
"""

BODY_HTML = r"""
<div id="view"><canvas id="cv"></canvas>
  <div id="hud"><h1 id="title"></h1>
    <div class="help">drag: rotate &middot; shift/right-drag: pan &middot; wheel: zoom
      &middot; double-click: reset view &middot; space: play/pause</div></div>
  <div id="legend"></div>
</div>
<div id="bar">
  <button id="play" type="button" title="play / pause (space)">&#9654; play</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="time">
  <span id="tlabel">t = 0.000 s</span>
  <select id="speed" title="playback speed">
    <option value="0.1">0.1&times;</option><option value="0.25">0.25&times;</option>
    <option value="0.5">0.5&times;</option><option value="1" selected>1&times;</option>
    <option value="2">2&times;</option><option value="4">4&times;</option>
  </select>
  <label><input id="loop" type="checkbox"> loop</label>
</div>
"""

RENDERER_JS = r"""
(function () {
"use strict";
var D = JSON.parse(document.getElementById("pbds-data").textContent);
var root = document.documentElement;

function b64(s) {
  var bin = atob(s), n = bin.length, u = new Uint8Array(n);
  for (var i = 0; i < n; i++) u[i] = bin.charCodeAt(i);
  return u.buffer;
}
function hex2(c) { var h = Math.round(c).toString(16); return h.length < 2 ? "0" + h : h; }

var times = new Float64Array(b64(D.times));
var NF = times.length;
var IDENT = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0];

var bodies = D.bodies.map(function (b) {
  var o = { name: b.name, kind: b.kind, color: b.color, opacity: b.opacity,
            cull: !!b.cull, width: b.width || 2, bias: b.bias || 0, on: b.on_sphere || null };
  o.verts = new Float32Array(b64(b.verts));
  o.nv = o.verts.length / 3;
  if (b.kind === "tris") {
    o.faces = new Uint32Array(b64(b.faces));
    o.fcol = b.fcol ? new Uint8Array(b64(b.fcol)) : null;
  }
  o.poses = b.poses ? new Float32Array(b64(b.poses)) : null;
  o.fixed = b.fixed || IDENT;
  o.counts = b.counts ? new Int32Array(b64(b.counts)) : null;
  o.world = new Float32Array(o.verts.length);
  o.scr = new Float32Array(2 * o.nv);
  o.dep = new Float32Array(o.nv);
  return o;
});

var maxPrims = 0;
bodies.forEach(function (o) {
  maxPrims += o.kind === "tris" ? o.faces.length / 3 : Math.max(o.nv - 1, 0);
});
var pDepth = new Float32Array(maxPrims), pXY = new Float32Array(6 * maxPrims);
var pKind = new Uint8Array(maxPrims), pCol = new Uint32Array(maxPrims);
var pBody = new Uint16Array(maxPrims), order = new Uint32Array(maxPrims);

// ---- camera -------------------------------------------------------------------------------
var cam0 = D.camera;
var cam = {};
function resetCamera() {
  cam.target = cam0.target.slice(); cam.az = cam0.azimuth; cam.el = cam0.elevation;
  cam.dist = cam0.distance; cam.fov = cam0.fov;
}
resetCamera();
function basis() {
  var az = cam.az * Math.PI / 180, el = cam.el * Math.PI / 180;
  var back = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
  var eye = [cam.target[0] + cam.dist * back[0], cam.target[1] + cam.dist * back[1],
             cam.target[2] + cam.dist * back[2]];
  var f = [-back[0], -back[1], -back[2]];
  var r = [f[1], -f[0], 0];  // f x z_up
  var rn = Math.hypot(r[0], r[1]) || 1; r = [r[0] / rn, r[1] / rn, 0];
  var u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
  return { eye: eye, f: f, r: r, u: u };
}

// ---- canvas -------------------------------------------------------------------------------
var cv = document.getElementById("cv");
var ctx = cv.getContext("2d");
var W = 1, H = 1, DPR = 1;
function resize() {
  DPR = window.devicePixelRatio || 1;
  var rect = cv.getBoundingClientRect();
  W = Math.max(1, Math.round(rect.width * DPR)); H = Math.max(1, Math.round(rect.height * DPR));
  cv.width = W; cv.height = H;
}

var frame = 0;
function poseOf(o, k) {
  if (!o.poses) return o.fixed;
  var p = o.poses, i = 12 * k;
  return [p[i], p[i + 1], p[i + 2], p[i + 3], p[i + 4], p[i + 5], p[i + 6], p[i + 7],
          p[i + 8], p[i + 9], p[i + 10], p[i + 11]];
}

function drawGrid(B, F) {
  var g = D.grid;
  if (!g) return;
  ctx.lineWidth = Math.max(1, DPR);
  for (var pass = 0; pass < 2; pass++) {
    for (var i = -g.n; i <= g.n; i++) {
      var major = (i % 5 === 0);
      if ((pass === 1) !== major) continue;
      ctx.strokeStyle = major ? "rgba(80,95,110,0.45)" : "rgba(80,95,110,0.18)";
      var a = i * g.step, e = g.n * g.step;
      seg3([g.cx + a, g.cy - e, g.z], [g.cx + a, g.cy + e, g.z], B, F);
      seg3([g.cx - e, g.cy + a, g.z], [g.cx + e, g.cy + a, g.z], B, F);
    }
  }
}
function proj(p, B, F) {
  var dx = p[0] - B.eye[0], dy = p[1] - B.eye[1], dz = p[2] - B.eye[2];
  var zc = dx * B.f[0] + dy * B.f[1] + dz * B.f[2];
  var xc = dx * B.r[0] + dy * B.r[1] + dz * B.r[2];
  var yc = dx * B.u[0] + dy * B.u[1] + dz * B.u[2];
  return [W / 2 + F * xc / zc, H / 2 - F * yc / zc, zc];
}
function seg3(a, b, B, F) {
  var near = 1e-3 * cam.dist;
  var pa = proj(a, B, F), pb = proj(b, B, F);
  if (pa[2] < near && pb[2] < near) return;
  if (pa[2] < near || pb[2] < near) {  // clip against the near plane in world space
    var da = pa[2] - near, db = pb[2] - near, s = da / (da - db);
    var c = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])];
    if (pa[2] < near) pa = proj(c, B, F); else pb = proj(c, B, F);
  }
  ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
}

var GV = new Float64Array(6), GROW = 0.6;
function growV(vx, vy, ax, ay, bx, by, slot) {
  var ux = vx - ax, uy = vy - ay, wx = vx - bx, wy = vy - by;
  var lu = Math.hypot(ux, uy) || 1, lw = Math.hypot(wx, wy) || 1;
  ux /= lu; uy /= lu; wx /= lw; wy /= lw;
  var sx = ux + wx, sy = uy + wy, ls = Math.hypot(sx, sy);
  if (ls < 1e-9) { GV[slot] = vx; GV[slot + 1] = vy; return; }
  var half = ls / 2, sin = Math.sqrt(Math.max(1e-12, 1 - half * half));
  var m = Math.min(GROW * DPR / sin, 4 * GROW * DPR) / ls;
  GV[slot] = vx + sx * m; GV[slot + 1] = vy + sy * m;
}

// Is the point (x, y, z) on the camera's side of the sphere about c it lies on?
function facing(c, eye, x, y, z) {
  return (eye[0] - x) * (x - c[0]) + (eye[1] - y) * (y - c[1]) + (eye[2] - z) * (z - c[2]) >= 0;
}

function render(k) {
  frame = k;
  var B = basis();
  var F = 0.5 * H / Math.tan(cam.fov * Math.PI / 360);
  var near = 1e-3 * cam.dist;
  var bg = ctx.createLinearGradient(0, 0, 0, H);
  bg.addColorStop(0, D.background[0]); bg.addColorStop(1, D.background[1]);
  ctx.fillStyle = bg; ctx.fillRect(0, 0, W, H);
  drawGrid(B, F);

  // light: from the upper left of the camera, plus a weak head light
  var L = [-0.35 * B.r[0] + 0.75 * B.u[0] - 0.56 * B.f[0],
           -0.35 * B.r[1] + 0.75 * B.u[1] - 0.56 * B.f[1],
           -0.35 * B.r[2] + 0.75 * B.u[2] - 0.56 * B.f[2]];
  var n = 0;
  for (var bi = 0; bi < bodies.length; bi++) {
    var o = bodies[bi], M = poseOf(o, k), v = o.verts, w = o.world, s = o.scr, d = o.dep;
    for (var i = 0; i < o.nv; i++) {
      var x = v[3 * i], y = v[3 * i + 1], z = v[3 * i + 2];
      var wx = M[0] * x + M[1] * y + M[2] * z + M[3];
      var wy = M[4] * x + M[5] * y + M[6] * z + M[7];
      var wz = M[8] * x + M[9] * y + M[10] * z + M[11];
      w[3 * i] = wx; w[3 * i + 1] = wy; w[3 * i + 2] = wz;
      var dx = wx - B.eye[0], dy = wy - B.eye[1], dz = wz - B.eye[2];
      var zc = dx * B.f[0] + dy * B.f[1] + dz * B.f[2];
      d[i] = zc;
      var q = F / Math.max(zc, near);
      s[2 * i] = W / 2 + q * (dx * B.r[0] + dy * B.r[1] + dz * B.r[2]);
      s[2 * i + 1] = H / 2 - q * (dx * B.u[0] + dy * B.u[1] + dz * B.u[2]);
    }
    var c = o.color;
    if (o.kind === "tris") {
      var fa = o.faces, nf = fa.length / 3, fc = o.fcol;
      for (var j = 0; j < nf; j++) {
        var a = fa[3 * j], b = fa[3 * j + 1], e = fa[3 * j + 2];
        if (d[a] < near || d[b] < near || d[e] < near) continue;
        var ax = w[3 * a], ay = w[3 * a + 1], az = w[3 * a + 2];
        var ux = w[3 * b] - ax, uy = w[3 * b + 1] - ay, uz = w[3 * b + 2] - az;
        var vx = w[3 * e] - ax, vy = w[3 * e + 1] - ay, vz = w[3 * e + 2] - az;
        var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
        var nn = Math.hypot(nx, ny, nz);
        if (!(nn > 0)) continue;
        nx /= nn; ny /= nn; nz /= nn;
        var tv = nx * (B.eye[0] - ax) + ny * (B.eye[1] - ay) + nz * (B.eye[2] - az);
        if (o.on && !facing(o.on, B.eye, ax + (ux + vx) / 3, ay + (uy + vy) / 3,
                            az + (uz + vz) / 3)) continue;
        if (tv < 0) { if (o.cull) continue; nx = -nx; ny = -ny; nz = -nz; }
        var lam = Math.max(0, nx * L[0] + ny * L[1] + nz * L[2]);
        var head = Math.max(0, -(nx * B.f[0] + ny * B.f[1] + nz * B.f[2]));
        var I = 0.30 + 0.55 * lam + 0.22 * head;
        var r0, g0, b0;
        if (fc) { r0 = fc[3 * j]; g0 = fc[3 * j + 1]; b0 = fc[3 * j + 2]; }
        else { r0 = c[0]; g0 = c[1]; b0 = c[2]; }
        var R = Math.min(255, r0 * I) | 0, G = Math.min(255, g0 * I) | 0;
        var Bc = Math.min(255, b0 * I) | 0;
        pKind[n] = 0; pBody[n] = bi; pCol[n] = (R << 16) | (G << 8) | Bc;
        pDepth[n] = (d[a] + d[b] + d[e]) / 3 - o.bias;
        pXY[6 * n] = s[2 * a]; pXY[6 * n + 1] = s[2 * a + 1];
        pXY[6 * n + 2] = s[2 * b]; pXY[6 * n + 3] = s[2 * b + 1];
        pXY[6 * n + 4] = s[2 * e]; pXY[6 * n + 5] = s[2 * e + 1];
        n++;
      }
    } else {  // polyline
      var cnt = o.counts ? Math.min(o.counts[k], o.nv) : o.nv;
      var col = (c[0] << 16) | (c[1] << 8) | c[2];
      for (var j2 = 0; j2 + 1 < cnt; j2++) {
        if (d[j2] < near || d[j2 + 1] < near) continue;
        if (o.on && !facing(o.on, B.eye, 0.5 * (w[3 * j2] + w[3 * j2 + 3]),
                            0.5 * (w[3 * j2 + 1] + w[3 * j2 + 4]),
                            0.5 * (w[3 * j2 + 2] + w[3 * j2 + 5]))) continue;
        pKind[n] = 1; pBody[n] = bi; pCol[n] = col;
        pDepth[n] = 0.5 * (d[j2] + d[j2 + 1]) - o.bias;
        pXY[6 * n] = s[2 * j2]; pXY[6 * n + 1] = s[2 * j2 + 1];
        pXY[6 * n + 2] = s[2 * j2 + 2]; pXY[6 * n + 3] = s[2 * j2 + 3];
        n++;
      }
    }
  }
  var ord = order.subarray(0, n);
  for (var m = 0; m < n; m++) ord[m] = m;
  ord.sort(function (p, q) { return pDepth[q] - pDepth[p]; });
  ctx.lineJoin = "round"; ctx.lineCap = "round";
  for (var t = 0; t < n; t++) {
    var p = ord[t], ob = bodies[pBody[p]], cc = pCol[p];
    var css = ob.opacity < 1
      ? "rgba(" + (cc >> 16) + "," + ((cc >> 8) & 255) + "," + (cc & 255) + "," + ob.opacity + ")"
      : "#" + hex2(cc >> 16) + hex2((cc >> 8) & 255) + hex2(cc & 255);
    var x0 = pXY[6 * p], y0 = pXY[6 * p + 1], x1 = pXY[6 * p + 2], y1 = pXY[6 * p + 3];
    ctx.beginPath();
    if (pKind[p] === 0) {
      var x2 = pXY[6 * p + 4], y2 = pXY[6 * p + 5];
      if (ob.opacity >= 1) {
        // offset the edges of opaque triangles outwards by ~half a pixel (mitred, limited):
        // neighbours overlap, so no seams show and no stroke is needed
        growV(x0, y0, x1, y1, x2, y2, 0); growV(x1, y1, x2, y2, x0, y0, 2);
        growV(x2, y2, x0, y0, x1, y1, 4);
        x0 = GV[0]; y0 = GV[1]; x1 = GV[2]; y1 = GV[3]; x2 = GV[4]; y2 = GV[5];
      }
      ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.lineTo(x2, y2);
      ctx.closePath();
      ctx.fillStyle = css; ctx.fill();
    } else {
      ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
      ctx.strokeStyle = css; ctx.lineWidth = ob.width * DPR; ctx.stroke();
    }
  }
  slider.value = String(k);
  tlabel.textContent = "t = " + times[k].toFixed(3) + " s  (" + (k + 1) + "/" + NF + ")";
}

// ---- controls -----------------------------------------------------------------------------
var slider = document.getElementById("slider");
var tlabel = document.getElementById("tlabel");
var playBtn = document.getElementById("play");
var speedSel = document.getElementById("speed");
var loopBox = document.getElementById("loop");
document.getElementById("title").textContent = D.title;
slider.max = String(Math.max(NF - 1, 0));
if (NF < 2) { slider.disabled = true; playBtn.disabled = true; }
loopBox.checked = !!D.loop;
speedSel.value = String(D.speed);
if (speedSel.value === "") speedSel.value = "1";

var legend = document.getElementById("legend");
D.legend.forEach(function (it) {
  var row = document.createElement("div"), sw = document.createElement("span");
  sw.className = "sw";
  sw.style.background = "rgb(" + it.color.join(",") + ")";
  row.appendChild(sw); row.appendChild(document.createTextNode(it.label));
  legend.appendChild(row);
});

var playing = false, simT = 0, lastWall = null, dirty = true;
function frameAt(tq) {  // last frame with times[k] <= tq
  var lo = 0, hi = NF - 1;
  if (tq <= times[0]) return 0;
  if (tq >= times[hi]) return hi;
  while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (times[mid] <= tq) lo = mid; else hi = mid; }
  return lo;
}
function setPlaying(p) {
  playing = p && NF > 1;
  playBtn.innerHTML = playing ? "&#10074;&#10074; pause" : "&#9654; play";
  lastWall = null;
  if (playing && frame >= NF - 1) { simT = times[0]; }
  if (playing) schedule();
}
var pending = false;
function schedule() { if (!pending) { pending = true; requestAnimationFrame(tick); } }
function tick(now) {
  pending = false;
  if (playing) {
    if (lastWall !== null) simT += (now - lastWall) / 1000 * parseFloat(speedSel.value);
    lastWall = now;
    if (simT >= times[NF - 1]) {
      if (loopBox.checked) simT = times[0]; else { simT = times[NF - 1]; setPlaying(false); }
    }
    var k = frameAt(simT);
    if (k !== frame) dirty = true;
    frame = k;
  }
  if (dirty) { render(frame); dirty = false; }
  if (playing) schedule();
}
function redraw() { dirty = true; schedule(); }
playBtn.addEventListener("click", function () { setPlaying(!playing); });
slider.addEventListener("input", function () {
  setPlaying(false);
  frame = parseInt(slider.value, 10) || 0; simT = times[frame]; redraw();
});
window.addEventListener("keydown", function (e) {
  if (e.code === "Space" && e.target.tagName !== "INPUT" && e.target.tagName !== "SELECT") {
    e.preventDefault(); setPlaying(!playing);
  } else if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
    if (e.target === slider) return;
    setPlaying(false);
    frame = Math.max(0, Math.min(NF - 1, frame + (e.key === "ArrowRight" ? 1 : -1)));
    simT = times[frame]; redraw();
  }
});
var drag = null;
cv.addEventListener("contextmenu", function (e) { e.preventDefault(); });
cv.addEventListener("pointerdown", function (e) {
  drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 || e.button === 1 };
  cv.setPointerCapture(e.pointerId); cv.classList.add("drag");
});
cv.addEventListener("pointermove", function (e) {
  if (!drag) return;
  var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
  drag.x = e.clientX; drag.y = e.clientY;
  if (drag.pan) {
    var B = basis(), s = cam.dist * 2 * Math.tan(cam.fov * Math.PI / 360) / (H / DPR);
    for (var i = 0; i < 3; i++) cam.target[i] += s * (-dx * B.r[i] + dy * B.u[i]);
  } else {
    cam.az -= 0.4 * dx; cam.el = Math.max(-89, Math.min(89, cam.el + 0.4 * dy));
  }
  redraw();
});
function endDrag() { drag = null; cv.classList.remove("drag"); }
cv.addEventListener("pointerup", endDrag);
cv.addEventListener("pointercancel", endDrag);
cv.addEventListener("wheel", function (e) {
  e.preventDefault(); cam.dist *= Math.exp(0.0015 * e.deltaY); redraw();
}, { passive: false });
cv.addEventListener("dblclick", function () { resetCamera(); redraw(); });
window.addEventListener("resize", function () { resize(); redraw(); });

// ---- start --------------------------------------------------------------------------------
var params = new URLSearchParams(window.location.search || "");
var t0 = params.has("t") ? parseFloat(params.get("t")) : times[0];
if (!isFinite(t0)) t0 = times[0];
var autoplay = params.has("play") ? params.get("play") !== "0" : !!D.autoplay;
simT = t0; frame = frameAt(t0);
resize();
var tStart = performance.now();
render(frame);
root.setAttribute("data-pbds-render-ms", (performance.now() - tStart).toFixed(1));
if (params.has("bench")) {  // ?bench=K: mean time [ms] of K further renders
  var reps = Math.max(1, parseInt(params.get("bench"), 10) || 10);
  tStart = performance.now();
  for (var rb = 0; rb < reps; rb++) render((frame + rb) % NF);
  root.setAttribute("data-pbds-bench-ms", ((performance.now() - tStart) / reps).toFixed(1));
}
dirty = false;
if (root.getAttribute("data-pbds-status") === "loading") {
  root.setAttribute("data-pbds-status", "ok");
}
if (autoplay) setPlaying(true);
})();
"""


def page(title_html: str, data_json: str) -> str:
    """The complete page: ``title_html`` already HTML-escaped, ``data_json`` script-safe."""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{title_html}</title>\n"
        f"<script>{STATUS_JS}</script>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f"{BODY_HTML}\n"
        f'<script type="application/json" id="pbds-data">{data_json}</script>\n'
        f"<script>{RENDERER_JS}</script>\n</body>\n</html>\n"
    )
