// rdht studio: the page. It sends the fields to the server, which computes everything with
// rdht's Python (the design, responses, robustness, certificate, twin), and draws the answer.
"use strict";

const FIELDS = ["target_freq_hz", "target_zeta", "structure", "dt_ms", "torque_limit_nm"];
const SLIDERS = ["target_freq_hz", "target_zeta", "dt_ms", "torque_limit_nm"];
const COLORS = { loop: "#1f5fa8", target: "#2a9d3a", baseline: "#888", twin: "#e07000", measured: "#c0392b" };

const $ = (id) => document.getElementById(id);

// the design fields: id, label (static markup), and the slider's name for assistive technology
const FIELD_SPECS = [
  ["target_freq_hz", "target frequency w<sub>t</sub>, Hz", "target frequency"],
  ["target_zeta", "target damping ξ<sub>t</sub>", "target damping"],
  ["structure", "structure", null],
  ["dt_ms", "sample period, ms", "sample period"],
  ["torque_limit_nm", "torque limit, Nm", "torque limit"],
];

function el(tag, attrs, parent) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

// each field: its label, a number box and a slider (a select for the structure), the certified
// targets' track under the target slider, and the line that says why a value is refused
function buildFields() {
  const box = $("design-fields");
  const before = $("design-reason");
  for (const [f, label, aria] of FIELD_SPECS) {
    const div = el("div", { class: "field", "data-field": f });
    el("label", { for: f }, div).innerHTML = label;
    if (aria === null) {
      el("select", { id: f }, div);
    } else {
      el("input", { id: f, type: "number", step: "any" }, div);
      el("input", { id: f + "-slider", type: "range", "aria-label": aria + " slider" }, div);
    }
    if (f === "target_freq_hz") {
      const row = el("div", { class: "cert-row" }, div);
      el("div", { id: "cert-track", class: "cert-track" }, row);
      el("span", { id: "cert-label", class: "cert-label" }, row);
    }
    el("div", { class: "reason", id: f + "-reason" }, div);
    if (f === "structure") el("div", { class: "status", id: "structure-choice" }, div);
    box.insertBefore(div, before);
  }
}

const studio = {
  state: null,
  design: null,
  baseline: null,
  twin: null,
  hri: null,
  certified: null,
  refused: false, // the last design request had a refused field
  delay: null, // the delay range of a design (asked after it is drawn: the slowest part)
  baselineDelay: null,
  timings: [], // ms from a field's input to the redraw of the plots and numbers (performance.now())
  delayTimings: [], // ms from a field's input to the delay range shown
  breakdown: [], // per timed redraw: the request (server compute + transfer) and the drawing, ms
  inflight: false,
  pending: false,
  inputT0: null,
  pendingCert: false,
  certAgain: false,
  pendingDelay: false,
  delayAgain: false,
  plots: {},
  idle() {
    return !this.inflight && !this.pending && !this.pendingDelay;
  },
};
window.studio = studio;

async function api(path, body) {
  const opts = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const r = await fetch(path, opts);
  return r.json();
}

function fields() {
  const out = {};
  for (const f of FIELDS) {
    const el = $(f);
    out[f] = f === "structure" ? el.value : el.value.trim() === "" ? el.value : Number(el.value);
  }
  return out;
}

function setReason(field, text) {
  const r = $(field + "-reason");
  if (r) r.textContent = text || "";
  const el = $(field);
  if (el) el.classList.toggle("bad", !!text);
}

function clearReasons() {
  for (const f of FIELDS.concat(["design", "hose_cm"])) setReason(f, "");
}

function showErrors(errors) {
  for (const [k, v] of Object.entries(errors)) setReason(FIELDS.includes(k) || k === "hose_cm" ? k : "design", v);
}

// ---------------------------------------------------------------------------------------------
// set-up
// ---------------------------------------------------------------------------------------------

