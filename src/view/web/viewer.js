// lls view: loads /maps.json and the maps (/maps/<name>.f32, little-endian f32), uploads them as
// float textures and draws them with /ward.frag (see src/view/mod.rs for what it computes).
//
// URL query (all optional): light=X,Y,Z (mm), intensity=I or R,G,B (default |light|², as
// `lls render --point-light X,Y,Z`), mode=lit|diffuse|specular|raking|normals|env|rho_d|rho_s|
// alpha|displacement|translucency|residual|mask, exposure=E (linear multiplier), bare=1 (canvas
// 1:1 with the maps at the top-left, no UI). After the first frame with every map is drawn,
// document.title becomes "ready" and <html data-ready="1">; on failure, "error: ...".
"use strict";

const MODES = { lit: 0, diffuse: 1, specular: 2, raking: 0, normals: 3, env: 4,
  rho_d: 10, rho_s: 11, alpha: 12, displacement: 13, translucency: 14, residual: 15, mask: 16 };
const KEYS = { l: "lit", d: "diffuse", s: "specular", r: "raking", n: "normals", e: "env",
  1: "rho_d", 2: "rho_s", 3: "alpha", 4: "displacement", 5: "translucency", 6: "residual", 7: "mask" };
const RAKING_ELEVATION = 10 * Math.PI / 180;
const SKY = [0.85, 0.92, 1.0], GROUND = [0.25, 0.22, 0.2];

const q = new URLSearchParams(location.search);
const bare = q.get("bare") === "1";
const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const state = {
  mode: "lit", exposure: 1, light: [0, 1, 0], intensity: 1, colour: [1, 1, 1],
  zoom: 1, origin: [0, 0], radius: 1,
};
let meta, gl, prog, uni = {}, data = {}, ready = false, pending = false;

function fail(msg) {
  document.title = "error: " + msg;
  $("status").textContent = "error: " + msg;
  console.error(msg);
}

function numbers(s, what) {
  const v = s.split(",").map(Number);
  if (v.some((x) => !Number.isFinite(x))) throw new Error(`${what}: expected numbers, found ${s}`);
  return v;
}

// World helpers.
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const len = (a) => Math.hypot(a[0], a[1], a[2]);
const norm = (a) => scale(a, 1 / (len(a) || 1));

// Image right and image up as horizontal world directions (for dragging the light).
function imageAxes() {
  if (meta.rectified) return [[1, 0, 0], [0, 0, -1]]; // the texel grid: right = +x, up = −z
  const r = meta.camera.world_from_camera; // rows
  let right = [r[0][0], 0, r[2][0]], up = [-r[0][1], 0, -r[2][1]];
  if (len(right) < 1e-6) right = [1, 0, 0];
  if (len(up) < 1e-6) up = [0, 0, -1];
  return [norm(right), norm(up)];
}

// Light direction from the map centre ↔ a point of the unit disc (x right, y up on screen).
function lightFromDisc(x, y) {
  const r = Math.hypot(x, y);
  if (r > 1) { x /= r; y /= r; }
  const h = Math.sqrt(Math.max(0, 1 - x * x - y * y));
  const [right, up] = imageAxes();
  const elev = Math.max(h, Math.sin(Math.PI / 180));
  const dir = norm(add(add(scale(right, x), scale(up, y)), [0, elev, 0]));
  state.light = add(meta.centre_mm, scale(dir, state.radius));
}
function discFromLight() {
  const [right, up] = imageAxes();
  const d = norm(sub(state.light, meta.centre_mm));
  return [d[0] * right[0] + d[2] * right[2], d[0] * up[0] + d[2] * up[2]];
}

// The light actually used: raking moves it to 10° elevation at the same azimuth and distance.
function effectiveLight() {
  if (state.mode !== "raking") return { pos: state.light, gain: 1 };
  const v = sub(state.light, meta.centre_mm);
  const r = len(v), h = Math.hypot(v[0], v[2]);
  const az = h > 1e-9 ? [v[0] / h, 0, v[2] / h] : imageAxes()[0];
  const dir = add(scale(az, Math.cos(RAKING_ELEVATION)), [0, Math.sin(RAKING_ELEVATION), 0]);
  return { pos: add(meta.centre_mm, scale(dir, r)), gain: 1 / Math.sin(RAKING_ELEVATION) };
}

