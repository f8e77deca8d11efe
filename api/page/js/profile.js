// The altitude profile under the map: along the path's horizontal track, the path's height, the
// terrain, the terrain plus the clearance the path must keep there, and the vertical extent of
// every kill zone the track passes, widened by its clearance (over, under or through).
// Hovering (or the arrow keys once focused) moves a cursor that the map follows.

import { metres } from "./geo.js";
import { el, fmt, points, text, ticks } from "./svg.js";

export class ProfileChart {
  constructor(svg, readout, { onHover }) {
    this.svg = svg;
    this.readout = readout;
    this.onHover = onHover;
    this.data = null;
    this.cursor = null;
    svg.addEventListener("mousemove", (e) => this._mouse(e));
    svg.addEventListener("mouseleave", () => this.setCursor(null, true));
    svg.addEventListener("keydown", (e) => this._key(e));
    this.draw();
  }

  set(profile) {
    this.data = profile;
    if (this.cursor !== null && profile && this.cursor >= profile.distance.length) {
      this.cursor = null;
    }
    this.draw();
  }

  get metric() {
    return Boolean(this.data && !this.data.geo_defaulted);
  }

  h(s) { return this.metric ? s * this.data.unit_m : s; }

  v(z) { return this.metric ? this.data.alt_amsl_m + z * this.data.vertical_unit_m : z; }

  label(kind, value) {
    if (!this.metric) return `${fmt(value)} u`;
    return kind === "h" ? metres(value) : `${value.toFixed(0)} m`;
  }

  draw() {
    const svg = this.svg;
    svg.replaceChildren();
    const width = svg.clientWidth || 800;
    const height = svg.clientHeight || 180;
    svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    const p = this.data;
    if (!p) {
      text(svg, width / 2, height / 2, "The altitude profile appears here once there is a path.",
           { class: "empty", "text-anchor": "middle" });
      this.readout.textContent = "";
      return;
    }
    const left = 60;
    const right = 12;
    const top = 16;
    const bottom = 26;
    const s = p.distance.map((d) => this.h(d));
    const ground = p.ground.map((z) => this.v(z));
    const path = p.z.map((z) => this.v(z));
    const needed = p.ground.map((g, i) => this.v(g + p.required[i]));
    const ceiling = this.v(p.bounds_z[1]);
    let lo = Math.min(...ground);
    let hi = Math.max(...path, ...needed, ...ground);
    for (const zone of p.zones) {
      for (const value of zone.top) hi = Math.max(hi, Math.min(this.v(value), ceiling));
    }
    const pad = (hi - lo) * 0.06 || 1;
    lo -= pad;
    hi += pad;
    const x0 = s[0];
    const x1 = s[s.length - 1] || 1;
    const gx = (v) => left + ((width - left - right) * (v - x0)) / (x1 - x0 || 1);
    const gy = (v) => top + (height - top - bottom) * (1 - (v - lo) / (hi - lo));
    this.gx = gx;
    this.gy = gy;
    this.s = s;
    const base = height - bottom;
    el("rect", { x: left, y: top, width: width - left - right, height: base - top,
                 class: "frame" }, svg);
    for (const t of ticks(lo, hi, 4)) {
      el("line", { x1: left, x2: width - right, y1: gy(t), y2: gy(t), class: "grid" }, svg);
      text(svg, left - 5, gy(t) + 4, this.metric ? t.toFixed(0) : fmt(t, 3),
           { class: "tick", "text-anchor": "end" });
    }
    for (const t of ticks(x0, x1, 8)) {
      text(svg, gx(t), height - 8, this.metric ? metres(t) : fmt(t, 3),
           { class: "tick", "text-anchor": "middle" });
    }
    text(svg, 4, 11, this.metric ? "m AMSL" : "units", { class: "tick" });
    const clip = el("clipPath", { id: "profile-clip" }, el("defs", {}, svg));
    el("rect", { x: left, y: top, width: width - left - right, height: base - top }, clip);
    const plot = el("g", { "clip-path": "url(#profile-clip)" }, svg);
    // kill zones (widened by their clearance) first: the path is drawn over them
    for (const zone of p.zones) {
      const g = el("g", { class: `pz pz-${zone.shape} pz-${zone.relation}`,
                          "data-zone": `${zone.kind}.${zone.index}` }, plot);
      let run = [];
      const flush = () => {
        if (run.length > 1) {
          const upper = run.map((k) => `${gx(s[zone.where[k]]).toFixed(1)},${gy(Math.min(this.v(zone.top[k]), ceiling)).toFixed(1)}`);
          const lower = run.map((k) => `${gx(s[zone.where[k]]).toFixed(1)},${gy(this.v(zone.bottom[k])).toFixed(1)}`);
          el("polygon", { points: upper.concat(lower.reverse()).join(" "), class: "body" }, g);
        }
        run = [];
      };
      zone.where.forEach((sample, k) => {
        if (k > 0 && sample !== zone.where[k - 1] + 1) flush();
        run.push(k);
      });
      flush();
      const mid = zone.where[Math.floor(zone.where.length / 2)];
      const peak = Math.max(...zone.top);
      text(g, gx(s[mid]), Math.max(top + 10, gy(Math.min(this.v(peak), ceiling)) - 3),
           `${zone.index}: ${zone.relation}`, { class: "zone-label", "text-anchor": "middle" });
    }
    const groundLine = points(s.map(gx), ground.map(gy));
    el("polygon", { points: `${gx(x0)},${base} ${groundLine} ${gx(x1)},${base}`,
                    class: "ground" }, plot);
    if (p.required.some((r) => r > 0)) {
      el("polyline", { points: points(s.map(gx), needed.map(gy)), class: "needed" }, plot);
    }
    for (const f of p.fixed) {
      const x = gx(this.h(f));
      el("line", { x1: x, x2: x, y1: top, y2: base, class: "fixed-line" }, plot);
      text(plot, x + 3, top + 11, "fixed", { class: "tick" });
    }
    el("polyline", { points: points(s.map(gx), path.map(gy)), class: "profile-path" }, plot);
    for (const d of p.vertices) {
      const k = nearest(p.distance, d);
      el("circle", { cx: gx(this.h(d)), cy: gy(path[k]), r: 2.5, class: "vertex" }, plot);
    }
    this.cursorLine = el("line", { y1: top, y2: base, class: "cursor", visibility: "hidden" }, svg);
    this.cursorDot = el("circle", { r: 4, class: "cursor-dot", visibility: "hidden" }, svg);
    svg.dataset.samples = String(p.distance.length);
    svg.dataset.zones = String(p.zones.length);
    svg.dataset.crossed = p.zones.filter((z) => z.relation === "through").map((z) => `${z.kind}.${z.index}`).join(" ");
    this.ground = ground;
    this.path = path;
    this.needed = needed;
    if (this.cursor !== null) this.setCursor(this.cursor);
    else this.summary();
  }