function buildPlots() {
  const box = $("plots");
  const card = $("numbers-card");
  box.innerHTML = "";
  delete studio.plots.hri; // drawn on demand (the interaction button), for the source loaded then
  studio.hri = null;
  $("hri-status").textContent = "";
  const P = (key, o) => (studio.plots[key] = new Plot(box, Object.assign({ id: "plot-" + key }, o)));
  P("plant_mag", { title: "plant |P|: measured and fitted", xlabel: "Hz", ylabel: "dB", xlog: true });
  P("plant_phase", { title: "plant phase", xlabel: "Hz", ylabel: "deg", xlog: true });
  P("coherence", { title: "coherence of the measured FRF", xlabel: "Hz", ylabel: "γ²", xlog: true });
  P("cl_mag", { title: "closed loop |y/r| against G_t", xlabel: "Hz", ylabel: "dB", xlog: true });
  P("cl_phase", { title: "closed loop phase against G_t", xlabel: "Hz", ylabel: "deg", xlog: true });
  P("d_mag", { title: "input disturbance |y/d|", xlabel: "Hz", ylabel: "dB", xlog: true });
  P("sp_step", { title: "setpoint step (1 Nm)", xlabel: "s", ylabel: "Nm" });
  P("d_step", { title: "input-disturbance step (1 Nm)", xlabel: "s", ylabel: "Nm" });
  box.appendChild(card);
}

function initFields(st) {
  const lim = st.limits;
  const sel = $("structure");
  sel.innerHTML = "";
  for (const s of lim.structure.choices) {
    const o = document.createElement("option");
    o.value = s;
    o.textContent = s;
    sel.appendChild(o);
  }
  for (const f of SLIDERS) {
    const s = $(f + "-slider");
    s.min = lim[f].slider[0];
    s.max = lim[f].slider[1];
    s.step = lim[f].step;
  }
  for (const f of FIELDS) {
    $(f).value = st.defaults[f];
    if (SLIDERS.includes(f)) $(f + "-slider").value = st.defaults[f];
  }
  $("hose_cm").value = st.twin_hose_cm;
  fitTargetSlider();
}

function fitTargetSlider() {
  // the target slider ends below Nyquist of the sample period
  const dt = Number($("dt_ms").value);
  const s = $("target_freq_hz-slider");
  const top = studio.state.limits.target_freq_hz.slider[1];
  s.max = dt > 0 ? Math.min(top, Math.floor(0.49e3 / dt)) : top;
}

function showSource(st) {
  const s = st.source;
  $("source-label").textContent = s.path ? `${s.path} (${s.error ? "not loaded" : s.kind})` : "no plant loaded";
  const err = $("error");
  err.hidden = !s.error;
  err.textContent = s.error || "";
  const p = st.plant;
  const sum = $("plant-summary");
  if (!p) {
    sum.textContent = "Open a plant.json, a log or an FRF file.";
    return;
  }
  const fit = st.fit.quality ? `; fit ${st.fit.quality}` : "";
  sum.textContent =
    `w = ${p.freq_hz.toFixed(3)} Hz, ζ = ${p.zeta.toFixed(4)}, τ = ${p.delay_ms.toFixed(3)} ms (${p.convention}` +
    (p.sample_period_s ? `, at ${+(p.sample_period_s * 1e3).toPrecision(4)} ms` : "") +
    `)${fit}` +
    (s.notes.length ? `. ${s.notes.join("; ")}` : "");
}

async function load(stateObj) {
  const st = stateObj || (await api("/api/state"));
  studio.state = st;
  studio.design = null;
  studio.baseline = null;
  studio.baselineDelay = null;
  studio.twin = null;
  studio.certified = null;
  studio.delay = null;
  showSource(st);
  drawWarnings([]);
  document.querySelector("#numbers tbody").innerHTML = "";
  $("design-fields").disabled = !st.plant;
  if (!st.plant) {
    buildPlots();
    return;
  }
  initFields(st);
  buildPlots();
  drawPlant();
  drawCertified();
  requestDesign(true);
}

