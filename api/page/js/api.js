// The service's HTTP API as the page uses it: JSON in and out, RFC 9457 problem documents as
// ApiError, the API key (asked for once when the service wants one, kept for the browser
// session), and Server-Sent Events read over fetch (EventSource cannot send the key).

const KEY_STORAGE = "gcs-planner-api-key";

export class ApiError extends Error {
  constructor(status, problem, headers) {
    const detail = (problem && (problem.detail || problem.title)) || `HTTP ${status}`;
    super(detail);
    this.status = status;
    this.problem = problem || {};
    this.headers = headers;
  }

  /** Every invalid field: [{pointer: "/planner/waypoints", msg, loc}] */
  get fieldErrors() {
    return (this.problem.errors || []).map((e) => ({
      pointer: (e.pointer || "").replace(/^#/, ""),
      loc: e.loc || [],
      msg: e.msg || String(e),
    }));
  }
}

export class Api {
  constructor({ askKey } = {}) {
    this.askKey = askKey; // async () => string | null
    this.key = sessionStorage.getItem(KEY_STORAGE);
  }

  headers(extra = {}) {
    const h = { ...extra };
    if (this.key) h["X-API-Key"] = this.key;
    return h;
  }

  async fetch(method, path, { json, body, contentType, signal, headers, retried } = {}) {
    const init = { method, signal, headers: this.headers(headers), cache: "no-cache" };
    if (json !== undefined) {
      init.body = JSON.stringify(json);
      init.headers["Content-Type"] = contentType || "application/json";
    } else if (body !== undefined) {
      init.body = body;
      if (contentType) init.headers["Content-Type"] = contentType;
    }
    const response = await fetch(path, init);
    if (response.status === 401 && !retried && this.askKey) {
      const key = await this.askKey();
      if (key) {
        this.key = key;
        sessionStorage.setItem(KEY_STORAGE, key);
        return this.fetch(method, path, { json, body, contentType, signal, headers, retried: true });
      }
    }
    return response;
  }

  /** A JSON answer, or ApiError carrying the problem document. */
  async request(method, path, options = {}) {
    const response = await this.fetch(method, path, options);
    const type = response.headers.get("content-type") || "";
    const data = type.includes("json") ? await response.json().catch(() => null) : null;
    if (!response.ok) throw new ApiError(response.status, data, response.headers);
    return { status: response.status, headers: response.headers, data };
  }

  get(path, options) { return this.request("GET", path, options); }
  post(path, json, options = {}) { return this.request("POST", path, { ...options, json }); }
  delete(path, options) { return this.request("DELETE", path, options); }

  /** Server-Sent Events of ``path``: yields {event, data (parsed JSON), id}. */
  async *events(path, signal) {
    const response = await this.fetch("GET", path, {
      signal, headers: { Accept: "text/event-stream" },
    });
    if (!response.ok) {
      const data = await response.json().catch(() => null);
      throw new ApiError(response.status, data, response.headers);
    }
    const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
    let buffer = "";
    try {
      for (;;) {
        const { value, done } = await reader.read();
        if (done) return;
        buffer += value.replace(/\r\n?/g, "\n");
        let cut;
        while ((cut = buffer.indexOf("\n\n")) >= 0) {
          const block = buffer.slice(0, cut);
          buffer = buffer.slice(cut + 2);
          const message = parseEvent(block);
          if (message) yield message;
        }
      }
    } finally {
      reader.cancel().catch(() => {});
    }
  }
}

function parseEvent(block) {
  let event = "message";
  let id = null;
  const data = [];
  for (const line of block.split("\n")) {
    if (!line || line.startsWith(":")) continue;
    const colon = line.indexOf(":");
    const field = colon < 0 ? line : line.slice(0, colon);
    let value = colon < 0 ? "" : line.slice(colon + 1);
    if (value.startsWith(" ")) value = value.slice(1);
    if (field === "event") event = value;
    else if (field === "data") data.push(value);
    else if (field === "id") id = value;
  }
  if (!data.length) return null;
  const text = data.join("\n");
  let parsed;
  try { parsed = JSON.parse(text); } catch { parsed = text; }
  return { event, id, data: parsed };
}

/** The file name of a Content-Disposition header, or ``fallback``. */
export function attachmentName(headers, fallback) {
  const value = headers.get("content-disposition") || "";
  const star = /filename\*=UTF-8''([^;]+)/i.exec(value);
  if (star) return decodeURIComponent(star[1]);
  const plain = /filename="?([^";]+)"?/i.exec(value);
  return plain ? plain[1] : fallback;
}
