// The dashboard's entry point: the API key form and a hash router over the pages.
//   #/campaigns[?state=S]       campaign list
//   #/submit                    submit form
//   #/campaign/ID               campaign page (live)
//   #/campaign/ID/realisation/K realisation view
//   #/compare[?ids=A,B,...]     compare view

import { getKey, setKey } from "./api.js";
import * as campaign from "./page_campaign.js";
import * as compare from "./page_compare.js";
import * as list from "./page_list.js";
import * as realisation from "./page_realisation.js";
import * as submit from "./page_submit.js";
import { dropToast } from "./util.js";

const ROUTES = [
  [/^\/campaigns$/, list, "campaigns", () => ({})],
  [/^\/submit$/, submit, "submit", () => ({})],
  [/^\/campaign\/([0-9a-f]+)$/, campaign, "campaigns", (m) => ({ id: m[1] })],
  [/^\/campaign\/([0-9a-f]+)\/realisation\/(\d+)$/, realisation, "campaigns",
    (m) => ({ id: m[1], index: Number(m[2]) })],
  [/^\/compare$/, compare, "compare", () => ({})],
];

let cleanup = null;

function route() {
  const hash = location.hash.replace(/^#/, "") || "/campaigns";
  const [path, qs] = hash.split("?");
  const query = new URLSearchParams(qs || "");
  if (cleanup) cleanup();
  cleanup = null;
  dropToast();
  const view = document.getElementById("view");
  view.replaceChildren();
  for (const [re, page, nav, params] of ROUTES) {
    const m = path.match(re);
    if (!m) continue;
    for (const a of document.querySelectorAll("nav a")) {
      a.classList.toggle("active", a.dataset.nav === nav);
    }
    cleanup = page.render(view, { ...params(m), query }) || null;
    window.scrollTo(0, 0);
    return;
  }
  location.hash = "#/campaigns";
}

function showKeyState() {
  const state = document.getElementById("key-state");
  state.textContent = getKey() ? "key set" : "no key";
  state.classList.toggle("set", Boolean(getKey()));
}

function setupKey() {
  const form = document.getElementById("key-form");
  const input = document.getElementById("api-key");
  input.value = getKey();
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    setKey(input.value.trim());
    showKeyState();
    route();
  });
  showKeyState();
}

setupKey();
window.addEventListener("hashchange", route);
route();
