// The Plan, Mission and Jobs panels: what a run reports while it plans, the final path's
// verification (least clearances, flyable or not and why), mission downloads and uploads, and
// the job list.

import { attachmentName, ApiError } from "./api.js";
import { facts, h, when } from "./dom.js";
import { metres } from "./geo.js";
import { fmt } from "./svg.js";

const METRICS = [
  ["path_length_ratio", "f1 path length ratio"], ["kill", "f2 kill"], ["radar", "f3 radar"],
  ["altitude", "f4 altitude"], ["turn_violations", "g1 turns"], ["slope_violations", "g2 slopes"],
  ["terrain_violations", "g3 terrain"], ["map_violations", "g4 map"],
];

export function metricsTable(metrics) {
  const m = metrics || {};
  return h("table", { class: "metrics" },
           h("tbody", {}, METRICS.map(([key, label]) => h("tr", {},
             h("th", { scope: "row", text: label }), h("td", { text: fmt(m[key], 4), dataset: { metric: key } })))));
}

/** Lengths of the verification in metres when the result has them, else units. */
function length(v, key) {
  const value = v[key];
  if (value === null || value === undefined) return "–";
  const m = v.metres && v.metres[key];
  return m === null || m === undefined ? `${fmt(value, 4)} units` : `${metres(m)} (${fmt(value, 4)} u)`;
}

/** The final result: flyable or not and why, then the least clearances. */
export function verificationView(result) {
  const v = result.verification || {};
  const flyable = result.flyable;
  const reasons = result.unflyable_reasons || [];
  const verdict = h("div", { class: `verdict ${flyable ? "ok" : "bad"}`, id: "verdict",
                             dataset: { flyable: String(flyable) } },
                    h("strong", { text: flyable === true ? "Flyable" : flyable === false ? "Not flyable" : "Not assessed" }),
                    flyable === false && reasons.length ? h("span", { text: ` — ${reasons[0]}` }) : null);
  const list = reasons.length > 1 ? h("ul", { class: "reasons" }, reasons.slice(1).map((r) => h("li", { text: r }))) : null;
  const zone = v.nearest_missile === null || v.nearest_missile === undefined ? "no kill zones"
    : `missiles.${v.nearest_missile} (${v.nearest_missile_shape}), segment ${v.kill_zone_segment}`;
  const rows = [
    ["Success (Table III)", result.success ? "yes" : "no", result.success ? "ok" : "bad"],
    ["Collision free", v.collision_free ? "yes" : "no", v.collision_free ? "ok" : "bad"],
    ["Least kill-zone clearance", length(v, "kill_zone_clearance"), v.kill_zone_margin < 0 ? "bad" : ""],
    ["  needed", length(v, "required_zone_clearance")],
    ["  nearest zone", zone],
    ["Least terrain clearance", length(v, "terrain_clearance")],
    ["  needed", length(v, "required_terrain_clearance")],
    ["Terrain margin (least)", length(v, "terrain_margin"), v.terrain_margin < 0 ? "bad" : ""],
    ["Inside bounds", v.inside_bounds === false ? `no (point ${v.outside_point})` : "yes", v.inside_bounds === false ? "bad" : ""],
    ["Terrain check", v.terrain_samples ? `${v.terrain_samples} samples, errs ≤ ${length(v, "terrain_error_bound")}` : "–"],
    ["Fixed points", String((result.fixed_points || []).length)],
    ["G_c / G_s / G_t", ["constraints", "primary", "all"].map((k) => fmt((result.convergence || {})[k])).join(" / ")],
    ["Planned in", `${fmt(result.elapsed_s, 3)} s${result.stopped_early ? " (stopped early: best so far)" : ""}`],
  ];
  return h("div", { class: "verification" }, verdict, list, facts(rows));
}

/** Where the verification found the least clearances, for the map. */
export function verificationMarks(result) {
  const v = result.verification || {};
  const marks = [];
  if (v.kill_zone_point) {
    marks.push({ x: v.kill_zone_point[0], y: v.kill_zone_point[1], z: v.kill_zone_point[2],
                 ok: !(v.kill_zone_margin < 0),
                 label: `least kill-zone clearance ${length(v, "kill_zone_clearance")} (missiles.${v.nearest_missile})` });
  }
  if (v.terrain_margin_point) {
    marks.push({ x: v.terrain_margin_point[0], y: v.terrain_margin_point[1], z: v.terrain_margin_point[2],
                 ok: !(v.terrain_margin < 0), label: `least terrain margin ${length(v, "terrain_margin")}` });
  }
  return marks;
}

