"""The replay page: one self-contained HTML file that animates a recorded episode.

A map-like view (local flat earth around the agents, north up, a scale bar in NM): tracks as
trails, aircraft as arrows (agents coloured, surrounding traffic grey), each agent's protected
zone (radius R), conflict edges (dashed; red while in LoS), DGN's attention as edge weights, and a
side panel with each agent's action and reward at the decision. Controls: play / pause, step
back / forward, a time slider and a speed selector. No network access: the data and the script
are inside the page. Draws from the recorded dict only (:mod:`skysep.evaluation.replay`).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from skysep.files import write_text

_TEMPLATE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
body{font-family:system-ui,sans-serif;margin:0;display:flex;height:100vh;background:#f4f5f7;color:#222}
#map{flex:1;position:relative}
canvas{width:100%;height:100%;display:block;background:#fbfbf8}
#side{width:330px;padding:12px 16px;overflow:auto;background:#fff;border-left:1px solid #ddd;font-size:14px}
h1{font-size:17px;margin:4px 0 8px} .muted{color:#666} .bad{color:#c0392b;font-weight:600} .ok{color:#1e8449;font-weight:600}
#controls{display:flex;gap:6px;align-items:center;margin:10px 0} button{padding:4px 10px}
input[type=range]{width:100%} table{border-collapse:collapse;width:100%} td,th{padding:2px 4px;border-bottom:1px solid #eee;text-align:left}
.sw{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:4px;vertical-align:middle}
</style></head><body>
<div id="map"><canvas id="cv"></canvas></div>
<div id="side">
<h1>__TITLE__</h1>
<div class="muted" id="meta"></div>
<div id="controls">
<button id="play" title="play / pause (space)">▶ play</button>
<button id="back" title="previous decision (←)">◀</button>
<button id="fwd" title="next decision (→)">▶</button>
<select id="speed"><option value="1">1×</option><option value="4" selected>4×</option><option value="16">16×</option></select>
</div>
<input type="range" id="slider" min="0" value="0" step="any">
<div id="clock"></div>
<h2 style="font-size:15px">Agents at this decision</h2>
<table id="agents"></table>
<h2 style="font-size:15px">Conflicts</h2>
<div id="conf"></div>
<p class="muted">Dashed lines: predicted conflicts (red: loss of separation now). Circles: protected zones
(radius R). Blue lines between agents: attention of the policy (DGN), width ∝ weight.</p>
</div>
<script id="data" type="application/json">__DATA__</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const F = D.frames, NA = D.n_agents, COLORS = ["#1f77b4","#d62728","#2ca02c","#9467bd","#ff7f0e","#17becf","#8c564b","#e377c2","#bcbd22","#7f7f7f"];
const cv = document.getElementById("cv"), ctx = cv.getContext("2d");
const slider = document.getElementById("slider");
slider.max = F[F.length - 1].t;
let t = 0, playing = false, last = null;
// local flat earth around the agents' start: x east, y north [NM]
const lat0 = F[0].lat.slice(0, NA).reduce((a, b) => a + b, 0) / NA, lon0 = F[0].lon.slice(0, NA).reduce((a, b) => a + b, 0) / NA;
const kx = 60 * Math.cos(lat0 * Math.PI / 180);
const xy = (lat, lon) => [(lon - lon0) * kx, (lat - lat0) * 60];
let ext = 0;
for (const f of F) for (let k = 0; k < NA; k++) { const p = xy(f.lat[k], f.lon[k]); ext = Math.max(ext, Math.abs(p[0]), Math.abs(p[1])); }
ext = Math.max(ext * 1.15, 3 * D.rpz_nm);
function frameAt(time) {
  let k = 0; while (k < F.length - 2 && F[k + 1].t <= time) k++;
  const a = F[k], b = F[Math.min(k + 1, F.length - 1)];
  const u = b.t > a.t ? Math.min(1, Math.max(0, (time - a.t) / (b.t - a.t))) : 0;
  const n = a.lat.length, lat = [], lon = [], trk = [];
  for (let i = 0; i < n; i++) {
    lat.push(a.lat[i] + u * (b.lat[i] - a.lat[i])); lon.push(a.lon[i] + u * (b.lon[i] - a.lon[i]));
    let d = ((b.trk[i] - a.trk[i] + 540) % 360) - 180; trk.push(a.trk[i] + u * d);
  }
  return {k, u, lat, lon, trk, dec: u > 0.999 ? b : a, next: b};
}
function resize() { const r = cv.getBoundingClientRect(); cv.width = r.width * devicePixelRatio; cv.height = r.height * devicePixelRatio; draw(); }
function draw() {
  const W = cv.width, H = cv.height, s = Math.min(W, H) / (2 * ext);
  const P = (x, y) => [W / 2 + x * s, H / 2 - y * s];
  ctx.clearRect(0, 0, W, H);
  // grid every 10 NM (UAV: every 0.1 NM)
  const step = ext > 20 ? 10 : (ext > 2 ? 1 : 0.1);
  ctx.strokeStyle = "#e6e6e0"; ctx.lineWidth = 1;
  for (let g = -Math.ceil(ext / step) * step; g <= ext; g += step) {
    let [a, b] = P(g, -ext), [c, d] = P(g, ext); ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
    [a, b] = P(-ext, g); [c, d] = P(ext, g); ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
  }
  const fr = frameAt(t), n = fr.lat.length;
  // trails of the agents
  for (let i = 0; i < NA; i++) {
    ctx.strokeStyle = COLORS[i % COLORS.length]; ctx.globalAlpha = 0.5; ctx.lineWidth = 2 * devicePixelRatio; ctx.beginPath();
    for (let k = 0; k <= fr.k; k++) { const [x, y] = P(...xy(F[k].lat[i], F[k].lon[i])); k ? ctx.lineTo(x, y) : ctx.moveTo(x, y); }
    const [x, y] = P(...xy(fr.lat[i], fr.lon[i])); ctx.lineTo(x, y); ctx.stroke(); ctx.globalAlpha = 1;
  }
  // attention between agents
  const att = fr.next.attention;
  if (att) for (let i = 0; i < NA; i++) for (let j = 0; j < NA; j++) if (i !== j && att[i][j] > 0.02) {
    const [a, b] = P(...xy(fr.lat[i], fr.lon[i])), [c, d] = P(...xy(fr.lat[j], fr.lon[j]));
    ctx.strokeStyle = "rgba(31,119,180,0.55)"; ctx.lineWidth = 1 + 8 * att[i][j] * devicePixelRatio;
    ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
  }
  // conflicts at the decision shown
  ctx.setLineDash([6 * devicePixelRatio, 5 * devicePixelRatio]);
  for (const c of fr.dec.conflicts) {
    const [a, b] = P(...xy(fr.lat[c.i], fr.lon[c.i])), [x, y] = P(...xy(fr.lat[c.j], fr.lon[c.j]));
    ctx.strokeStyle = c.los ? "#c0392b" : "#e67e22"; ctx.lineWidth = (c.los ? 3 : 1.5) * devicePixelRatio;
    ctx.beginPath(); ctx.moveTo(a, b); ctx.lineTo(x, y); ctx.stroke();
  }
  ctx.setLineDash([]);
  // aircraft
  const inLos = new Set(); for (const c of fr.dec.conflicts) if (c.los) { inLos.add(c.i); inLos.add(c.j); }
  for (let i = n - 1; i >= 0; i--) {
    const [x, y] = P(...xy(fr.lat[i], fr.lon[i])), agent = i < NA, col = agent ? COLORS[i % COLORS.length] : "#8a8a8a";
    if (agent) { ctx.beginPath(); ctx.arc(x, y, D.rpz_nm * s, 0, 2 * Math.PI); ctx.fillStyle = inLos.has(i) ? "rgba(192,57,43,0.12)" : "rgba(31,119,180,0.06)";
      ctx.fill(); ctx.strokeStyle = inLos.has(i) ? "#c0392b" : col; ctx.lineWidth = devicePixelRatio; ctx.stroke(); }
    const r = (agent ? 9 : 6) * devicePixelRatio, h = fr.trk[i] * Math.PI / 180;
    ctx.save(); ctx.translate(x, y); ctx.rotate(h); ctx.beginPath(); ctx.moveTo(0, -r); ctx.lineTo(0.6 * r, 0.8 * r); ctx.lineTo(0, 0.4 * r); ctx.lineTo(-0.6 * r, 0.8 * r); ctx.closePath();
    ctx.fillStyle = col; ctx.fill(); ctx.restore();
    if (agent) { ctx.fillStyle = "#222"; ctx.font = `${12 * devicePixelRatio}px system-ui`; ctx.fillText(D.ids[i], x + r, y - r); }
  }
  // scale bar
  const bar = step * s, [bx, by] = [20 * devicePixelRatio, H - 20 * devicePixelRatio];
  ctx.strokeStyle = "#222"; ctx.lineWidth = 2 * devicePixelRatio; ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(bx + bar, by); ctx.stroke();
  ctx.fillStyle = "#222"; ctx.font = `${12 * devicePixelRatio}px system-ui`; ctx.fillText(`${step} NM`, bx, by - 6 * devicePixelRatio);
  ctx.fillText("N ↑", W - 40 * devicePixelRatio, 24 * devicePixelRatio);
  panel(fr);
  cv.dataset.t = t.toFixed(2); cv.dataset.x0 = P(...xy(fr.lat[0], fr.lon[0]))[0].toFixed(1); cv.dataset.y0 = P(...xy(fr.lat[0], fr.lon[0]))[1].toFixed(1);
}
function panel(fr) {
  const d = fr.next;
  document.getElementById("clock").textContent = `t = ${t.toFixed(1)} s — decision ${fr.k + (fr.u > 0.999 ? 1 : 0)} of ${F.length - 1}`;
  let rows = "<tr><th></th><th>action</th><th>reward</th><th>FL</th><th>kt</th></tr>";
  for (let i = 0; i < NA; i++) rows += `<tr><td><span class="sw" style="background:${COLORS[i % COLORS.length]}"></span>${D.ids[i]}</td><td>${d.actions ? d.actions[i] : "–"}</td><td>${d.rewards ? d.rewards[i].toFixed(2) : "–"}</td><td>${d.fl[i]}</td><td>${d.gs_kt[i].toFixed(0)}</td></tr>`;
  document.getElementById("agents").innerHTML = rows;
  const c = fr.dec.conflicts;
  document.getElementById("conf").innerHTML = c.length ? c.map(x => `${D.ids[x.i]} – ${D.ids[x.j]}: t<sub>cpa</sub> ${x.tcpa_s} s, d<sub>cpa</sub> ${x.dcpa_nm} NM${x.los ? ' <span class="bad">LoS</span>' : ""}`).join("<br>") : '<span class="ok">none</span>';
  slider.value = t;
}
function tick(now) { if (!playing) return; if (last !== null) { t += (now - last) / 1000 * D.decision_s * +document.getElementById("speed").value / 3; }
  last = now; if (t >= +slider.max) { t = +slider.max; playing = false; document.getElementById("play").textContent = "▶ play"; } draw(); if (playing) requestAnimationFrame(tick); }
document.getElementById("play").onclick = () => { playing = !playing; last = null; document.getElementById("play").textContent = playing ? "❚❚ pause" : "▶ play"; if (playing) { if (t >= +slider.max) t = 0; requestAnimationFrame(tick); } };
const stepTo = dk => { const k = frameAt(t).k + (dk > 0 ? 1 : (frameAt(t).u > 0.001 ? 0 : -1)); t = F[Math.max(0, Math.min(F.length - 1, k))].t; draw(); };
document.getElementById("fwd").onclick = () => stepTo(1); document.getElementById("back").onclick = () => stepTo(-1);
slider.oninput = () => { t = +slider.value; draw(); };
document.addEventListener("keydown", e => { if (e.key === " ") document.getElementById("play").click(); if (e.key === "ArrowRight") stepTo(1); if (e.key === "ArrowLeft") stepTo(-1); });
document.getElementById("meta").innerHTML = `scenario ${D.scenario} · policy <b>${D.policy}</b> · ${D.ids.length} aircraft, ${NA} agents · R = ${D.rpz_nm.toFixed(2)} NM · decisions every ${D.decision_s} s · ` +
  (D.solved ? '<span class="ok">solved</span>' : (D.terminated ? '<span class="bad">cleared after a loss of separation</span>' : '<span class="bad">not solved in time</span>')) + ` · ${D.los_pairs} LoS`;
window.addEventListener("resize", resize); resize();
</script></body></html>
"""


def write_replay(episode: dict, path: str | Path, title: str | None = None) -> Path:
    """Write the replay page of a recorded episode (:func:`skysep.evaluation.replay.record_episode`)."""
    title = title or f"skysep replay — {episode['policy']} on {episode['scenario']}"
    data = json.dumps(episode, separators=(",", ":")).replace("</", "<\\/")  # no </script> inside the JSON
    page = _TEMPLATE.replace("__TITLE__", html.escape(title)).replace("__DATA__", data)
    return write_text(page, path)
