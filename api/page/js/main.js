// The operator's page: open a scenario (committed, or a local JSON / GeoJSON / .plan / result
// file), edit it on the map and in the form, plan it with live progress over Server-Sent Events,
// inspect the final path (verification, altitude profile), download and upload its mission, and
// reopen any job. Everything it asks for comes from this service.

import { Api } from "./api.js";
import { ConvergenceChart } from "./chart.js";
import { $, h } from "./dom.js";
import { ScenarioForm, getAt, setAt } from "./form.js";
import { MapView, setTerrainNote } from "./map.js";
import { JobsPanel, MissionPanel, metricsTable, verificationMarks, verificationView } from "./panels.js";
import { ProfileChart } from "./profile.js";
import { fmt } from "./svg.js";

const ACTIVE = new Set(["queued", "running"]);
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
const clone = (doc) => structuredClone(doc);

class App {
  async start() {
    this.api = new Api({ askKey: () => this.askKey() });
    this.config = await (await fetch("/ui/config", { cache: "no-cache" })).json();
    this.scenario = null;
    this.job = null;
    this.follow = null;
    this.terrainCache = new Map();
    this.profileSeq = 0;
    this.profileFinal = false;
    this.setupTabs();
    this.map = new MapView($("#map"), {
      tiles: this.config.tiles,
      onMove: (key, x, y, opts) => this.movePoint(key, x, y, opts),
      onAdd: (kind, x, y) => this.addAt(kind, x, y),
      onSelect: (key) => this.selected(key),
      onHover: (xy) => this.hoverMap(xy),
    });
    this.form = new ScenarioForm($("#scenario-form"), {
      onChange: (path, opts) => this.edited(path, opts),
      onSelect: (key) => this.map.select(key),
    });
    this.form.configure(this.config);
    this.chart = new ConvergenceChart($("#chart"));
    this.profile = new ProfileChart($("#profile-svg"), $("#profile-readout"), {
      onHover: (i) => this.hoverProfile(i),
    });
    this.mission = new MissionPanel($("#mission"), this.api, {
      formats: this.config.formats, defaultEndpoint: this.config.default_endpoint,
    });
    this.jobs = new JobsPanel($("#jobs"), this.api, { onOpen: (id) => this.openJob(id) });
    this.wire();
    new ResizeObserver(() => { this.profile.draw(); this.map.invalidate(); }).observe($(".view"));
    await this.loadScenarioList();
    await this.route();
    document.body.dataset.ready = "true";
  }

  // -- page furniture -----------------------------------------------------------------------------
  setupTabs() {
    const tabs = [...document.querySelectorAll('[role="tab"]')];
    const show = (tab, focus) => {
      for (const t of tabs) {
        const on = t === tab;
        t.setAttribute("aria-selected", String(on));
        t.tabIndex = on ? 0 : -1;
        $(`#${t.getAttribute("aria-controls")}`).hidden = !on;
      }
      if (focus) tab.focus();
      if (tab.id === "tab-jobs") this.jobs.load();
      if (tab.id === "tab-plan") this.chart.draw();
    };
    this.showTab = (name, focus = false) => show($(`#tab-${name}`), focus);
    tabs.forEach((tab, i) => {
      tab.addEventListener("click", () => show(tab, false));
      tab.addEventListener("keydown", (e) => {
        const step = { ArrowRight: 1, ArrowLeft: -1, Home: -i, End: tabs.length - 1 - i }[e.key];
        if (step === undefined) return;
        e.preventDefault();
        show(tabs[(i + step + tabs.length) % tabs.length], true);
      });
    });
  }

