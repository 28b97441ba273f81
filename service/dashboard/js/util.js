// Shared bits of the pages: a toast line, number, time and duration formats, progress bars.

import { h } from "./svg.js";

export function toast(text, kind = "info") {
  const box = document.getElementById("toast");
  box.textContent = text;
  box.className = `toast ${kind}`;
  box.hidden = false;
  box.dataset.shown = Date.now();
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => { box.hidden = true; }, 6000);
}

// Hide the toast on a page change, unless it was shown just now (e.g. "submitted").
export function dropToast() {
  const box = document.getElementById("toast");
  if (!box.hidden && Date.now() - Number(box.dataset.shown || 0) > 1500) box.hidden = true;
}

export function pct(x, digits = 1) {
  return x === null || x === undefined || Number.isNaN(x) ? "–" : `${(100 * x).toFixed(digits)} %`;
}

export function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "–";
  const s = Math.round(seconds);
  if (s < 60) return `${s} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${s % 60} s`;
  return `${Math.floor(s / 3600)} h ${Math.floor((s % 3600) / 60)} min`;
}

export function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toISOString().replace("T", " ").slice(0, 19);
}

export function rate(x) {
  return x === null || x === undefined ? "–" : `${x >= 100 ? x.toFixed(0) : x.toFixed(1)}/s`;
}

// A progress bar: role=progressbar with aria-valuenow in percent (whole numbers).
export function progressBar(progress, state) {
  const value = Math.round(100 * (progress || 0));
  return h("div", { class: `progress state-${state}`, role: "progressbar", "aria-valuemin": 0,
    "aria-valuemax": 100, "aria-valuenow": value, "data-progress": value },
    h("div", { class: "progress-fill", style: `width:${value}%` }),
    h("span", { class: "progress-text" }, `${value} %`));
}

export function updateProgressBar(bar, progress, state) {
  const value = Math.round(100 * (progress || 0));
  bar.className = `progress state-${state}`;
  bar.setAttribute("aria-valuenow", value);
  bar.dataset.progress = value;
  bar.querySelector(".progress-fill").style.width = `${value}%`;
  bar.querySelector(".progress-text").textContent = `${value} %`;
}

export function stableShare(c) {
  return c.counts.done ? c.counts.stable / c.counts.done : null;
}

export function errorBox(err) {
  const text = err && err.describe ? err.describe() : String(err);
  return h("p", { class: "error-box", role: "alert" }, text);
}

// Cached campaign specs (a spec never changes), for the preset column of the list.
const specs = new Map();
export function rememberSpec(c) {
  if (c.spec) specs.set(c.id, c.spec);
}
export function knownSpec(id) {
  return specs.get(id);
}
export function presetOf(spec) {
  if (!spec) return "…";
  if (spec.gsc && spec.gsc.base_from) return `from ${spec.gsc.base_from.campaign.slice(0, 8)}`;
  return (spec.gsc && spec.gsc.preset) || "custom";
}