async function fetchBytes(path) {
  const res = await fetch(path);
  if (!res.ok) throw new Error(`${path}: HTTP ${res.status}`);
  return res.arrayBuffer();
}

function compile(type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
  return s;
}

function texture(unit, values, channels) {
  const t = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0 + unit);
  gl.bindTexture(gl.TEXTURE_2D, t);
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
  for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(gl.TEXTURE_2D, p, gl.CLAMP_TO_EDGE);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  const [internal, format] = channels === 3 ? [gl.RGB32F, gl.RGB] : [gl.R32F, gl.RED];
  gl.texImage2D(gl.TEXTURE_2D, 0, internal, meta.width, meta.height, 0, format, gl.FLOAT, values);
}

async function init() {
  meta = await (await fetch("/maps.json")).json();
  const W = meta.width, H = meta.height;
  if (bare) document.body.classList.add("bare");
  gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true, alpha: false });
  if (!gl) throw new Error("WebGL2 is not available in this browser");
  if (W > gl.getParameter(gl.MAX_TEXTURE_SIZE) || H > gl.getParameter(gl.MAX_TEXTURE_SIZE))
    throw new Error(`maps ${W}×${H} exceed this GPU's texture size`);

  // Settings: defaults, then the URL.
  state.radius = len(sub(meta.camera.position_mm, meta.centre_mm)) || 500;
  lightFromDisc(-0.35, 0.45);
  state.intensity = state.radius * state.radius;
  if (q.has("light")) {
    const v = numbers(q.get("light"), "light");
    if (v.length !== 3) throw new Error("light: expected X,Y,Z");
    state.light = v;
    state.radius = len(sub(v, meta.centre_mm)) || state.radius;
    state.intensity = len(v) ** 2;
  }
  if (q.has("intensity")) {
    const v = numbers(q.get("intensity"), "intensity");
    if (v.length === 1) state.intensity = v[0];
    else if (v.length === 3) { const m = Math.max(...v) || 1; state.intensity = m; state.colour = v.map((x) => x / m); }
    else throw new Error("intensity: expected I or R,G,B");
  }
  if (q.has("mode")) {
    if (!(q.get("mode") in MODES)) throw new Error("mode: unknown " + q.get("mode"));
    state.mode = q.get("mode");
  }
  if (q.has("exposure")) state.exposure = numbers(q.get("exposure"), "exposure")[0];

  // Shader and maps, one request at a time: tiny_http 0.12 can leave one of a burst of new
  // connections unserved while its pool threads sit on idle keep-alive connections.
  const frag = await (await fetch("/ward.frag")).text();
  for (const name of meta.maps) data[name] = new Float32Array(await fetchBytes(`/maps/${name}.f32`));
  const vert = `#version 300 es
    void main() { vec2 p = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1)); gl_Position = vec4(p, 0.0, 1.0); }`;
  prog = gl.createProgram();
  gl.attachShader(prog, compile(gl.VERTEX_SHADER, vert));
  gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, frag));
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("link: " + gl.getProgramInfoLog(prog));
  gl.useProgram(prog);
  const n = gl.getProgramParameter(prog, gl.ACTIVE_UNIFORMS);
  for (let k = 0; k < n; k++) {
    const name = gl.getActiveUniform(prog, k).name.replace(/\[0\]$/, "");
    uni[name] = gl.getUniformLocation(prog, name);
  }
  const slots = [["rho_d", "uRhoD", 3], ["rho_s", "uRhoS", 3], ["alpha", "uAlpha", 1], ["normal", "uNormal", 3],
    ["displacement", "uDisp", 1], ["translucency", "uTrans", 3], ["residual", "uResidual", 1], ["mask", "uMask", 1],
    ["rho_s2", "uRhoS2", 3], ["alpha2", "uAlpha2", 1]];
  slots.forEach(([name, u, ch], unit) => {
    texture(unit, data[name] || new Float32Array(W * H * ch), ch);
    if (uni[u]) gl.uniform1i(uni[u], unit);
  });
  const set1 = (u, f, ...v) => uni[u] && gl[f](uni[u], ...v);
  set1("uHasNormal", "uniform1i", data.normal ? 1 : 0);
  set1("uHasDisp", "uniform1i", data.displacement ? 1 : 0);
  set1("uHasTrans", "uniform1i", data.translucency ? 1 : 0);
  set1("uHasSecond", "uniform1i", data.rho_s2 ? 1 : 0);
  set1("uSize", "uniform2i", W, H);
  set1("uModel", "uniform1i", { ward: 0, ggx: 1, beckmann: 2 }[meta.model] ?? 0);
  const c = meta.camera, r = c.world_from_camera;
  set1("uCamPos", "uniform3f", ...c.position_mm);
  // Column-major: the columns of world_from_camera are its rows' k-th entries.
  set1("uWorldFromCamera", "uniformMatrix3fv", false, [r[0][0], r[1][0], r[2][0], r[0][1], r[1][1], r[2][1], r[0][2], r[1][2], r[2][2]]);
  set1("uFocal", "uniform1f", c.focal_px);
  set1("uPrincipal", "uniform2f", ...c.principal_point_px);
  // Rectified maps: texel (i, j)'s centre is (x0 + (i + ½)s, d, z0 + (j + ½)s), seen from above.
  const g = meta.rectified;
  set1("uRectified", "uniform1i", g ? 1 : 0);
  set1("uGrid", "uniform3f", g ? g.mm_per_px : 1, g ? g.x0_mm : 0, g ? g.z0_mm : 0);
  const s = meta.scales;
  set1("uScaleRhoD", "uniform1f", s.rho_d);
  set1("uScaleRhoS", "uniform1f", s.rho_s);
  set1("uScaleTrans", "uniform1f", s.translucency);
  set1("uScaleAlpha", "uniform1f", s.alpha);
  set1("uScaleResidual", "uniform1f", s.residual);
  set1("uDispRange", "uniform2f", s.displacement_min_mm, s.displacement_max_mm);
  set1("uSky", "uniform3f", ...SKY);
  set1("uGround", "uniform3f", ...GROUND);

  resize();
  if (!bare) setupUi();
  draw();
  gl.finish();
  ready = true;
  document.documentElement.dataset.ready = "1";
  document.title = "ready";
  $("status").textContent = `${W}×${H}`;
}

