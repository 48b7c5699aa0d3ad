// gpcpid serve: the page. Every change sends the whole form to /api/update; the newest
// request wins (older ones are aborted here and superseded on the server).
"use strict";

const $ = (sel) => document.querySelector(sel);
const CLIENT = Math.random().toString(36).slice(2, 12) + Date.now().toString(36);
let seq = 0;              // last request sent
let shown = 0;            // last answer drawn
let inflight = null;      // AbortController of the pending update
let reportCtl = null;
let meta = null;          // /api/defaults
let last = null;          // last good answer
let lastReport = null;
let changedAt = 0;
window.__gpcpid = { latencies: [], client: CLIENT };

const COLORS = { gpc: "#1f77b4", baseline: "#d62728" };

// ------------------------------------------------------------------ form <-> request
function inputs() { return document.querySelectorAll("[data-key]"); }

function setPath(obj, path, value) {
  const parts = path.split(".");
  let o = obj;
  for (let i = 0; i < parts.length - 1; i++) { o = (o[parts[i]] ??= {}); }
  o[parts[parts.length - 1]] = value;
}

function getPath(obj, path) {
  return path.split(".").reduce((o, k) => (o == null ? undefined : o[k]), obj);
}

function readForm() {
  const req = { client: CLIENT };
  for (const el of inputs()) {
    const key = el.dataset.key;
    let v;
    if (el.type === "checkbox") v = el.checked;
    else if (el.tagName === "SELECT") {
      const opt = el.options[el.selectedIndex];
      v = opt && opt.dataset.physical ? el.dataset.preset : (el.value === "" ? null : el.value);
    }
    else v = el.value.trim();
    if (el.disabled && el.type !== "checkbox" && el.tagName !== "SELECT") continue;
    if (el.closest("[hidden]")) continue;
    setPath(req, key, v);
  }
  return req;
}

function writeField(key, value) {
  const el = document.getElementById(key);
  if (!el) return;
  if (el.type === "checkbox") el.checked = !!value;
  else el.value = value == null ? "" : String(value);
  syncSlider(key);
}

function syncSlider(key) {
  const x = Number(document.getElementById(key).value);
  const sl = document.querySelector(`[data-log-for="${key}"]`);
  if (sl && Number.isFinite(x) && x > 0) sl.value = Math.log10(x).toFixed(2);
  const lin = document.querySelector(`[data-lin-for="${key}"]`);
  if (lin && Number.isFinite(x)) lin.value = String(x);
}

function fromSlider(sl) {
  const key = sl.dataset.logFor;
  const v = Math.pow(10, Number(sl.value));
  document.getElementById(key).value = Number(v.toPrecision(3)).toString();
}

function el(id) { return document.getElementById(id); }

// in physical mode the coefficients come from the physical parameters: the preset box says
// so (disabled) instead of keeping a preset's name; the preset chosen before is kept for the
// request (its manual move weights) and comes back when the mode changes back
function presetBox(physical) {
  const sel = el("plant.condition");
  let opt = sel.querySelector("option[data-physical]");
  if (physical) {
    if (!opt) {
      opt = document.createElement("option");
      opt.dataset.physical = "1";
      opt.value = "(physical)";
      opt.textContent = "— (from the physical parameters)";
      sel.appendChild(opt);
    }
    if (!sel.disabled) sel.dataset.preset = sel.value;
    sel.value = opt.value;
    sel.disabled = true;
  } else {
    if (opt) {
      if (sel.disabled) sel.value = sel.dataset.preset || sel.options[0].value;
      opt.remove();
    }
    sel.disabled = false;
  }
}

function applyMode() {
  const mode = el("plant.mode").value;
  presetBox(mode === "physical");
  for (const k of ["A1", "A2", "KA3"]) el("plant." + k).disabled = mode !== "custom";
  el("physical").hidden = mode !== "physical";
  el("coef").hidden = mode === "physical";
  if (mode === "preset") {
    const c = meta.conditions[el("plant.condition").value];
    for (const k of ["A1", "A2", "KA3"]) el("plant." + k).value = c[k];
  }
  const manual = el("design.weights").value === "manual";
  for (const m of document.querySelectorAll(".manual")) m.hidden = !manual;
}