  wire() {
    $("#plan-button").addEventListener("click", () => this.submit());
    $("#cancel-button").addEventListener("click", () => this.cancel());
    $("#open-file").addEventListener("click", () => $("#file-input").click());
    $("#file-input").addEventListener("change", (e) => this.openFile(e.target.files[0]));
    $("#scenario-select").addEventListener("change", (e) => {
      if (e.target.value) this.openScenario(e.target.value);
    });
    $("#save-scenario").addEventListener("click", () => this.saveScenario());
    $("#fit-map").addEventListener("click", () => this.map.fit());
    $("#remove-selected").addEventListener("click", () => this.removeSelected());
    document.querySelectorAll("[data-add]").forEach((button) => button.addEventListener("click", () => {
      if (!this.scenario) return;
      this.map.startAdd(button.dataset.add);
      $("#map-hint").textContent = `Click the map to place the ${button.textContent.replace("+ ", "").toLowerCase()} (Esc cancels).`;
    }));
    window.addEventListener("hashchange", () => this.route());
  }

  status(text) {
    $("#run-status").textContent = text;
  }

  askKey() {
    const dialog = $("#key-dialog");
    const input = $("#key-input");
    input.value = "";
    if (!this.keyWired) {
      $("#key-cancel").addEventListener("click", () => dialog.close("cancel"));
      this.keyWired = true;
    }
    if (this.keyAsked) return this.keyAsked; // one dialog for every call that needs the key
    this.keyAsked = new Promise((resolve) => {
      dialog.addEventListener("close", () => {
        this.keyAsked = null;
        resolve(dialog.returnValue === "ok" && input.value ? input.value : null);
      }, { once: true });
      dialog.returnValue = "";
      dialog.showModal();
    });
    return this.keyAsked;
  }

  async route() {
    const params = new URLSearchParams(location.hash.slice(1));
    if (params.get("job") && (!this.job || this.job.id !== params.get("job"))) {
      await this.openJob(params.get("job"));
    } else if (params.get("scenario") && params.get("scenario") !== this.scenarioName) {
      await this.openScenario(params.get("scenario"));
    } else if (!this.scenario && !params.toString()) {
      const names = [...$("#scenario-select").options].map((o) => o.value);
      if (names.includes("example")) await this.openScenario("example");
    }
  }

  setHash(key, value) {
    const next = `#${key}=${encodeURIComponent(value)}`;
    if (location.hash !== next) history.replaceState(null, "", next);
  }

  // -- scenarios ----------------------------------------------------------------------------------
  async loadScenarioList() {
    const select = $("#scenario-select");
    try {
      const { data } = await this.api.get("/scenarios");
      for (const s of data.scenarios) {
        const parts = [`${s.missiles} zones`];
        if (s.cylinders) parts.push(`${s.cylinders} cylinders`);
        if (s.vias) parts.push(`${s.vias} vias`);
        if (s.terrain && s.terrain !== "shekel") parts.push(s.terrain);
        if (s.geo) parts.push("geo");
        select.append(h("option", { value: s.name, text: `${s.name} (${parts.join(", ")})`, disabled: Boolean(s.error) }));
      }
      if (!data.scenarios.length) select.options[0].textContent = "No committed scenarios here";
    } catch (error) {
      select.options[0].textContent = `Scenarios unavailable (${error.message})`;
    }
  }

  async openScenario(name) {
    try {
      const { data } = await this.api.get(`/scenarios/${encodeURIComponent(name)}`);
      this.scenarioName = name;
      $("#scenario-select").value = name;
      this.setScenario(data, { label: name });
      this.setHash("scenario", name);
    } catch (error) {
      this.status(`Cannot open ${name}: ${error.message}`);
    }
  }

  async openFile(file) {
    if (!file) return;
    $("#file-input").value = "";
    let doc;
    try {
      doc = JSON.parse(await file.text());
    } catch (error) {
      this.status(`${file.name} is not JSON: ${error.message}`);
      return;
    }
    try {
      if (doc && doc.type === "FeatureCollection") {
        await this.importDoc(doc, "application/geo+json", file.name);
      } else if (doc && doc.fileType === "Plan") {
        await this.importDoc(doc, "application/json", file.name);
      } else if (doc && doc.input && Array.isArray(doc.path)) {
        this.setScenario(doc.input, { label: file.name });
        this.showResult({ id: null, status: "file", result: doc }, { fromFile: true });
      } else {
        this.setScenario(doc, { label: file.name });
      }
      this.scenarioName = null;
      $("#scenario-select").value = "";
      history.replaceState(null, "", location.pathname);
    } catch (error) {
      this.status(`Cannot open ${file.name}: ${error.message}`);
      const errors = error.fieldErrors || [];
      this.notes([`${file.name}: ${error.message}`, ...errors.map((e) => `${e.pointer.slice(1).replaceAll("/", ".")}: ${e.msg}`)]);
    }
  }