// -- mission ---------------------------------------------------------------------------------------
const FORMAT_LABELS = { items: "MAVLink items (JSON)", qgc: "QGroundControl .plan", wpl: "QGC WPL 110 (Mission Planner)",
                        geojson: "GeoJSON", kml: "KML" };
const FINAL_UPLOAD = new Set(["succeeded", "failed", "cancelled", "refused", "done", "error",
                              "completed", "interrupted"]);
const uploadDone = (u) => FINAL_UPLOAD.has(u.status) || Boolean(u.finished_at);

export class MissionPanel {
  constructor(root, api, { formats, defaultEndpoint }) {
    this.root = root;
    this.api = api;
    this.formats = formats;
    this.defaultEndpoint = localStorage.getItem("gcs-planner-endpoint") || defaultEndpoint;
    this.job = null;
    this.render();
  }

  setJob(job) {
    this.job = job;
    this.render();
    if (job && job.result) this.loadUploads();
  }

  render() {
    const job = this.job;
    this.root.replaceChildren();
    if (!job || !job.result) {
      this.root.append(h("p", { class: "hint", text: "A finished plan's mission can be downloaded and uploaded here." }));
      return;
    }
    const result = job.result;
    const warning = result.flyable === false || result.geo_defaulted
      ? h("p", { class: "warning", id: "mission-warning", text: result.flyable === false
        ? `Not flyable: ${(result.unflyable_reasons || [])[0] || "see the Plan panel"}. Exports say so; uploads need force.`
        : "The scenario gives no geo origin: the mission sits at the default one; uploads need force." })
      : null;
    const downloads = h("div", { class: "downloads", role: "group", "aria-label": "Download the mission" },
                        this.formats.map((f) => h("button", { type: "button", class: "download", dataset: { format: f },
                                                              text: FORMAT_LABELS[f] || f, onclick: () => this.download(f) })));
    this.downloadNote = h("p", { class: "hint", id: "download-note", role: "status" });
    const endpointId = "upload-endpoint";
    this.endpoint = h("input", { id: endpointId, type: "text", value: this.defaultEndpoint, autocomplete: "off",
                                 spellcheck: "false", dataset: { pointer: "/endpoint" } });
    this.verify = h("input", { id: "upload-verify", type: "checkbox", checked: true });
    this.force = h("input", { id: "upload-force", type: "checkbox" });
    this.button = h("button", { type: "submit", class: "primary", id: "upload-button", text: "Upload" });
    this.outcome = h("div", { id: "upload-result", class: "upload-result", role: "status", "aria-live": "polite" });
    const form = h("form", { class: "upload", onsubmit: (e) => { e.preventDefault(); this.upload(); } },
                   h("div", { class: "field" }, h("label", { for: endpointId, text: "Vehicle endpoint" }),
                     h("div", { class: "control" }, this.endpoint)),
                   h("p", { class: "hint", text: "udpout:HOST:PORT, udpin:, udp:, tcp:HOST:PORT (the service's allow-list applies)" }),
                   h("div", { class: "field check" }, this.verify, h("label", { for: "upload-verify", text: "Read back and verify every item" })),
                   h("div", { class: "field check force" }, this.force,
                     h("label", { for: "upload-force", text: "Force: upload even if not flyable (recorded as forced)" })),
                   this.button);
    this.history = h("div", { class: "uploads", id: "upload-history" });
    this.root.append(
      h("h3", { text: "Download" }), warning, downloads, this.downloadNote,
      h("h3", { text: "Upload to a vehicle" }), form, this.outcome,
      h("h3", { text: "Uploads of this job" }), this.history,
    );
  }

  async download(format) {
    const job = this.job;
    this.downloadNote.textContent = `Preparing ${FORMAT_LABELS[format] || format}…`;
    try {
      const response = await this.api.fetch("GET", `/plan/${job.id}/mission?format=${format}`);
      if (!response.ok) {
        const problem = await response.json().catch(() => null);
        throw new ApiError(response.status, problem, response.headers);
      }
      const blob = await response.blob();
      const name = attachmentName(response.headers, `mission-${format}`);
      const url = URL.createObjectURL(blob);
      const a = h("a", { href: url, download: name, class: "visually-hidden" });
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
      const flyable = response.headers.get("x-flyable");
      this.downloadNote.textContent = `Downloaded ${name} (${blob.size} bytes)` +
        (flyable === "false" ? ` — marked not flyable: ${response.headers.get("x-unflyable-reason") || ""}` : "");
      this.downloadNote.dataset.last = format;
    } catch (error) {
      this.downloadNote.textContent = `Download failed: ${error.message}`;
    }
  }

