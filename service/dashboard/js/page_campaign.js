// Campaign page, live through the event stream: progress and counts, the unstable rate per
// parameter bin with confidence bands, mu_ts against each parameter with the top-N
// highlighted, the top-N table, recommended ranges, unstable realisations by criterion;
// cancel, the HTML report and the CSV/Parquet downloads.

import { API, follow, get, openWithKey, post } from "./api.js";
import {
  criterionChart, rateChart, scatterChart, scatterLegend,
} from "./charts.js";
import { regionBox, regionPanel, sensitivityPanel, stabilityMap } from "./maps.js";
import { fmt, h } from "./svg.js";
import {
  duration, errorBox, pct, progressBar, rate, stableShare, toast, updateProgressBar, when,
} from "./util.js";

const ENDED = ["completed", "failed", "cancelled"];
const SUMMARY_MS = 1000;
const POINTS_MS = 3000;

function throttle(fn, ms) {
  let last = 0;
  let timer = null;
  const run = () => {
    last = Date.now();
    timer = null;
    fn();
  };
  const call = (now = false) => {
    if (now) {
      clearTimeout(timer);
      run();
      return;
    }
    if (timer) return;
    timer = setTimeout(run, Math.max(0, ms - (Date.now() - last)));
  };
  call.cancel = () => clearTimeout(timer);
  return call;
}

function section(title, ...content) {
  return h("section", { class: "panel" }, h("h2", {}, title), ...content);
}