// ---------------------------------------------------------------------------------------------
// requests: at most one design in flight; moves during it are folded into the next one
// ---------------------------------------------------------------------------------------------

function requestDesign(certToo, timed = true) {
  // timed: a user's move, whose redraw time is recorded in studio.timings
  if (timed && studio.inputT0 === null) studio.inputT0 = performance.now();
  if (certToo) studio.wantCert = true;
  if (studio.inflight) {
    studio.pending = true;
    return;
  }
  sendDesign();
}

async function sendDesign() {
  studio.inflight = true;
  studio.pending = false;
  const t0 = studio.inputT0;
  studio.inputT0 = null;
  const wantCert = studio.wantCert;
  studio.wantCert = false;
  $("busy").hidden = false;
  let res;
  const tf0 = performance.now();
  try {
    res = await api("/api/design", { fields: fields() });
  } catch (e) {
    res = { error: "the studio server does not answer (was it stopped?)" };
  }
  const tf1 = performance.now();
  studio.refused = !!res.errors;
  if (!studio.certified) drawCertified(); // none is asked for while a value is refused
  if (res.errors) {
    showErrors(res.errors);
  } else if (res.error) {
    $("error").hidden = false;
    $("error").textContent = res.error;
  } else {
    clearReasons();
    studio.design = res;
    studio.twin = null;
    drawDesign();
  }
  await new Promise((r) => requestAnimationFrame(() => r()));
  if (t0 !== null && !res.errors && !res.error) {
    const end = performance.now();
    studio.timings.push(end - t0);
    studio.breakdown.push({ request_ms: tf1 - tf0, draw_ms: end - tf1 });
  }
  // the delay range of what is drawn, unless another move is already waiting
  if (!studio.pending && !res.errors && !res.error && !delayFor(studio.design)) requestDelay(t0);
  studio.inflight = false;
  if (wantCert && !res.errors) requestCertified();
  if (studio.pending) sendDesign();
  else $("busy").hidden = true;
}

// the same loop: the delay range does not depend on the torque limit
const sameLoop = (a, b) => ["target_freq_hz", "target_zeta", "structure", "dt_ms"].every((k) => a[k] === b[k]);

function delayFor(d) {
  if (!d) return null;
  if (studio.delay && sameLoop(studio.delay.settings, d.settings)) return studio.delay;
  if (d === studio.baseline) return studio.baselineDelay;
  return null;
}

async function requestDelay(t0) {
  // one search at a time; a design drawn meanwhile asks again when it ends
  if (studio.pendingDelay) {
    studio.delayAgain = true;
    return;
  }
  studio.pendingDelay = true;
  try {
    const res = await api("/api/delay_range", { fields: fields() });
    const d = studio.design;
    if (!res.errors && !res.error && d && sameLoop(res.settings, d.settings)) {
      studio.delay = res;
      if (studio.baseline && !studio.baselineDelay && sameLoop(res.settings, studio.baseline.settings)) studio.baselineDelay = res;
      drawNumbers();
      await new Promise((r) => requestAnimationFrame(() => r()));
      if (t0 !== null) studio.delayTimings.push(performance.now() - t0);
    } else if (d && !delayFor(d)) {
      studio.delayAgain = true; // the fields moved on meanwhile
    }
  } catch (e) {
    // the design request reports a server that does not answer
  } finally {
    studio.pendingDelay = false;
    if (studio.delayAgain) {
      studio.delayAgain = false;
      if (studio.design && !delayFor(studio.design)) requestDelay(null);
    }
  }
}

