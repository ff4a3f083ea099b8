// usvctl view: the page. Plain JavaScript, no build step, no external request.
// Its state is window.usvView (read by the tests): boats {id: {x, y, theta, stamp, seen, sx, sy, ghost}},
// links, view (the map's transform), t, schedule, hold, alerts, may_command, frames drawn.
"use strict";

const COLORS = { fresh: "#4fd67a", stale: "#f0b040", lost: "#ff4a4a" };
const TRAIL_POINTS = 600;
const HULL_M = 2.0;           // drawn hull length [m] (at least HULL_MIN_PX)
const HULL_MIN_PX = 16;

const V = window.usvView = {
  mode: null, hello: null, boats: {}, links: [], trails: {}, t: null, time: null, schedule: [], hold: null,
  alerts: [], may_command: false, connected: false, frames: 0, snapshots: 0, lastResult: null, lags: [],
  view: { ox: 0, oy: 0, scale: 4, cx: 0, cy: 0, fitted: false, follow: true },
  replay: { index: 0, playing: false },
};
V.toScreen = (x, y) => [V.view.cx + (x - V.view.ox) * V.view.scale, V.view.cy - (y - V.view.oy) * V.view.scale];
V.toWorld = (sx, sy) => [V.view.ox + (sx - V.view.cx) / V.view.scale, V.view.oy - (sy - V.view.cy) / V.view.scale];

const $ = (id) => document.getElementById(id);
const canvas = $("map"), ctx = canvas.getContext("2d");
const tl = $("timeline-canvas"), tctx = tl.getContext("2d");
let ws = null, wantDraw = true;

function fmt(v, digits = 2) { return (v === null || v === undefined || !isFinite(v)) ? "-" : Number(v).toFixed(digits); }
function esc(s) { return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c])); }
function lawOf(id) { const b = V.hello.boats.find((b) => b.id === id); return b ? b.law : "?"; }
function isLeader(id) { const l = lawOf(id); return l === "virtual" || l === "track"; }

// ---- start: the fleet's description, then (live) the feed
async function start() {
  const token = new URLSearchParams(location.search).get("token");
  const res = await fetch("/api/hello", { cache: "no-store" });
  V.hello = await res.json();
  V.mode = V.hello.mode;
  $("fleet-name").textContent = `${V.hello.name} (${V.hello.fleet})`;
  $("mode").textContent = V.mode;
  const sel = $("shape");
  for (const s of V.hello.shapes) { const o = document.createElement("option"); o.textContent = s; sel.appendChild(o); }
  for (const b of V.hello.boats) V.trails[b.id] = [];
  if (V.mode === "replay") return startReplay();
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : "");
  connect(url);
}

function connect(url) {
  ws = new WebSocket(url);
  ws.onopen = () => { V.connected = true; };
  ws.onclose = () => { V.connected = false; $("mode").textContent = "disconnected"; $("mode").className = "pill off";
                       setTimeout(() => connect(url), 1000); };
  ws.onmessage = (ev) => {
    let m; try { m = JSON.parse(ev.data); } catch (e) { return; }
    if (m.type === "welcome") { V.may_command = m.may_command; showRights(m.token_required); $("mode").textContent = "live"; $("mode").className = "pill"; }
    else if (m.type === "snapshot") onSnapshot(m);
    else if (m.type === "where") $("cursor").textContent = `E ${fmt(m.x, 1)} N ${fmt(m.y, 1)} m   ${fmt(m.lat, 7)}, ${fmt(m.lon, 7)}`;
    else if (m.type === "result") { V.lastResult = m; $("command-result").textContent = `${m.command}: ${m.ok ? "sent" : "refused: " + m.result}`; }
    else if (m.type === "error") { V.lastResult = m; $("command-result").textContent = `error: ${m.error}`; }
  };
}

function showRights(tokenRequired) {
  const r = $("rights");
  r.textContent = V.may_command ? "may command" : (V.mode === "replay" ? "replay (read-only)" : "read-only" + (tokenRequired ? " (no token)" : ""));
  r.className = "pill " + (V.may_command ? "rw" : "ro");
  for (const id of ["set-shape", "hold-all", "confirm-yes"]) $(id).disabled = !V.may_command;
}