// ------------------------------------------------------------------ errors
function clearErrors() {
  for (const e of document.querySelectorAll("[data-err]")) e.textContent = "";
  for (const e of document.querySelectorAll(".invalid")) e.classList.remove("invalid");
  el("global-error").hidden = true;
}

function showError(field, message) {
  clearErrors();
  let f = field;
  let box = null;
  while (f) {
    box = document.querySelector(`[data-err="${f}"]`);
    if (box) break;
    f = f.includes(".") ? f.slice(0, f.lastIndexOf(".")) : "";
  }
  if (box) {
    box.textContent = message;
    const input = document.getElementById(f);
    if (input) input.classList.add("invalid");
  } else {
    el("global-error").textContent = message;
    el("global-error").hidden = false;
  }
}

// ------------------------------------------------------------------ requests
function status(text, cls) {
  const s = el("status");
  s.textContent = text;
  s.className = "status" + (cls ? " " + cls : "");
}

function schedule() {
  changedAt = performance.now();
  if (schedule.pending) return;
  schedule.pending = true;
  requestAnimationFrame(() => { schedule.pending = false; send(); });
}

async function send() {
  const mySeq = ++seq;
  const body = readForm();
  body.seq = mySeq;
  const t0 = changedAt || performance.now();
  if (inflight) inflight.abort();
  const ctl = new AbortController();
  inflight = ctl;
  document.body.dataset.state = "busy";
  status("computing…", "busy");
  let resp, data;
  try {
    resp = await fetch("/api/update", { method: "POST", signal: ctl.signal,
      headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    data = await resp.json();
  } catch (e) {
    if (e.name === "AbortError") return;
    if (mySeq === seq) { status("no answer from the server: " + e, "bad"); document.body.dataset.state = "error"; }
    return;
  }
  if (mySeq !== seq) return;  // a newer request is on its way
  inflight = null;
  const answered = performance.now() - t0;
  if (resp.status === 409) return;
  if (resp.status !== 200) {
    const err = data.error || { field: "", message: "error " + resp.status };
    showError(err.field, err.message);
    status("not updated: " + err.message, "bad");
    document.body.dataset.state = "invalid";
    document.body.dataset.errorSeq = String(mySeq);
    return;
  }
  clearErrors();
  last = data;
  await draw(data);
  shown = mySeq;
  const ms = performance.now() - t0;
  window.__gpcpid.latencies.push({ seq: mySeq, answer: answered, drawn: ms,
    server: Number(resp.headers.get("X-Compute-Ms")) });
  status(`updated in ${ms.toFixed(0)} ms (server ${resp.headers.get("X-Compute-Ms")} ms)`);
  document.body.dataset.drawn = String(mySeq);
  document.body.dataset.state = "ready";
  // the library's full report is slow (exact margins, fit errors): ask for it once the page
  // has been still for a moment, not on every slider step
  el("report").classList.add("stale");
  clearTimeout(fetchReport.timer);
  fetchReport.timer = setTimeout(() => { if (mySeq === seq) fetchReport(body); }, 350);
}

async function fetchReport(body) {
  if (reportCtl) reportCtl.abort();
  const ctl = new AbortController();
  reportCtl = ctl;
  const mySeq = body.seq;
  try {
    const r = await fetch("/api/report", { method: "POST", signal: ctl.signal,
      headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    if (r.status !== 200 || mySeq !== seq) return;
    lastReport = await r.json();
    if (mySeq !== seq) return;
    drawReport(lastReport);
    el("report").classList.remove("stale");
    document.body.dataset.report = String(mySeq);
  } catch (e) { /* aborted or superseded */ }
}

async function download(url, fallbackName) {
  const body = readForm();
  const r = await fetch(url, { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body) });
  if (r.status !== 200) {
    const data = await r.json();
    const err = data.error || { field: "", message: "error " + r.status };
    showError(err.field, err.message);
    return;
  }
  const cd = r.headers.get("Content-Disposition") || "";
  const m = /filename="([^"]+)"/.exec(cd);
  const blob = await r.blob();
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = m ? m[1] : fallbackName;
  document.body.appendChild(a);
  a.click();
  setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
}

// ------------------------------------------------------------------ numbers
function dec(s) {
  const b = atob(s);
  const u = new Uint8Array(b.length);
  for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
  return new Float32Array(u.buffer);
}

function fmt(x, digits = 4) {
  if (x === null || x === undefined) return "—";
  if (typeof x === "boolean") return x ? "yes" : "no";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

// ------------------------------------------------------------------ plots
const BASE_LAYOUT = {
  margin: { l: 52, r: 12, t: 26, b: 36 }, font: { size: 11 },
  legend: { orientation: "v", x: 1, xanchor: "right", y: 1, yanchor: "top", font: { size: 10 },
    bgcolor: "rgba(255,255,255,0.8)", bordercolor: "#d8dce6", borderwidth: 1 },
  paper_bgcolor: "#fff", plot_bgcolor: "#fff",
  uirevision: "keep",  // a zoom or pan survives the redraws, as in a desktop tuner
};
const CONFIG = { displaylogo: false, responsive: true,
  modeBarButtonsToRemove: ["lasso2d", "select2d", "toImage"] };

function ctlRuns(data) {
  return ["gpc", "baseline"].filter((k) => data.controllers[k]).map((k) => [k, data.controllers[k]]);
}

// the time plots open on the transient: a few settling times of the slower controller (not a
// 10-s transient in a 200-s axis); the whole run with the checkbox "full run", when a run does
// not settle, or when the disturbance (later in the run) is on
const SETTLING_TIMES_SHOWN = 4;

function timeRange(data) {
  const full = [0, data.duration];
  if (el("view-full").checked || data.disturbance) return full;
  let ts = 0;
  for (const [, c] of ctlRuns(data)) {
    const s = c.runs[0].metrics.settling_time;
    if (s == null || !Number.isFinite(s)) return full;
    ts = Math.max(ts, s);
  }
  const topt = timeOptimal();
  const end = Math.max(SETTLING_TIMES_SHOWN * ts, topt != null ? 1.5 * topt : 0, 20 * data.Ts);
  return end >= data.duration ? full : [0, end];
}

function drawRoll(data) {
  const traces = [{ x: [0, data.duration], y: [data.step, data.step], name: "reference",
    mode: "lines", line: { color: "#444", dash: "dash", width: 1 } }];
  for (const [k, c] of ctlRuns(data)) {
    c.runs.forEach((run, i) => {
      const tr = run.trace.roll;
      traces.push({ x: dec(tr.t), y: dec(tr.y), mode: "lines",
        name: i === 0 ? c.name : c.name + " ±30 % A1, A2", showlegend: i === 0 || i === 1,
        hovertext: run.label,
        legendgroup: k + (i === 0 ? "" : "fam"),
        line: { color: COLORS[k], width: i === 0 ? 2 : 0.8, dash: k === "baseline" && i === 0 ? "dot" : "solid" },
        opacity: i === 0 ? 1 : 0.45 });
    });
  }
  const shapes = [];
  const topt = timeOptimal();
  if (topt != null) shapes.push({ type: "line", x0: topt, x1: topt, yref: "paper", y0: 0, y1: 1,
    line: { color: "#2ca02c", dash: "dash", width: 1 } });
  return Plotly.react("plot-roll", traces, { ...BASE_LAYOUT, shapes,
    title: { text: "roll φ [deg]", font: { size: 12 }, x: 0.01, xanchor: "left" },
    xaxis: { title: { text: "time [s]" }, range: timeRange(data) }, yaxis: { zeroline: true } },
    CONFIG);
}

function drawCommands(data) {
  const traces = [];
  for (const [k, c] of ctlRuns(data)) {
    const run = c.runs[0];
    for (const [sig, axis] of [["u_fin", "y"], ["u_thruster", "y2"]]) {
      const tr = run.trace[sig];
      traces.push({ x: dec(tr.t), y: dec(tr.y), mode: "lines", yaxis: axis, xaxis: axis === "y" ? "x" : "x2",
        name: `${c.name} ${sig === "u_fin" ? "fin" : "thruster"}`, legendgroup: k,
        line: { color: COLORS[k], width: 1.4, dash: k === "baseline" ? "dot" : "solid" } });
    }
  }
  const shapes = [];
  if (data.limits.on) {
    for (const [ch, yref] of [["fin", "y"], ["thruster", "y2"]]) {
      const lim = data.limits[ch];
      if (lim == null) continue;
      for (const s of [1, -1]) shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref,
        y0: s * lim, y1: s * lim, line: { color: "#999", dash: "dash", width: 1 } });
    }
  }
  return Plotly.react("plot-cmd", traces, { ...BASE_LAYOUT, shapes,
    title: { text: "saturated commands [deg]: fin (top), thruster (bottom)", font: { size: 12 }, x: 0.01, xanchor: "left" },
    grid: { rows: 2, columns: 1, pattern: "independent" },
    xaxis: { matches: "x2", showticklabels: false },
    xaxis2: { title: { text: "time [s]" }, range: timeRange(data) },
    yaxis: { title: { text: "u fin" } }, yaxis2: { title: { text: "u thruster" } } }, CONFIG);
}

