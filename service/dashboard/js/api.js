// The REST API as the pages use it: the API key (kept in sessionStorage, sent as X-API-Key),
// JSON requests with errors as ApiError, server-sent events over fetch (EventSource cannot
// send a header), and authenticated downloads.

export const API = "/api/v1";
const KEY_NAME = "gsc-api-key";

export function getKey() {
  return sessionStorage.getItem(KEY_NAME) || "";
}

export function setKey(key) {
  if (key) sessionStorage.setItem(KEY_NAME, key);
  else sessionStorage.removeItem(KEY_NAME);
}

function headers(extra = {}) {
  const h = { Accept: "application/json", ...extra };
  const key = getKey();
  if (key) h["X-API-Key"] = key;
  return h;
}

export class ApiError extends Error {
  constructor(status, detail) {
    super(typeof detail === "string" ? detail : `HTTP ${status}`);
    this.status = status;
    this.detail = detail;
  }

  // A line for people: the detail text, or the first validation messages.
  describe() {
    if (Array.isArray(this.detail)) {
      return this.detail.map((d) => `${(d.loc || []).join(".")}: ${d.msg}`).join("; ");
    }
    const hint = this.status === 401 || this.status === 403 ? " (enter an API key above)" : "";
    return `${this.status}: ${this.message}${hint}`;
  }
}

async function parse(response) {
  const text = await response.text();
  let body = null;
  try {
    body = text ? JSON.parse(text) : null;
  } catch {
    body = text;
  }
  if (!response.ok) {
    throw new ApiError(response.status, body && body.detail !== undefined ? body.detail : body);
  }
  return body;
}

export async function get(path, params = {}) {
  const query = new URLSearchParams();
  for (const [name, value] of Object.entries(params)) {
    if (value === undefined || value === null || value === "") continue;
    for (const v of Array.isArray(value) ? value : [value]) query.append(name, v);
  }
  const qs = query.toString();
  const response = await fetch(`${API}${path}${qs ? `?${qs}` : ""}`, { headers: headers() });
  return parse(response);
}

export async function post(path, body) {
  const response = await fetch(`${API}${path}`, {
    method: "POST",
    headers: headers({ "Content-Type": "application/json" }),
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  return parse(response);
}

// Follow /campaigns/{id}/events. Calls onEvent(name, data) per event; reconnects with
// Last-Event-ID after a dropped connection; falls back to polling GET /campaigns/{id} (as a
// "state" event) when the stream cannot be opened. Returns a function that stops it.
export function follow(campaignId, onEvent, { pollMs = 1500 } = {}) {
  let stopped = false;
  let lastId = null;
  const controller = new AbortController();

  async function stream() {
    const h = headers({ Accept: "text/event-stream" });
    if (lastId !== null) h["Last-Event-ID"] = lastId;
    const response = await fetch(`${API}/campaigns/${campaignId}/events`, {
      headers: h,
      signal: controller.signal,
    });
    if (!response.ok || !response.body) throw await parse(response).catch((e) => e);
    const reader = response.body.getReader();
    const decoder = new TextDecoder();
    let buffer = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return false;
      buffer += decoder.decode(value, { stream: true });
      let cut;
      while ((cut = buffer.indexOf("\n\n")) >= 0) {
        const block = buffer.slice(0, cut);
        buffer = buffer.slice(cut + 2);
        let name = "message";
        let data = "";
        for (const line of block.split("\n")) {
          if (line.startsWith(":")) continue;
          const colon = line.indexOf(":");
          const field = colon < 0 ? line : line.slice(0, colon);
          const val = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
          if (field === "event") name = val;
          else if (field === "data") data += val;
          else if (field === "id") lastId = val;
        }
        if (!data) continue;
        const parsed = JSON.parse(data);
        onEvent(name, parsed);
        if (name === "end") return true;
      }
    }
  }

  async function poll() {
    while (!stopped) {
      try {
        const c = await get(`/campaigns/${campaignId}`);
        onEvent("state", c);
        if (["completed", "failed", "cancelled"].includes(c.state)) {
          onEvent("end", { id: c.id, state: c.state });
          return;
        }
      } catch (err) {
        onEvent("error", err);
      }
      await new Promise((r) => setTimeout(r, pollMs));
    }
  }

  (async () => {
    let failures = 0;
    while (!stopped) {
      try {
        if (await stream()) return;
        failures = 0;
      } catch (err) {
        if (stopped) return;
        failures += 1;
        if (err instanceof ApiError && err.status === 429) {
          await poll(); // too many streams open: poll the campaign instead
          return;
        }
        if (err instanceof ApiError && err.status < 500) {
          onEvent("error", err);
          return;
        }
        if (failures >= 3) {
          await poll();
          return;
        }
      }
      await new Promise((r) => setTimeout(r, 1000));
    }
  })();

  return () => {
    stopped = true;
    controller.abort();
  };
}

// Fetch path with the key and hand the body to the browser: a download (filename) or a new
// tab (no filename, e.g. the HTML report).
export async function openWithKey(path, filename) {
  const response = await fetch(path, { headers: headers({ Accept: "*/*" }) });
  if (!response.ok) throw await parse(response).catch((e) => e);
  const url = URL.createObjectURL(await response.blob());
  const a = document.createElement("a");
  a.href = url;
  if (filename) a.download = filename;
  else a.target = "_blank";
  a.rel = "noopener";
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}
