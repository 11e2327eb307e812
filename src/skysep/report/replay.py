"""The replay page: one self-contained HTML file that plays a recorded episode as a radar view.

What a controller sees (north up, local flat earth around the agents):

* a basemap -- Natural Earth coastlines and land borders (offline, :mod:`skysep.report.basemap`),
  a latitude/longitude graticule labelled in degrees and minutes, a scale bar and north arrow;
* every aircraft as a track symbol with a speed vector (its position in one decision interval),
  a history trail and a data block on a leader line: callsign, level (flight level en-route,
  feet for UAVs) with a climb/descent arrow, ground speed; agents in colour, other traffic grey;
* a circle of radius R/2 around each aircraft, so two circles touch exactly when the pair is at
  the separation minimum R, and overlap only inside it; a pair in loss of separation (LoS: closer
  than R and H at once) is drawn in red with a halo; predicted conflicts (within the look-ahead)
  as amber dashed lines; DGN's attention (only for a DGN policy) as blue lines;
* a separation timeline under the map: each agent's distance to its nearest aircraft within the
  vertical minimum, over the episode, against R, with a cursor (click it to jump there);
* a side panel: the outcome, each agent's action, reward, level and speed at the decision, the
  conflicts; controls: play/pause (space), decision back/forward (arrow keys), a time slider,
  speed in multiples of real time, mouse-wheel zoom, and PNG export of the view.

No network access: the data, the map and the script are inside the page. Draws from the recorded
dict only (:mod:`skysep.evaluation.replay`) plus the basemap lines.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from skysep.files import write_text

_TEMPLATE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
body{font-family:system-ui,sans-serif;margin:0;display:flex;height:100vh;background:#0e151d;color:#dfe6ee}
#main{flex:1;display:flex;flex-direction:column;min-width:0}
#map{flex:1;position:relative;min-height:0} #cv{width:100%;height:100%;display:block;background:#15202b;cursor:crosshair}
#tl{height:150px;width:100%;display:block;background:#101922;border-top:1px solid #2a3744;cursor:pointer}
#side{width:360px;padding:12px 16px;overflow:auto;background:#f7f8fa;color:#222;border-left:1px solid #ccc;font-size:14px}
h1{font-size:17px;margin:4px 0 8px} h2{font-size:15px;margin:14px 0 6px}
.muted{color:#555} .bad{color:#b03a2e;font-weight:600} .ok{color:#1e8449;font-weight:600}
#controls{display:flex;gap:6px;align-items:center;margin:10px 0;flex-wrap:wrap} button,select{padding:4px 9px;font-size:13px}
input[type=range]{width:100%} table{border-collapse:collapse;width:100%;font-size:13px}
td,th{padding:2px 4px;border-bottom:1px solid #e3e3e3;text-align:left} th{font-weight:600}
.sw{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:4px;vertical-align:middle}
dl{margin:0;font-size:13px} dt{font-weight:600;margin-top:6px} dd{margin:0 0 0 0;color:#444}
</style></head><body>
<div id="main"><div id="map"><canvas id="cv"></canvas></div><canvas id="tl"></canvas></div>
<div id="side">
<h1>__TITLE__</h1>
<div id="meta"></div>
<div id="controls">
<button id="play" title="play / pause (space)">▶ play</button>
<button id="back" title="previous decision (←)">◀ decision</button>
<button id="fwd" title="next decision (→)">decision ▶</button>
<label>speed <select id="speed" title="simulated seconds per second of playback">
<option value="1">1× real time</option><option value="5">5×</option><option value="10">10×</option><option value="30">30×</option><option value="60">60×</option></select></label>
<button id="png" title="save the map as it is now as a PNG file">save PNG</button>
</div>
<input type="range" id="slider" min="0" value="0" step="any">
<div id="clock"></div>
<h2>Agents at this decision</h2>
<table id="agents"></table>
<h2>Conflicts now</h2>
<div id="conf"></div>
<h2>How to read the view</h2>
<dl id="legend"></dl>
</div>
<script id="data" type="application/json">__DATA__</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const F = D.frames, NA = D.n_agents, N = D.ids.length, UAV = D.env === "uav_compound";
const COLORS = ["#4fa3ff","#ff6b6b","#6ee07a","#c792ea","#ffb347","#4dd0e1","#f48fb1","#d4e157","#a1887f","#90a4ae","#ffd54f","#80cbc4"];
const col = i => i < NA ? COLORS[i % COLORS.length] : "#9aa5b1";
const cv = document.getElementById("cv"), ctx = cv.getContext("2d"), tl = document.getElementById("tl"), tctx = tl.getContext("2d");
const slider = document.getElementById("slider"), T = F[F.length - 1].t;
slider.max = T;
let t = 0, playing = false, last = null, zoom = 1;
// local flat earth around the agents' tracks: x east, y north [NM]
let la0 = 1e9, la1 = -1e9, lo0 = 1e9, lo1 = -1e9;
for (const f of F) for (let k = 0; k < NA; k++) { la0 = Math.min(la0, f.lat[k]); la1 = Math.max(la1, f.lat[k]); lo0 = Math.min(lo0, f.lon[k]); lo1 = Math.max(lo1, f.lon[k]); }
const lat0 = (la0 + la1) / 2, lon0 = (lo0 + lo1) / 2, kx = 60 * Math.cos(lat0 * Math.PI / 180);
const xy = (lat, lon) => [(lon - lon0) * kx, (lat - lat0) * 60];
const ext0 = Math.max(1.25 * Math.max((lo1 - lo0) * kx, (la1 - la0) * 60) / 2, 3 * D.rpz_nm);
const dist = v => UAV ? `${Math.round(v * 1852)} m` : `${v.toFixed(1)} NM`;
const level = (f, i) => UAV ? `${Math.round(f.alt_ft[i])} ft` : `FL${String(Math.round(f.alt_ft[i] / 100)).padStart(3, "0")}`;
const trend = (f, i) => !f.vs_fpm ? "" : (f.vs_fpm[i] > 50 ? " ↑" : (f.vs_fpm[i] < -50 ? " ↓" : ""));
const mmss = s => `${Math.floor(s / 60)}:${String(Math.round(s % 60)).padStart(2, "0")}`;
function frameAt(time) {
  let k = 0; while (k < F.length - 2 && F[k + 1].t <= time) k++;
  const a = F[k], b = F[Math.min(k + 1, F.length - 1)];
  const u = b.t > a.t ? Math.min(1, Math.max(0, (time - a.t) / (b.t - a.t))) : 0;
  const lat = [], lon = [], trk = [];
  for (let i = 0; i < N; i++) {
    lat.push(a.lat[i] + u * (b.lat[i] - a.lat[i])); lon.push(a.lon[i] + u * (b.lon[i] - a.lon[i]));
    const d = ((b.trk[i] - a.trk[i] + 540) % 360) - 180; trk.push(a.trk[i] + u * d);
  }
  const dec = u > 0.999 ? b : a;
  return {k, u, lat, lon, trk, dec, next: b};
}
function dm(v, pos, neg) { const a = Math.abs(v), d = Math.floor(a + 1e-9), m = Math.round((a - d) * 60); return `${d}°${String(m).padStart(2, "0")}′${v >= 0 ? pos : neg}`; }
function niceStep(span) { const c = [1/60, 2/60, 5/60, 10/60, 0.25, 0.5, 1, 2, 5]; for (const s of c) if (span / s <= 8) return s; return 10; }
function resize() { for (const c of [cv, tl]) { const r = c.getBoundingClientRect(); c.width = Math.max(1, r.width * devicePixelRatio); c.height = Math.max(1, r.height * devicePixelRatio); } draw(); }
function draw() {
  const W = cv.width, H = cv.height, px = devicePixelRatio, ext = ext0 / zoom, s = Math.min(W, H) / (2 * ext);
  const P = (x, y) => [W / 2 + x * s, H / 2 - y * s], PL = (lat, lon) => P(...xy(lat, lon));
  ctx.fillStyle = "#15202b"; ctx.fillRect(0, 0, W, H);
  // graticule in degrees and minutes
  const latSpan = 2 * ext / 60 * Math.max(1, H / W), lonSpan = 2 * ext / kx * Math.max(1, W / H);
  const gs = niceStep(Math.max(latSpan, lonSpan));
  ctx.strokeStyle = "#223140"; ctx.lineWidth = px; ctx.fillStyle = "#7d8c9b"; ctx.font = `${11 * px}px system-ui`;
  for (let g = Math.floor((lat0 - latSpan) / gs) * gs; g <= lat0 + latSpan; g += gs) { const [, y] = PL(g, lon0); if (y < 0 || y > H) continue;
    ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(W, y); ctx.stroke(); ctx.fillText(dm(g, "N", "S"), 4 * px, y - 3 * px); }
  for (let g = Math.floor((lon0 - lonSpan) / gs) * gs; g <= lon0 + lonSpan; g += gs) { const [x] = PL(lat0, g); if (x < 0 || x > W) continue;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H); ctx.stroke(); ctx.fillText(dm(g, "E", "W"), x + 3 * px, H - 6 * px); }
  // basemap
  for (const [key, style, dash] of [["border", "#5b6b7c", [6, 4]], ["coast", "#7fa3c0", []]]) {
    ctx.strokeStyle = style; ctx.lineWidth = 1.3 * px; ctx.setLineDash(dash.map(v => v * px));
    for (const line of (D.map && D.map[key]) || []) { ctx.beginPath(); line.forEach(([lo, la], k) => { const [x, y] = PL(la, lo); k ? ctx.lineTo(x, y) : ctx.moveTo(x, y); }); ctx.stroke(); }
  }
  ctx.setLineDash([]);
  const fr = frameAt(t), dec = fr.dec;
  // trails: the agents' flown tracks, everyone's last positions as history dots
  for (let i = 0; i < N; i++) {
    if (i < NA) { ctx.strokeStyle = col(i); ctx.globalAlpha = 0.55; ctx.lineWidth = 2 * px; ctx.beginPath();
      for (let k = 0; k <= fr.k; k++) { const [x, y] = PL(F[k].lat[i], F[k].lon[i]); k ? ctx.lineTo(x, y) : ctx.moveTo(x, y); }
      const [x, y] = PL(fr.lat[i], fr.lon[i]); ctx.lineTo(x, y); ctx.stroke(); ctx.globalAlpha = 1; }
    else { ctx.fillStyle = "#6c7884"; for (let k = Math.max(0, fr.k - 4); k <= fr.k; k++) { const [x, y] = PL(F[k].lat[i], F[k].lon[i]); ctx.fillRect(x - px, y - px, 2 * px, 2 * px); } }
  }
  const inLos = new Set(); for (const c of dec.conflicts) if (c.los) { inLos.add(c.i); inLos.add(c.j); }
  // protected zones: radius R/2 around each aircraft -- two circles touch at the minimum R
  for (let i = 0; i < N; i++) {
    const [x, y] = PL(fr.lat[i], fr.lon[i]); if (x < -50 || y < -50 || x > W + 50 || y > H + 50) continue;
    ctx.beginPath(); ctx.arc(x, y, D.rpz_nm / 2 * s, 0, 2 * Math.PI);
    if (inLos.has(i)) { ctx.fillStyle = "rgba(231,76,60,0.28)"; ctx.fill(); ctx.strokeStyle = "#ff5b4a"; ctx.lineWidth = 2 * px; }
    else { ctx.strokeStyle = i < NA ? col(i) : "#56626e"; ctx.globalAlpha = 0.7; ctx.lineWidth = px; ctx.setLineDash([3 * px, 3 * px]); }
    ctx.stroke(); ctx.setLineDash([]); ctx.globalAlpha = 1;
  }
  // attention between agents (DGN policies only)
  const att = fr.next.attention;
  if (att) for (let i = 0; i < NA; i++) for (let j = 0; j < NA; j++) if (i !== j && att[i][j] > 0.02) {
    const [a, b] = PL(fr.lat[i], fr.lon[i]), [c, d] = PL(fr.lat[j], fr.lon[j]);
    ctx.strokeStyle = "rgba(79,163,255,0.5)"; ctx.lineWidth = (1 + 8 * att[i][j]) * px; ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
  }
  // conflicts at the decision shown: predicted (amber, dashed), LoS (red)
  for (const c of dec.conflicts) {
    const [a, b] = PL(fr.lat[c.i], fr.lon[c.i]), [x, y] = PL(fr.lat[c.j], fr.lon[c.j]);
    ctx.strokeStyle = c.los ? "#ff5b4a" : "#f5a623"; ctx.lineWidth = (c.los ? 2.5 : 1.5) * px; ctx.setLineDash(c.los ? [] : [6 * px, 5 * px]);
    ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(x, y); ctx.stroke();
  }
  ctx.setLineDash([]);
  // symbols, speed vectors and data blocks
  let inView = 0;
  for (let i = N - 1; i >= 0; i--) {
    const [x, y] = PL(fr.lat[i], fr.lon[i]); const seen = x >= 0 && y >= 0 && x <= W && y <= H; if (i >= NA && seen) inView++;
    if (!seen) continue;
    const h = fr.trk[i] * Math.PI / 180, v = dec.gs_kt[i] / 3600 * D.decision_s * s;  // NM flown in one decision
    ctx.strokeStyle = col(i); ctx.lineWidth = 1.5 * px; ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + v * Math.sin(h), y - v * Math.cos(h)); ctx.stroke();
    const r = (i < NA ? 6 : 4.5) * px;
    ctx.fillStyle = inLos.has(i) ? "#ff5b4a" : col(i);
    if (i < NA) { ctx.beginPath(); ctx.moveTo(x, y - r); ctx.lineTo(x + r, y); ctx.lineTo(x, y + r); ctx.lineTo(x - r, y); ctx.closePath(); ctx.fill(); }
    else ctx.fillRect(x - r / 2, y - r / 2, r, r);
    const bx = x + 14 * px, by = y - 16 * px, lh = 12.5 * px;
    ctx.strokeStyle = i < NA ? "#aab6c2" : "#5c6873"; ctx.lineWidth = px; ctx.beginPath(); ctx.moveTo(x + 3 * px, y - 3 * px); ctx.lineTo(bx - 2 * px, by + 2 * px); ctx.stroke();
    ctx.font = `${(i < NA ? 600 : 400)} ${11.5 * px}px ui-monospace,monospace`; ctx.fillStyle = i < NA ? "#f2f5f8" : "#a3adb7";
    ctx.fillText(D.ids[i], bx, by - lh);
    ctx.font = `${11 * px}px ui-monospace,monospace`;
    ctx.fillText(level(dec, i) + trend(dec, i), bx, by);
    ctx.fillText(`${Math.round(dec.gs_kt[i])} kt`, bx, by + lh);
  }
  // scale bar and north arrow
  const steps = UAV ? [25, 50, 100, 200, 500, 1000, 2000].map(m => m / 1852) : [0.5, 1, 2, 5, 10, 20, 50, 100];
  const bar = steps.find(v => v * s > W / 8) || steps[steps.length - 1], [bx, by] = [18 * px, H - 30 * px];
  ctx.strokeStyle = "#dfe6ee"; ctx.lineWidth = 2 * px; ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(bx + bar * s, by); ctx.stroke();
  ctx.fillStyle = "#dfe6ee"; ctx.font = `${12 * px}px system-ui`; ctx.fillText(UAV ? dist(bar) : `${bar} NM`, bx, by - 6 * px);
  ctx.fillText("N ↑", W - 40 * px, 22 * px);
  if (D.map && D.map.source) { ctx.fillStyle = "#66758a"; ctx.font = `${10 * px}px system-ui`; ctx.fillText("map: " + D.map.source, 60 * px, 16 * px); }
  cv.dataset.t = t.toFixed(2); const [x0, y0] = PL(fr.lat[0], fr.lon[0]); cv.dataset.x0 = x0.toFixed(1); cv.dataset.y0 = y0.toFixed(1);
  cv.dataset.inView = inView; cv.dataset.zone = (D.rpz_nm / 2 * s).toFixed(2); cv.dataset.scale = s.toFixed(4);
  timeline(); panel(fr, inView);
}
function timeline() {
  const W = tl.width, H = tl.height, px = devicePixelRatio, l = 54 * px, r = 12 * px, top = 14 * px, bot = 24 * px;
  tctx.fillStyle = "#101922"; tctx.fillRect(0, 0, W, H);
  let ymax = 2 * D.rpz_nm; for (const f of F) for (let i = 0; i < NA; i++) if (f.closest && f.closest[i]) ymax = Math.max(ymax, Math.min(f.closest[i][1], 4 * D.rpz_nm));
  const X = v => l + (W - l - r) * v / Math.max(T, 1e-9), Y = v => H - bot - (H - top - bot) * Math.min(v, ymax) / ymax;
  tctx.fillStyle = "rgba(231,76,60,0.13)"; tctx.fillRect(l, Y(D.rpz_nm), W - l - r, Y(0) - Y(D.rpz_nm));
  tctx.strokeStyle = "#ff5b4a"; tctx.setLineDash([5 * px, 4 * px]); tctx.lineWidth = px; tctx.beginPath(); tctx.moveTo(l, Y(D.rpz_nm)); tctx.lineTo(W - r, Y(D.rpz_nm)); tctx.stroke(); tctx.setLineDash([]);
  tctx.font = `${10.5 * px}px system-ui`; tctx.fillStyle = "#ff8a7d"; tctx.fillText(`R = ${dist(D.rpz_nm)}`, l + 4 * px, Y(D.rpz_nm) - 3 * px);
  tctx.fillStyle = "#8d9aa7"; tctx.fillText(dist(0), 6 * px, Y(0)); tctx.fillText(dist(ymax), 6 * px, Y(ymax) + 8 * px);
  tctx.fillText("nearest aircraft within H", l + 4 * px, top - 2 * px);
  for (let k = 0; k <= 4; k++) { const v = T * k / 4; tctx.fillText(mmss(v), X(v) - 10 * px, H - 6 * px); }
  if (F[0].closest) for (let i = 0; i < NA; i++) {
    tctx.strokeStyle = col(i); tctx.lineWidth = 1.8 * px; tctx.beginPath(); let pen = false;
    for (const f of F) { const c = f.closest[i]; if (!c) { pen = false; continue; } const [x, y] = [X(f.t), Y(c[1])]; pen ? tctx.lineTo(x, y) : tctx.moveTo(x, y); pen = true; }
    tctx.stroke();
  }
  tctx.strokeStyle = "#f2f5f8"; tctx.lineWidth = 1.5 * px; tctx.beginPath(); tctx.moveTo(X(t), top); tctx.lineTo(X(t), H - bot); tctx.stroke();
  tl.dataset.cursor = X(t).toFixed(1);
}
function panel(fr, inView) {
  const d = fr.next, dec = fr.dec, k = fr.k + (fr.u > 0.999 ? 1 : 0);
  document.getElementById("clock").textContent = `t = ${t.toFixed(1)} s (${mmss(t)}) — decision ${k} of ${F.length - 1}`;
  let rows = "<tr><th>callsign</th><th>action</th><th>reward</th><th>level</th><th>speed</th><th>nearest</th></tr>";
  for (let i = 0; i < NA; i++) { const c = dec.closest ? dec.closest[i] : null;
    rows += `<tr><td><span class="sw" style="background:${col(i)}"></span>${D.ids[i]}</td><td>${d.actions ? d.actions[i] : "–"}</td>` +
      `<td>${d.rewards ? d.rewards[i].toFixed(2) : "–"}</td><td>${level(dec, i)}</td><td>${Math.round(dec.gs_kt[i])} kt</td><td>${c ? dist(c[1]) : "–"}</td></tr>`; }
  document.getElementById("agents").innerHTML = rows;
  const c = dec.conflicts;
  document.getElementById("conf").innerHTML = c.length ? c.map(x => `${D.ids[x.i]} – ${D.ids[x.j]}: closest ${dist(x.dcpa_nm)} in ${x.tcpa_s} s${x.los ? ' <span class="bad">loss of separation</span>' : ""}`).join("<br>") : '<span class="ok">none</span>';
  document.getElementById("meta").innerHTML = meta(inView);
  slider.value = t;
}
function meta(inView) {
  const outcome = D.solved ? '<span class="ok">solved</span> (clear, and stayed clear once flown on)' : (D.terminated ? '<span class="bad">cleared only after a loss of separation</span>' : '<span class="bad">not solved in time</span>');
  return `scenario <b>${D.scenario}</b> · policy <b>${D.policy}</b><br>${NA} agents (in colour) and ${N - NA} other aircraft (grey; ${inView} in view)<br>` +
    `minima: R = ${dist(D.rpz_nm)} horizontally, H = ${Math.round(D.hpz_ft)} ft vertically · a decision every ${D.decision_s} s<br>outcome: ${outcome} · ${D.los_pairs} LoS pair event${D.los_pairs === 1 ? "" : "s"}`;
}
document.getElementById("legend").innerHTML = [
  ["◆ colour / ■ grey", "agents (the policy steers them) / other traffic; the line ahead is the track flown in one decision"],
  ["data block", `callsign, level (${UAV ? "feet" : "flight level"}, ↑ climbing, ↓ descending), ground speed`],
  ["dashed circles", `radius R/2 = ${dist(D.rpz_nm / 2)}: two circles touch when a pair is exactly at the minimum R, and overlap only inside it`],
  ["red", "loss of separation: closer than R and H at the same time"],
  ["amber dashed line", "a predicted conflict within the look-ahead"],
].concat(F.some(f => f.attention) ? [["blue lines", "the DGN policy's attention between agents, width ∝ weight"]] : [])
  .concat([["timeline", "each agent's distance to its nearest aircraft within H; below the red line is a loss of separation"]])
  .map(([a, b]) => `<dt>${a}</dt><dd>${b}</dd>`).join("");
const sp = document.getElementById("speed"); sp.value = String([1, 5, 10, 30, 60].find(v => T / v <= 20) || 60);
function tick(now) { if (!playing) return; if (last !== null) t += (now - last) / 1000 * +sp.value;
  last = now; if (t >= T) { t = T; playing = false; document.getElementById("play").textContent = "▶ play"; } draw(); if (playing) requestAnimationFrame(tick); }
document.getElementById("play").onclick = () => { playing = !playing; last = null; document.getElementById("play").textContent = playing ? "❚❚ pause" : "▶ play"; if (playing) { if (t >= T) t = 0; requestAnimationFrame(tick); } };
const stepTo = dk => { const f = frameAt(t), k = f.k + (dk > 0 ? 1 : (f.u > 0.001 ? 0 : -1)); t = F[Math.max(0, Math.min(F.length - 1, k))].t; draw(); };
document.getElementById("fwd").onclick = () => stepTo(1); document.getElementById("back").onclick = () => stepTo(-1);
slider.oninput = () => { t = +slider.value; draw(); };
tl.onclick = e => { const r = tl.getBoundingClientRect(), l = 54, rr = 12; t = Math.max(0, Math.min(T, (e.clientX - r.left - l) / (r.width - l - rr) * T)); draw(); };
cv.onwheel = e => { e.preventDefault(); zoom = Math.max(0.25, Math.min(20, zoom * (e.deltaY < 0 ? 1.2 : 1 / 1.2))); draw(); };
document.getElementById("png").onclick = () => { const a = document.createElement("a"); a.download = `replay-${D.policy}-${D.scenario}-t${Math.round(t)}s.png`.replace(/[^A-Za-z0-9._+-]/g, "_"); a.href = cv.toDataURL("image/png"); a.click(); };
document.addEventListener("keydown", e => { if (e.key === " ") { e.preventDefault(); document.getElementById("play").click(); } if (e.key === "ArrowRight") stepTo(1); if (e.key === "ArrowLeft") stepTo(-1); });
window.addEventListener("resize", resize); resize();
</script></body></html>
"""