  async upload() {
    const job = this.job;
    const endpoint = this.endpoint.value.trim();
    localStorage.setItem("gcs-planner-endpoint", endpoint);
    const body = { endpoint, verify: this.verify.checked };
    if (this.force.checked) body.force = true;
    this.button.disabled = true;
    this.showOutcome({ status: "uploading" }, `Uploading to ${endpoint}…`);
    try {
      const answer = await this.api.post(`/plan/${job.id}/upload`, body);
      let outcome = answer.data;
      if (answer.status === 202) outcome = await this.follow(answer);
      this.showOutcome(outcome);
    } catch (error) {
      if (error instanceof ApiError) this.showProblem(error);
      else this.showOutcome({ status: "failed", error: error.message });
    } finally {
      this.button.disabled = false;
      this.loadUploads();
    }
  }

  /** An upload run as an operation (202): follow it until it reaches a final state. */
  async follow(answer) {
    const data = answer.data || {};
    const url = answer.headers.get("location") || (data.links && (data.links.self || data.links.status)) ||
      (data.id ? `/plan/${this.job.id}/uploads/${data.id}` : null);
    let current = data.upload || data;
    const deadline = Date.now() + 180000;
    while (url && !uploadDone(current) && Date.now() < deadline) {
      this.showOutcome(current, `Uploading: ${current.step || current.status || "running"}` +
        (current.progress && current.progress.total ? ` (${current.progress.done}/${current.progress.total})` : ""));
      await new Promise((resolve) => setTimeout(resolve, 300));
      const next = await this.api.get(url);
      current = (next.data && (next.data.upload || next.data)) || current;
    }
    return current;
  }

  showProblem(error) {
    const p = error.problem || {};
    if (error.status === 409 && p.unflyable_reasons) {
      this.outcome.replaceChildren(h("div", { class: "refused", id: "upload-refused", dataset: { status: "409" } },
        h("strong", { text: "Refused (409): " }), h("span", { text: p.detail || error.message }),
        p.unflyable_reasons.length > 1 ? h("ul", { class: "reasons" }, p.unflyable_reasons.slice(1).map((r) => h("li", { text: r }))) : null,
        h("p", { class: "hint", text: "Nothing was sent. Tick Force to upload it anyway; the record keeps that it was forced." })));
      this.outcome.dataset.status = "refused";
      this.force.closest(".field").classList.add("attention");
      this.force.focus();
      return;
    }
    if (p.upload) { this.showOutcome(p.upload, `${error.status}: ${p.detail || error.message}`); return; }
    const errors = (p.errors || []).map((e) => `${(e.loc || []).slice(1).join(".")}: ${e.msg}`);
    this.outcome.replaceChildren(h("div", { class: "refused", dataset: { status: String(error.status) } },
      h("strong", { text: `Not uploaded (${error.status}): ` }), h("span", { text: p.detail || error.message }),
      errors.length ? h("ul", {}, errors.map((e) => h("li", { text: e }))) : null));
    this.outcome.dataset.status = "failed";
  }

  showOutcome(u, headline) {
    const status = u.status || "unknown";
    this.outcome.dataset.status = status;
    const verified = u.verified === true ? "verified" : u.verified === false ? "NOT verified" : "not verified (not asked)";
    const rows = status === "uploading" ? [] : [
      ["Status", status, status === "succeeded" ? "ok" : "bad"],
      ["ACK", u.ack || "none"],
      ["Items", u.items === undefined ? "–" : String(u.items)],
      ["Read-back", verified, u.verified === true ? "ok" : u.verified === false ? "bad" : ""],
      ["Partial mission on the vehicle", u.partial ? "possibly" : "no", u.partial ? "bad" : ""],
      ["Forced", u.forced ? "yes" : "no", u.forced ? "bad" : ""],
      u.error ? ["Error", u.error, "bad"] : null,
      u.elapsed_s !== undefined ? ["Took", `${fmt(u.elapsed_s, 3)} s`] : null,
    ];
    const forced = (u.forced_reasons || []).length
      ? h("ul", { class: "reasons" }, u.forced_reasons.map((r) => h("li", { text: `forced although: ${r}` }))) : null;
    this.outcome.replaceChildren(...[
      h("p", { class: `upload-headline ${status}`, text: headline ||
        (status === "succeeded" ? `Uploaded: ${u.ack}, ${u.items} items, ${verified}${u.forced ? ", forced" : ""}` : `Upload ${status}`) }),
      facts(rows), forced].filter(Boolean));
  }