function resize() {
  const W = meta.width, H = meta.height;
  if (bare) {
    canvas.width = W; canvas.height = H;
    canvas.style.width = W + "px"; canvas.style.height = H + "px";
    state.zoom = 1; state.origin = [0, 0];
    return;
  }
  const dpr = window.devicePixelRatio || 1;
  const cw = Math.max(1, window.innerWidth - 260), ch = Math.max(1, window.innerHeight);
  canvas.style.width = cw + "px"; canvas.style.height = ch + "px";
  canvas.width = Math.round(cw * dpr); canvas.height = Math.round(ch * dpr);
}

function fit() {
  const z = Math.min(canvas.width / meta.width, canvas.height / meta.height);
  state.zoom = z;
  state.origin = [(meta.width - canvas.width / z) / 2, (meta.height - canvas.height / z) / 2];
}

function draw() {
  pending = false;
  gl.viewport(0, 0, canvas.width, canvas.height);
  const { pos, gain } = effectiveLight();
  const I = scale(state.colour, state.intensity);
  gl.uniform1i(uni.uMode, MODES[state.mode]);
  gl.uniform3f(uni.uLightPos, ...pos);
  gl.uniform3f(uni.uIntensity, ...I);
  gl.uniform1f(uni.uExposure, state.exposure * gain);
  gl.uniform2f(uni.uOrigin, ...state.origin);
  gl.uniform1f(uni.uZoom, state.zoom);
  gl.uniform1f(uni.uCanvasHeight, canvas.height);
  gl.drawArrays(gl.TRIANGLES, 0, 3);
  if (!bare) updatePanel();
}
function redraw() {
  if (!pending) { pending = true; requestAnimationFrame(draw); }
}

