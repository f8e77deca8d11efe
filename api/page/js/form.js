// The scenario form: every field of SPEC §1 the operator edits (points, zones, limits and
// clearance, preferences, planner and mission settings, geo), written into the scenario
// document as typed; keys the form does not know are kept as they are. The service is the
// judge of validity: its 422 problem names each field by a JSON pointer, and the message is
// shown beside the input that carries that pointer (or the nearest enclosing one).

import { h } from "./dom.js";

const DEFAULT_GEO = { origin: { lat: -35.363261, lon: 149.16523, alt_amsl_m: 584.0 },
                      unit_m: 100.0, vertical_unit_m: 100.0, rotation_deg: 0.0 };

export function getAt(doc, path) {
  return path.reduce((node, key) => (node === undefined || node === null ? undefined : node[key]), doc);
}

export function setAt(doc, path, value) {
  let node = doc;
  path.slice(0, -1).forEach((key, i) => {
    if (node[key] === undefined || node[key] === null || typeof node[key] !== "object") {
      node[key] = typeof path[i + 1] === "number" ? [] : {};
    }
    node = node[key];
  });
  node[path[path.length - 1]] = value;
}

export function deleteAt(doc, path) {
  const parent = getAt(doc, path.slice(0, -1));
  if (parent && typeof parent === "object") delete parent[path[path.length - 1]];
}

function pointer(path) {
  return `/${path.join("/")}`;
}

/** What an input's text means: a number when it reads as one, else the text as typed (the
 * service then says what is wrong with it), or ``empty`` for a blank. */
function parseNumber(raw, empty) {
  const value = raw.trim();
  if (value === "") return empty;
  const number = Number(value);
  return Number.isFinite(number) ? number : value;
}

let uid = 0;
function nextId(prefix) {
  uid += 1;
  return `${prefix}-${uid}`;
}

export class ScenarioForm {
  constructor(root, { onChange, onSelect }) {
    this.root = root;
    this.onChange = onChange;
    this.onSelect = onSelect;
    this.algorithms = [];
    this.caps = {};
    this.doc = null;
    this.open = new Set(["points", "planner", "limits"]);
  }

  configure({ algorithms, caps }) {
    this.algorithms = algorithms || [];
    this.caps = caps || {};
  }

  render(doc) {
    this.doc = doc;
    const root = this.root;
    // keep which sections are open across renders
    root.querySelectorAll("details[data-section]").forEach((d) => {
      if (d.open) this.open.add(d.dataset.section); else this.open.delete(d.dataset.section);
    });
    root.replaceChildren();
    if (!doc) {
      root.append(h("p", { class: "hint", text: "Open a committed scenario or a local file to begin." }));
      return;
    }
    root.append(
      h("div", { class: "form-errors", id: "form-errors", role: "alert", hidden: true }),
      this.section("points", "Map, start and goal", [
        this.text(["name"], "Name"),
        this.pair(["bounds", "x"], "Bounds x", "low", "high", "units"),
        this.pair(["bounds", "y"], "Bounds y", "low", "high", "units"),
        this.pair(["bounds", "z"], "Bounds z (altitude band)", "low", "high", "units", [0, 1.5]),
        this.point(["start"], "Start"),
        this.point(["goal"], "Goal"),
      ]),
      this.list("vias", "Vias", ["vias"], (i) => this.point(["vias", i], `Via ${i + 1}`, true),
                () => this.addTo(["vias"], this.middle())),
      this.zones("missiles", "Kill zones"),
      this.zones("radars", "Radars"),
      this.section("limits", "Limits and clearance", [
        this.num(["limits", "max_turn_deg"], "Largest turn", "deg", 60),
        this.pair(["limits", "slope"], "Slope limits", "alpha", "beta", "dz/dh", [-1, 1]),
        this.num(["limits", "clearance", "terrain"], "Terrain clearance", "units", 0.1, this.metresHint("vertical")),
        this.num(["limits", "clearance", "zones"], "Kill-zone clearance", "units", 0.05, this.metresHint("unit")),
      ]),
      this.section("preferences", "Preferences (success thresholds)", [
        this.num(["preferences", "path_length_ratio"], "Path length ratio f1 <", "", 1.5),
        this.num(["preferences", "kill"], "Kill f2 ≤", "", 0),
        this.num(["preferences", "radar"], "Radar f3 <", "", 30),
        this.num(["preferences", "altitude"], "Altitude f4 <", "units", 0.5),
      ]),
      this.section("planner", "Planner", [
        this.select(["planner", "algorithm"], "Algorithm",
                    this.algorithms.map((a) => [a.name, a.name, a.description]), "separate-jade-plus"),
        this.select(["planner", "coordinates"], "Coordinates",
                    [["rotated", "rotated (eq. 25)"], ["cartesian", "cartesian"]], "rotated"),
        this.num(["planner", "waypoints"], "Waypoints N_w", "", 20, this.capHint("waypoints")),
        this.num(["planner", "dividing_points"], "Dividing points N_d", "", 6, this.capHint("dividing_points")),
        this.num(["planner", "population"], "Population N_p", "", 10, this.capHint("population")),
        this.num(["planner", "generations"], "Generations", "", 100, this.capHint("generations")),
        this.num(["planner", "seed"], "Seed", "", 1),
        this.check(["planner", "auto_fixed_points"], "Automatic intermediate fixed points", true),
        this.num(["planner", "time_budget_s"], "Time budget", "s", "", "blank: the planner's default", null),
      ]),
      this.section("mission", "Mission", [
        this.select(["mission", "autopilot"], "Autopilot", [["ardupilot", "ArduPilot"], ["px4", "PX4"]], "ardupilot"),
        this.select(["mission", "altitude_frame"], "Altitude frame",
                    [["relative", "relative to the start"], ["amsl", "AMSL"], ["terrain", "above terrain"]], "relative"),
        this.num(["mission", "takeoff_alt_m"], "Take-off altitude", "m", 20),
        this.num(["mission", "acceptance_radius_m"], "Acceptance radius", "m", 5),
        this.num(["mission", "speed_m_s"], "Speed", "m/s", "", "blank: the vehicle's own", null),
        this.select(["mission", "end"], "Mission end",
                    [["rtl", "return to launch"], ["land", "land at the goal"], ["none", "none"]], "rtl"),
      ]),
      this.geoSection(),
      this.terrainSection(),
    );
  }

