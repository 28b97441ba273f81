// The dashboard's charts, drawn from the API's JSON with svg.js.

import { PALETTE, extent, fmt, frame, h, legend, s } from "./svg.js";

const STABLE = "#2563eb";
const UNSTABLE = "#dc2626";
const TOP = "#f59e0b";

function xDomain(info) {
  const lows = info.bins.map((b) => b.low);
  const highs = info.bins.map((b) => b.high);
  const lo = info.low ?? Math.min(...lows);
  const hi = info.high ?? Math.max(...highs);
  return [lo, hi];
}

// Unstable rate per bin of one parameter: bars, the confidence band as whiskers and a shaded
// band, the recommended ranges shaded green. One <g class="bar-group"> per parameter.
export function rateChart(name, info) {
  const kind = info.scale === "log" ? "log" : "linear";
  const f = frame({ x: { kind, domain: xDomain(info) }, y: { domain: [0, 1] },
    xlabel: name, ylabel: "unstable rate", title: name, cls: "rate" });
  const rec = s("g", { class: "recommended" });
  for (const [lo, hi] of info.recommended || []) {
    rec.append(s("rect", { x: f.x(lo), y: f.m.top, width: Math.max(1, f.x(hi) - f.x(lo)),
      height: f.H - f.m.top - f.m.bottom, class: "rec-range" }));
  }
  f.plot.append(rec);
  const group = s("g", { class: "bar-group", "data-param": name });
  const band = [];
  for (const b of info.bins) {
    const x0 = f.x(b.low);
    const x1 = f.x(b.high);
    const title = s("title", {}, `${fmt(b.low)} – ${fmt(b.high)}: ${b.unstable}/${b.n} unstable`
      + (b.rate === null ? "" : ` (${fmt(100 * b.rate, 3)} %, CI ${fmt(100 * b.ci_low, 3)}–`
      + `${fmt(100 * b.ci_high, 3)} %)`));
    if (b.rate === null) {
      group.append(s("rect", { x: x0 + 0.5, y: f.m.top, width: Math.max(0.5, x1 - x0 - 1),
        height: f.H - f.m.top - f.m.bottom, class: "bar-empty" }, title));
      continue;
    }
    group.append(s("rect", { x: x0 + 0.5, y: f.y(b.rate), width: Math.max(0.5, x1 - x0 - 1),
      height: f.y(0) - f.y(b.rate), class: "bar", "data-n": b.n }, title));
    const xm = (x0 + x1) / 2;
    group.append(s("line", { x1: xm, x2: xm, y1: f.y(b.ci_low), y2: f.y(b.ci_high),
      class: "ci" }));
    band.push([x0, x1, b.ci_low, b.ci_high]);
  }
  if (band.length) {
    const upper = band.flatMap(([x0, x1, , hi]) => [`${x0},${f.y(hi)}`, `${x1},${f.y(hi)}`]);
    const lower = band.slice().reverse()
      .flatMap(([x0, x1, lo]) => [`${x1},${f.y(lo)}`, `${x0},${f.y(lo)}`]);
    f.plot.append(s("polygon", { points: [...upper, ...lower].join(" "), class: "ci-band" }));
  }
  f.plot.append(group);
  return h("figure", { class: "chart-box" }, f.svg);
}

// mu_ts against one parameter: stable and unstable points, the top-N highlighted and ranked.
// onPick(index) is called when a point is clicked.
export function scatterChart(name, kind, points, top, onPick) {
  const xsv = points.columns[name] || [];
  const mu = points.columns.mu_ts || [];
  const idx = points.columns.index || [];
  const stable = points.columns.stable || [];
  const topX = top.map((t) => t[name]);
  const topY = top.map((t) => t.mu_ts);
  const positive = [...mu, ...topY].every((v) => v === null || v > 0);
  const ykind = positive ? "log" : "linear";
  const xd = extent([...xsv, ...topX], { positive: kind === "log" });
  const yd = extent([...mu, ...topY], { positive });
  const f = frame({ x: { kind, domain: xd }, y: { kind: ykind, domain: yd }, xlabel: name,
    ylabel: "mu_ts", title: `mu_ts vs ${name}`, cls: "scatter" });
  const pts = s("g", { class: "points" });
  const strip = f.m.top + 4; // rows without mu_ts (not simulated, or a numerical failure)
  for (let i = 0; i < xsv.length; i++) {
    const x = xsv[i];
    const y = mu[i];
    if (x === null || (kind === "log" && x <= 0) || (ykind === "log" && y !== null && y <= 0)) {
      continue;
    }
    const ok = stable[i] === true;
    if (y === null) {
      pts.append(s("rect", { x: f.x(x) - 1.5, y: strip - 3, width: 3, height: 6,
        class: "pt pt-nomu", "data-index": idx[i], onclick: () => onPick(idx[i]) },
      s("title", {}, `#${idx[i]} ${name}=${fmt(x)}: no mu_ts (${points.columns
        .failure_reason[i] || "?"})`)));
      continue;
    }
    pts.append(s("circle", { cx: f.x(x), cy: f.y(y), r: 2.2,
      class: `pt ${ok ? "pt-stable" : "pt-unstable"}`, "data-index": idx[i],
      onclick: () => onPick(idx[i]) }, s("title", {}, `#${idx[i]} ${name}=${fmt(x)} `
      + `mu_ts=${fmt(y)} ${ok ? "stable" : "unstable"}`)));
  }
  f.plot.append(pts);
  const tops = s("g", { class: "top-points" });
  top.forEach((t) => {
    if (t[name] === null || t.mu_ts === null) return;
    const cx = f.x(t[name]);
    const cy = f.y(t.mu_ts);
    tops.append(s("circle", { cx, cy, r: 5, class: "pt pt-top", "data-index": t.index,
      onclick: () => onPick(t.index) }, s("title", {}, `rank ${t.rank}: #${t.index}`)));
    tops.append(s("text", { x: cx + 6, y: cy - 5, class: "rank-label" }, t.rank));
  });
  f.plot.append(tops);
  return h("figure", { class: "chart-box" }, f.svg);
}