  async importDoc(doc, contentType, name) {
    const { data } = await this.api.request("POST", "/scenario/import", { json: doc, contentType });
    this.setScenario(data.scenario, { label: name });
    this.notes(data.notes.length ? [`Imported ${name}:`, ...data.notes] : [`Imported ${name}.`]);
  }

  notes(lines) {
    const box = $("#scenario-notes");
    box.hidden = !lines || !lines.length;
    box.replaceChildren(...(lines || []).map((line) => h("span", { text: line })));
  }

  setScenario(doc, { label, keepJob = false } = {}) {
    this.scenario = clone(doc);
    this.scenarioLabel = label || doc.name || "scenario";
    if (!keepJob) {
      this.stopFollowing();
      this.job = null;
      this.map.setPath(null);
      this.map.setMarks([]);
      this.profile.set(null);
      this.mission.setJob(null);
      this.resetPlanPanel();
      this.notes([]);
    }
    this.form.render(this.scenario);
    this.map.setScenario(this.scenario, { fit: true });
    $("#map").dataset.scenario = this.scenarioLabel;
    this.scheduleTerrain();
    $("#plan-button").disabled = false;
    $("#save-scenario").disabled = false;
    this.status(`${this.scenarioLabel}: ${(this.scenario.missiles || []).length} kill zones, ` +
                `${(this.scenario.radars || []).length} radars`);
  }

  edited(path, { structure = false } = {}) {
    if (structure) this.form.render(this.scenario);
    this.map.setScenario(this.scenario);
    if (["bounds", "terrain", "geo"].includes(path[0])) this.scheduleTerrain();
    if (this.shownPath) this.scheduleProfile(this.shownPath.path, this.shownPath.fixed, { edit: true });
  }

  movePoint(key, x, y, { refocus = false } = {}) {
    const path = key.split(".").map((p) => (/^\d+$/.test(p) ? Number(p) : p));
    const old = getAt(this.scenario, path) || [];
    const round = (v) => Math.round(v * 1e4) / 1e4;
    setAt(this.scenario, path, [round(x), round(y), ...(old.length === 3 ? [old[2]] : [])]);
    this.form.render(this.scenario);
    this.edited(path);
    if (refocus) this.map.focusPoint(key);
  }

  addAt(kind, x, y) {
    $("#map-hint").textContent = "";
    if (!kind) return;
    if (kind === "via") {
      this.scenario.vias = [...(this.scenario.vias || []), [x, y]];
    } else if (kind === "radar") {
      this.scenario.radars = [...(this.scenario.radars || []), { at: [x, y], radius: 0.75 }];
    } else {
      this.scenario.missiles = [...(this.scenario.missiles || []), { at: [x, y], radius: 0.25, shape: kind }];
    }
    this.form.open.add(kind === "via" ? "vias" : kind === "radar" ? "radars" : "missiles");
    this.edited([kind === "via" ? "vias" : kind === "radar" ? "radars" : "missiles"], { structure: true });
    $("#map-hint").textContent = `Added a ${kind === "via" ? "via" : kind === "radar" ? "radar" : `kill zone (${kind})`} at (${x}, ${y}).`;
  }

  selected(key) {
    this.form.highlight(key);
    $("#remove-selected").disabled = !key;
    $("#map-hint").textContent = key ? `Selected ${key}.` : "";
  }

