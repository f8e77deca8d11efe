// The map: Leaflet with L.CRS.Simple in scenario units over the terrain image the service renders
// (offline), or latitude/longitude over the tiles of GCS_TILE_URL. Draws bounds, kill zones
// (balls and cylinders distinguished), radars, start, goal, vias (draggable, and movable with
// the arrow keys when focused), the path as it improves, the final path with its fixed points
// and the places where the verification found the least clearances.

import { fromLatLon, geoOf, metres, toLatLon } from "./geo.js";

const L = window.L;

const STYLE = {
  bounds: { color: "#37474f", weight: 1.5, fill: false, dashArray: "4 4", interactive: false },
  ball: { color: "#b71c1c", weight: 1.5, fillColor: "#e53935", fillOpacity: 0.18 },
  ballCore: { stroke: false, fillColor: "#b71c1c", fillOpacity: 0.22, interactive: false },
  cylinder: { color: "#7f0000", weight: 3, dashArray: "7 4", fillColor: "#c62828",
              fillOpacity: 0.34 },
  clearance: { color: "#b71c1c", weight: 1, dashArray: "1 4", fill: false, interactive: false },
  radarBall: { color: "#1565c0", weight: 1, dashArray: "2 4", fillColor: "#42a5f5",
               fillOpacity: 0.05 },
  radarCylinder: { color: "#0d47a1", weight: 2, dashArray: "8 5", fillColor: "#1e88e5",
                   fillOpacity: 0.1 },
  progress: { color: "#e65100", weight: 3, dashArray: "7 6", opacity: 0.95 },
  final: { color: "#0d47a1", weight: 3.5, opacity: 0.95 },
  unflyable: { color: "#6a1b9a", weight: 3.5, opacity: 0.95 },
};

function icon(kind, label) {
  return L.divIcon({
    className: `mk mk-${kind}`, html: `<span>${label}</span>`,
    iconSize: kind === "fixed" ? [18, 18] : [26, 26],
  });
}

export class MapView {
  constructor(element, { tiles, onMove, onAdd, onSelect, onHover, onRemove }) {
    this.tiles = tiles || null;
    this.handlers = { onMove, onAdd, onSelect, onHover, onRemove };
    this.geo = geoOf({});
    this.scenario = null;
    this.selected = null;
    this.adding = null;
    const common = { zoomSnap: 0.25, zoomDelta: 0.5, keyboard: true, boxZoom: true };
    if (this.tiles) {
      this.map = L.map(element, { ...common, maxZoom: this.tiles.max_zoom });
      L.tileLayer(this.tiles.url, { maxZoom: this.tiles.max_zoom,
                                    attribution: this.tiles.attribution }).addTo(this.map);
      L.control.scale({ imperial: false }).addTo(this.map);
    } else {
      this.map = L.map(element, { ...common, crs: L.CRS.Simple, minZoom: -6, maxZoom: 14,
                                  attributionControl: false });
      this.scaleBar = new ScaleBar(this);
      this.scaleBar.addTo(this.map);
    }
    this.map.setView([5, 5], 5);
    this.layers = {
      terrain: L.layerGroup().addTo(this.map),
      zones: L.layerGroup().addTo(this.map),
      radars: L.layerGroup().addTo(this.map),
      path: L.layerGroup().addTo(this.map),
      points: L.layerGroup().addTo(this.map),
      marks: L.layerGroup().addTo(this.map),
    };
    L.control.layers(null, {
      "Terrain": this.layers.terrain, "Kill zones": this.layers.zones,
      "Radars": this.layers.radars, "Path": this.layers.path,
      "Clearance marks": this.layers.marks,
    }, { position: "topright", collapsed: true }).addTo(this.map);
    this.legend = new Legend();
    this.legend.addTo(this.map);
    this.cursor = L.circleMarker([0, 0], { radius: 7, color: "#000", weight: 2,
                                           fillColor: "#ffeb3b", fillOpacity: 1,
                                           interactive: false, className: "map-cursor" });
    this.map.on("click", (e) => this._click(e));
    element.addEventListener("keydown", (e) => {
      if (e.key === "Escape" && this.adding) this.cancelAdd();
    });
  }