export function scatterLegend() {
  return legend([["stable", STABLE], ["unstable", UNSTABLE], ["top-N (lowest mu_ts)", TOP],
    ["no mu_ts (top strip: not simulated or failed)", "#9ca3af"]]);
}

// Unstable realisations per criterion (one may fail several): horizontal bars.
export function criterionChart(byCriterion, unstable) {
  const names = Object.keys(byCriterion);
  const max = Math.max(1, ...Object.values(byCriterion));
  const rows = names.map((n) => {
    const v = byCriterion[n];
    return h("div", { class: "crit-row", "data-criterion": n },
      h("span", { class: "crit-name" }, n),
      h("span", { class: "crit-bar-wrap" },
        h("span", { class: "crit-bar", style: `width:${(100 * v) / max}%` })),
      h("span", { class: "crit-value" },
        `${v}${unstable ? ` (${fmt((100 * v) / unstable, 3)} %)` : ""}`));
  });
  return h("div", { class: "criteria" }, rows);
}

// Time series: one polyline per entry of series ({label: values}) against t.
export function lineChart(t, series, { ylabel = "", title = "" } = {}) {
  const all = Object.values(series).flat();
  const f = frame({ width: 480, height: 240, x: { domain: extent(t, { pad: 0 }) },
    y: { domain: extent(all) }, xlabel: "t (s)", ylabel, title, cls: "lines" });
  const labels = Object.keys(series);
  labels.forEach((label, k) => {
    const ys = series[label];
    const pts = [];
    for (let i = 0; i < t.length; i++) {
      if (ys[i] !== null && Number.isFinite(ys[i])) pts.push(`${f.x(t[i])},${f.y(ys[i])}`);
    }
    f.plot.append(s("polyline", { points: pts.join(" "), class: "series",
      stroke: PALETTE[k % PALETTE.length], "data-label": label }));
  });
  return h("figure", { class: "chart-box" }, f.svg,
    legend(labels.map((l, k) => [l, PALETTE[k % PALETTE.length]])));
}

// Eigenvalues in the complex plane with the bounds of the stability criteria: Re = 0, and
// the T_min bounds Re = -1/T_min and Im = +-2 pi/T_min. full: the axes include the bounds.
export function eigenChart(eig, bounds, { full = true } = {}) {
  const re = eig.re;
  const im = eig.im;
  const xd = full
    ? extent([...re, bounds.re_min * 1.15, 0], { pad: 0.04 })
    : extent([...re, 0], { pad: 0.08 });
  const yd = full
    ? extent([...im, bounds.im_max * 1.15, -bounds.im_max * 1.15], { pad: 0.02 })
    : extent([...im, 0], { pad: 0.08 });
  const f = frame({ width: 420, height: 280, x: { domain: xd }, y: { domain: yd },
    xlabel: "Re λ (1/s)", ylabel: "Im λ (1/s)", cls: "eigen",
    title: full ? "eigenvalues and the T_min bounds" : "eigenvalues near the origin" });
  const g = s("g", { class: "bounds" });
  const [y0, y1] = [f.y(yd[0]), f.y(yd[1])];
  const [x0, x1] = [f.x(xd[0]), f.x(xd[1])];
  g.append(s("line", { x1: f.x(0), x2: f.x(0), y1: y0, y2: y1, class: "bound-zero" }));
  g.append(s("line", { x1: f.x(bounds.re_min), x2: f.x(bounds.re_min), y1: y0, y2: y1,
    class: "bound-tmin", "data-bound": "re_min" }));
  for (const sign of [1, -1]) {
    const py = f.y(sign * bounds.im_max);
    g.append(s("line", { x1: x0, x2: x1, y1: py, y2: py, class: "bound-tmin",
      "data-bound": sign > 0 ? "im_max" : "im_min" }));
  }
  f.plot.append(g);
  const pts = s("g", { class: "eigs" });
  for (let i = 0; i < re.length; i++) {
    const bad = re[i] >= 0 || re[i] <= bounds.re_min || Math.abs(im[i]) >= bounds.im_max;
    pts.append(s("circle", { cx: f.x(re[i]), cy: f.y(im[i]), r: 3,
      class: `eig ${bad ? "eig-bad" : ""}` }, s("title", {}, `${fmt(re[i], 4)} ${im[i] < 0
      ? "−" : "+"} ${fmt(Math.abs(im[i]), 4)}j`)));
  }
  f.plot.append(pts);
  return h("figure", { class: "chart-box" }, f.svg);
}

