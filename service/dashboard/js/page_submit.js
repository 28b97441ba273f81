// Submit form: a case and a preset, the sampled parameters and their ranges, the contingency,
// the number of realisations. Sent as {"preset": P, ...overrides}; the API validates, and each
// 422 error is shown next to the field its loc names (data-loc="parameters.0.low", ...).

import { get, post } from "./api.js";
import { h } from "./svg.js";
import { errorBox, toast } from "./util.js";

const NAMES = [..."MDK"].flatMap((m) => ["11", "12", "21", "22"].map((ij) => m + ij));
const DISTRIBUTIONS = ["log_uniform", "uniform", "values"];
const EVENT_FIELDS = {
  load_step: [["bus", 5], ["p", 0.5], ["q", 0.5], ["sign", "random"], ["time", 1.0]],
  branch_outage: [["branch", 0], ["time", 1.0]],
  device_trip: [["device", 1], ["time", 1.0]],
  generator_trip: [["bus", 1], ["id", ""], ["time", 1.0]],
  import_trip: [["bus", 1], ["mw", 100], ["time", 1.0]],
  largest_infeed_trip: [["n", 1], ["time", 1.0]],
};

// "1.5" -> 1.5, "" -> null, anything else stays text (the API names it).
function value(input) {
  const text = input.value.trim();
  if (text === "") return null;
  const n = Number(text);
  return Number.isFinite(n) ? n : text;
}

function list(input) {
  const text = input.value.trim();
  if (!text) return null;
  return text.split(/[,\s]+/).filter(Boolean).map((t) => (Number.isFinite(Number(t))
    ? Number(t) : t));
}

function field(label, loc, input, hint) {
  input.dataset.loc = loc;
  input.setAttribute("aria-label", label);
  if (!input.id) input.id = `f-${loc.replaceAll(".", "-")}`;
  return h("div", { class: "field", "data-field": loc },
    h("label", { for: input.id }, label), input,
    hint ? h("small", { class: "hint" }, hint) : null);
}

function text(v, attrs = {}) {
  return h("input", { type: "text", inputmode: "decimal", value: v ?? "", autocomplete: "off",
    ...attrs });
}

function select(options, current) {
  return h("select", {}, options.map((o) => h("option", { value: o, selected: o === current },
    o)));
}

function paramRow(p, i, onRemove) {
  const dist = select(DISTRIBUTIONS, p.distribution || "log_uniform");
  const low = text(p.low);
  const high = text(p.high);
  const vals = text((p.values || []).join(", "));
  const row = h("div", { class: "param-row", "data-loc": `parameters.${i}` },
    field("name", `parameters.${i}.name`, select(NAMES, p.name)),
    field("distribution", `parameters.${i}.distribution`, dist),
    field("low", `parameters.${i}.low`, low),
    field("high", `parameters.${i}.high`, high),
    field("values", `parameters.${i}.values`, vals, "for 'values': a, b, c"),
    field("devices", `parameters.${i}.devices`, text((p.devices || []).join(", ")),
      "buses; empty: all"),
    h("button", { type: "button", class: "remove", onclick: onRemove,
      "aria-label": `remove parameter ${i + 1}` }, "×"));
  const sync = () => row.classList.toggle("discrete", dist.value === "values");
  dist.addEventListener("change", sync);
  sync();
  return row;
}

function readParam(row, i) {
  const get1 = (name) => row.querySelector(`[data-loc="parameters.${i}.${name}"]`);
  const out = { name: get1("name").value, distribution: get1("distribution").value };
  if (out.distribution === "values") out.values = list(get1("values"));
  else {
    out.low = value(get1("low"));
    out.high = value(get1("high"));
  }
  const devices = list(get1("devices"));
  if (devices) out.devices = devices;
  return out;
}

function eventRow(ev, i, onRemove, onType) {
  const type = select(Object.keys(EVENT_FIELDS), ev.type || "load_step");
  type.addEventListener("change", () => onType(type.value));
  const fields = EVENT_FIELDS[ev.type || "load_step"].map(([name, dflt]) => {
    const loc = `contingency.${i}.${name}`;
    const input = name === "sign"
      ? select(["random", "1", "-1"], String(ev.sign ?? dflt))
      : text(ev[name] ?? dflt);
    return field(name, loc, input);
  });
  return h("div", { class: "event-row", "data-loc": `contingency.${i}` },
    field("type", `contingency.${i}.type`, type), fields,
    h("button", { type: "button", class: "remove", onclick: onRemove,
      "aria-label": `remove event ${i + 1}` }, "×"));
}