def map_box(episode: dict, margin_nm: float = 0.0) -> tuple[float, float, float, float]:
    """(lat_min, lat_max, lon_min, lon_max) of every aircraft over the episode, grown by a margin."""
    lats = [v for f in episode["frames"] for v in f["lat"]]
    lons = [v for f in episode["frames"] for v in f["lon"]]
    dlat = margin_nm / 60.0
    return min(lats) - dlat, max(lats) + dlat, min(lons) - 3 * dlat, max(lons) + 3 * dlat


def with_map(episode: dict) -> dict:
    """The episode with the basemap lines of its area (``"map"``; kept when it has them): the
    aircraft's box grown by 10 R, at least 5 NM."""
    if "map" in episode:
        return episode
    from skysep.report.basemap import lines

    return {**episode, "map": lines(*map_box(episode, margin_nm=max(5.0, 10 * episode["rpz_nm"])))}


def write_replay(episode: dict, path: str | Path, title: str | None = None, basemap: bool = True) -> Path:
    """Write the replay page of a recorded episode (:func:`skysep.evaluation.replay.record_episode`),
    with the basemap lines of the area (``basemap=False``: none)."""
    title = title or f"skysep replay — {episode['policy']} on {episode['scenario']}"
    if basemap:
        episode = with_map(episode)
    data = json.dumps(episode, separators=(",", ":")).replace("</", "<\\/")  # no </script> inside the JSON
    page = _TEMPLATE.replace("__TITLE__", html.escape(title)).replace("__DATA__", data)
    return write_text(page, path)