  async loadUploads() {
    if (!this.job) return;
    try {
      const { data } = await this.api.get(`/plan/${this.job.id}/uploads`);
      const uploads = data.uploads || [];
      this.history.replaceChildren(uploads.length ? h("table", { class: "jobs" },
        h("thead", {}, h("tr", {}, ["When", "Endpoint", "Status", "Items", "Verified", "Forced"].map((t) => h("th", { scope: "col", text: t })))),
        h("tbody", {}, uploads.map((u) => h("tr", {},
          h("td", { text: when(u.created_at) }), h("td", { text: u.endpoint }), h("td", { text: u.status }),
          h("td", { text: String(u.items) }), h("td", { text: u.verified === null ? "–" : u.verified ? "yes" : "no" }),
          h("td", { text: u.forced ? "yes" : "no" })))))
        : h("p", { class: "hint", text: "None yet." }));
    } catch (error) {
      this.history.replaceChildren(h("p", { class: "hint", text: `Uploads unavailable: ${error.message}` }));
    }
  }
}

// -- jobs ------------------------------------------------------------------------------------------
export class JobsPanel {
  constructor(root, api, { onOpen }) {
    this.root = root;
    this.api = api;
    this.onOpen = onOpen;
    this.flyable = new Map(); // job id -> flyable of its (final) result
    this.root.append(h("div", { class: "jobs-head" },
      h("button", { type: "button", class: "small", id: "jobs-refresh", text: "Refresh", onclick: () => this.load() }),
      this.count = h("span", { class: "hint", role: "status" })));
    this.table = h("div", { class: "table-wrap" });
    this.root.append(this.table);
  }

  async load() {
    let data;
    try {
      ({ data } = await this.api.get("/plans?limit=50"));
    } catch (error) {
      this.count.textContent = `Jobs unavailable: ${error.message}`;
      return;
    }
    this.count.textContent = `${data.total} job${data.total === 1 ? "" : "s"}, newest first`;
    const rows = data.jobs.map((job) => {
      const flyable = h("td", { class: "flyable", text: job.has_result ? "…" : "–" });
      if ("flyable" in job) this.showFlyable(flyable, job.flyable, job.unflyable_reason);
      const progress = job.progress ? `${job.progress.generation}/${job.progress.generations}` : "–";
      const row = h("tr", { dataset: { job: job.id, status: job.status } },
        h("td", { text: when(job.created_at) }), h("td", { text: job.scenario }),
        h("td", {}, h("span", { class: `state state-${job.status}`, text: job.status })),
        h("td", { text: progress }), flyable,
        h("td", {}, h("button", { type: "button", class: "small", text: "Open", "aria-label": `Open job ${job.id.slice(0, 8)} (${job.scenario})`,
                                  onclick: () => this.onOpen(job.id) })));
      if (job.has_result && !("flyable" in job)) this.fillFlyable(job, flyable);
      return row;
    });
    this.table.replaceChildren(h("table", { class: "jobs", id: "jobs-table" },
      h("thead", {}, h("tr", {}, ["Submitted", "Scenario", "Status", "Generation", "Flyable", ""].map((t) => h("th", { scope: "col", text: t })))),
      h("tbody", {}, rows)));
  }

  /** A service whose job list does not say flyable: a finished job's comes from the job itself
   * (once). */
  async fillFlyable(job, cell) {
    const final = !["queued", "running"].includes(job.status);
    let value = final ? this.flyable.get(job.id) : undefined;
    if (value === undefined) {
      try {
        const { data } = await this.api.get(`/plan/${job.id}`);
        value = data.result ? data.result.flyable : null;
        if (final) this.flyable.set(job.id, value);
      } catch { value = null; }
    }
    this.showFlyable(cell, value, null);
  }

  showFlyable(cell, value, reason) {
    cell.textContent = value === true ? "yes" : value === false ? "no" : "–";
    cell.className = `flyable ${value === true ? "ok" : value === false ? "bad" : ""}`;
    if (reason) cell.title = reason;
  }
}