  summary() {
    const p = this.data;
    if (!p) return;
    const crossed = [...new Set(p.zones.filter((z) => z.relation === "through").map((z) => `${z.kind}.${z.index}`))];
    const least = Math.min(...p.z.map((z, i) => z - p.ground[i] - p.required[i]));
    const margin = this.metric ? `${(least * p.vertical_unit_m).toFixed(1)} m` : `${fmt(least)} units`;
    this.readout.textContent = `Track ${this.label("h", this.h(p.distance[p.distance.length - 1]))}` +
      ` · least height over terrain + clearance ${margin}` +
      ` · kill zones entered: ${crossed.length ? crossed.join(", ") : "none"}`;
  }

  indexAt(x, y) {
    if (!this.data) return null;
    let best = 0;
    let bestD = Infinity;
    for (let i = 0; i < this.data.x.length; i += 1) {
      const d = (this.data.x[i] - x) ** 2 + (this.data.y[i] - y) ** 2;
      if (d < bestD) { bestD = d; best = i; }
    }
    return best;
  }

  setCursor(index, fromSelf = false) {
    this.cursor = index;
    if (!this.data || !this.cursorLine) return;
    if (index === null) {
      this.cursorLine.setAttribute("visibility", "hidden");
      this.cursorDot.setAttribute("visibility", "hidden");
      this.summary();
      if (fromSelf) this.onHover(null);
      return;
    }
    const x = this.gx(this.s[index]);
    this.cursorLine.setAttribute("x1", x);
    this.cursorLine.setAttribute("x2", x);
    this.cursorLine.setAttribute("visibility", "visible");
    this.cursorDot.setAttribute("cx", x);
    this.cursorDot.setAttribute("cy", this.gy(this.path[index]));
    this.cursorDot.setAttribute("visibility", "visible");
    const p = this.data;
    const above = p.z[index] - p.ground[index];
    const scale = this.metric ? p.vertical_unit_m : 1;
    const unit = (v) => (this.metric ? `${(v * scale).toFixed(1)} m` : `${fmt(v)} u`);
    const inside = p.zones.filter((z) => {
      const k = z.where.indexOf(index);
      return k >= 0 && p.z[index] >= z.bottom[k] && p.z[index] <= z.top[k];
    }).map((z) => `${z.kind}.${z.index}`);
    this.readout.textContent = `at ${this.label("h", this.s[index])}: path ${this.label("v", this.path[index])}` +
      `, terrain ${this.label("v", this.ground[index])}, ${unit(above)} above it` +
      ` (needs ${unit(p.required[index])})${inside.length ? `, inside ${inside.join(", ")}` : ""}`;
    if (fromSelf) this.onHover(index);
  }

  _mouse(event) {
    if (!this.data || !this.gx) return;
    const box = this.svg.getBoundingClientRect();
    const x = ((event.clientX - box.left) / box.width) * (this.svg.viewBox.baseVal.width || box.width);
    let best = 0;
    let bestD = Infinity;
    this.s.forEach((v, i) => {
      const d = Math.abs(this.gx(v) - x);
      if (d < bestD) { bestD = d; best = i; }
    });
    this.setCursor(best, true);
  }

  _key(event) {
    if (!this.data) return;
    const n = this.data.distance.length;
    const step = event.shiftKey ? Math.ceil(n / 10) : Math.max(1, Math.ceil(n / 100));
    let index = this.cursor ?? 0;
    if (event.key === "ArrowRight") index = Math.min(n - 1, index + step);
    else if (event.key === "ArrowLeft") index = Math.max(0, index - step);
    else if (event.key === "Home") index = 0;
    else if (event.key === "End") index = n - 1;
    else if (event.key === "Escape") { this.setCursor(null, true); return; } else return;
    event.preventDefault();
    this.setCursor(index, true);
  }
}

function nearest(values, target) {
  let best = 0;
  for (let i = 0; i < values.length; i += 1) {
    if (Math.abs(values[i] - target) < Math.abs(values[best] - target)) best = i;
  }
  return best;
}