  removeSelected() {
    const key = this.map.selected;
    if (!key) return;
    const [kind, index] = key.split(".");
    this.scenario[kind].splice(Number(index), 1);
    this.map.selected = null;
    this.selected(null);
    this.edited([kind], { structure: true });
    $("#map-hint").textContent = `Removed ${key}.`;
  }

  saveScenario() {
    const blob = new Blob([`${JSON.stringify(this.scenario, null, 2)}\n`], { type: "application/json" });
    const url = URL.createObjectURL(blob);
    const a = h("a", { href: url, download: `${this.scenario.name || "scenario"}.json`, class: "visually-hidden" });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }

  // -- terrain and profile ------------------------------------------------------------------------
  scheduleTerrain() {
    clearTimeout(this.terrainTimer);
    this.terrainTimer = setTimeout(() => this.loadTerrain(), 150);
  }

  async loadTerrain() {
    const s = this.scenario;
    if (!s) return;
    const parts = { bounds: s.bounds };
    if (s.terrain) parts.terrain = s.terrain;
    if (s.geo) parts.geo = s.geo;
    const key = JSON.stringify(parts);
    let image = this.terrainCache.get(key);
    if (!image) {
      setTerrainNote(this.map, "rendering the terrain…");
      try {
        ({ data: image } = await this.api.post("/scenario/terrain", parts));
        this.terrainCache.set(key, image);
      } catch (error) {
        setTerrainNote(this.map, `terrain not shown: ${error.message}`);
        this.map.setTerrain(null);
        return;
      }
    }
    if (JSON.stringify({ bounds: this.scenario.bounds, ...(this.scenario.terrain ? { terrain: this.scenario.terrain } : {}),
                         ...(this.scenario.geo ? { geo: this.scenario.geo } : {}) }) !== key) return;
    this.map.setTerrain(image);
    const range = image.height_range_m
      ? `${image.height_range_m[0].toFixed(0)}–${image.height_range_m[1].toFixed(0)} m AMSL`
      : `${fmt(image.height_range[0])}–${fmt(image.height_range[1])} units`;
    setTerrainNote(this.map, `terrain ${range}` +
      (image.contour_interval ? `, contours every ${fmt(image.contour_interval)} u` : ""));
    $("#map").dataset.terrain = image.key;
  }

  scheduleProfile(path, fixed, { final = false, edit = false } = {}) {
    this.shownPath = { path, fixed };
    if (final && this.job && this.job.id && !edit) {
      this.fetchProfile(() => this.api.get(`/plan/${this.job.id}/profile`), true);
      return;
    }
    if (this.profileFinal && !edit) return; // a late progress report after the final path
    this.pendingProfile = { path, fixed };
    if (!this.profileBusy) this.drainProfiles();
  }

  async drainProfiles() {
    this.profileBusy = true;
    while (this.pendingProfile) {
      const { path, fixed } = this.pendingProfile;
      this.pendingProfile = null;
      await this.fetchProfile(() => this.api.post("/scenario/profile",
        { scenario: this.scenario, path, fixed_points: fixed || [], samples: 400 }), false);
    }
    this.profileBusy = false;
  }

  async fetchProfile(call, final) {
    this.profileSeq += 1;
    const seq = this.profileSeq;
    if (final) this.profileFinal = true;
    try {
      const { data } = await call();
      if (seq !== this.profileSeq) return; // a newer profile was asked for
      this.profile.set(data);
    } catch (error) {
      if (seq === this.profileSeq) $("#profile-readout").textContent = `Profile not available: ${error.message}`;
    }
  }

  hoverMap(xy) {
    if (!xy || !this.profile.data) {
      this.profile.setCursor(null);
      this.map.setCursor(null);
      return;
    }
    const i = this.profile.indexAt(xy[0], xy[1]);
    this.profile.setCursor(i);
    this.map.setCursor(this.profile.data.x[i], this.profile.data.y[i]);
  }

  hoverProfile(i) {
    if (i === null || !this.profile.data) this.map.setCursor(null);
    else this.map.setCursor(this.profile.data.x[i], this.profile.data.y[i]);
  }