  section(key, title, children, count = null) {
    return h("details", { "data-section": key, open: this.open.has(key) },
             h("summary", {}, title, count === null ? null : h("span", { class: "count", text: ` (${count})` })),
             h("div", { class: "section-body" }, children));
  }

  field(path, label, control, unit, hint) {
    const wrap = h("div", { class: "field", dataset: { pointer: pointer(path) } },
                   h("label", { for: control.id, text: label }),
                   h("div", { class: "control" }, control, unit ? h("span", { class: "unit", text: unit }) : null));
    if (hint) wrap.append(h("p", { class: "hint", text: hint }));
    return wrap;
  }

  input(path, { value, placeholder, inputmode, empty, kind = "number", width }) {
    const id = nextId("f");
    const shown = value === undefined || value === null ? "" : String(value);
    const input = h("input", { id, type: "text", value: shown, placeholder, inputmode,
                               autocomplete: "off", spellcheck: "false", class: width,
                               dataset: { pointer: pointer(path) } });
    input.addEventListener("change", () => {
      if (kind === "text") setAt(this.doc, path, input.value);
      else {
        const parsed = parseNumber(input.value, empty);
        if (parsed === undefined) deleteAt(this.doc, path); else setAt(this.doc, path, parsed);
      }
      this.clearFieldError(input);
      this.onChange(path);
    });
    return input;
  }

  text(path, label) {
    return this.field(path, label, this.input(path, { value: getAt(this.doc, path), kind: "text" }));
  }

  num(path, label, unit, placeholder, hint, empty) {
    const control = this.input(path, { value: getAt(this.doc, path), placeholder,
                                       inputmode: "decimal", empty });
    return this.field(path, label, control, unit, hint);
  }

  pair(path, label, first, second, unit, placeholders = ["", ""]) {
    const value = getAt(this.doc, path) || [];
    const fieldset = h("fieldset", { class: "pair", dataset: { pointer: pointer(path) } },
                       h("legend", { text: label }));
    [first, second].forEach((name, i) => {
      const input = this.input([...path, i], { value: value[i], placeholder: placeholders[i],
                                               inputmode: "decimal", width: "short" });
      input.addEventListener("change", () => this.clearFieldError(fieldset));
      fieldset.append(h("label", { for: input.id, class: "sub", text: name }), input);
    });
    if (unit) fieldset.append(h("span", { class: "unit", text: unit }));
    return fieldset;
  }