export function eigenLegend(tMin) {
  return legend([["eigenvalue", "#111827"], ["outside a bound", UNSTABLE],
    [`T_min = ${tMin} s bounds`, TOP], ["Re λ = 0", "#6b7280"]]);
}

// Compare: unstable rate per bin of several campaigns on shared axes (step lines and bands).
export function rateCompareChart(name, series) {
  const kind = series.some((c) => c.info.scale === "log") ? "log" : "linear";
  const lows = series.map((c) => xDomain(c.info)[0]);
  const highs = series.map((c) => xDomain(c.info)[1]);
  const f = frame({ x: { kind, domain: [Math.min(...lows), Math.max(...highs)] },
    y: { domain: [0, 1] }, xlabel: name, ylabel: "unstable rate", title: name,
    cls: "rate-compare" });
  const group = s("g", { class: "bar-group", "data-param": name });
  series.forEach((c) => {
    // runs of non-empty bins, each drawn as a step line over its confidence band
    const runs = [[]];
    for (const b of c.info.bins) {
      if (b.rate === null) runs.push([]);
      else runs[runs.length - 1].push(b);
    }
    for (const bins of runs.filter((r) => r.length)) {
      const line = bins.flatMap((b) => [`${f.x(b.low)},${f.y(b.rate)}`,
        `${f.x(b.high)},${f.y(b.rate)}`]);
      const upper = bins.flatMap((b) => [`${f.x(b.low)},${f.y(b.ci_high)}`,
        `${f.x(b.high)},${f.y(b.ci_high)}`]);
      const lower = bins.slice().reverse().flatMap((b) => [`${f.x(b.high)},${f.y(b.ci_low)}`,
        `${f.x(b.low)},${f.y(b.ci_low)}`]);
      group.append(s("polygon", { points: [...upper, ...lower].join(" "), fill: c.color,
        class: "ci-band-compare" }));
      group.append(s("polyline", { points: line.join(" "), stroke: c.color, class: "series",
        "data-campaign": c.id }));
    }
  });
  f.plot.append(group);
  return h("figure", { class: "chart-box" }, f.svg);
}

// Compare: mu_ts distributions (density per log10 bin) of several campaigns, shared axes.
export function muCompareChart(series, nbins = 30, chartWidth = 760) {
  const all = series.flatMap((c) => c.values).filter((v) => v !== null && v > 0);
  const [lo, hi] = extent(all, { positive: true, pad: 0.01, fallback: [1e-3, 1] });
  const a = Math.log10(lo);
  const b = Math.log10(hi);
  const width = (b - a) / nbins;
  const hist = series.map((c) => {
    const counts = new Array(nbins).fill(0);
    let n = 0;
    for (const v of c.values) {
      if (v === null || !(v > 0)) continue;
      const k = Math.min(nbins - 1, Math.max(0, Math.floor((Math.log10(v) - a) / width)));
      counts[k] += 1;
      n += 1;
    }
    return counts.map((k) => (n ? k / n / width : 0));
  });
  const ymax = Math.max(0.01, ...hist.flat());
  const f = frame({ width: chartWidth, height: chartWidth > 500 ? 300 : 260,
    x: { kind: "log", domain: [lo, hi] },
    y: { domain: [0, ymax * 1.08] }, xlabel: "mu_ts", ylabel: "density (per decade)",
    title: "mu_ts distribution (stable realisations)", cls: "mu-compare" });
  series.forEach((c, k) => {
    const pts = [];
    hist[k].forEach((d, i) => {
      const x0 = f.x(10 ** (a + i * width));
      const x1 = f.x(10 ** (a + (i + 1) * width));
      pts.push(`${x0},${f.y(d)}`, `${x1},${f.y(d)}`);
    });
    f.plot.append(s("polyline", { points: pts.join(" "), stroke: c.color, class: "series hist",
      "data-campaign": c.id }));
  });
  return h("figure", { class: "chart-box wide" }, f.svg);
}
