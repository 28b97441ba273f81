// Realisation view: re-simulate one stored realisation on demand and show the centre-of-inertia
// frequency, the internal frequency and terminal voltage of the converters (IBRs; the 12
// largest on a large grid), and its eigenvalues in the complex plane with the T_min bounds.

import { get } from "./api.js";
import { eigenChart, eigenLegend, lineChart } from "./charts.js";
import { fmt, h } from "./svg.js";
import { errorBox } from "./util.js";

function busSeries(map) {
  return Object.fromEntries(Object.entries(map).map(([bus, v]) => [`bus ${bus}`, v]));
}

function shownTitle(r) {
  const shown = Object.keys(r.omega).length;
  return shown < r.converters_total
    ? `Internal frequency ω (the ${shown} largest of ${r.converters_total} converters)`
    : "Internal frequency ω";
}

export function render(root, { id, index }) {
  const body = h("div", { class: "realisation-body" },
    h("p", { class: "muted", id: "resim-status" }, `re-simulating realisation #${index}…`));
  root.append(h("section", { class: "page realisation-page", "data-index": index },
    h("p", {}, h("a", { href: `#/campaign/${id}` }, "← campaign")),
    h("h1", {}, `Realisation #${index}`), body));
  let alive = true;
  const started = performance.now();
  get(`/campaigns/${id}/realisations/${index}`).then((r) => {
    if (!alive) return;
    const took = (performance.now() - started) / 1000;
    const cfg = r.configuration;
    const stored = r.stored;
    const params = Object.entries(cfg).filter(([k]) => !["index", "mu_ts", "stable"].includes(k));
    const verdict = cfg.stable ? "stable" : `unstable (${stored.failure_reason || "?"})`;
    body.replaceChildren(
      h("dl", { class: "facts" },
        h("dt", {}, "verdict (re-simulated)"),
        h("dd", { id: "resim-verdict", class: cfg.stable ? "ok" : "bad" }, verdict),
        h("dt", {}, "mu_ts"), h("dd", {}, fmt(cfg.mu_ts, 4)),
        h("dt", {}, "stored verdict"), h("dd", {}, stored.stable ? "stable" : "unstable"),
        params.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, fmt(v, 4))]),
        h("dt", {}, "T_min"), h("dd", {}, `${r.t_min} s`),
        h("dt", {}, "answered in"), h("dd", {}, `${took.toFixed(1)} s (cached after the first)`)),
      h("section", { class: "panel traj-coi" }, h("h2", {}, "Centre-of-inertia frequency"),
        lineChart(r.t, { "ω CoI": r.omega_coi }, { ylabel: "ω_CoI (pu)" })),
      h("div", { class: "chart-grid two" },
        h("section", { class: "panel traj-omega" }, h("h2", {}, shownTitle(r)),
          lineChart(r.t, busSeries(r.omega), { ylabel: "ω (pu)" })),
        h("section", { class: "panel traj-v" }, h("h2", {}, "Terminal voltage"),
          lineChart(r.t, busSeries(r.v), { ylabel: "|v| (pu)" }))),
      h("section", { class: "panel eigen-panel" }, h("h2", {},
        `Eigenvalues (${r.eigenvalues.re.length} modes)`), eigenLegend(r.t_min),
      h("div", { class: "chart-grid two" },
        eigenChart(r.eigenvalues, r.bounds, { full: true }),
        eigenChart(r.eigenvalues, r.bounds, { full: false }))));
    root.querySelector(".realisation-page").dataset.ready = "true";
  }).catch((err) => body.replaceChildren(errorBox(err)));
  return () => { alive = false; };
}