function drawBode(data) {
  const traces = [];
  const shapes = [];
  let lo = Infinity, hi = -Infinity;
  for (const [k, c] of ctlRuns(data)) {
    const w = dec(c.freq.w);
    const mag = dec(c.freq.mag_db);
    for (let i = 0; i < w.length; i++) {
      if (w[i] >= 1e-2 && Number.isFinite(mag[i])) { lo = Math.min(lo, mag[i]); hi = Math.max(hi, mag[i]); }
    }
    traces.push({ x: w, y: mag, name: c.name, mode: "lines", legendgroup: k,
      line: { color: COLORS[k], width: 1.5, dash: k === "baseline" ? "dot" : "solid" } });
    traces.push({ x: w, y: dec(c.freq.phase_deg), name: c.name + " phase", mode: "lines", legendgroup: k,
      showlegend: false, xaxis: "x2", yaxis: "y2",
      line: { color: COLORS[k], width: 1.5, dash: k === "baseline" ? "dot" : "solid" } });
    const m = c.margins;
    if (m.wc != null) traces.push({ x: [m.wc], y: [0], mode: "markers", showlegend: false,
      marker: { color: COLORS[k], size: 7, symbol: "circle-open" }, hovertext: `PM ${fmt(m.phase_deg)}° at ${fmt(m.wc)} rad/s` });
    if (m.w180 != null) traces.push({ x: [m.w180], y: [-(m.gain_db ?? 0)], mode: "markers", showlegend: false,
      marker: { color: COLORS[k], size: 7, symbol: "x" }, hovertext: `GM ${fmt(m.gain_db)} dB at ${fmt(m.w180)} rad/s` });
  }
  shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref: "y", y0: 0, y1: 0, line: { color: "#999", width: 1 } });
  shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref: "y2", y0: -180, y1: -180, line: { color: "#999", width: 1 } });
  return Plotly.react("plot-bode", traces, { ...BASE_LAYOUT, shapes,
    title: { text: "loop L = Σ Cᵢ Gᵢ at the sensor: |L| [dB] and phase [deg]", font: { size: 12 }, x: 0.01, xanchor: "left" },
    grid: { rows: 2, columns: 1, pattern: "independent" },
    xaxis: { type: "log", matches: "x2", showticklabels: false, range: [-3, Math.log10(Math.PI / data.Ts)] },
    xaxis2: { type: "log", title: { text: "ω [rad/s]" }, range: [-3, Math.log10(Math.PI / data.Ts)] },
    yaxis: { range: [Math.max(lo - 5, -120), Math.min(hi + 5, 160)], title: { text: "dB" } },
    yaxis2: { title: { text: "deg" } } }, CONFIG);
}