// ---- live snapshots
function onSnapshot(m) {
  V.snapshots += 1;
  // the feed's lag: the wall clock at arrival less the newest state's stamp (meaningful where fleet time is
  // Unix time, as on real boats; a SITL run faster than real time makes it meaningless)
  if (m.time) { V.lags.push(Date.now() / 1000 - m.time); if (V.lags.length > 300) V.lags.shift(); }
  V.t = m.t; V.time = m.time; V.schedule = m.schedule; V.links = m.links; V.hold = m.hold; V.epoch = m.epoch;
  const boats = {};
  for (const b of m.boats) {
    const old = V.boats[b.id] || {};
    boats[b.id] = Object.assign({}, b, { sx: old.sx, sy: old.sy, drawnStamp: old.drawnStamp });
    if (b.x !== null && b.seen !== "lost") {
      const tr = V.trails[b.id] || (V.trails[b.id] = []);
      const last = tr[tr.length - 1];
      if (!last || last[0] !== b.x || last[1] !== b.y) tr.push([b.x, b.y]);
      if (tr.length > TRAIL_POINTS) tr.shift();
    }
  }
  V.boats = boats;
  V.alerts = m.alerts;
  renderSide();
  wantDraw = true;
}

// ---- replay: every frame is in the hello; the slider picks the trace's row at t
function startReplay() {
  const run = V.hello.run;
  V.may_command = false; showRights(false);
  $("replay").hidden = false; $("controls").hidden = true;
  const slider = $("slider");
  slider.min = run.t[0]; slider.max = run.t[run.t.length - 1]; slider.value = run.t[0];
  slider.addEventListener("input", () => { V.replay.playing = false; $("play").textContent = "Play"; seek(Number(slider.value)); });
  $("play").addEventListener("click", () => {
    V.replay.playing = !V.replay.playing; $("play").textContent = V.replay.playing ? "Pause" : "Play";
    V.replay.lastWall = performance.now();
    if (V.replay.playing && V.replay.index >= run.t.length - 1) seek(run.t[0]);
  });
  V.schedule = run.schedule;
  seek(run.t[0]);
}