export function render(root, { id, query }) {
  const topN = Number(query.get("top") || 5);
  const head = h("div", { class: "campaign-head" });
  const bar = progressBar(0, "queued");
  const facts = h("dl", { class: "facts" });
  const actions = h("div", { class: "actions" });
  const message = h("div", {});
  const rateBox = h("div", { class: "rate-chart chart-grid" });
  const scatterBox = h("div", { class: "scatter-grid chart-grid" });
  const topBox = h("div", { class: "table-wrap" });
  const recBox = h("div", {});
  const critBox = h("div", {});
  const regionBoxEl = h("div", {});
  const mapsBox = h("div", { class: "map-grid chart-grid" });
  const sensBox = h("div", {});
  const liveNote = h("span", { class: "live muted small" });
  const waiting = () => h("p", { class: "muted placeholder" }, "waiting for the first chunk…");
  for (const box of [rateBox, scatterBox, topBox, recBox, critBox, regionBoxEl, mapsBox,
    sensBox]) box.append(waiting());
  const topSel = h("select", { id: "top-n", "aria-label": "top N" },
    [5, 10, 20, 50].map((n) => h("option", { value: n, selected: n === topN }, `top ${n}`)));
  topSel.addEventListener("change", () => {
    location.hash = `#/campaign/${id}?top=${topSel.value}`;
  });
  root.append(h("section", { class: "page campaign-page", "data-id": id },
    head, bar, facts, actions, message,
    section("Recommended region (joint box of the parameters)", regionBoxEl),
    section("Stability maps (stable share per cell; dots: stable realisations; red: region)",
      mapsBox),
    section("Unstable rate per parameter bin (95 % confidence band; green: recommended)",
      rateBox),
    section("mu_ts against each parameter (click a point to re-simulate it)", scatterLegend(),
      scatterBox),
    section(`Top ${topN} (stable, lowest mu_ts)`, topSel, topBox),
    section("Recommended ranges", recBox),
    section("Unstable realisations by criterion", critBox),
    section("Sensitivity (Sobol' indices)", sensBox)));

  let campaign = null;
  let summary = null;
  let points = null;
  let alive = true;
  const pick = (index) => { location.hash = `#/campaign/${id}/realisation/${index}`; };

  function drawHead(c) {
    head.replaceChildren(h("h1", {}, c.name, " ", h("span",
      { class: `badge state-${c.state}`, id: "campaign-state" }, c.state)),
    h("div", { class: "muted small mono" }, c.id), liveNote);
    updateProgressBar(bar, c.progress, c.state);
    const item = (k, v) => [h("dt", {}, k), h("dd", { "data-fact": k }, v)];
    facts.replaceChildren(
      ...item("done", `${c.counts.done} / ${c.counts.total}`),
      ...item("stable share", pct(stableShare(c))),
      ...item("unstable", String(c.counts.unstable)),
      ...item("numerical failures", `${c.counts.failed} (in unstable)`),
      ...item("chunks", `${c.chunks.done} / ${c.chunks.total}${c.chunks.failed
        ? ` (${c.chunks.failed} failed)` : ""}`),
      ...item("realisations/s", rate(c.realisations_per_s)),
      ...item("ETA", duration(c.eta_s)),
      ...item("created", when(c.created_at)),
      ...item("finished", when(c.finished_at)),
      ...(c.spec ? item("preset", c.spec.gsc.preset || "custom") : []));
    const link = (label, path, filename) => h("a", { class: "button", href: path,
      "data-link": label, "aria-disabled": c.counts.done ? null : "true", onclick: (ev) => {
        ev.preventDefault();
        if (!c.counts.done) return;
        openWithKey(path, filename).catch((err) => toast(err.describe
          ? err.describe() : String(err), "error"));
      } }, label);
    const canCancel = ["queued", "running"].includes(c.state);
    actions.replaceChildren(...[
      canCancel ? h("button", { type: "button", class: "danger", id: "cancel", onclick: async () => {
        try {
          drawHead(await post(`/campaigns/${id}/cancel`));
          toast("cancel requested");
        } catch (err) {
          toast(err.describe(), "error");
        }
      } }, "Cancel") : null,
      link("HTML report", `${API}/campaigns/${id}/report`),
      link("CSV", `${API}/campaigns/${id}/results?format=csv`, `campaign-${id}.csv`),
      link("Parquet", `${API}/campaigns/${id}/results?format=parquet`,
        `campaign-${id}.parquet`),
      h("a", { class: "button", href: `#/compare?ids=${id}` }, "Compare…")].filter(Boolean));
    message.replaceChildren(c.error ? errorBox(c.error) : "");
  }

  function drawSummary() {
    if (!summary) return;
    const params = Object.entries(summary.parameters);
    rateBox.replaceChildren(...params.map(([name, info]) => rateChart(name, info)));
    const top = summary.top || [];
    const names = params.map(([n]) => n);
    topBox.replaceChildren(top.length ? h("table", { class: "top-table responsive" },
      h("thead", {}, h("tr", {}, ["rank", "index", ...names, "mu_ts"].map((t) => h("th", {}, t)))),
      h("tbody", {}, top.map((t) => h("tr", { class: "clickable", "data-index": t.index,
        onclick: () => pick(t.index) },
      h("td", { "data-label": "rank" }, t.rank),
      h("td", { "data-label": "index" }, h("a", { href: `#/campaign/${id}/realisation/${t.index}` },
        `#${t.index}`)),
      names.map((n) => h("td", { "data-label": n }, fmt(t[n], 4))),
      h("td", { "data-label": "mu_ts" }, fmt(t.mu_ts, 4))))))
      : h("p", { class: "muted" }, "no stable realisation yet"));
    recBox.replaceChildren(h("table", { class: "rec-table responsive" },
      h("thead", {}, h("tr", {}, h("th", {}, "parameter"), h("th", {}, "sampled"),
        h("th", {}, `ranges with unstable rate ≤ ${pct(summary.settings.threshold, 0)}`
          + " (upper confidence bound)"))),
      h("tbody", {}, params.map(([n, info]) => h("tr", { "data-param": n },
        h("td", { "data-label": "parameter" }, n),
        h("td", { "data-label": "sampled" }, `${fmt(info.low)} – ${fmt(info.high)} (${info.scale})`),
        h("td", { "data-label": "recommended" }, info.recommended.length
          ? info.recommended.map(([lo, hi]) => `[${fmt(lo)}, ${fmt(hi)}]`).join(", ")
          : "none"))))));
    const region = summary.recommended_region;
    regionBoxEl.replaceChildren(regionPanel(region));
    const maps = summary.maps;
    if (maps && maps.pairs.length) {
      mapsBox.replaceChildren(...maps.pairs.map((pair) => stabilityMap(pair, maps.parameters,
        maps.stable_points, regionBox(region))));
    }
    sensBox.replaceChildren(sensitivityPanel(summary.sensitivity));
    critBox.replaceChildren(criterionChart(summary.by_criterion, summary.counts.unstable),
      h("p", { class: "muted small" }, `${summary.counts.unstable} unstable (of which `
        + `${summary.counts.failed_numeric} numerical failures) of `
        + `${summary.counts.total}; one realisation may fail several criteria`));
    drawPoints();
  }

  function drawPoints() {
    if (!summary || !points) return;
    const top = summary.top || [];
    scatterBox.replaceChildren(...Object.entries(summary.parameters).map(([name, info]) =>
      scatterChart(name, info.scale === "log" ? "log" : "linear", points, top, pick)));
    scatterBox.dataset.points = points.returned;
  }

  const loadSummary = throttle(async () => {
    try {
      summary = await get(`/campaigns/${id}/summary`, { top_n: topN });
      if (alive) drawSummary();
    } catch (err) {
      if (err.status === 409) rateBox.replaceChildren(waiting());
      else rateBox.replaceChildren(errorBox(err));
    }
  }, SUMMARY_MS);
  const loadPoints = throttle(async () => {
    try {
      points = await get(`/campaigns/${id}/points`, { limit: 2000 });
      if (alive) drawPoints();
    } catch (err) {
      scatterBox.replaceChildren(errorBox(err));
    }
  }, POINTS_MS);

  get(`/campaigns/${id}`).then((c) => {
    if (!alive) return;
    campaign = c;
    drawHead(c);
    if (c.counts.done) {
      loadSummary(true);
      loadPoints(true);
    }
  }).catch((err) => message.replaceChildren(errorBox(err)));

  const stop = follow(id, (name, data) => {
    if (!alive) return;
    if (name === "state") {
      campaign = { ...data, spec: campaign && campaign.spec };
      drawHead(campaign);
      liveNote.textContent = ENDED.includes(data.state) ? "" : "live";
    } else if (name === "progress") {
      loadSummary();
      loadPoints();
    } else if (name === "end") {
      liveNote.textContent = "";
      loadSummary(true);
      loadPoints(true);
      root.querySelector(".campaign-page").dataset.ended = data.state;
    } else if (name === "error") {
      message.replaceChildren(errorBox(data));
    }
  });

  return () => {
    alive = false;
    stop();
    loadSummary.cancel();
    loadPoints.cancel();
  };
}