async function requestCertified() {
  // one scan at a time; a change meanwhile asks again when it ends
  if (studio.pendingCert) {
    studio.certAgain = true;
    return;
  }
  studio.pendingCert = true;
  try {
    const asked = fields();
    const res = await api("/api/certified", { fields: asked });
    const now = fields();
    if (["target_zeta", "dt_ms", "structure"].some((k) => asked[k] !== now[k])) {
      studio.certAgain = true; // the fields moved on meanwhile
    } else if (!res.errors && !res.error) {
      studio.certified = res.certified;
      drawCertified();
      // the warning's wording names the set once it is known
      requestDesign(false, false);
    }
  } finally {
    studio.pendingCert = false;
    if (studio.certAgain) {
      studio.certAgain = false;
      requestCertified();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// drawing
// ---------------------------------------------------------------------------------------------

// each plot's width read before any of them is redrawn (Plot.measure)
function measurePlots(keys) {
  for (const k of keys) studio.plots[k].measure();
}

function drawPlant() {
  measurePlots(["plant_mag", "plant_phase", "coherence"]);
  const st = studio.state;
  const m = st.measured;
  const model = st.model;
  const ser = (k) => [
    m ? { x: m.freq_hz, y: m[k], color: COLORS.measured, dots: true, label: "measured" } : null,
    { x: model.freq_hz, y: model[k], color: COLORS.loop, label: "fit" },
  ];
  studio.plots.plant_mag.draw({ series: ser("mag_db") });
  studio.plots.plant_phase.draw({ series: ser("phase_deg") });
  studio.plots.coherence.draw({
    series: [m && m.coherence ? { x: m.freq_hz, y: m.coherence, color: COLORS.measured, label: "coherence" } : null],
    ylim: [0, 1.05],
    hlines: [{ y: 0.9, color: "#aaa" }],
  });
}

function drawCertified() {
  const track = $("cert-track");
  track.innerHTML = "";
  const c = studio.certified;
  const s = $("target_freq_hz-slider");
  // the slider's thumb centre runs from half a thumb in from each end
  const lo = Number(s.min);
  const hi = Number(s.max);
  track.classList.toggle("none", !c);
  if (!c) {
    $("cert-label").textContent = !studio.state.measured
      ? "no measured FRF: no certificate"
      : studio.refused
        ? "certificate: none while a value is refused"
        : "certificate: …";
    return;
  }
  const band = (a, b, cls) => {
    const x0 = Math.max(0, (a - lo) / (hi - lo));
    const x1 = Math.min(1, (b - lo) / (hi - lo));
    if (x1 <= x0) return null;
    const d = document.createElement("div");
    d.className = cls;
    d.style.left = (100 * x0).toFixed(2) + "%";
    d.style.width = (100 * (x1 - x0)).toFixed(2) + "%";
    track.appendChild(d);
    return d;
  };
  band(c.search_hz[0], c.search_hz[1], "cert-searched");
  for (const [a, b] of c.intervals_hz) {
    const d = band(a, b, "cert-band");
    if (!d) continue;
    d.dataset.lo = a;
    d.dataset.hi = b;
  }
  const spans = c.intervals_hz.map(([a, b]) => `${a.toFixed(1)}–${b.toFixed(1)} Hz`).join(", ");
  $("cert-label").textContent =
    `certified (green): ${spans || "none"}; red: not certified; grey: not searched (ξt ${c.target_zeta}, ${c.structure})`;
}

function drawDesign() {
  measurePlots(["cl_mag", "cl_phase", "d_mag", "sp_step", "d_step"]);
  const d = studio.design;
  const b = studio.baseline;
  const tw = studio.twin;
  const bodeX = d.bode.freq_hz;
  const xlim = [bodeX[0], bodeX[bodeX.length - 1]];
  const base = (get, lbl) => (b ? Object.assign({ color: COLORS.baseline, dash: "5 3", label: lbl || "baseline" }, get(b)) : null);
  // the closed loop against G_t (8), and the pinned baseline's, for one quantity of the Bode plot
  const againstTarget = (plot, key, extra) =>
    studio.plots[plot].draw(
      Object.assign(
        {
          xlim,
          series: [
            { x: bodeX, y: d.bode["target_" + key], color: COLORS.target, width: 2.6, label: "G_t" },
            base((x) => ({ x: x.bode.freq_hz, y: x.bode["loop_" + key] })),
            { x: bodeX, y: d.bode["loop_" + key], color: COLORS.loop, label: "loop" },
          ],
        },
        extra,
      ),
    );
  againstTarget("cl_mag", "mag_db", { ylim: clampRange(d.bode.loop_mag_db, -60, 20) });
  againstTarget("cl_phase", "phase_deg");
  studio.plots.d_mag.draw({
    xlim,
    series: [
      base((x) => ({ x: x.bode.freq_hz, y: x.bode.disturbance_mag_db })),
      { x: bodeX, y: d.bode.disturbance_mag_db, color: COLORS.loop, label: "loop" },
    ],
    ylim: clampRange(d.bode.disturbance_mag_db, -80, 30),
  });
  const sp = d.setpoint_step;
  const tEnd = sp.t_s[sp.t_s.length - 1];
  studio.plots.sp_step.draw({
    xlim: [0, tEnd],
    series: [
      { x: sp.target_t_s, y: sp.target_y, color: COLORS.target, width: 2.6, label: "G_t" },
      base((x) => ({ x: x.setpoint_step.t_s, y: x.setpoint_step.y })),
      tw ? { x: tw.setpoint_step.t_s, y: tw.setpoint_step.y, color: COLORS.twin, label: "twin" } : null,
      { x: sp.t_s, y: sp.y, color: COLORS.loop, label: "model" },
    ],
    hlines: [{ y: 1, color: "#bbb" }],
  });
  const ds = d.disturbance_step;
  const last = (x) => x.disturbance_step.t_s[x.disturbance_step.t_s.length - 1];
  studio.plots.d_step.draw({
    xlim: [0, b ? Math.max(last(d), last(b)) : last(d)],
    series: [
      base((x) => ({ x: x.disturbance_step.t_s, y: x.disturbance_step.y })),
      tw ? { x: tw.disturbance_step.t_s, y: tw.disturbance_step.y, color: COLORS.twin, label: "twin" } : null,
      { x: ds.t_s, y: ds.y, color: COLORS.loop, label: "model" },
    ],
    hlines: [{ y: 0, color: "#bbb" }],
  });
  $("structure-choice").textContent = d.structure_choice
    ? `auto chose ${d.structure}: ${d.structure_choice.reason}`
    : "";
  drawWarnings(d.warnings);
  drawNumbers();
}

function clampRange(v, lo, hi) {
  let a = Infinity;
  let b = -Infinity;
  for (const x of v) {
    if (x === null) continue;
    a = Math.min(a, x);
    b = Math.max(b, x);
  }
  a = Math.max(a, lo);
  b = Math.min(b, hi);
  const pad = 0.06 * (b - a || 1);
  return [a - pad, b + pad];
}

function drawWarnings(list) {
  const box = $("warnings");
  box.innerHTML = "";
  for (const w of list) {
    const el = document.createElement("div");
    el.className = "warning";
    el.dataset.kind = w.kind;
    el.textContent = "warning: " + w.text;
    box.appendChild(el);
  }
}

const num = (x, p = 4) => (x === null || x === undefined ? "–" : Number(x).toPrecision(p));

function rows(d, dr) {
  // dr: the delay range of d, or null while it is being computed
  const r = d.robustness;
  const c = d.certificate;
  const set = c && c.set;
  const freq = (k) => (dr.stable_with_freq_error[k] ? "stable" : "UNSTABLE");
  return [
    ["kp", num(d.gains.kp)],
    ["ki, 1/s", num(d.gains.ki)],
    ["kd, s", num(d.gains.kd)],
    ["Tf, ms", num(d.gains.Tf * 1e3)],
    ["c0 / r_i / r_f", `${num(d.gains.c0, 3)} / ${num(d.gains.r_i, 3)} / ${num(d.gains.r_f, 3)}`],
    ["true delay survived, ms", dr ? `${dr.delay_min_ms.toFixed(2)} – ${dr.delay_max_ms.toFixed(2)}${dr.delay_max_searched ? "+" : ""}` : "…", "delay"],
    ["model delay, ms", r.delay_model_ms.toFixed(3)],
    ["w −10 % / +10 %", dr ? `${freq("-10%")} / ${freq("+10%")}` : "…", "freq"],
    ["phase margin (delay-free)", r.phase_margin_deg === null ? "–" : `${r.phase_margin_deg.toFixed(1)}° at ${r.crossover_hz.toFixed(1)} Hz`],
    ["robust index at w_t", c && c.at_target ? `${c.at_target.index.toFixed(3)} (≤ ${(1 / c.safety).toFixed(3)})` : "–", c && !c.certified ? "bad" : ""],
    ["certified max w_t, Hz", set && set.max_target_freq_hz !== null ? set.max_target_freq_hz.toFixed(2) : c ? "…" : "no FRF"],
    ["disturbance peak, Nm/Nm", num(r.disturbance_peak_nm_per_nm, 3)],
    ["disturbance 2 % settling, ms", r.disturbance_settling_ms === null ? "not settled" : r.disturbance_settling_ms.toFixed(0)],
  ];
}

function drawNumbers() {
  const body = document.querySelector("#numbers tbody");
  body.innerHTML = "";
  const cur = rows(studio.design, delayFor(studio.design));
  const base = studio.baseline ? rows(studio.baseline, delayFor(studio.baseline)) : null;
  $("baseline-head").textContent = studio.baseline
    ? `baseline (${studio.baseline.settings.target_freq_hz} Hz, ${studio.baseline.settings.structure})`
    : "baseline";
  cur.forEach((row, i) => {
    const tr = document.createElement("tr");
    if (row[2] === "bad") tr.className = "bad";
    tr.dataset.row = row[0];
    for (const v of [row[0], row[1], base ? base[i][1] : ""]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.appendChild(td);
    }
    body.appendChild(tr);
  });
}

// ---------------------------------------------------------------------------------------------
// events
// ---------------------------------------------------------------------------------------------

function wire() {
  for (const f of SLIDERS) {
    $(f + "-slider").addEventListener("input", (e) => {
      $(f).value = e.target.value;
      changed(f);
    });
    $(f).addEventListener("change", () => {
      const v = Number($(f).value);
      if (isFinite(v)) $(f + "-slider").value = v;
      changed(f);
    });
  }
  $("structure").addEventListener("change", () => changed("structure"));
  $("pin-btn").addEventListener("click", () => {
    if (!studio.design) return;
    studio.baseline = studio.design;
    studio.baselineDelay = delayFor(studio.design);
    $("unpin-btn").disabled = false;
    drawDesign();
  });
  $("unpin-btn").addEventListener("click", () => {
    studio.baseline = null;
    studio.baselineDelay = null;
    $("unpin-btn").disabled = true;
    if (studio.design) drawDesign();
  });
  $("twin-btn").addEventListener("click", runTwin);
  $("hri-btn").addEventListener("click", () => runHri("elbow"));
  $("save-btn").addEventListener("click", () =>
    writeFile("/api/save", $("save-path").value, { force: $("save-force").checked }),
  );
  $("export-btn").addEventListener("click", () => writeFile("/api/export", $("export-path").value));
  $("open-btn").addEventListener("click", openFile);
}

function changed(f) {
  setReason(f, "");
  if (f === "dt_ms") fitTargetSlider();
  const certToo = f !== "target_freq_hz" && f !== "torque_limit_nm";
  if (certToo) {
    studio.certified = null; // the set of the old damping, period or structure no longer holds
    drawCertified();
  }
  requestDesign(certToo);
}

function status(text, bad) {
  const s = $("file-status");
  s.textContent = text;
  s.classList.toggle("bad", !!bad);
}

async function writeFile(endpoint, path, extra) {
  status("writing…");
  const res = await api(endpoint, { fields: fields(), path, ...(extra || {}) });
  if (res.errors) {
    showErrors(res.errors);
    status("not written: a field is refused", true);
  } else if (res.error) status(res.error, true);
  else
    status(
      `wrote ${res.saved}` +
        (res.files ? ` (${res.files.join(", ")})` : "") +
        (res.refused_without_force ? ` (saved anyway: ${res.refused_without_force})` : ""),
      !!res.refused_without_force,
    );
}

async function runTwin() {
  const btn = $("twin-btn");
  btn.disabled = true;
  btn.textContent = "twin running…";
  setReason("hose_cm", "");
  try {
    const res = await api("/api/twin", { fields: fields(), hose_cm: Number($("hose_cm").value) });
    if (res.errors) showErrors(res.errors);
    else if (res.error) setReason("hose_cm", res.error);
    else {
      studio.twin = res;
      if (studio.design) drawDesign();
    }
  } finally {
    btn.disabled = false;
    btn.textContent = "Run on the twin";
  }
}

// the passivity verdict in words, from /api/hri's answer
function passivityText(res) {
  const bands = res.non_passive_band_hz.map(([lo, hi]) => `${lo.toPrecision(3)}-${hi.toPrecision(3)} Hz`).join(", ");
  return res.passive
    ? `the port is passive (min real part ${res.min_real_part.toPrecision(4)} Nm s/rad)`
    : `the port is not passive: min real part ${res.min_real_part.toPrecision(4)} Nm s/rad at ${res.freq_hz_at_min.toPrecision(3)} Hz` +
        (bands ? `, non-passive in ${bands}` : "");
}

// the stable region at the envelope's first inertia: stiffness x damping, stable / unstable
function drawHri() {
  const res = studio.hri;
  if (!res) return;
  if (!studio.plots.hri) {
    studio.plots.hri = new Plot($("plots"), { id: "plot-hri", title: "", xlabel: "arm stiffness, Nm/rad", ylabel: "arm damping, Nm s/rad", xlog: true, ylog: true });
    $("plots").appendChild($("numbers-card"));
  }
  const j = res.stable_region.length ? res.stable_region[0].inertia_kgm2 : null;
  const pts = res.stable_region.filter((p) => p.inertia_kgm2 === j);
  const pick = (stable) => {
    const sel = pts.filter((p) => p.stable === stable);
    return { x: sel.map((p) => p.stiffness_nm_per_rad), y: sel.map((p) => p.damping_nms_per_rad) };
  };
  const st = pick(true);
  const un = pick(false);
  const h = res.human;
  studio.plots.hri.opts.title = `coupled stability with the ${h.name} (arm inertia ${j === null ? "-" : j.toPrecision(3)} kg m²)`;
  studio.plots.hri.draw({
    series: [
      { x: st.x, y: st.y, color: COLORS.target, dots: true, width: 5, label: `stable (${st.x.length})` },
      { x: un.x, y: un.y, color: COLORS.measured, dots: true, width: 5, label: `unstable (${un.x.length})` },
    ],
    xlim: h.stiffness_nm_per_rad,
    ylim: h.damping_nms_per_rad,
  });
  $("hri-status").textContent = `${h.name}: ${passivityText(res)}; stable at ${st.x.length} of ${pts.length} points`;
}

async function runHri(human) {
  const btn = $("hri-btn");
  btn.disabled = true;
  btn.textContent = "interaction running…";
  $("hri-status").textContent = "";
  try {
    const res = await api("/api/hri", { fields: fields(), human });
    if (res.errors) showErrors(res.errors);
    else if (res.error) $("hri-status").textContent = res.error;
    else {
      studio.hri = res;
      drawHri();
    }
  } finally {
    btn.disabled = false;
    btn.textContent = "Interaction (elbow)";
  }
}

async function openFile() {
  const res = await api("/api/open", { path: $("open-path").value });
  if (res.error) {
    $("error").hidden = false;
    $("error").textContent = res.error;
    return;
  }
  load(res);
}

buildFields();
wire();
load();