function rowAt(t) {           // the last row with time <= t (binary search)
  const ts = V.hello.run.t;
  let lo = 0, hi = ts.length - 1;
  if (t <= ts[0]) return 0;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ts[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
  return lo;
}

function seek(t) {
  const run = V.hello.run, k = rowAt(t);
  V.replay.index = k; V.t = run.t[k]; V.time = null;
  const boats = {}, links = [];
  for (const info of V.hello.boats) {
    const c = run.boats[String(info.id)];
    const g = (c.gx[k] === null || c.gx[k] === undefined) ? null : [c.gx[k], c.gy[k], c.theta[k]];
    boats[info.id] = { id: info.id, law: info.law, seen: "fresh", x: c.x[k], y: c.y[k], theta: c.theta[k], stamp: run.t[k], ghost: g,
                       status: { F: c.F[k], T: c.T[k], law: info.law }, replay: true };
    for (const j of info.neighbours) links.push({ from: info.id, to: j, status: "fresh" });
    const from = Math.max(0, k - TRAIL_POINTS);
    V.trails[info.id] = [];
    for (let i = from; i <= k; i += 1) V.trails[info.id].push([c.x[i], c.y[i]]);
  }
  V.boats = boats; V.links = links;
  $("replay-t").textContent = `t = ${fmt(V.t, 2)} s`;
  $("slider").value = V.t;
  renderSide();
  wantDraw = true;
}

function replayStep(now) {
  if (!V.replay.playing) return;
  const dt = (now - (V.replay.lastWall || now)) / 1000 * Number($("speed").value);
  V.replay.lastWall = now;
  const run = V.hello.run, end = run.t[run.t.length - 1];
  const next = Math.min(end, V.t + dt);
  if (next >= end) { V.replay.playing = false; $("play").textContent = "Play"; }
  V.replay.clock = (V.replay.clock === undefined ? V.t : V.replay.clock) + dt;
  seek(Math.max(next, V.replay.clock));
  if (!V.replay.playing) V.replay.clock = undefined;
}
V.seek = (t) => seek(t);

// ---- the side panel
function renderSide() {
  $("fleet-time").textContent = V.time ? new Date(V.time * 1000).toISOString().substring(11, 23) : "-";
  $("sched-t").textContent = fmt(V.t, 1);
  const al = $("alerts");
  al.innerHTML = V.alerts.slice(-30).reverse().map((a) => `<li>${esc(a.text)}</li>`).join("");
  const hs = $("hold-state");
  if (V.hold) {
    hs.textContent = V.hold.all ? `HOLD ALL ${V.hold.id}: every boat holds (${V.hold.acked.join(", ")})`
                                : `HOLD ALL ${V.hold.id} sent: waiting for ${V.hold.waiting.join(", ")}; acked ${V.hold.acked.length}`;
    hs.className = V.hold.all ? "all" : "";
  }
  const html = [];
  for (const info of V.hello.boats) {
    const b = V.boats[info.id]; if (!b) continue;
    const s = b.status || {};
    const alert = (s.failsafe && s.failsafe !== "none") || s.saturated || b.seen === "lost";
    const nb = Object.entries(s.neighbours || {}).map(([j, r]) => `<span class="${esc(r.status)}">${esc(j)}:${esc(r.status)} ${fmt(r.age, 2)}s</span>`).join(" ");
    const lim = info.limits;
    const bar = (v, range, name) => {
      if (!range || v === null || v === undefined) return `<div class="kv">${name} ${fmt(v, 0)}</div>`;
      const span = range[1] - range[0], zero = (-range[0]) / span * 100, pos = (v - range[0]) / span * 100;
      const left = Math.min(zero, pos), width = Math.abs(pos - zero);
      return `<div class="kv">${name} ${fmt(v, 0)} [${fmt(range[0], 0)}, ${fmt(range[1], 0)}]</div>` +
             `<div class="bar"><span class="${s.saturated ? "sat" : ""}" style="left:${left}%;width:${Math.max(width, 0.5)}%"></span></div>`;
    };
    html.push(`<div class="panel ${alert ? "alert" : ""}" data-boat="${info.id}">
      <div class="title">boat ${info.id} <span class="kv">${esc(info.law)}${info.neighbours.length ? " &rarr; " + info.neighbours.join(",") : ""}</span>
        <span class="${esc(b.seen)}">${esc(b.seen)}</span> ${b.age !== undefined && b.age !== null ? fmt(b.age, 2) + " s" : ""}</div>
      ${b.replay || !b.status || b.status_recent ? "" : `<div class="kv stale">status ${fmt(b.status_age, 1)} s old</div>`}
      ${b.replay ? "" : `<div class="kv">mode ${esc(s.mode || "-")} failsafe ${esc(s.failsafe || "-")}${s.reason ? ": " + esc(s.reason) : ""}</div>
      <div class="kv">errors ${(s.errors || []).map((e) => fmt(e, 3)).join(", ") || "-"} ${s.saturated ? "<b class='lost'>SAT</b>" : ""}${s.hold ? " <b>HOLD " + esc(s.hold.id) + (s.hold.autopilot_hold ? " (autopilot HOLD)" : "") + "</b>" : ""}</div>
      <div class="kv">links ${nb || "-"}</div>`}
      ${info.law === "virtual" ? "" : bar(s.F, lim && lim.F, "F [N]") + bar(s.T, lim && lim.T, "T [N m]")}
    </div>`);
  }
  $("panels").innerHTML = html.join("");
}

// ---- the map
function resize() {
  const r = canvas.getBoundingClientRect();
  canvas.width = Math.max(1, Math.round(r.width)); canvas.height = Math.max(1, Math.round(r.height));
  tl.width = Math.max(1, Math.round(tl.getBoundingClientRect().width));
  V.view.cx = canvas.width / 2; V.view.cy = canvas.height / 2;
  wantDraw = true;
}

function fit() {
  const pts = Object.values(V.boats).filter((b) => b.x !== null && b.x !== undefined);
  if (!pts.length) return;
  const xs = pts.map((b) => b.x), ys = pts.map((b) => b.y);
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  V.view.ox = (x0 + x1) / 2; V.view.oy = (y0 + y1) / 2;
  if (!V.view.fitted) {
    const span = Math.max(x1 - x0, y1 - y0, 10) * 2.2;
    V.view.scale = Math.min(canvas.width, canvas.height) / span;
    V.view.fitted = true;
  }
}

function hull(x, y, theta, style) {
  const [sx, sy] = V.toScreen(x, y);
  const L = Math.max(HULL_M * V.view.scale, HULL_MIN_PX), W = L * 0.45;
  ctx.save(); ctx.translate(sx, sy); ctx.rotate(-theta);
  ctx.beginPath();
  ctx.moveTo(L * 0.6, 0); ctx.lineTo(L * 0.15, W / 2); ctx.lineTo(-L * 0.4, W / 2); ctx.lineTo(-L * 0.4, -W / 2);
  ctx.lineTo(L * 0.15, -W / 2); ctx.closePath();
  ctx.setLineDash(style.dash || []); ctx.lineWidth = style.width || 1.5;
  if (style.fill) { ctx.fillStyle = style.fill; ctx.fill(); }
  ctx.strokeStyle = style.stroke; ctx.stroke();
  ctx.restore();
  return [sx, sy];
}

function niceLength(px) {      // a 1-2-5 length of about px pixels, in metres
  const m = px / V.view.scale, p = Math.pow(10, Math.floor(Math.log10(m)));
  for (const k of [5, 2, 1]) if (k * p <= m) return k * p;
  return p;
}

function draw() {
  V.frames += 1;
  if (V.view.follow || !V.view.fitted) fit();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#0b2233"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  // grid
  const g = niceLength(80);
  const [wx0, wy1] = V.toWorld(0, 0), [wx1, wy0] = V.toWorld(canvas.width, canvas.height);
  ctx.strokeStyle = "#143449"; ctx.lineWidth = 1; ctx.setLineDash([]);
  ctx.beginPath();
  for (let x = Math.ceil(wx0 / g) * g; x <= wx1; x += g) { const [sx] = V.toScreen(x, 0); ctx.moveTo(sx, 0); ctx.lineTo(sx, canvas.height); }
  for (let y = Math.ceil(wy0 / g) * g; y <= wy1; y += g) { const [, sy] = V.toScreen(0, y); ctx.moveTo(0, sy); ctx.lineTo(canvas.width, sy); }
  ctx.stroke();
  // trails
  for (const [id, tr] of Object.entries(V.trails)) {
    if (tr.length < 2) continue;
    ctx.strokeStyle = isLeader(Number(id)) ? "rgba(200,200,255,0.35)" : "rgba(120,200,255,0.45)"; ctx.lineWidth = 1.2;
    ctx.beginPath();
    tr.forEach(([x, y], i) => { const [sx, sy] = V.toScreen(x, y); if (i) ctx.lineTo(sx, sy); else ctx.moveTo(sx, sy); });
    ctx.stroke();
  }
  // links, coloured by freshness
  for (const l of V.links) {
    const a = V.boats[l.from], b = V.boats[l.to];
    if (!a || !b || a.x === null || b.x === null) continue;
    const [ax, ay] = V.toScreen(a.x, a.y), [bx, by] = V.toScreen(b.x, b.y);
    ctx.strokeStyle = COLORS[l.status] || "#888"; ctx.lineWidth = 2; ctx.setLineDash(l.status === "lost" ? [4, 4] : []);
    ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(bx, by); ctx.stroke();
  }
  ctx.setLineDash([]);
  // hulls
  for (const b of Object.values(V.boats)) {
    if (b.x === null || b.x === undefined) continue;
    const leader = isLeader(b.id), virtual = lawOf(b.id) === "virtual";
    const s = b.status || {};
    const fill = leader ? null : (b.seen === "lost" ? "#5a2020" : (s.hold ? "#6b5a10" : (s.failsafe && s.failsafe !== "none" ? "#7a3a10" : "#1e6fa8")));
    const [sx, sy] = hull(b.x, b.y, b.theta, { stroke: leader ? "#c8c8ff" : (COLORS[b.seen] || "#fff"), fill: virtual ? null : (fill || "#3b4f8a"),
                                                 dash: virtual ? [5, 4] : [], width: 2 });
    b.sx = sx; b.sy = sy; b.drawnStamp = b.stamp;
    ctx.fillStyle = "#fff"; ctx.font = "12px DejaVu Sans, sans-serif";
    ctx.fillText(String(b.id), sx + 10, sy - 10);
  }
  // ghosts (desired slots), over the hulls so that a boat in its slot still shows it
  for (const b of Object.values(V.boats)) {
    if (b.ghost) hull(b.ghost[0], b.ghost[1], b.ghost[2], { stroke: "rgba(255,255,255,0.8)", dash: [3, 3], width: 1 });
  }
  // scale bar
  const len = niceLength(120), px = len * V.view.scale;
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath();
  ctx.moveTo(16, canvas.height - 18); ctx.lineTo(16 + px, canvas.height - 18);
  ctx.moveTo(16, canvas.height - 23); ctx.lineTo(16, canvas.height - 13); ctx.moveTo(16 + px, canvas.height - 23); ctx.lineTo(16 + px, canvas.height - 13);
  ctx.stroke(); ctx.fillStyle = "#fff"; ctx.fillText(`${len} m`, 20 + px, canvas.height - 14);
  ctx.fillText("N \u2191  E \u2192", canvas.width - 70, 18);
  drawTimeline();
}

function drawTimeline() {
  // a replay: the whole run; live: from 40 s before now to 80 s after (a long run's changes stay apart)
  const w = tl.width, h = tl.height, now = (V.t !== null && isFinite(V.t)) ? V.t : 0;
  const t0 = V.mode === "replay" ? V.hello.run.t[0] : Math.max(0, now - 40);
  const t1 = V.mode === "replay" ? V.hello.run.t[V.hello.run.t.length - 1] : t0 + 120;
  tctx.fillStyle = "#10202d"; tctx.fillRect(0, 0, w, h);
  const X = (t) => 8 + (w - 16) * (Math.min(t1, Math.max(t0, t)) - t0) / Math.max(1e-9, t1 - t0);
  tctx.fillStyle = "#7f97aa"; tctx.font = "10px DejaVu Sans, sans-serif";
  tctx.fillText(`${fmt(t0, 0)} s`, 8, h - 2); tctx.fillText(`${fmt(t1, 0)} s`, w - 40, h - 2);
  tctx.font = "11px DejaVu Sans, sans-serif";
  (V.schedule || []).forEach((c) => {
    tctx.fillStyle = "#2f5878"; tctx.fillRect(X(c.at), 6, Math.max(2, X(c.at + (c.over || 0)) - X(c.at)), 14);
    tctx.fillStyle = "#dde6ee"; tctx.fillText(`${c.shape}${c.over ? " /" + fmt(c.over, 0) + "s" : ""}`, X(c.at) + 2, 32);
  });
  if (V.t !== null && isFinite(V.t)) { tctx.fillStyle = "#ff5a5a"; tctx.fillRect(X(V.t) - 1, 2, 2, h - 4); }
}

function loop(now) {
  if (V.mode === "replay") replayStep(now);
  if (wantDraw) { wantDraw = false; if (V.hello) draw(); }
  requestAnimationFrame(loop);
}

// ---- pan, zoom, cursor
let drag = null, lastWhere = 0;
canvas.addEventListener("mousedown", (e) => { drag = [e.offsetX, e.offsetY]; V.view.follow = false; });
window.addEventListener("mouseup", () => { drag = null; });
canvas.addEventListener("mousemove", (e) => {
  if (drag) {
    V.view.ox -= (e.offsetX - drag[0]) / V.view.scale; V.view.oy += (e.offsetY - drag[1]) / V.view.scale;
    drag = [e.offsetX, e.offsetY]; wantDraw = true;
  }
  const [x, y] = V.toWorld(e.offsetX, e.offsetY);
  const now = performance.now();
  if (ws && ws.readyState === 1 && now - lastWhere > 100) { lastWhere = now; ws.send(JSON.stringify({ type: "where", x, y })); }
  else if (!ws) $("cursor").textContent = `E ${fmt(x, 1)} N ${fmt(y, 1)} m`;
});
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  const [x, y] = V.toWorld(e.offsetX, e.offsetY);
  V.view.scale = Math.min(500, Math.max(0.01, V.view.scale * Math.exp(-e.deltaY * 0.001)));
  V.view.follow = false;
  V.view.ox = x - (e.offsetX - V.view.cx) / V.view.scale; V.view.oy = y + (e.offsetY - V.view.cy) / V.view.scale;
  wantDraw = true;
}, { passive: false });
canvas.addEventListener("dblclick", () => { V.view.follow = true; V.view.fitted = false; wantDraw = true; });

// ---- commands
function send(doc) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(doc)); }
let proposed = null;
$("set-shape").addEventListener("click", () => {
  const overText = $("over").value.trim() || "auto";
  const over = overText === "auto" ? "auto" : Number(overText);
  const atText = $("at").value.trim();
  proposed = { type: "set_shape", shape: $("shape").value, over, profile: $("profile").value, assign: $("assign").value,
               at: atText === "" ? null : Number(atText) };
  $("confirm-text").textContent = `Change every boat to ${proposed.shape} over ${overText}` +
    ` (${proposed.profile}${proposed.assign === "auto" ? ", places assigned" : ""}) at ` +
    `${atText === "" ? "3 s from now" : "t = " + atText + " s"}?`;
  $("confirm").hidden = false;
});
$("confirm-yes").addEventListener("click", () => { if (proposed) send(proposed); proposed = null; $("confirm").hidden = true; });
$("confirm-no").addEventListener("click", () => { proposed = null; $("confirm").hidden = true; });
$("hold-all").addEventListener("click", () => send({ type: "hold_all" }));

window.addEventListener("resize", resize);
resize();
requestAnimationFrame(loop);
start().catch((e) => { $("mode").textContent = "error: " + e; $("mode").className = "pill off"; });