  /** [x, y] or [x, y, z]: a blank z puts the point on the terrain. */
  point(path, label, removable = false) {
    const value = getAt(this.doc, path) || [];
    const fieldset = h("fieldset", { class: "point", dataset: { pointer: pointer(path) } },
                       h("legend", { text: label }));
    ["x", "y", "z"].forEach((axis, i) => {
      const id = nextId("p");
      const shown = value[i] === undefined ? "" : String(value[i]);
      const input = h("input", { id, type: "text", inputmode: "decimal", value: shown, class: "short",
                                 placeholder: i === 2 ? "terrain" : "", autocomplete: "off",
                                 dataset: { pointer: pointer([...path, i]) } });
      input.addEventListener("change", () => {
        const point = [...(getAt(this.doc, path) || [])];
        const parsed = parseNumber(input.value, undefined);
        if (i === 2 && parsed === undefined) point.length = 2;
        else point[i] = parsed === undefined ? "" : parsed;
        setAt(this.doc, path, point);
        this.clearFieldError(fieldset);
        this.onChange(path);
      });
      fieldset.append(h("label", { for: id, class: "sub", text: axis }), input);
    });
    if (removable) {
      fieldset.append(h("button", { type: "button", class: "small", "aria-label": `Remove ${label}`,
                                    text: "Remove", onclick: () => this.removeFrom(path) }));
    }
    return fieldset;
  }

  select(path, label, options, fallback) {
    const id = nextId("s");
    const current = getAt(this.doc, path) ?? fallback;
    const select = h("select", { id, dataset: { pointer: pointer(path) } });
    const names = options.map((o) => o[0]);
    if (!names.includes(current)) options = [[current, `${current} (unknown here)`], ...options];
    for (const [value, text, title] of options) {
      select.append(h("option", { value, text, title, selected: value === current }));
    }
    select.addEventListener("change", () => {
      setAt(this.doc, path, select.value);
      this.clearFieldError(select);
      this.onChange(path);
    });
    return this.field(path, label, select);
  }

  check(path, label, fallback) {
    const id = nextId("c");
    const input = h("input", { id, type: "checkbox", checked: (getAt(this.doc, path) ?? fallback) === true,
                               dataset: { pointer: pointer(path) } });
    input.addEventListener("change", () => {
      setAt(this.doc, path, input.checked);
      this.onChange(path);
    });
    return h("div", { class: "field check", dataset: { pointer: pointer(path) } }, input,
             h("label", { for: id, text: label }));
  }

  list(key, title, path, row, add) {
    const items = getAt(this.doc, path) || [];
    const body = items.map((_, i) => row(i));
    body.push(h("button", { type: "button", class: "small add", onclick: add, text: `Add ${title.toLowerCase().replace(/s$/, "")}` }));
    const section = this.section(key, title, body, items.length);
    section.dataset.pointer = pointer(path);
    return section;
  }

  zones(kind, title) {
    const items = this.doc[kind] || [];
    const radar = kind === "radars";
    const table = h("table", { class: "zones", dataset: { pointer: `/${kind}` } },
                    h("caption", { class: "visually-hidden", text: title }),
                    h("thead", {}, h("tr", {}, ["#", "x", "y", "z", "radius"].concat(radar ? ["intensity"] : [])
                      .concat(["shape", ""]).map((t) => h("th", { scope: "col", text: t })))));
    const tbody = h("tbody");
    items.forEach((zone, i) => {
      const base = [kind, i];
      const tr = h("tr", { dataset: { pointer: pointer(base), zone: `${kind}.${i}` } });
      tr.append(h("th", { scope: "row" }, h("button", { type: "button", class: "link",
                                                        "aria-label": `Show ${kind}.${i} on the map`,
                                                        text: String(i), onclick: () => this.onSelect(`${kind}.${i}`) })));
      const at = zone.at || [];
      [0, 1, 2].forEach((k) => {
        const id = nextId("z");
        const input = h("input", { id, type: "text", inputmode: "decimal", class: k === 2 ? "tinier" : "tiny",
                                   value: at[k] === undefined ? "" : String(at[k]),
                                   placeholder: k === 2 ? "gnd" : "",
                                   title: k === 2 ? "blank: on the terrain" : null,
                                   "aria-label": `${kind}.${i} ${["x", "y", "z"][k]}`,
                                   dataset: { pointer: pointer([...base, "at", k]) } });
        input.addEventListener("change", () => {
          const point = [...(zone.at || [])];
          const parsed = parseNumber(input.value, undefined);
          if (k === 2 && parsed === undefined) point.length = 2;
          else point[k] = parsed === undefined ? "" : parsed;
          zone.at = point;
          this.clearFieldError(input);
          this.onChange([...base, "at"]);
        });
        tr.append(h("td", {}, input));
      });
      const numbers = radar ? [["radius", 0.75], ["intensity", 0.25]] : [["radius", 0.25]];
      for (const [name, fallback] of numbers) {
        const input = this.input([...base, name], { value: zone[name], placeholder: String(fallback),
                                                   inputmode: "decimal", width: "tinier" });
        input.setAttribute("aria-label", `${kind}.${i} ${name}`);
        tr.append(h("td", {}, input));
      }
      const shape = h("select", { "aria-label": `${kind}.${i} shape`, dataset: { pointer: pointer([...base, "shape"]) } },
                      ["ball", "cylinder"].map((s) => h("option", { value: s, text: s, selected: (zone.shape || "ball") === s })));
      shape.addEventListener("change", () => {
        zone.shape = shape.value;
        this.onChange([...base, "shape"]);
      });
      tr.append(h("td", {}, shape));
      tr.append(h("td", {}, h("button", { type: "button", class: "small", text: "✕",
                                          "aria-label": `Remove ${kind}.${i}`, title: `Remove ${kind}.${i}`,
                                          onclick: () => this.removeFrom(base) })));
      tbody.append(tr);
    });
    table.append(tbody);
    const add = h("button", { type: "button", class: "small add", text: radar ? "Add radar" : "Add kill zone",
                              onclick: () => this.addTo([kind], radar ? { at: this.middle(), radius: 0.75 }
                                : { at: this.middle(), radius: 0.25, shape: "ball" }) });
    const section = this.section(kind, title, [h("div", { class: "table-wrap" }, table), add], items.length);
    section.dataset.pointer = `/${kind}`;
    return section;
  }