  ll(x, y, z = 0) {
    return this.tiles ? L.latLng(...toLatLon(x, y, z, this.geo)) : L.latLng(y, x);
  }

  xy(latlng) {
    return this.tiles ? fromLatLon(latlng.lat, latlng.lng, this.geo) : [latlng.lng, latlng.lat];
  }

  radius(r) {
    return this.tiles ? r * this.geo.unit : r;
  }

  setScenario(scenario, { fit = false } = {}) {
    this.scenario = scenario;
    this.geo = geoOf(scenario);
    this.legend.update(scenario, this.geo);
    if (this.scaleBar) this.scaleBar.update();
    for (const key of ["zones", "radars", "points"]) this.layers[key].clearLayers();
    const b = scenario.bounds || { x: [0, 10], y: [0, 10] };
    const [x0, x1] = b.x;
    const [y0, y1] = b.y;
    const corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]].map(([x, y]) => this.ll(x, y));
    L.polygon(corners, { ...STYLE.bounds, className: "bounds" }).addTo(this.layers.points);
    const zones = (scenario.limits && scenario.limits.clearance &&
                   scenario.limits.clearance.zones) ?? 0.05;
    (scenario.missiles || []).forEach((m, i) => this._zone("missiles", i, m, zones));
    (scenario.radars || []).forEach((r, i) => this._zone("radars", i, r, 0));
    this._point("start", scenario.start, "S", "Start");
    this._point("goal", scenario.goal, "G", "Goal");
    (scenario.vias || []).forEach((v, i) => this._point(`vias.${i}`, v, String(i + 1),
                                                        `Via ${i + 1}`));
    if (fit) this.fit();
  }

  fit() {
    if (!this.scenario) return;
    const b = this.scenario.bounds;
    const bounds = L.latLngBounds([this.ll(b.x[0], b.y[0]), this.ll(b.x[1], b.y[1]),
                                   this.ll(b.x[0], b.y[1]), this.ll(b.x[1], b.y[0])]);
    this.map.invalidateSize();
    this.map.fitBounds(bounds, { padding: [12, 12] });
  }

  _zone(kind, index, zone, margin) {
    if (!zone || !Array.isArray(zone.at)) return;
    const [x, y] = zone.at;
    const radius = Number(zone.radius ?? (kind === "missiles" ? 0.25 : 0.75));
    const shape = zone.shape === "cylinder" ? "cylinder" : "ball";
    const key = `${kind}.${index}`;
    const selected = this.selected === key;
    const group = kind === "missiles" ? this.layers.zones : this.layers.radars;
    const style = kind === "missiles" ? STYLE[shape]
      : (shape === "cylinder" ? STYLE.radarCylinder : STYLE.radarBall);
    const circle = L.circle(this.ll(x, y), {
      ...style, radius: this.radius(radius),
      weight: selected ? style.weight + 2.5 : style.weight,
      className: `${kind === "missiles" ? "zone" : "radar"} ${kind === "missiles" ? "zone" : "radar"}-${shape}${selected ? " selected" : ""}`,
    });
    const title = `${key}: ${kind === "missiles" ? "kill zone" : "radar"}, ${shape}, ` +
      `radius ${radius}${this.geo.given ? ` (${metres(radius * this.geo.unit)})` : ""}`;
    circle.bindTooltip(title, { sticky: true });
    circle.on("click", (e) => {
      if (this.adding) return;
      L.DomEvent.stopPropagation(e);
      this.select(key);
    });
    circle.addTo(group);
    if (kind === "missiles" && shape === "ball") {
      L.circle(this.ll(x, y), { ...STYLE.ballCore, radius: this.radius(radius * 0.45) })
        .addTo(group);
    }
    if (kind === "missiles" && margin > 0) {
      L.circle(this.ll(x, y), { ...STYLE.clearance, radius: this.radius(radius + margin),
                                className: "zone-clearance" }).addTo(group);
    }
  }

  _point(key, point, label, title) {
    if (!Array.isArray(point) || point.length < 2) return;
    const kind = key.startsWith("vias") ? "via" : key;
    const marker = L.marker(this.ll(point[0], point[1], point[2]), {
      icon: icon(kind, label), draggable: true, keyboard: true, autoPan: true,
      title: `${title} (${point[0]}, ${point[1]}) — drag, or focus and use the arrow keys`,
      alt: title, riseOnHover: true, zIndexOffset: kind === "via" ? 400 : 600,
    });
    marker.on("dragend", () => {
      const [x, y] = this.xy(marker.getLatLng());
      this.handlers.onMove(key, x, y);
    });
    marker.on("add", () => {
      const el = marker.getElement();
      if (!el) return;
      el.dataset.point = key;
      el.addEventListener("keydown", (e) => this._nudge(e, key, point));
    });
    marker.addTo(this.layers.points);
  }

  _nudge(event, key, point) {
    const steps = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, 1], ArrowDown: [0, -1] };
    const step = steps[event.key];
    if (!step) return;
    event.preventDefault();
    event.stopPropagation();
    const b = this.scenario.bounds;
    const unit = Math.max(b.x[1] - b.x[0], b.y[1] - b.y[0]) / (event.shiftKey ? 10 : 100);
    const round = (v) => Math.round(v * 1e6) / 1e6;
    this.handlers.onMove(key, round(point[0] + step[0] * unit), round(point[1] + step[1] * unit),
                         { refocus: true });
  }

  focusPoint(key) {
    this.layers.points.eachLayer((layer) => {
      const el = layer.getElement && layer.getElement();
      if (el && el.dataset && el.dataset.point === key) el.focus();
    });
  }

  select(key) {
    this.selected = key;
    if (this.scenario) this.setScenario(this.scenario);
    this.handlers.onSelect(key);
  }

  startAdd(kind) {
    this.adding = kind;
    this.map.getContainer().classList.add("adding");
    this.map.getContainer().focus();
  }

  cancelAdd() {
    this.adding = null;
    this.map.getContainer().classList.remove("adding");
    this.handlers.onAdd(null);
  }

  _click(event) {
    if (!this.adding) {
      if (this.selected) this.select(null);
      return;
    }
    const kind = this.adding;
    this.adding = null;
    this.map.getContainer().classList.remove("adding");
    const [x, y] = this.xy(event.latlng);
    this.handlers.onAdd(kind, Math.round(x * 1000) / 1000, Math.round(y * 1000) / 1000);
  }

  setTerrain(image) {
    this.layers.terrain.clearLayers();
    if (!image) return;
    const [x0, x1] = image.extent.x;
    const [y0, y1] = image.extent.y;
    if (this.tiles && this.geo.rotation !== 0) return; // a rotated image: the tiles show the ground
    const bounds = this.tiles ? [this.ll(x0, y0), this.ll(x1, y1)] : [[y0, x0], [y1, x1]];
    L.imageOverlay(image.image, bounds, {
      className: "terrain-image", opacity: this.tiles ? 0.55 : 1, alt: "Terrain",
    }).addTo(this.layers.terrain);
  }

  /** The path: ``final`` false while the run improves it. */
  setPath(path, { final = false, fixed = [], flyable = null } = {}) {
    this.layers.path.clearLayers();
    const container = this.map.getContainer();
    if (!path || path.length < 2) {
      container.dataset.path = "none";
      return;
    }
    container.dataset.path = final ? "final" : "progress";
    if (!final) container.dataset.progressPaths = String(Number(container.dataset.progressPaths || 0) + 1);
    const latlngs = path.map((p) => this.ll(p[0], p[1], p[2]));
    const style = !final ? STYLE.progress : (flyable === false ? STYLE.unflyable : STYLE.final);
    const line = L.polyline(latlngs, {
      ...style, className: `path ${final ? "path-final" : "path-progress"}`,
    }).addTo(this.layers.path);
    // a wide invisible line makes the path easy to hover
    const hover = L.polyline(latlngs, { opacity: 0, weight: 16, className: "path-hover" })
      .addTo(this.layers.path);
    hover.on("mousemove", (e) => this.handlers.onHover(this.xy(e.latlng)));
    hover.on("mouseout", () => this.handlers.onHover(null));
    if (final) {
      path.slice(1, -1).forEach((p) => L.circleMarker(this.ll(p[0], p[1], p[2]), {
        radius: 3, color: style.color, weight: 1, fillColor: "#fff", fillOpacity: 1,
        interactive: false, className: "waypoint",
      }).addTo(this.layers.path));
      fixed.forEach((p, i) => L.marker(this.ll(p[0], p[1], p[2]), {
        icon: icon("fixed", "◆"), keyboard: false, interactive: true,
        title: `Fixed point ${i + 1} (${p.map((v) => v.toFixed(3)).join(", ")})`,
      }).addTo(this.layers.path));
    }
    line.bringToFront();
  }

  /** Where the verification found the least clearances: [{x, y, label}]. */
  setMarks(marks) {
    this.layers.marks.clearLayers();
    for (const mark of marks || []) {
      L.circleMarker(this.ll(mark.x, mark.y, mark.z), {
        radius: 6, color: mark.ok ? "#1b5e20" : "#d50000", weight: 2.5, fill: false,
        className: `verification-mark ${mark.ok ? "ok" : "bad"}`,
      }).bindTooltip(mark.label).addTo(this.layers.marks);
    }
  }

  setCursor(x, y) {
    if (x === null || x === undefined) {
      this.cursor.remove();
      return;
    }
    this.cursor.setLatLng(this.ll(x, y));
    if (!this.map.hasLayer(this.cursor)) this.cursor.addTo(this.map);
  }

  invalidate() {
    this.map.invalidateSize();
  }
}

