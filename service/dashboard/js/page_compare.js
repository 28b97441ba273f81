// Compare: two or more campaigns side by side, the unstable rate per bin of every parameter
// and the mu_ts distributions, on shared axes.

import { get } from "./api.js";
import { muCompareChart, rateCompareChart } from "./charts.js";
import { PALETTE, h, legend } from "./svg.js";
import { errorBox, pct } from "./util.js";

export function render(root, { query }) {
  const chosen = new Set((query.get("ids") || "").split(",").filter(Boolean));
  const picker = h("div", { class: "picker" });
  const out = h("div", { class: "compare-out" });
  const go = h("button", { type: "button", class: "primary", id: "compare-go" }, "Compare");
  root.append(h("section", { class: "page compare-page" }, h("h1", {}, "Compare campaigns"),
    h("p", { class: "muted" }, "Pick two or more campaigns with finished chunks."), picker, go,
    out));

  go.addEventListener("click", () => {
    const ids = [...picker.querySelectorAll("input:checked")].map((i) => i.value);
    location.hash = `#/compare?ids=${ids.join(",")}`;
  });

  let alive = true;
  get("/campaigns", { limit: 200 }).then((page) => {
    if (!alive) return;
    const usable = page.items.filter((c) => c.counts.done > 0);
    picker.replaceChildren(...usable.map((c) => h("label", { class: "pick" },
      h("input", { type: "checkbox", value: c.id, checked: chosen.has(c.id) }),
      ` ${c.name} `, h("span", { class: "muted small" },
        `${c.id.slice(0, 8)} · ${c.state} · ${c.counts.done} done`))));
    if (!usable.length) picker.append(h("p", { class: "muted" }, "no campaign has results yet"));
  }).catch((err) => picker.replaceChildren(errorBox(err)));

  if (chosen.size) {
    out.append(h("p", { class: "muted" }, "loading…"));
    const ids = [...chosen];
    Promise.all(ids.map(async (id, k) => {
      const [c, summary, points] = await Promise.all([get(`/campaigns/${id}`),
        get(`/campaigns/${id}/summary`), get(`/campaigns/${id}/points`,
          { columns: "mu_ts", limit: 50000 })]);
      const mu = points.columns.mu_ts.filter((v, i) => points.columns.stable[i] === true);
      return { id, name: c.name, color: PALETTE[k % PALETTE.length], summary, values: mu };
    })).then((series) => {
      if (!alive) return;
      const names = [...new Set(series.flatMap((c) => Object.keys(c.summary.parameters)))];
      const rates = names.map((n) => rateCompareChart(n, series
        .filter((c) => c.summary.parameters[n])
        .map((c) => ({ ...c, info: c.summary.parameters[n] }))));
      out.replaceChildren(
        legend(series.map((c) => [`${c.name} (${c.id.slice(0, 8)}): unstable `
          + `${pct(c.summary.counts.unstable_rate)}`, c.color])),
        h("section", { class: "panel" }, h("h2", {}, "Unstable rate per bin (shared axes)"),
          h("div", { class: "chart-grid rate-compare-grid" }, rates)),
        h("section", { class: "panel" }, h("h2", {}, "mu_ts distributions"),
          muCompareChart(series, 30, window.innerWidth < 700 ? 420 : 760)));
      out.dataset.ready = "true";
    }).catch((err) => out.replaceChildren(errorBox(err)));
  }
  return () => { alive = false; };
}