  geoSection() {
    const given = Boolean(this.doc.geo && this.doc.geo.origin);
    const id = nextId("g");
    const toggle = h("input", { id, type: "checkbox", checked: given, dataset: { pointer: "/geo" } });
    toggle.addEventListener("change", () => {
      if (toggle.checked) this.doc.geo = { ...structuredClone(DEFAULT_GEO), ...(this.doc.geo || {}),
                                           origin: { ...DEFAULT_GEO.origin, ...((this.doc.geo || {}).origin || {}) } };
      else delete this.doc.geo;
      this.onChange(["geo"]);
      this.render(this.doc);
    });
    const children = [h("div", { class: "field check", dataset: { pointer: "/geo" } }, toggle,
                        h("label", { for: id, text: "Place the scenario on Earth (geo origin)" })),
                      h("p", { class: "hint", text: given
                        ? "Units map to metres here; missions fly at this place."
                        : "No origin: the default one is used, and uploads need force." })];
    if (given) {
      children.push(
        this.num(["geo", "origin", "lat"], "Origin latitude", "deg"),
        this.num(["geo", "origin", "lon"], "Origin longitude", "deg"),
        this.num(["geo", "origin", "alt_amsl_m"], "Altitude of z = 0", "m AMSL"),
        this.num(["geo", "unit_m"], "Metres per unit", "m", 100),
        this.num(["geo", "vertical_unit_m"], "Metres per height unit", "m", 100),
        this.num(["geo", "rotation_deg"], "Rotation of x from east", "deg", 0),
      );
    }
    return this.section("geo", "Geo", children);
  }

  terrainSection() {
    const terrain = this.doc.terrain || { kind: "shekel" };
    const children = [h("p", { class: "hint", text: `Kind: ${terrain.kind || "shekel"}` })];
    if (!terrain.kind || terrain.kind === "shekel") {
      children.push(this.num(["terrain", "scale"], "Shekel scale s", "units", 0.1),
                    h("p", { class: "hint", text: `${(terrain.peaks || []).length || 30} peaks${terrain.peaks ? "" : " (SPEC §7 defaults)"}` }));
    } else if (terrain.kind === "flat") {
      children.push(this.num(["terrain", "height"], "Height", "units", 0));
    } else if (terrain.kind === "grid") {
      const rows = (terrain.heights || []).length;
      const cols = rows ? terrain.heights[0].length : 0;
      children.push(h("p", { class: "hint", text: `${cols} × ${rows} heights from (${terrain.origin}) every (${terrain.spacing}) units` }));
    } else if (terrain.kind === "geotiff") {
      children.push(this.text(["terrain", "path"], "Raster file"));
    }
    const section = this.section("terrain", "Terrain", children);
    section.dataset.pointer = "/terrain";
    return section;
  }

  metresHint(kind) {
    if (!this.doc.geo || !this.doc.geo.origin) return null;
    const factor = kind === "vertical" ? (this.doc.geo.vertical_unit_m ?? 100) : (this.doc.geo.unit_m ?? 100);
    return `1 unit = ${factor} m`;
  }

  capHint(name) {
    return this.caps[name] ? `at most ${this.caps[name]} here` : null;
  }