/** A scale bar for the scenario-unit map: metres when the scenario gives geo, else units. */
const ScaleBar = L.Control.extend({
  options: { position: "bottomleft" },
  initialize(view) { this.view = view; },
  onAdd(map) {
    this.el = L.DomUtil.create("div", "scale-bar");
    this.bar = L.DomUtil.create("div", "scale-bar-line", this.el);
    this.text = L.DomUtil.create("span", "scale-bar-text", this.el);
    map.on("zoomend moveend resize", () => this.update());
    return this.el;
  },
  update() {
    if (!this.el) return;
    const map = this.view.map;
    const pxPerUnit = 2 ** map.getZoom();
    const geo = this.view.geo;
    const perPx = (geo.given ? geo.unit : 1) / pxPerUnit;
    const target = 120 * perPx;
    const pow = 10 ** Math.floor(Math.log10(target));
    const nice = [5, 2, 1].map((f) => f * pow).find((v) => v <= target) || pow;
    this.bar.style.width = `${Math.round(nice / perPx)}px`;
    this.text.textContent = geo.given ? metres(nice) : `${+nice.toPrecision(3)} units`;
  },
});

const Legend = L.Control.extend({
  options: { position: "bottomright" },
  onAdd() {
    this.el = L.DomUtil.create("div", "legend");
    L.DomEvent.disableClickPropagation(this.el);
    L.DomEvent.disableScrollPropagation(this.el);
    this.details = L.DomUtil.create("details", "legend-symbols", this.el);
    L.DomUtil.create("summary", "", this.details).textContent = "Legend";
    const rows = [
      ["sw-ball", "kill zone, ball"], ["sw-cylinder", "kill zone, cylinder"],
      ["sw-clearance", "its clearance"], ["sw-radar", "radar"],
      ["sw-progress", "path while planning"], ["sw-final", "planned path"],
      ["sw-unflyable", "path, not flyable"], ["sw-mark", "least clearances"],
    ];
    for (const [cls, text] of rows) {
      const row = L.DomUtil.create("div", "legend-row", this.details);
      L.DomUtil.create("span", `swatch ${cls}`, row);
      L.DomUtil.create("span", "", row).textContent = text;
    }
    this.geoNote = L.DomUtil.create("div", "legend-note", this.el);
    this.terrainNote = L.DomUtil.create("div", "legend-note terrain-note", this.el);
    return this.el;
  },
  update(scenario, geo) {
    if (!this.el) return;
    this.geoNote.textContent = geo.given
      ? `1 unit = ${metres(geo.unit)}, heights × ${metres(geo.vertical)}`
      : "no geo origin: scenario units";
  },
});

export function setTerrainNote(view, text) {
  if (view.legend.terrainNote) view.legend.terrainNote.textContent = text;
}