function readEvent(row, i) {
  const type = row.querySelector(`[data-loc="contingency.${i}.type"]`).value;
  const out = { type };
  for (const [name] of EVENT_FIELDS[type]) {
    const input = row.querySelector(`[data-loc="contingency.${i}.${name}"]`);
    out[name] = name === "sign" ? (input.value === "random" ? "random" : Number(input.value))
      : value(input);
  }
  return out;
}

// The element for a 422 loc (["body", "parameters", 0, ...]): the exact field, else the field
// named at the start of the message ("low: must be > 0 ..."), else the nearest enclosing one.
export function fieldFor(form, loc, msg) {
  const path = loc.slice(loc[0] === "body" ? 1 : 0).map(String);
  const head = /^([A-Za-z_][\w.[\]]*):\s/.exec(msg || "");
  const candidates = [];
  if (head) {
    const named = head[1].replace(/\[(\d+)\]/g, ".$1").split(".");
    candidates.push([...path, ...named].join("."), named.join("."));
  }
  for (let n = path.length; n > 0; n--) candidates.push(path.slice(0, n).join("."));
  for (const c of candidates) {
    const el = form.querySelector(`[data-loc="${CSS.escape(c)}"]`);
    if (el) return el;
  }
  return null;
}

export function render(root) {
  const state = { presets: [], params: [], events: [] };
  const form = h("form", { class: "submit-form", novalidate: true });
  const general = h("div", { class: "form-errors", "data-loc": "" });
  const presetSel = h("select", {});
  const caseSel = h("select", {});
  const name = text("", { inputmode: "text" });
  const nReal = text(128, { inputmode: "numeric" });
  const seed = text(1, { inputmode: "numeric" });
  const chunk = text(32, { inputmode: "numeric" });
  const tEnd = text(20);
  const dt = text(0.01);
  const crit = Object.fromEntries(["eps_rho", "eps_omega", "window_s", "t_min"]
    .map((k) => [k, text("")]));
  const paramBox = h("div", { class: "rows", "data-loc": "parameters" });
  const eventBox = h("div", { class: "rows", "data-loc": "contingency" });
  const tiesNote = h("p", { class: "muted small" });
  const submitBtn = h("button", { type: "submit", class: "primary" }, "Submit campaign");

  function drawParams() {
    paramBox.replaceChildren(...state.params.map((p, i) => paramRow(p, i, () => {
      state.params = readParams();
      state.params.splice(i, 1);
      drawParams();
    })));
  }
  function drawEvents() {
    eventBox.replaceChildren(...state.events.map((ev, i) => eventRow(ev, i, () => {
      state.events = readEvents();
      state.events.splice(i, 1);
      drawEvents();
    }, (type) => {
      state.events = readEvents();
      state.events[i] = { type };
      drawEvents();
    })));
    if (!state.events.length) eventBox.append(h("p", { class: "muted small" }, "no event"));
  }
  const readParams = () => [...paramBox.querySelectorAll(".param-row")].map(readParam);
  const readEvents = () => [...eventBox.querySelectorAll(".event-row")].map(readEvent);

  function loadPreset(nameOf) {
    const preset = state.presets.find((p) => p.name === nameOf);
    if (!preset) return;
    const spec = preset.spec;
    state.params = spec.parameters.map((p) => ({ ...p }));
    state.events = spec.contingency.map((e) => ({ ...e }));
    name.value = `${spec.name}-web`;
    caseSel.value = spec.grid.case;
    tEnd.value = spec.simulation.t_end;
    dt.value = spec.simulation.dt;
    seed.value = spec.seed;
    for (const [k, input] of Object.entries(crit)) input.value = spec.criteria[k];
    const ties = Object.entries(spec.ties || {});
    tiesNote.textContent = ties.length
      ? `ties kept from the preset: ${ties.map(([f, l]) => `${f} follows ${l}`).join(", ")}`
      : "";
    drawParams();
    drawEvents();
  }
  presetSel.addEventListener("change", () => loadPreset(presetSel.value));

  function clearErrors() {
    for (const e of form.querySelectorAll(".field-error")) e.remove();
    for (const e of form.querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
    general.replaceChildren();
  }

  function showErrors(detail) {
    const items = Array.isArray(detail) ? detail : [{ loc: [], msg: String(detail) }];
    let first = null;
    for (const d of items) {
      const el = fieldFor(form, d.loc || [], d.msg);
      const note = h("div", { class: "field-error", role: "alert",
        "data-for": (d.loc || []).slice(1).join(".") }, d.msg);
      if (el && el.matches("input, select")) {
        el.setAttribute("aria-invalid", "true");
        el.closest(".field").append(note);
      } else if (el && el !== general) {
        el.prepend(note);
      } else {
        general.append(note);
      }
      first = first || note;
    }
    if (first) first.scrollIntoView({ block: "center" });
  }

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors();
    const body = {
      preset: presetSel.value,
      name: name.value.trim() || undefined,
      grid: { case: caseSel.value },
      parameters: readParams(),
      contingency: readEvents(),
      n_realisations: value(nReal),
      seed: value(seed),
      chunk_size: value(chunk),
      simulation: { t_end: value(tEnd), dt: value(dt) },
      criteria: Object.fromEntries(Object.entries(crit).map(([k, input]) => [k, value(input)])),
    };
    submitBtn.disabled = true;
    try {
      const c = await post("/campaigns", body);
      toast(`campaign ${c.name} submitted (${c.state})`);
      location.hash = `#/campaign/${c.id}`;
    } catch (err) {
      if (err.status === 422) showErrors(err.detail);
      else general.append(errorBox(err));
    } finally {
      submitBtn.disabled = false;
    }
  });

  form.append(
    h("h1", {}, "Submit a campaign"), general,
    h("fieldset", {}, h("legend", {}, "Grid and preset"),
      h("div", { class: "grid3" }, field("preset", "preset", presetSel, "a shipped spec"),
        field("case", "grid.case", caseSel), field("name", "name", name))),
    h("fieldset", {}, h("legend", {}, "Sampled parameters"), paramBox, tiesNote,
      h("button", { type: "button", onclick: () => {
        state.params = readParams();
        state.params.push({ name: "M22", distribution: "log_uniform", low: 0.01, high: 100 });
        drawParams();
      } }, "+ parameter")),
    h("fieldset", {}, h("legend", {}, "Contingency"), eventBox,
      h("button", { type: "button", onclick: () => {
        state.events = readEvents();
        state.events.push({ type: "load_step" });
        drawEvents();
      } }, "+ event")),
    h("fieldset", {}, h("legend", {}, "Run"),
      h("div", { class: "grid3" },
        field("realisations", "n_realisations", nReal),
        field("seed", "seed", seed),
        field("chunk size", "chunk_size", chunk, "realisations per task"),
        field("t_end (s)", "simulation.t_end", tEnd),
        field("dt (s)", "simulation.dt", dt))),
    h("fieldset", {}, h("legend", {}, "Stability criteria"),
      h("div", { class: "grid3" },
        field("eps_rho (1/s)", "criteria.eps_rho", crit.eps_rho, "settling band of rho"),
        field("eps_omega (pu)", "criteria.eps_omega", crit.eps_omega, "settling band of omega"),
        field("window_s (s)", "criteria.window_s", crit.window_s, "settling window at the end"),
        field("T_min (s)", "criteria.t_min", crit.t_min, "fastest mode allowed"))),
    h("div", { class: "actions" }, submitBtn));
  root.append(h("section", { class: "page" }, form));

  Promise.all([get("/presets"), get("/cases")]).then(([presets, cases]) => {
    state.presets = presets.items;
    presetSel.replaceChildren(...presets.items.map((p) => h("option", { value: p.name },
      p.name)));
    caseSel.replaceChildren(...cases.items.map((c) => h("option", { value: c.id },
      `${c.name} (${c.buses} buses, ${c.generators} converters)`)));
    loadPreset(presets.items[0] && (presets.items.find((p) => p.name === "vsm") ||
      presets.items[0]).name);
    presetSel.value = state.presets.some((p) => p.name === "vsm") ? "vsm"
      : presetSel.value;
    form.dataset.ready = "true";
  }).catch((err) => general.append(errorBox(err)));
}