  middle() {
    const b = this.doc.bounds || { x: [0, 10], y: [0, 10] };
    return [(b.x[0] + b.x[1]) / 2, (b.y[0] + b.y[1]) / 2];
  }

  addTo(path, item) {
    const list = getAt(this.doc, path) || [];
    list.push(item);
    setAt(this.doc, path, list);
    const key = path[0];
    this.open.add(key);
    this.onChange(path, { structure: true });
  }

  removeFrom(path) {
    const list = getAt(this.doc, path.slice(0, -1));
    list.splice(path[path.length - 1], 1);
    this.onChange(path.slice(0, -1), { structure: true });
  }

  /** Scroll to and mark a zone's row (``missiles.3``). */
  highlight(key) {
    this.root.querySelectorAll("tr.selected").forEach((tr) => tr.classList.remove("selected"));
    if (!key) return;
    const row = this.root.querySelector(`tr[data-zone="${key}"]`);
    if (!row) return;
    const details = row.closest("details");
    if (details && !details.open) details.open = true;
    row.classList.add("selected");
    row.scrollIntoView({ block: "nearest" });
  }

  clearErrors() {
    this.root.querySelectorAll(".field-error").forEach((e) => e.remove());
    this.root.querySelectorAll("[aria-invalid]").forEach((e) => {
      e.removeAttribute("aria-invalid");
      e.removeAttribute("aria-describedby");
    });
    this.root.querySelectorAll(".invalid").forEach((e) => e.classList.remove("invalid"));
    const box = this.root.querySelector("#form-errors");
    if (box) { box.hidden = true; box.replaceChildren(); }
  }

  clearFieldError(node) {
    const holder = node.closest("[data-pointer]");
    const scope = node.closest(".field, fieldset, tr") || holder;
    if (!scope) return;
    scope.classList.remove("invalid");
    scope.querySelectorAll(".field-error").forEach((e) => e.remove());
    scope.querySelectorAll("[aria-invalid]").forEach((e) => e.removeAttribute("aria-invalid"));
    if (scope.nextElementSibling && scope.nextElementSibling.classList.contains("field-error")) {
      scope.nextElementSibling.remove();
    }
  }

  /** The service's field errors beside their fields: [{pointer, msg}]; the first is focused. */
  showErrors(errors, detail) {
    this.clearErrors();
    const box = this.root.querySelector("#form-errors");
    const unplaced = [];
    let first = null;
    for (const error of errors) {
      const target = this.find(error.pointer);
      if (!target) { unplaced.push(error); continue; }
      const message = h("p", { class: "field-error", id: nextId("err"),
                               text: target.exact ? error.msg : `${error.pointer.slice(1).replaceAll("/", ".")}: ${error.msg}` });
      const node = target.node;
      const input = node.matches("input, select") ? node : node.querySelector("input, select");
      const container = node.matches("input, select") ? (node.closest(".field, fieldset, td") || node) : node;
      if (container.tagName === "TR") {
        const cell = h("td", { colspan: container.children.length });
        cell.append(message);
        const row = h("tr", { class: "field-error" }, cell);
        container.after(row);
      } else if (container.tagName === "DETAILS") {
        container.querySelector(".section-body").prepend(message);
      } else {
        container.append(message);
      }
      container.classList.add("invalid");
      if (input) {
        input.setAttribute("aria-invalid", "true");
        input.setAttribute("aria-describedby", message.id);
      }
      for (let d = container.closest("details"); d; d = d.parentElement && d.parentElement.closest("details")) d.open = true;
      if (!first) first = input || container;
    }
    if (box) {
      box.hidden = false;
      box.append(h("p", { text: detail || `The service refused the scenario (${errors.length} problem${errors.length === 1 ? "" : "s"}).` }));
      if (unplaced.length) {
        box.append(h("ul", {}, unplaced.map((e) => h("li", { text: `${e.pointer ? e.pointer.slice(1).replaceAll("/", ".") + ": " : ""}${e.msg}` }))));
      }
    }
    if (first) { first.focus(); first.scrollIntoView({ block: "center" }); } else if (box) box.scrollIntoView();
    return errors.length - unplaced.length;
  }

  /** The element for a pointer, or its nearest ancestor's. */
  find(ptr) {
    if (!ptr) return null;
    const parts = ptr.split("/").filter(Boolean);
    for (let n = parts.length; n > 0; n -= 1) {
      const key = `/${parts.slice(0, n).join("/")}`;
      const node = this.root.querySelector(`[data-pointer="${CSS.escape(key)}"]`);
      if (node) return { node, exact: n === parts.length };
    }
    return null;
  }
}
