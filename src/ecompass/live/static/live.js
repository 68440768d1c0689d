// ecompass live: the page follows server-sent events; nothing is fetched from anywhere else.
"use strict";
const token = new URLSearchParams(location.search).get("token");
const q = token ? "?token=" + encodeURIComponent(token) : "";
const $ = (id) => document.getElementById(id);
const fmt = (v, d = 1) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));
let plotted = false;
window.ecompassLive = { status: null, health: null, refits: 0 };

function showStatus(s) {
  window.ecompassLive.status = s;
  window.ecompassLive.refits += 1;
  $("heading-error").textContent = fmt(s.heading_error_deg, 2);
  $("heading-error-level").textContent = fmt(s.heading_error_level_deg, 2);
  $("level").textContent = s.level || "not yet";
  $("levels").textContent = `(good <= ${s.levels.good} deg, excellent <= ${s.levels.excellent} deg)`;
  $("target").textContent = s.target;
  $("progress").style.width = (100 * s.progress).toFixed(0) + "%";
  $("progress-pct").textContent = (100 * s.progress).toFixed(0);
  $("points").textContent = s.kept;
  for (const [k, id] of [["gaps", "gaps"], ["variance", "variance"], ["wobble", "wobble"], ["fit_error", "fit-error"]]) {
    const v = s.motioncal[k];
    const el = $(id);
    el.textContent = fmt(v) + " %";
    el.className = v !== null && v < s.limits[k] ? "ok" : "warn";
    $("lim-" + k).textContent = `MotionCal < ${s.limits[k]}`;
  }
  $("model").textContent = s.model || "-";
  $("refit").textContent = s.refit;
  $("fit-ms").textContent = s.fit_ms === null ? "" : `${s.fit_ms.toFixed(0)} ms`;
  const g = $("guidance");
  g.replaceChildren();
  const items = s.model ? s.motions : s.refused.slice(0, 3).concat(s.motions);
  for (const t of items) { const li = document.createElement("li"); li.textContent = t; g.appendChild(li); }
  if (!items.length) { const li = document.createElement("li"); li.textContent = "every region has samples"; g.appendChild(li); }
  $("save").disabled = !s.can_save;
  $("send").disabled = !s.can_save;
  if (s.figure) {
    const layout = Object.assign({}, s.figure.layout, { uirevision: "keep" });   // keep the user's rotation
    (plotted ? Plotly.react : Plotly.newPlot)($("sphere"), s.figure.data, layout, { displaylogo: false });
    plotted = true;
  }
  document.body.dataset.refit = s.refit;
}

function showHealth(h) {
  window.ecompassLive.health = h;
  $("source").textContent = `${h.source} [${h.state}]`;
  const sk = h.skipped;
  const skipped = Object.values(sk).reduce((a, b) => a + b, 0);
  $("health").textContent = `${h.format} | ${h.rate_hz.toFixed(0)} samples/s | ${h.samples} received` +
    (h.recorded === null ? "" : `, ${h.recorded} recorded`) +
    ` | skipped ${skipped} lines (${sk.garbage || 0} garbage, ${sk.partial || 0} cut, ${sk.echo || 0} echo)` +
    ` | reconnects ${h.reconnects}`;
}

async function post(path) {
  const r = await fetch(path + q, { method: "POST" });
  const out = await r.json();
  $("result").textContent = out.message;
  return out;
}
$("save").addEventListener("click", () => post("save"));
$("send").addEventListener("click", () => post("send"));

const es = new EventSource("events" + q);
es.addEventListener("status", (e) => showStatus(JSON.parse(e.data)));
es.addEventListener("health", (e) => showHealth(JSON.parse(e.data)));