function drawNyquist(data) {
  const traces = [];
  for (const [k, c] of ctlRuns(data)) {
    const re = dec(c.freq.re), im = dec(c.freq.im);
    traces.push({ x: re, y: im, name: c.name, mode: "lines", legendgroup: k,
      line: { color: COLORS[k], width: 1.5, dash: k === "baseline" ? "dot" : "solid" } });
    traces.push({ x: re, y: im.map((v) => -v), name: c.name + " (ω<0)", mode: "lines", legendgroup: k,
      showlegend: false, line: { color: COLORS[k], width: 0.7, dash: "dot" }, opacity: 0.5 });
  }
  const r = 1 / data.ms_target;
  traces.push({ x: [-1], y: [0], mode: "markers", name: "−1", marker: { color: "#000", symbol: "cross", size: 8 } });
  const shapes = [{ type: "circle", x0: -1 - r, x1: -1 + r, y0: -r, y1: r,
    line: { color: "#2ca02c", width: 1.5 } }];
  return Plotly.react("plot-nyquist", traces, { ...BASE_LAYOUT, shapes,
    title: { text: `Nyquist, circle: Ms = ${fmt(data.ms_target, 3)} (radius 1/Ms around −1)`, font: { size: 12 }, x: 0.01, xanchor: "left" },
    xaxis: { range: [-3, 1.5], title: { text: "Re L" }, zeroline: true },
    yaxis: { range: [-2.2, 2.2], scaleanchor: "x", scaleratio: 1, title: { text: "Im L" }, zeroline: true } }, CONFIG);
}