// ---- interactive UI (not in bare mode) ----

function updatePanel() {
  const fmt = (v) => (Math.abs(v) >= 1e4 ? v.toExponential(3) : +v.toFixed(2));
  $("mode").value = state.mode;
  // Light position in whole millimetres (the fields step by 10 mm).
  ["lx", "ly", "lz"].forEach((id, k) => { if (document.activeElement !== $(id)) $(id).value = Math.round(state.light[k]); });
  if (document.activeElement !== $("intensity")) $("intensity").value = fmt(state.intensity);
  $("exposure").value = Math.log2(state.exposure);
  $("exposureValue").textContent = "× " + state.exposure.toPrecision(3);
  drawHemi();
}

function drawHemi() {
  const h = $("hemi"), c = h.getContext("2d"), R = h.width / 2 - 4;
  c.clearRect(0, 0, h.width, h.height);
  c.strokeStyle = "#777"; c.fillStyle = "#303036";
  c.beginPath(); c.arc(h.width / 2, h.height / 2, R, 0, 2 * Math.PI); c.fill(); c.stroke();
  for (const e of [30, 60]) { c.beginPath(); c.arc(h.width / 2, h.height / 2, R * Math.cos(e * Math.PI / 180), 0, 2 * Math.PI); c.stroke(); }
  const [x, y] = discFromLight();
  c.fillStyle = "#ffd24a";
  c.beginPath(); c.arc(h.width / 2 + x * R, h.height / 2 - y * R, 5, 0, 2 * Math.PI); c.fill();
}

function mapPixelAt(ev) {
  const rect = canvas.getBoundingClientRect(), dpr = canvas.width / rect.width;
  const x = (ev.clientX - rect.left) * dpr, y = (ev.clientY - rect.top) * dpr;
  return [state.origin[0] + x / state.zoom, state.origin[1] + y / state.zoom];
}

function readout(ev) {
  const [u, v] = mapPixelAt(ev), i = Math.floor(u), j = Math.floor(v);
  if (i < 0 || j < 0 || i >= meta.width || j >= meta.height) { $("readout").textContent = ""; return; }
  const k = j * meta.width + i, f = (x) => x.toFixed(3);
  const rgb = (a) => a ? `${f(a[3 * k])} ${f(a[3 * k + 1])} ${f(a[3 * k + 2])}` : "-";
  let t = `pixel ${i},${j}\nρ_d ${rgb(data.rho_d)}\nρ_s ${rgb(data.rho_s)}\nα   ${f(data.alpha[k])}\n`;
  const g = meta.rectified; // the texel's centre on the object's plane
  if (g) t += `x,z ${((i + 0.5) * g.mm_per_px + g.x0_mm).toFixed(2)}, ${((j + 0.5) * g.mm_per_px + g.z0_mm).toFixed(2)} mm\n`;
  if (data.normal) t += `n   ${rgb(data.normal)}\n`;
  if (data.displacement) t += `d   ${f(data.displacement[k])} mm\n`;
  if (data.translucency) t += `ρ_t ${rgb(data.translucency)}\n`;
  t += `res ${data.residual[k].toExponential(2)}  mask ${data.mask[k]}`;
  $("readout").textContent = t;
}