  // -- planning -----------------------------------------------------------------------------------
  resetPlanPanel() {
    $("#job-line").textContent = "No plan yet: open a scenario and press Plan.";
    $("#generation").textContent = "–";
    this.setProgressCount(0);
    $("#elapsed").textContent = "–";
    $("#progress-bar").value = 0;
    $("#best-metrics").replaceChildren();
    $("#metrics-title").textContent = "Best path so far";
    $("#verification").replaceChildren(h("p", { class: "hint", text: "Shown when the plan is done." }));
    this.chart.reset(getAt(this.scenario || {}, ["planner", "generations"]) ?? 100,
                     (this.scenario && this.scenario.preferences) || { path_length_ratio: 1.5, kill: 0, radar: 30, altitude: 0.5 });
    this.profileFinal = false;
    this.shownPath = null;
    $("#map").dataset.progressPaths = "0";
    document.body.dataset.job = "none";
  }

  setProgressCount(n) {
    this.progressCount = n;
    const el = $("#progress-count");
    el.dataset.count = String(n);
    el.textContent = `${n} progress update${n === 1 ? "" : "s"}`;
  }

  async submit() {
    if (!this.scenario) return;
    this.form.clearErrors();
    $("#plan-button").disabled = true;
    this.status(`${this.scenarioLabel}: submitting…`);
    try {
      const { data } = await this.api.post("/plan", this.scenario);
      this.startJob(data);
    } catch (error) {
      $("#plan-button").disabled = false;
      if ([413, 415, 422].includes(error.status)) {
        this.showTab("scenario");
        const placed = this.form.showErrors(error.fieldErrors, `The service refused the scenario: ${error.message}`);
        this.status(`Refused (${error.status}): ${placed} field${placed === 1 ? "" : "s"} to fix — ${error.message}`);
        document.body.dataset.job = "refused";
      } else {
        this.status(`Not submitted: ${error.message}`);
      }
    }
  }

  startJob(job) {
    this.job = job;
    this.setHash("job", job.id);
    this.resetPlanPanel();
    this.map.setPath(null);
    this.map.setMarks([]);
    this.profile.set(null);
    this.mission.setJob(null);
    this.showTab("plan");
    this.showStatus(job);
    this.followJob(job.id);
  }

  stopFollowing() {
    if (this.follow) this.follow.abort();
    this.follow = null;
  }

  async followJob(id) {
    this.stopFollowing();
    const controller = new AbortController();
    this.follow = controller;
    let ended = false;
    for (let attempt = 0; !ended && attempt < 30 && !controller.signal.aborted; attempt += 1) {
      try {
        for await (const event of this.api.events(`/plan/${id}/events`, controller.signal)) {
          if (event.event === "progress") this.onProgress(event.data);
          else if (event.event === "status" || event.event === "end") this.showStatus(event.data);
          if (event.event === "end") { ended = true; break; }
        }
      } catch (error) {
        if (controller.signal.aborted) return;
        if (error.status === 404) break;
      }
      if (!ended) await sleep(1000); // the stream broke off: pick it up again
    }
    if (controller.signal.aborted) return;
    this.follow = null;
    await this.loadJob(id);
  }

  onProgress(p) {
    if (!this.job) return;
    this.setProgressCount(this.progressCount + 1);
    $("#generation").textContent = `generation ${p.generation}/${p.generations}`;
    $("#elapsed").textContent = `${fmt(p.elapsed_s, 3)} s`;
    $("#progress-bar").max = p.generations || 1;
    $("#progress-bar").value = p.generation;
    $("#best-metrics").replaceChildren(metricsTable(p.metrics),
      h("p", { class: `hint ${p.success ? "ok" : ""}`, text: p.success ? "meets every constraint and preference"
        : p.feasible ? "meets the constraints, not yet every preference" : "does not meet the constraints yet" }));
    this.chart.add(p);
    if (p.path) {
      this.map.setPath(p.path, { final: false });
      this.scheduleProfile(p.path, []);
    }
    document.body.dataset.job = "running";
  }