function timeOptimal() {
  const x = (last && last.design_extras && last.design_extras.time_optimal_s);
  if (x != null) return x;
  return lastReport && lastReport.time_optimal_s != null ? lastReport.time_optimal_s : null;
}

// ------------------------------------------------------------------ table
function metricRows(data) {
  const rows = [];
  const g = (name) => rows.push({ group: name });
  const add = (label, id, get, opts = {}) => rows.push({ label, id, get, ...opts });
  const chans = ["fin", "thruster"];
  g("gains (continuous, parallel)");
  for (const ch of chans) {
    add(`kp ${ch}`, `kp-${ch}`, (c) => c.gains[ch] && c.gains[ch].kp);
    add(`ki ${ch} [1/s]`, `ki-${ch}`, (c) => c.gains[ch] && c.gains[ch].ki);
    add(`kd ${ch} [s]`, `kd-${ch}`, (c) => c.gains[ch] && c.gains[ch].kd);
  }
  g("loop at the sensor (full-order plant, exact delay)");
  add("stable (spectral radius)", "stable", (c) => `${c.stable ? "yes" : "NO"} (${fmt(c.spectral_radius, 5)})`,
    { cls: (c) => (c.stable ? "good" : "bad") });
  add("gain margin [dB]", "gm", (c) => c.margins.gain_db);
  add("phase margin [deg]", "pm", (c) => c.margins.phase_deg);
  add("delay margin [s]", "dm", (c) => c.margins.delay_s);
  add("crossover ωc [rad/s]", "wc", (c) => c.margins.wc);
  add("Ms", "ms", (c) => c.ms, { cls: (c) => (c.ms_ok ? "" : "bad") });
  add("Mt", "mt", (c) => c.mt);
  g(`scenario (${fmt(data.step)}° step, ${fmt(data.duration)} s)`);
  const m = (k) => (c) => c.runs[0].metrics[k];
  add("settling 2 % [s]", "settling_time", (c) => (c.runs[0].metrics.settling_time ?? "not settled"));
  add("overshoot [%]", "overshoot", m("overshoot"));
  add("rise 10-90 % [s]", "rise_time", m("rise_time"));
  add("IAE [deg·s]", "iae", m("iae"));
  add("steady-state error [deg]", "steady_state_error", m("steady_state_error"));
  add("error variance [deg²]", "error_variance", m("error_variance"), { title: "from 20 s to the end" });
  add("energy fin [deg²·s]", "energy_fin", m("energy_fin"));
  add("energy thruster [deg²·s]", "energy_thruster", m("energy_thruster"));
  add("saturated fin [%]", "saturated_fin", (c) => 100 * c.runs[0].metrics.saturated_fin);
  add("saturated thruster [%]", "saturated_thruster", (c) => 100 * c.runs[0].metrics.saturated_thruster);
  add("diverged", "diverged", m("diverged"), { cls: (c) => (c.runs[0].metrics.diverged ? "bad" : "") });
  const extra = new Set();
  for (const [, c] of ctlRuns(data)) for (const k of Object.keys(c.runs[0].metrics)) extra.add(k);
  const known = new Set(["iae", "ise", "itae", "overshoot", "rise_time", "settling_time", "steady_state_error",
    "error_variance", "energy_fin", "energy_thruster", "rms_fin", "rms_thruster", "max_abs_fin",
    "max_abs_thruster", "saturated_fin", "saturated_thruster", "diverged", "divergence_time"]);
  for (const k of extra) {  // metrics this library adds; a row only where one has a value
    if (known.has(k)) continue;
    if (ctlRuns(data).every(([, c]) => c.runs[0].metrics[k] == null)) continue;
    add(k.replaceAll("_", " "), k, m(k));
  }
  if (data.controllers.gpc && data.controllers.gpc.runs.length > 1) {
    g("±30 % on A1, A2 (worst of 4 corners)");
    const worst = (k, f = Math.max) => (c) => {
      const v = c.runs.slice(1).map((r) => r.metrics[k]);
      if (v.some((x) => x === null)) return k === "settling_time" ? "not settled" : null;
      return f(...v);
    };
    add("settling 2 % [s]", "unc-settling", worst("settling_time"));
    add("overshoot [%]", "unc-overshoot", worst("overshoot"));
    add("IAE [deg·s]", "unc-iae", worst("iae"));
  }
  g("physical bound");
  add(`time-optimal ${fmt(data.step)}° move [s]`, "time-optimal", (c, k) => (k === "gpc" ? timeOptimal() : null),
    { title: "from the library's design (time_optimal_s) when it provides one" });
  return rows;
}

