// Campaign list: name, preset, state, live progress, stable share, rate, ETA, created and
// finished; filter by state. Refreshed every 2 s while shown.

import { get } from "./api.js";
import { h } from "./svg.js";
import {
  duration, errorBox, knownSpec, pct, presetOf, progressBar, rate, rememberSpec, stableShare,
  when,
} from "./util.js";

const STATES = ["queued", "running", "completed", "failed", "cancelling", "cancelled"];
const REFRESH_MS = 2000;

function row(c) {
  const cell = (label, ...content) => h("td", { "data-label": label },
    h("div", { class: "cell" }, ...content));
  return h("tr", { class: "campaign-row", "data-id": c.id, "data-state": c.state },
    cell("name", h("a", { href: `#/campaign/${c.id}`, class: "campaign-link" }, c.name),
      h("div", { class: "muted small mono" }, c.id.slice(0, 8))),
    cell("preset", h("span", { class: "preset" }, presetOf(knownSpec(c.id)))),
    cell("state", h("span", { class: `badge state-${c.state}` }, c.state)),
    cell("progress", progressBar(c.progress, c.state),
      h("div", { class: "muted small" }, `${c.counts.done} / ${c.counts.total}`)),
    cell("stable", pct(stableShare(c))),
    cell("rate", rate(c.realisations_per_s)),
    cell("ETA", duration(c.eta_s)),
    cell("created", when(c.created_at)),
    cell("finished", when(c.finished_at)));
}

export function render(root, { query }) {
  const selected = query.get("state") || "";
  const filter = h("select", { id: "state-filter", "aria-label": "filter by state" },
    h("option", { value: "" }, "all states"),
    STATES.map((st) => h("option", { value: st, selected: st === selected }, st)));
  filter.addEventListener("change", () => {
    location.hash = filter.value ? `#/campaigns?state=${filter.value}` : "#/campaigns";
  });
  const body = h("tbody");
  const status = h("p", { class: "muted small" });
  const table = h("table", { class: "campaigns responsive" },
    h("thead", {}, h("tr", {}, ["name", "preset", "state", "progress", "stable share",
      "realisations/s", "ETA", "created (UTC)", "finished (UTC)"].map((t) => h("th", {}, t)))),
    body);
  root.append(h("section", { class: "page" },
    h("div", { class: "page-head" }, h("h1", {}, "Campaigns"),
      h("div", { class: "actions" }, filter, h("a", { class: "button", href: "#/submit" },
        "New campaign"))),
    table, status));

  let timer = null;
  let alive = true;
  async function refresh() {
    try {
      const page = await get("/campaigns", { state: selected || undefined, limit: 100 });
      if (!alive) return;
      const missing = page.items.filter((c) => !knownSpec(c.id));
      await Promise.all(missing.map((c) => get(`/campaigns/${c.id}`).then(rememberSpec)
        .catch(() => {})));
      if (!alive) return;
      body.replaceChildren(...page.items.map(row));
      if (!page.items.length) {
        body.append(h("tr", {}, h("td", { colspan: 9, class: "muted" },
          selected ? `no ${selected} campaign` : "no campaign yet")));
      }
      status.replaceChildren(`${page.total} campaign(s); updated ${new Date()
        .toLocaleTimeString()}`);
    } catch (err) {
      status.replaceChildren(errorBox(err));
    }
    if (alive) timer = setTimeout(refresh, REFRESH_MS);
  }
  refresh();
  return () => {
    alive = false;
    clearTimeout(timer);
  };
}