def write_replay_gif(episode: dict, path: str | Path, steps_per_decision: int = 4, fps: int = 8) -> Path:
    """An animated GIF of the episode for slides and papers: the same view as the page (basemap,
    tracks, R/2 circles, red in LoS, callsign and level beside each aircraft, the clock), drawn
    with matplotlib at ``steps_per_decision`` frames between decisions (positions interpolated
    linearly, as the page does), ``fps`` frames per second."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from skysep.files import atomic_path

    episode = with_map(episode)
    frames, na, r = episode["frames"], episode["n_agents"], episode["rpz_nm"]
    uav = episode.get("env") == "uav_compound"
    lat = np.array([f["lat"] for f in frames])
    lon = np.array([f["lon"] for f in frames])
    lat0, lon0 = (lat[:, :na].min() + lat[:, :na].max()) / 2, (lon[:, :na].min() + lon[:, :na].max()) / 2
    kx = 60.0 * np.cos(np.radians(lat0))
    x, y = (lon - lon0) * kx, (lat - lat0) * 60.0
    ext = max(1.25 * max(np.ptp(x[:, :na]), np.ptp(y[:, :na])) / 2, 3 * r)
    colors = ["#4fa3ff", "#ff6b6b", "#6ee07a", "#c792ea", "#ffb347", "#4dd0e1", "#f48fb1", "#d4e157"]
    col = [colors[i % len(colors)] if i < na else "#9aa5b1" for i in range(x.shape[1])]
    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=100)
    fig.patch.set_facecolor("#15202b")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.94)
    ts = np.array([f["t"] for f in frames])
    times = np.linspace(0.0, ts[-1], (len(frames) - 1) * steps_per_decision + 1)

    ax.set_facecolor("#15202b")
    ax.set_xlim(-ext, ext)
    ax.set_ylim(-ext, ext)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for key, style, ls in (("border", "#5b6b7c", "--"), ("coast", "#7fa3c0", "-")):
        for line in episode["map"][key]:
            p = np.asarray(line)
            ax.plot((p[:, 0] - lon0) * kx, (p[:, 1] - lat0) * 60.0, color=style, lw=1, ls=ls)
    static = set(ax.get_children())

    def draw(tq: float) -> None:
        for a in list(ax.get_children()):  # the frame's own artists; the basemap stays
            if a not in static:
                a.remove()
        k = min(int(np.searchsorted(ts, tq, side="right")) - 1, len(frames) - 2)
        u = 0.0 if ts[k + 1] == ts[k] else float(np.clip((tq - ts[k]) / (ts[k + 1] - ts[k]), 0, 1))
        px, py = x[k] + u * (x[k + 1] - x[k]), y[k] + u * (y[k + 1] - y[k])
        dec = frames[k + 1] if u > 0.999 else frames[k]
        los = {a for c in dec["conflicts"] if c["los"] for a in (c["i"], c["j"])}
        for i in range(x.shape[1]):
            if i < na:
                ax.plot(
                    np.append(x[: k + 1, i], px[i]), np.append(y[: k + 1, i], py[i]), color=col[i], lw=1.6, alpha=0.6
                )
            red = i in los
            ax.add_patch(
                plt.Circle(
                    (px[i], py[i]),
                    r / 2,
                    fill=red,
                    facecolor="#e74c3c55",
                    edgecolor="#ff5b4a" if red else col[i],
                    ls="-" if red else ":",
                    lw=1.5 if red else 1,
                )
            )
            ax.plot(
                px[i], py[i], marker="D" if i < na else "s", ms=5 if i < na else 3.5, color="#ff5b4a" if red else col[i]
            )
            lvl = f"{dec['alt_ft'][i]:.0f} ft" if uav else f"FL{dec['alt_ft'][i] / 100:03.0f}"
            if abs(px[i]) < ext and abs(py[i]) < ext:
                ax.annotate(
                    f"{episode['ids'][i]}\n{lvl}",
                    (px[i], py[i]),
                    xytext=(8, 6),
                    textcoords="offset points",
                    color="#f2f5f8" if i < na else "#a3adb7",
                    fontsize=7,
                    family="monospace",
                )
        state = "LoS" if los else ("conflict predicted" if dec["conflicts"] else "clear")
        ax.set_title(
            f"{episode['policy']} on {episode['scenario']}   t = {tq:5.1f} s   {state}",
            color="#dfe6ee",
            fontsize=9,
            loc="left",
        )

    from PIL import Image

    images = []
    for tq in times:
        draw(tq)
        fig.canvas.draw()
        rgb = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
        # one palette, from the last frame (every track drawn), for every frame: quantising each
        # frame on its own costs 4x the drawing and makes colours flicker between frames
        images.append(rgb)
    palette = images[-1].quantize(96, dither=Image.Dither.NONE)
    images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    plt.close(fig)
    return Path(path)