function drawTable(data) {
  const body = el("metrics-body");
  const rows = metricRows(data);
  const ctl = data.controllers;
  el("head-gpc").textContent = ctl.gpc ? ctl.gpc.name : "GPC-PID";
  el("head-baseline").textContent = ctl.baseline ? ctl.baseline.name : "no baseline";
  const html = [];
  for (const r of rows) {
    if (r.group) { html.push(`<tr class="group"><td colspan="3">${r.group}</td></tr>`); continue; }
    const cells = ["gpc", "baseline"].map((k) => {
      const c = ctl[k];
      if (!c) return `<td id="m-${k}-${r.id}">—</td>`;
      let v;
      try { v = r.get(c, k); } catch (e) { v = null; }
      const cls = r.cls ? r.cls(c) : "";
      const raw = typeof v === "number" ? ` data-value="${v}"` : "";
      return `<td id="m-${k}-${r.id}" class="${cls}"${raw}>${fmt(v)}</td>`;
    });
    html.push(`<tr><td${r.title ? ` title="${r.title}"` : ""}>${r.label}</td>${cells.join("")}</tr>`);
  }
  body.innerHTML = html.join("");
}

function drawReport(rep) {
  const items = [];
  const put = (k, v) => items.push(`<dt>${k}</dt><dd>${typeof v === "object" && v !== null ? fmtObj(v) : fmt(v)}</dd>`);
  const loop = rep.loop || {};
  if (loop.margins) {
    put("loop GM / PM / DM", `${fmt(loop.margins.gain_db)} dB / ${fmt(loop.margins.phase_deg)}° / ${fmt(loop.margins.delay_s)} s`);
  }
  for (const k of Object.keys(loop)) if (!["margins", "controller"].includes(k)) put(`loop.${k}`, loop[k]);
  for (const k of ["tuning", "allocation", "time_optimal_s"]) if (rep[k] !== undefined) put(k, rep[k]);
  for (const [ch, c] of Object.entries(rep.channels || {})) {
    if (c.margins) put(`${ch}: GM / PM at its input`, `${fmt(c.margins.gain_db)} dB / ${fmt(c.margins.phase_deg)}°`);
    if (c.weights) put(`${ch}: R`, c.weights.R);
  }
  el("report-body").innerHTML = `<dl>${items.join("")}</dl>`;
  if (last) drawTable(last);
}

function fmtObj(o) {
  return Object.entries(o).map(([k, v]) => `${k}: ${typeof v === "object" && v !== null ? JSON.stringify(v) : fmt(v)}`).join(", ");
}

async function draw(data) {
  drawTable(data);  // the numbers first, then the charts
  await Promise.all([drawRoll(data), drawCommands(data), drawBode(data), drawNyquist(data)]);
}

