// The convergence chart, drawn as progress arrives: one small panel per metric of the best path
// so far (f1 path length ratio, f2 kill, f3 radar, f4 altitude, and the constraint violations),
// each with the scenario's success threshold, over the generations of the run.

import { el, fmt, points, text } from "./svg.js";

const SERIES = [
  { key: "path_length_ratio", label: "f1 length ratio", pref: "path_length_ratio" },
  { key: "kill", label: "f2 kill", pref: "kill" },
  { key: "radar", label: "f3 radar", pref: "radar" },
  { key: "altitude", label: "f4 altitude", pref: "altitude" },
  { key: "violations", label: "g violations", pref: null },
];
const VIOLATIONS = ["turn_violations", "slope_violations", "terrain_violations",
                    "map_violations"];

export class ConvergenceChart {
  constructor(svg) {
    this.svg = svg;
    this.reset(100, {});
  }

  reset(generations, preferences) {
    this.generations = Math.max(1, generations || 1);
    this.preferences = preferences || {};
    this.rows = [];
    this.draw();
  }

  /** One progress report (Progress: generation, metrics). */
  add(report) {
    const m = report.metrics || {};
    const violations = VIOLATIONS.reduce((sum, k) => sum + (m[k] || 0), 0);
    const row = { generation: report.generation, ...m, violations };
    const last = this.rows[this.rows.length - 1];
    if (last && last.generation === row.generation) this.rows[this.rows.length - 1] = row;
    else this.rows.push(row);
    if (report.generations) this.generations = Math.max(report.generations, row.generation);
    this.draw();
  }

  /** A result's history (every generation). */
  setHistory(history, generations) {
    this.rows = (history || []).map((h) => ({ ...h }));
    if (generations) this.generations = Math.max(generations, 1);
    this.draw();
  }

  draw() {
    const svg = this.svg;
    svg.replaceChildren();
    const width = svg.clientWidth || 380;
    const panel = 46;
    const left = 108;
    const right = 10;
    const height = SERIES.length * panel + 22;
    svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    svg.setAttribute("height", String(height));
    const gx = (g) => left + ((width - left - right) * g) / this.generations;
    SERIES.forEach((series, i) => {
      const top = i * panel + 4;
      const h = panel - 12;
      const values = this.rows.map((r) => r[series.key]).filter((v) => Number.isFinite(v));
      const threshold = series.pref ? this.preferences[series.pref] : 0;
      const all = values.concat(Number.isFinite(threshold) ? [threshold] : []);
      let lo = all.length ? Math.min(...all) : 0;
      let hi = all.length ? Math.max(...all) : 1;
      if (hi - lo < 1e-9) { hi += 0.5; lo -= 0.5; }
      const gy = (v) => top + h - ((v - lo) / (hi - lo)) * h;
      const g = el("g", { class: `series series-${series.key}` }, svg);
      el("rect", { x: left, y: top, width: width - left - right, height: h, class: "frame" }, g);
      text(g, 4, top + 13, series.label, { class: "label" });
      const last = values.length ? values[values.length - 1] : null;
      text(g, 4, top + 28, last === null ? "–" : fmt(last), { class: "value" });
      text(g, left - 4, top + 9, fmt(hi, 2), { class: "tick", "text-anchor": "end" });
      text(g, left - 4, top + h, fmt(lo, 2), { class: "tick", "text-anchor": "end" });
      if (Number.isFinite(threshold)) {
        el("line", { x1: left, x2: width - right, y1: gy(threshold), y2: gy(threshold),
                     class: "threshold" }, g);
      }
      const rows = this.rows.filter((r) => Number.isFinite(r[series.key]));
      el("polyline", { points: points(rows.map((r) => gx(r.generation)),
                                      rows.map((r) => gy(r[series.key]))),
                       class: "line" }, g);
    });
    const axis = SERIES.length * panel + 14;
    text(svg, left, axis, "0", { class: "tick" });
    text(svg, width - right, axis, `generation ${this.generations}`,
         { class: "tick", "text-anchor": "end" });
    svg.dataset.points = String(this.rows.length);
  }
}