  showStatus(job) {
    if (!this.job || job.id !== this.job.id) return;
    this.job = { ...this.job, ...job };
    const active = ACTIVE.has(job.status);
    $("#cancel-button").disabled = !active;
    $("#plan-button").disabled = active || !this.scenario;
    const line = `job ${job.id.slice(0, 8)} · ${job.scenario} · ${job.status}` +
      (job.error ? ` · ${job.error}` : "");
    $("#job-line").textContent = line;
    $("#job-line").dataset.status = job.status;
    this.status(line);
    document.body.dataset.job = job.status;
  }

  async loadJob(id) {
    try {
      const { data } = await this.api.get(`/plan/${id}`);
      if (!this.job || this.job.id !== id) return;
      this.showStatus(data);
      if (data.result) this.showResult(data);
      else $("#verification").replaceChildren(h("p", { class: "hint", text: data.error || `The job is ${data.status} and has no result.` }));
      this.jobs.load();
    } catch (error) {
      this.status(`Cannot read job ${id}: ${error.message}`);
    }
  }

  showResult(job, { fromFile = false } = {}) {
    const result = job.result;
    if (fromFile) this.job = { ...job, id: null };
    this.map.setPath(result.path, { final: true, fixed: result.fixed_points || [], flyable: result.flyable });
    this.map.setMarks(verificationMarks(result));
    $("#verification").replaceChildren(verificationView(result));
    $("#best-metrics").replaceChildren(metricsTable(result.metrics));
    $("#metrics-title").textContent = result.stopped_early ? "Best path when stopped" : "Final path";
    this.chart.setHistory(result.history, (result.parameters || {}).generations);
    const generations = (result.parameters || {}).generations;
    $("#generation").textContent = `${(result.history || []).length ? result.history[result.history.length - 1].generation : 0}` +
      `/${generations ?? "–"} generations`;
    $("#elapsed").textContent = `${fmt(result.elapsed_s, 3)} s`;
    $("#progress-bar").max = 1;
    $("#progress-bar").value = 1;
    this.scheduleProfile(result.path, result.fixed_points || [], { final: !fromFile });
    if (fromFile) {
      $("#job-line").textContent = `result file · ${result.scenario} · ${result.flyable ? "flyable" : "not flyable"}`;
      document.body.dataset.job = "file";
    } else {
      this.mission.setJob(job);
      document.body.dataset.job = `done-${job.status}`;
    }
    this.showTab("plan");
  }

  async cancel() {
    if (!this.job || !this.job.id) return;
    $("#cancel-button").disabled = true;
    this.status(`job ${this.job.id.slice(0, 8)}: cancelling…`);
    try {
      const { data } = await this.api.delete(`/plan/${this.job.id}`);
      this.showStatus(data);
    } catch (error) {
      this.status(`Cancel failed: ${error.message}`);
      $("#cancel-button").disabled = false;
    }
  }

  async openJob(id) {
    this.stopFollowing();
    try {
      const { data } = await this.api.get(`/plan/${id}`);
      const scenario = data.result ? data.result.input
        : (await this.api.get(`/plan/${id}/scenario`)).data;
      this.scenarioName = null;
      $("#scenario-select").value = "";
      this.setScenario(scenario, { label: data.scenario });
      this.job = data;
      this.setHash("job", id);
      this.showStatus(data);
      if (ACTIVE.has(data.status)) {
        this.showTab("plan");
        this.followJob(id);
      } else if (data.result) {
        this.showResult(data);
      } else {
        this.showTab("plan");
        $("#verification").replaceChildren(h("p", { class: "hint", text: data.error || `The job is ${data.status}.` }));
      }
    } catch (error) {
      this.status(`Cannot open job ${id}: ${error.message}`);
    }
  }
}

const app = new App();
window.addEventListener("DOMContentLoaded", () => {
  app.start().catch((error) => {
    document.body.dataset.ready = "error";
    $("#run-status").textContent = `The page could not start: ${error.message}`;
  });
});