// ------------------------------------------------------------------ start
async function start() {
  meta = await (await fetch("/api/defaults")).json();
  const d = meta.defaults;
  presetOptions();
  const caps = meta.capabilities;
  const bl = el("baseline.method");
  for (const [k, label] of Object.entries(meta.baselines)) bl.add(new Option(label, k));
  const aw = el("controller.anti_windup");
  for (const k of meta.anti_windup) aw.add(new Option(k === "design" ? "library default" : k, k));
  const wsel = el("design.weights");
  if (!caps.auto_weights) {
    wsel.querySelector('option[value="auto"]').disabled = true;
    wsel.querySelector('option[value="auto"]').textContent = "automatic (needs a newer gpcpid)";
  }
  el("allocation-row").hidden = !caps.allocation;
  const flat = (obj, prefix) => {
    for (const [k, v] of Object.entries(obj)) {
      const key = prefix ? `${prefix}.${k}` : k;
      if (v !== null && typeof v === "object" && k !== "options") flat(v, key);
      else if (k !== "options") writeField(key, v);
    }
  };
  flat(d, "");
  writeField("design.weights", caps.auto_weights ? "auto" : "manual");
  writeField("design.ms", caps.ms_default);
  setConditionDefaults();
  const md = caps.manual_defaults || {};  // empty field: the library's own default
  writeField("design.q_integral", md.q_integral ?? "");
  writeField("design.kappa", md.kappa ?? "");
  for (const k of ["design.q_integral", "design.kappa"]) el(k).placeholder = "library default";
  applyMode();
  for (const e of inputs()) {
    const ev = e.tagName === "SELECT" || e.type === "checkbox" ? "change" : "input";
    e.addEventListener(ev, () => {
      if (e.id === "plant.condition") setConditionDefaults();
      if (["plant.mode", "plant.condition", "design.weights"].includes(e.id)) applyMode();
      syncSlider(e.id);
      schedule();
    });
  }
  for (const sl of document.querySelectorAll("[data-log-for]")) {
    sl.addEventListener("input", () => { fromSlider(sl); schedule(); });
  }
  // the Ms target runs the library's weight search (0.1-0.2 s on this machine): live while
  // dragged, like the other sliders; a newer request supersedes an older one
  for (const sl of document.querySelectorAll("[data-lin-for]")) {
    sl.addEventListener("input", () => { el(sl.dataset.linFor).value = sl.value; schedule(); });
  }
  el("view-full").addEventListener("change", () => {
    if (last) Promise.all([drawRoll(last), drawCommands(last)]);
  });
  el("export-design").addEventListener("click", () => download("/api/export/design", "design.json"));
  el("export-scenario").addEventListener("click", () => download("/api/export/scenario?which=gpc", "scenario.toml"));
  el("export-baseline").addEventListener("click", () => download("/api/export/scenario?which=baseline", "baseline.toml"));
  schedule();
}

// the preset box lists /api/defaults' conditions (the paper's three, or the points of the
// vehicle file the server was started with); with a vehicle the physical mode takes only
// q̄, V and the altitude (the rest of the airframe is the file's)
function presetOptions() {
  const sel = el("plant.condition");
  sel.replaceChildren();
  for (const [k, c] of Object.entries(meta.conditions)) sel.add(new Option(c.label || k, k));
  const v = meta.vehicle;
  const info = el("vehicle-info");
  info.hidden = !v;
  if (!v) return;
  info.textContent = `vehicle ${v.name} (${v.file}), Ts = ${v.Ts} s`;
  info.title = "gpcpid serve --vehicle " + v.file;
  const keys = Object.keys(meta.defaults.plant.physical);
  for (const inp of el("physical").querySelectorAll("input[data-key]")) {
    inp.closest(".row").hidden = !keys.includes(inp.dataset.key.split(".").pop());
  }
}

function setConditionDefaults() {
  const c = meta.conditions[el("plant.condition").value];
  writeField("design.R_fin", c.R.fin);
  writeField("design.R_thruster", c.R.thruster);
  if (el("plant.mode").value !== "custom") for (const k of ["A1", "A2", "KA3"]) writeField("plant." + k, c[k]);
  // with a vehicle the physical mode starts from the chosen point's flight condition
  if (meta.vehicle && el("plant.mode").value !== "physical") {
    writeField("plant.physical.qbar", c.qbar);
    writeField("plant.physical.V", c.speed);
    writeField("plant.physical.altitude", c.altitude);
  }
}

start().catch((e) => { status("could not start: " + e, "bad"); document.body.dataset.state = "error"; });