function setupUi() {
  // The maps folder viewed (the capture it was fitted from on hover).
  const grid = meta.rectified ? ` · rectified, ${meta.rectified.mm_per_px} mm/px` : "";
  $("source").textContent = `${meta.folder ?? "maps"} · ${meta.width}×${meta.height}${grid}`;
  $("source").title = `fitted from ${meta.source}`;
  fit();
  window.addEventListener("resize", () => { resize(); fit(); redraw(); });
  $("mode").addEventListener("change", (e) => { state.mode = e.target.value; redraw(); });
  $("exposure").addEventListener("input", (e) => { state.exposure = 2 ** Number(e.target.value); redraw(); });
  ["lx", "ly", "lz"].forEach((id, k) => $(id).addEventListener("change", (e) => {
    const v = Number(e.target.value);
    if (Number.isFinite(v)) { state.light[k] = v; state.radius = len(sub(state.light, meta.centre_mm)) || state.radius; }
    redraw();
  }));
  $("intensity").addEventListener("change", (e) => { const v = Number(e.target.value); if (v >= 0) state.intensity = v; redraw(); });
  $("colour").addEventListener("input", (e) => {
    const hex = e.target.value, c = [1, 3, 5].map((o) => parseInt(hex.slice(o, o + 2), 16) / 255);
    state.colour = c.map((x) => x ** 2.2); // the picker is sRGB; the light is linear
    redraw();
  });

  // Drag: light (left button) or pan (shift, right or middle button).
  let drag = null;
  const discAt = (ev, el) => {
    const rect = el.getBoundingClientRect(), s = Math.min(rect.width, rect.height) / 2;
    return [(ev.clientX - rect.left - rect.width / 2) / s, -(ev.clientY - rect.top - rect.height / 2) / s];
  };
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (ev) => {
    canvas.setPointerCapture(ev.pointerId);
    drag = ev.shiftKey || ev.button !== 0 ? { pan: true, x: ev.clientX, y: ev.clientY } : { pan: false };
    if (!drag.pan) { lightFromDisc(...discAt(ev, canvas)); redraw(); }
  });
  canvas.addEventListener("pointermove", (ev) => {
    readout(ev);
    if (!drag) return;
    if (drag.pan) {
      const dpr = canvas.width / canvas.getBoundingClientRect().width;
      state.origin[0] -= (ev.clientX - drag.x) * dpr / state.zoom;
      state.origin[1] -= (ev.clientY - drag.y) * dpr / state.zoom;
      drag.x = ev.clientX; drag.y = ev.clientY;
    } else lightFromDisc(...discAt(ev, canvas));
    redraw();
  });
  canvas.addEventListener("pointerup", () => (drag = null));
  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const [u, v] = mapPixelAt(ev), k = Math.exp(-ev.deltaY * 0.0015);
    state.zoom = Math.min(64, Math.max(0.02, state.zoom * k));
    const rect = canvas.getBoundingClientRect(), dpr = canvas.width / rect.width;
    state.origin = [u - (ev.clientX - rect.left) * dpr / state.zoom, v - (ev.clientY - rect.top) * dpr / state.zoom];
    redraw();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => { fit(); redraw(); });
  const hemi = $("hemi");
  let hemiDrag = false;
  hemi.addEventListener("pointerdown", (ev) => { hemiDrag = true; hemi.setPointerCapture(ev.pointerId); lightFromDisc(...discAt(ev, hemi)); redraw(); });
  hemi.addEventListener("pointermove", (ev) => { if (hemiDrag) { lightFromDisc(...discAt(ev, hemi)); redraw(); } });
  hemi.addEventListener("pointerup", () => (hemiDrag = false));

  window.addEventListener("keydown", (ev) => {
    if (ev.target instanceof HTMLInputElement) return;
    const k = ev.key;
    if (k in KEYS && (KEYS[k] in MODES)) state.mode = KEYS[k];
    else if (k === "0") fit();
    else if (k === "+" || k === "=") state.zoom *= 1.25;
    else if (k === "-") state.zoom /= 1.25;
    else if (k === "[") state.exposure /= 2 ** 0.25;
    else if (k === "]") state.exposure *= 2 ** 0.25;
    else if (k.startsWith("Arrow")) {
      // Azimuth (left/right) and elevation (up/down) in 5° steps around the map centre.
      const v = sub(state.light, meta.centre_mm), r = len(v);
      let az = Math.atan2(v[2], v[0]), el = Math.asin(Math.min(1, v[1] / r));
      const step = 5 * Math.PI / 180;
      if (k === "ArrowLeft") az -= step; else if (k === "ArrowRight") az += step;
      else if (k === "ArrowUp") el = Math.min(Math.PI / 2, el + step); else el = Math.max(step / 5, el - step);
      state.light = add(meta.centre_mm, [r * Math.cos(el) * Math.cos(az), r * Math.sin(el), r * Math.cos(el) * Math.sin(az)]);
    } else return;
    ev.preventDefault();
    redraw();
  });
}

init().catch((e) => fail(e.message || String(e)));
