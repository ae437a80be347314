// A small SVG line plot for rdht studio: linear or log x, linear or log y, several series, shaded
// x-bands, a legend. No dependencies; everything it draws comes from the server's numbers.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";

function svgEl(name, attrs, parent) {
  const el = document.createElementNS(SVG_NS, name);
  for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, v);
  if (parent) parent.appendChild(el);
  return el;
}

function niceStep(span, n) {
  const raw = span / Math.max(n, 1);
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

function fmtTick(v) {
  const a = Math.abs(v);
  if (a === 0) return "0";
  if (a >= 1000 || a < 0.01) return v.toExponential(0);
  return String(Math.round(v * 1000) / 1000);
}

// an axis's ticks from lo to hi: 1, 2 and 5 per decade (log; the 1s major, at most 12 decades)
// or about n steps of a round size (linear); each {v, major, label}
function tickValues(lo, hi, log, n) {
  const out = [];
  if (log) {
    const e0 = Math.floor(Math.log10(lo));
    for (let e = e0; e <= Math.min(Math.ceil(Math.log10(hi)), e0 + 12); e++) {
      for (const m of [1, 2, 5]) {
        const v = m * Math.pow(10, e);
        if (v >= lo && v <= hi) out.push({ v, major: m === 1, label: fmtTick(v) });
      }
    }
    return out;
  }
  const st = niceStep(hi - lo, n);
  for (let v = Math.ceil(lo / st) * st, k = 0; v <= hi + 1e-9 * st && k < 50; v += st, k++) {
    out.push({ v, major: false, label: fmtTick(Math.abs(v) < 1e-12 ? 0 : v) });
  }
  return out;
}

class Plot {
  // opts: {title, xlabel, ylabel, xlog, ylog, height}
  constructor(container, opts) {
    this.opts = Object.assign({ height: 220, xlog: false, ylog: false }, opts);
    this.box = document.createElement("div");
    this.box.className = "plot";
    if (opts.id) this.box.id = opts.id;
    container.appendChild(this.box);
    this.svg = svgEl("svg", { class: "plot-svg", preserveAspectRatio: "none" }, this.box);
    this.width = 460;
    this.height = this.opts.height;
    this.svg.setAttribute("viewBox", `0 0 ${this.width} ${this.height}`);
    this.m = { l: 52, r: 10, t: 32, b: 32 }; // the title on the first line, the legend on the second
  }

  // the box's width for the next draw, read now: a page drawing several plots reads them all
  // first (one layout of the page), since a plot's width read after another plot was redrawn
  // lays the page out again, once per plot; redrawing a plot does not change another's width
  measure() {
    this.measured = this.svg.clientWidth;
  }

  // data: {series: [{x, y, color, dash, width, label, dots}], bands: [[x0, x1, color]],
  //        xlim: [a, b], ylim: [a, b], hlines: [{y, color, dash}]}
  draw(data) {
    const svg = this.svg;
    const boxWidth = this.measured ?? svg.clientWidth; // measure()'s, once, else read here
    this.measured = undefined;
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    // the drawing's units are the box's pixels: text and lines keep their shape at any width
    this.width = Math.max(200, Math.round(boxWidth || this.width));
    svg.setAttribute("viewBox", `0 0 ${this.width} ${this.height}`);
    const { l, r, t, b } = this.m;
    const W = this.width - l - r;
    const H = this.height - t - b;
    const xlog = this.opts.xlog;
    const ylog = this.opts.ylog;
    const fx = xlog ? (v) => Math.log10(v) : (v) => v;
    const fy = ylog ? (v) => Math.log10(v) : (v) => v;
    let [x0, x1] = data.xlim || this._range(data.series, "x", xlog);
    let [y0, y1] = data.ylim || this._range(data.series, "y", ylog, data.xlim);
    if (xlog && !(x0 > 0 && isFinite(x0) && x1 > 0 && isFinite(x1))) [x0, x1] = [1, 100];
    if (!(x1 > x0)) x1 = xlog ? x0 * 10 : x0 + 1;
    if (ylog && !(y0 > 0 && isFinite(y0) && y1 > 0 && isFinite(y1))) [y0, y1] = [1, 100];
    if (!(y1 > y0)) {
      if (ylog) {
        y0 /= 10;
        y1 *= 10;
      } else {
        y0 -= 1;
        y1 += 1;
      }
    }
    const X0 = fx(x0);
    const X1 = fx(x1);
    const Y0 = fy(y0);
    const Y1 = fy(y1);
    const sx = (v) => l + ((fx(v) - X0) / (X1 - X0)) * W;
    const sy = (v) => t + (1 - (fy(v) - Y0) / (Y1 - Y0)) * H;
    svgEl("rect", { x: l, y: t, width: W, height: H, class: "frame" }, svg);
    for (const [a, bb, color] of data.bands || []) {
      const xa = Math.max(l, sx(Math.max(a, x0)));
      const xb = Math.min(l + W, sx(Math.min(bb, x1)));
      if (xb > xa) svgEl("rect", { x: xa, y: t, width: xb - xa, height: H, fill: color || "#d8f0d8" }, svg);
    }
    // grid and ticks
    const g = svgEl("g", { class: "axes" }, svg);
    for (const k of tickValues(x0, x1, xlog, 6)) {
      const px = sx(k.v);
      svgEl("line", { x1: px, x2: px, y1: t, y2: t + H, class: k.major ? "grid major" : "grid" }, g);
      svgEl("text", { x: px, y: t + H + 13, class: "tick", "text-anchor": "middle" }, g).textContent = k.label;
    }
    for (const k of tickValues(y0, y1, ylog, 5)) {
      const py = sy(k.v);
      svgEl("line", { x1: l, x2: l + W, y1: py, y2: py, class: k.major ? "grid major" : "grid" }, g);
      svgEl("text", { x: l - 4, y: py + 3, class: "tick", "text-anchor": "end" }, g).textContent = k.label;
    }
    for (const h of data.hlines || []) {
      const py = sy(h.y);
      if (py >= t && py <= t + H) {
        svgEl("line", { x1: l, x2: l + W, y1: py, y2: py, stroke: h.color || "#888", "stroke-dasharray": h.dash || "4 3" }, svg);
      }
    }
    // series, clipped to the frame
    const clipId = "clip" + Math.random().toString(36).slice(2);
    const clip = svgEl("clipPath", { id: clipId }, svg);
    svgEl("rect", { x: l, y: t, width: W, height: H }, clip);
    const sg = svgEl("g", { "clip-path": `url(#${clipId})` }, svg);
    for (const s of data.series) {
      if (!s || !s.x) continue;
      if (s.dots) {
        let d = "";
        let n = 0;
        for (let i = 0; i < s.x.length; i++) {
          const xv = s.x[i];
          const yv = s.y[i];
          if (xv === null || yv === null || (xlog && xv <= 0) || (ylog && yv <= 0)) continue;
          const px = sx(xv);
          const py = sy(yv);
          d += `M${px.toFixed(1)} ${py.toFixed(1)}h0.01`;
          n++;
        }
        svgEl("path", { d, "data-points": n, "data-label": s.label || "", stroke: s.color, "stroke-width": s.width || 3, "stroke-linecap": "round", fill: "none", opacity: s.opacity || 0.55 }, sg);
        continue;
      }
      let d = "";
      let pen = false;
      for (let i = 0; i < s.x.length; i++) {
        const xv = s.x[i];
        const yv = s.y[i];
        if (xv === null || yv === null || (xlog && xv <= 0) || (ylog && yv <= 0)) {
          pen = false;
          continue;
        }
        d += (pen ? "L" : "M") + sx(xv).toFixed(1) + " " + sy(yv).toFixed(1);
        pen = true;
      }
      const attrs = { d, stroke: s.color, "stroke-width": s.width || 1.6, fill: "none" };
      if (s.dash) attrs["stroke-dasharray"] = s.dash;
      svgEl("path", attrs, sg);
    }
    // labels and legend
    const title = svgEl("text", { x: l, y: 13, class: "title" }, svg);
    title.textContent = this.opts.title || "";
    const xl = svgEl("text", { x: l + W, y: this.height - 4, class: "label", "text-anchor": "end" }, svg);
    xl.textContent = this.opts.xlabel || "";
    const yl = svgEl("text", { x: 11, y: t + H / 2, class: "label", "text-anchor": "middle", transform: `rotate(-90 11 ${t + H / 2})` }, svg);
    yl.textContent = this.opts.ylabel || "";
    let lx = l + W - 4;
    const legend = data.series.filter((s) => s && s.label).reverse();
    for (const s of legend) {
      const tx = svgEl("text", { x: lx, y: 26, class: "legend", "text-anchor": "end" }, svg);
      tx.textContent = s.label;
      const w = 6.2 * s.label.length;
      const ly = svgEl("line", { x1: lx - w - 18, x2: lx - w - 4, y1: 22, y2: 22, stroke: s.color, "stroke-width": s.dots ? 4 : 2 }, svg);
      if (s.dash) ly.setAttribute("stroke-dasharray", s.dash);
      lx -= w + 26;
    }
  }

  _range(series, key, log, xlim) {
    let lo = Infinity;
    let hi = -Infinity;
    for (const s of series) {
      if (!s || !s[key]) continue;
      const v = s[key];
      for (let i = 0; i < v.length; i++) {
        const a = v[i];
        if (a === null || (log && a <= 0)) continue;
        if (xlim && key === "y" && (s.x[i] < xlim[0] || s.x[i] > xlim[1])) continue;
        if (a < lo) lo = a;
        if (a > hi) hi = a;
      }
    }
    if (!isFinite(lo)) return log ? [1, 100] : [0, 1];
    if (log) return [lo, hi];
    const pad = 0.06 * (hi - lo || Math.abs(hi) || 1);
    return [lo - pad, hi + pad];
  }
}

window.Plot = Plot;
