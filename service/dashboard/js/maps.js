// Where the stable configurations are: the pairwise stability maps, the recommended region
// (verified box and checks) and the Sobol' indices, drawn from the summary's maps,
// recommended_region and sensitivity blocks.

import { fmt, frame, h, s } from "./svg.js";
import { pct } from "./util.js";

// Stable share 0..1 -> red (0) .. yellow .. green (1).
function shareColour(v) {
  const hue = Math.round(120 * Math.max(0, Math.min(1, v)));
  return `hsl(${hue}, 70%, 45%)`;
}

// One map: the cells coloured by stable share (grey: empty), the stable points on top and the
// region's box in red. One <g class="map-cells"> per pair.
export function stabilityMap(pair, params, points, box) {
  const px = params[pair.x];
  const py = params[pair.y];
  const f = frame({ width: 300, height: 260,
    x: { kind: px.scale === "log" ? "log" : "linear", domain: [px.low, px.high] },
    y: { kind: py.scale === "log" ? "log" : "linear", domain: [py.low, py.high] },
    xlabel: `${pair.x} (pu)`, ylabel: `${pair.y} (pu)`, title: `${pair.y} vs ${pair.x}`,
    cls: "map" });
  const cells = s("g", { class: "map-cells", "data-pair": `${pair.x}|${pair.y}` });
  pair.n.forEach((row, iy) => row.forEach((n, ix) => {
    const x0 = f.x(px.edges[ix]);
    const x1 = f.x(px.edges[ix + 1]);
    const y0 = f.y(py.edges[iy + 1]);
    const y1 = f.y(py.edges[iy]);
    const share = pair.share[iy][ix];
    cells.append(s("rect", { x: x0, y: y0, width: Math.max(0.5, x1 - x0),
      height: Math.max(0.5, y1 - y0), class: n ? "map-cell" : "map-cell empty",
      fill: n ? shareColour(share) : "#d9d9d9" },
    s("title", {}, n ? `${pair.stable[iy][ix]}/${n} stable (${fmt(100 * share, 3)} %)`
      : "no realisation")));
  }));
  f.plot.append(cells);
  const dots = s("g", { class: "map-points" });
  const xs = points[pair.x] || [];
  const ys = points[pair.y] || [];
  for (let i = 0; i < xs.length; i += 1) {
    dots.append(s("circle", { cx: f.x(xs[i]), cy: f.y(ys[i]), r: 1.4, class: "map-point" }));
  }
  f.plot.append(dots);
  if (box && box[pair.x] && box[pair.y]) {
    const [xa, xb] = box[pair.x];
    const [ya, yb] = box[pair.y];
    f.plot.append(s("rect", { x: f.x(xa), y: f.y(yb), width: f.x(xb) - f.x(xa),
      height: f.y(ya) - f.y(yb), class: "map-region" }));
  }
  return h("figure", { class: "chart-box" }, f.svg);
}

export function regionBox(region) {
  if (!region) return null;
  if (region.verified) return region.verified.bounds;
  return region.boxes && region.boxes.length ? region.boxes[0].bounds : null;
}

function boundsTable(bounds) {
  return h("table", { class: "region-table responsive" },
    h("thead", {}, h("tr", {}, ["parameter", "low (pu)", "high (pu)"].map((t) => h("th", {}, t)))),
    h("tbody", {}, Object.entries(bounds).map(([p, [lo, hi]]) => h("tr", { "data-param": p },
      h("td", { "data-label": "parameter" }, p), h("td", { "data-label": "low" }, fmt(lo, 4)),
      h("td", { "data-label": "high" }, fmt(hi, 4))))));
}

// The recommended region: the verified box with its verified share, else the candidate.
export function regionPanel(region) {
  if (!region) return h("p", { class: "muted" }, "no region yet");
  const target = pct(region.target, 0);
  const v = region.verified;
  if (v) {
    return h("div", { class: "region", "data-verified": "true" },
      h("p", {}, `Verified on ${v.n} fresh realisations drawn inside it (campaign `,
        h("a", { href: `#/campaign/${v.campaign}` }, v.campaign.slice(0, 8)), "): ",
      h("strong", { id: "region-share" }, pct(v.share, 1)), ` stable (95 % CI ${pct(v.ci_low, 1)}`
        + ` – ${pct(v.ci_high, 1)}; target ${target}), best mu_ts ${fmt(v.best_mu_ts, 3)}.`),
      boundsTable(v.bounds));
  }
  if (!region.found) {
    return h("p", { class: "muted" }, `No box reaches a stable share of ${target} yet.`);
  }
  const b = region.boxes[0];
  return h("div", { class: "region", "data-verified": "false" },
    h("p", {}, `Candidate (not verified yet: gsc campaign verify): ${b.stable} stable of ${b.n}`
      + ` (${pct(b.share, 1)}; CI ${pct(b.ci_low, 1)} – ${pct(b.ci_high, 1)}).`),
    boundsTable(b.bounds));
}

// Sobol' indices: first-order and total per parameter with their intervals, per output.
export function sensitivityPanel(sens) {
  if (!sens || !sens.available) {
    return h("p", { class: "muted" }, sens ? sens.reason : "no sensitivity data");
  }
  const charts = Object.entries(sens.outputs).map(([name, out]) => {
    const names = sens.parameters;
    const f = frame({ width: 360, height: 220, x: { domain: [0, names.length], ticks: 1 },
      y: { domain: [-0.2, 1.2] }, xlabel: "parameter", ylabel: "Sobol' index (–)",
      title: name === "stable" ? "verdict (stable = 1)" : "log10(mu_ts)", cls: "sobol" });
    names.forEach((p, i) => {
      const idx = out.indices[p];
      [["first", 0.15, "sobol-first"], ["total", 0.5, "sobol-total"]].forEach(([k, off, cls]) => {
        const x0 = f.x(i + off);
        const x1 = f.x(i + off + 0.32);
        const v = idx[k];
        const [lo, hi] = idx[`${k}_ci`];
        f.plot.append(s("rect", { x: x0, y: Math.min(f.y(v), f.y(0)), width: x1 - x0,
          height: Math.abs(f.y(0) - f.y(v)), class: cls },
        s("title", {}, `${p} ${k}: ${fmt(v, 3)} [${fmt(lo, 3)}, ${fmt(hi, 3)}]`)));
        const xm = (x0 + x1) / 2;
        f.plot.append(s("line", { x1: xm, x2: xm, y1: f.y(lo), y2: f.y(hi), class: "ci" }));
      });
      f.plot.append(s("text", { x: f.x(i + 0.5), y: f.H - f.m.bottom + 13, class: "tick",
        "text-anchor": "middle" }, p));
    });
    return h("figure", { class: "chart-box" }, f.svg);
  });
  return h("div", {}, h("div", { class: "chart-grid" }, charts),
    h("p", { class: "muted small" }, `Saltelli design, ${sens.n_base} base points; bars: first`
      + " order (light) and total (dark), whiskers: 95 % bootstrap intervals."));
}
