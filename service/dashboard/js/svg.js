// Small drawing kit: HTML and SVG element builders, linear and log10 scales with ticks, and a
// plot frame with axes. Charts are SVG with a viewBox, so they scale to their container.

// The SVG namespace is an XML identifier, never fetched.
const SVG_NS = "http://www.w3.org/2000/svg";

export function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(node.dataset, v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

export function s(tag, attrs = {}, ...children) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null) continue;
    if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

export const PALETTE = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2",
  "#ca8a04", "#db2777"];

export function fmt(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

function niceStep(span, count) {
  const raw = span / Math.max(count, 1);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const norm = raw / mag;
  const nice = norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10;
  return nice * mag;
}

// A scale from domain [d0, d1] to range [r0, r1]; kind "linear" or "log" (log10).
export function scale(kind, domain, range) {
  let [d0, d1] = domain;
  if (kind === "log") {
    d0 = Math.max(d0, 1e-300);
    d1 = Math.max(d1, d0 * 10);
  } else if (d0 === d1) {
    d0 -= 1;
    d1 += 1;
  }
  const [r0, r1] = range;
  const t = kind === "log" ? Math.log10 : (v) => v;
  const a = t(d0);
  const b = t(d1);
  const f = (v) => r0 + ((t(v) - a) / (b - a || 1)) * (r1 - r0);
  f.kind = kind;
  f.domain = [d0, d1];
  f.range = range;
  // Tick labels: decades for log scales, as many decimals as the step needs for linear ones.
  f.tickFormat = (count = 5) => {
    if (kind === "log") return (v) => fmt(v, 2);
    const step = niceStep(d1 - d0, count);
    const decimals = Math.max(0, Math.min(8, -Math.floor(Math.log10(step) + 1e-9)));
    const big = Math.max(Math.abs(d0), Math.abs(d1)) >= 1e5;
    return (v) => (big ? v.toExponential(1) : v.toFixed(decimals));
  };
  f.ticks = (count = 5) => {
    if (kind === "log") {
      const lo = Math.ceil(Math.log10(d0) - 1e-9);
      const hi = Math.floor(Math.log10(d1) + 1e-9);
      const every = Math.max(1, Math.ceil((hi - lo + 1) / (count + 1)));
      const out = [];
      for (let e = lo; e <= hi; e += every) out.push(10 ** e);
      return out;
    }
    const step = niceStep(d1 - d0, count);
    const out = [];
    for (let v = Math.ceil(d0 / step) * step; v <= d1 + step * 1e-9; v += step) {
      out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    }
    return out;
  };
  return f;
}

// Finite extent of values (optionally > 0 only), padded; fallback when empty.
export function extent(values, { positive = false, pad = 0.05, fallback = [0, 1] } = {}) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (v === null || v === undefined || !Number.isFinite(v) || (positive && v <= 0)) continue;
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  if (lo === Infinity) return fallback;
  if (positive) {
    if (lo === hi) return [lo / 2, hi * 2];
    const r = Math.log10(hi / lo) * pad;
    return [lo / 10 ** r, hi * 10 ** r];
  }
  if (lo === hi) return [lo - 1, hi + 1];
  const r = (hi - lo) * pad;
  return [lo - r, hi + r];
}

// An SVG plot frame: returns {svg, plot, x, y, W, H, m}. Axes, ticks, grid and labels drawn.
export function frame({
  width = 420, height = 240, x, y, xlabel = "", ylabel = "", title = "", cls = "",
  m = { top: title ? 24 : 10, right: 12, bottom: 38, left: 52 },
}) {
  const W = width;
  const H = height;
  const xs = scale(x.kind || "linear", x.domain, [m.left, W - m.right]);
  const ys = scale(y.kind || "linear", y.domain, [H - m.bottom, m.top]);
  const svg = s("svg", { viewBox: `0 0 ${W} ${H}`, class: `chart ${cls}`, role: "img",
    "aria-label": title || ylabel });
  if (title) svg.append(s("text", { x: m.left, y: 15, class: "chart-title" }, title));
  const axes = s("g", { class: "axes" });
  const xf = xs.tickFormat(x.ticks || 5);
  const yf = ys.tickFormat(y.ticks || 4);
  for (const v of xs.ticks(x.ticks || 5)) {
    const px = xs(v);
    axes.append(s("line", { x1: px, x2: px, y1: m.top, y2: H - m.bottom, class: "grid" }));
    axes.append(s("text", { x: px, y: H - m.bottom + 13, class: "tick", "text-anchor": "middle" },
      xf(v)));
  }
  for (const v of ys.ticks(y.ticks || 4)) {
    const py = ys(v);
    axes.append(s("line", { x1: m.left, x2: W - m.right, y1: py, y2: py, class: "grid" }));
    axes.append(s("text", { x: m.left - 4, y: py + 3, class: "tick", "text-anchor": "end" },
      yf(v)));
  }
  axes.append(s("rect", { x: m.left, y: m.top, width: W - m.left - m.right,
    height: H - m.top - m.bottom, class: "plot-border" }));
  axes.append(s("text", { x: (m.left + W - m.right) / 2, y: H - 6, class: "axis-label",
    "text-anchor": "middle" }, xlabel));
  axes.append(s("text", { x: 12, y: (m.top + H - m.bottom) / 2, class: "axis-label",
    "text-anchor": "middle", transform: `rotate(-90 12 ${(m.top + H - m.bottom) / 2})` }, ylabel));
  svg.append(axes);
  const clipId = `clip-${Math.random().toString(36).slice(2)}`;
  svg.append(s("clipPath", { id: clipId }, s("rect", { x: m.left, y: m.top,
    width: W - m.left - m.right, height: H - m.top - m.bottom })));
  const plot = s("g", { class: "plot", "clip-path": `url(#${clipId})` });
  svg.append(plot);
  return { svg, plot, x: xs, y: ys, W, H, m };
}

export function legend(items) {
  return h("div", { class: "legend" }, items.map(([label, color, cls]) =>
    h("span", { class: `legend-item ${cls || ""}` },
      h("span", { class: "swatch", style: `background:${color}` }), label)));
}
