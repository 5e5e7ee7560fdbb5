// The plan's map in local metres (x east, y north; north up): the area, optional basemap tiles,
// graph edges, condensed waypoints, each UAV's trajectory, the users (priority users as
// diamonds, coloured by outage at the shown slot), which UAV serves whom, the UAVs at the shown
// slot and the live vehicles over the planned tracks; metre ticks along the south and west
// edges, a scale bar and the north arrow in the margin, and a legend of every kind of mark.

import { tilesFor, toLocal } from "./geo.js";
import { clear, fmt, h, outageColour, svg, uavColour } from "./svg.js";

/** A round length near `m` metres (1, 2 or 5 times a power of ten): ticks and the scale bar. */
export function niceStep(m) {
  const p = 10 ** Math.floor(Math.log10(m));
  const f = m / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

/** Whether boxes [x0, y0, x1, y1] overlap. */
function overlaps(a, b) {
  return a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
}

/** The trajectory's distinct consecutive positions (a UAV holding a waypoint draws one point). */
function condensed(positions) {
  const out = [];
  for (const p of positions) {
    const last = out[out.length - 1];
    if (!last || last[0] !== p[0] || last[1] !== p[1]) out.push(p);
  }
  return out;
}

export class PlanMap {
  constructor(svgEl, legendEl, descEl) {
    this.el = svgEl;
    this.legend = legendEl;
    this.desc = descEl;
    this.plan = null;
    this.replay = null;
    this.slot = 0;
    this.tiles = null; // {url, attribution}
    this.trails = new Map(); // vehicle id -> [[x, y], ...]
    this.layers = {};
  }

  setTiles(url, attribution) {
    this.tiles = url ? { url, attribution: attribution || "" } : null;
  }

  y(v) {
    return this.height - v;
  }

  clearPlan() {
    this.plan = null;
    this.replay = null;
    this.trails.clear();
    for (const child of [...this.el.children]) {
      if (child.tagName !== "title" && child.tagName !== "desc") child.remove();
    }
    this.desc.textContent = "No plan shown.";
    clear(this.legend);
  }

  showPlan(plan, replay) {
    this.clearPlan();
    this.plan = plan;
    this.replay = replay;
    const sc = plan.scenario;
    this.width = sc.width_m;
    this.height = sc.height_m;
    this.origin = sc.origin;
    this.unit = Math.max(this.width, this.height) / 100; // symbol size
    const u = this.unit;
    // margins [m of the map]: tick labels and axis names west and south, scale and north above
    const m = { west: 13 * u, south: 10 * u, north: 9 * u, east: 3 * u };
    this.el.setAttribute("viewBox", `${-m.west} ${-m.north} ${this.width + m.west + m.east} ` +
      `${this.height + m.north + m.south}`);
    const L = (name) => {
      const g = svg("g", { class: name, id: `layer-${name}` });
      this.el.append(g);
      this.layers[name] = g;
      return g;
    };
    const base = L("basemap");
    this.drawTiles(base, m);
    // the area over the tiles (outline only then), under everything else
    this.el.append(svg("rect", {
      class: this.tiles ? "area tiled" : "area", x: 0, y: 0, width: this.width, height: this.height,
    }));
    const edges = L("edges");
    const wps = plan.waypoints_m;
    for (const [a, b] of plan.edges) {
      edges.append(svg("line", {
        class: "edge", x1: wps[a][0], y1: this.y(wps[a][1]), x2: wps[b][0], y2: this.y(wps[b][1]),
      }));
    }
    const tracks = L("tracks");
    for (const t of plan.trajectories) {
      const path = condensed(t.positions_m);
      const pts = path.map(([x, y]) => `${x},${this.y(y)}`).join(" ");
      const line = svg("polyline", { class: "track", "data-uav": t.uav, points: pts, stroke: uavColour(t.uav) });
      const moves = path.length - 1;
      line.append(svg("title", {}, [`UAV ${t.uav}: ${t.positions_m.length - 1} slots, ${moves} moves`]));
      tracks.append(line);
      if (moves === 0) { // a UAV that holds one waypoint: a ring around it
        tracks.append(svg("circle", {
          class: "hold", "data-uav": t.uav, cx: path[0][0], cy: this.y(path[0][1]), r: this.unit * 2.4,
          stroke: uavColour(t.uav),
        }));
      }
    }
    L("links");
    const wpl = L("waypoints");
    wps.forEach(([x, y], j) => {
      const c = svg("circle", { class: "waypoint", "data-waypoint": j, cx: x, cy: this.y(y), r: this.unit * 0.7 });
      c.append(svg("title", {}, [`waypoint ${j} (${x.toFixed(0)}, ${y.toFixed(0)}) m`]));
      wpl.append(c);
    });
    const users = L("users");
    const prio = plan.users.priority;
    this.userEls = plan.users.xy_m.map(([x, y], k) => {
      const r = this.unit * 0.55;
      const attrs = { "data-user": k, fill: outageColour(null) };
      let el;
      if (prio[k]) {
        const s = r * 1.7;
        const cy = this.y(y);
        el = svg("path", { ...attrs, class: "user priority", d: `M${x},${cy - s}L${x + s},${cy}L${x},${cy + s}L${x - s},${cy}Z` });
      } else {
        el = svg("circle", { ...attrs, class: "user", cx: x, cy: this.y(y), r });
      }
      el.append(svg("title"));
      users.append(el);
      return el;
    });
    const uavs = L("uavs");
    const n = plan.trajectories.length;
    this.uavEls = plan.trajectories.map((t, i) => {
      // later UAVs smaller and on top: UAVs at the same waypoint stay visible as rings (their
      // labels are stacked apart by layoutLabels)
      const r = this.unit * (1.1 + 0.45 * Math.min(n - 1 - i, 4));
      const g = svg("g", { class: "uav-marker", "data-uav": t.uav });
      g.append(svg("circle", { r, fill: uavColour(t.uav) }));
      g.append(svg("text", { class: "label", x: r + this.unit * 0.4, y: this.unit * 0.9, "data-y0": this.unit * 0.9,
        "font-size": this.unit * 2.6 }, [`UAV ${t.uav}`]));
      g.append(svg("title", {}, [`UAV ${t.uav}`]));
      uavs.append(g);
      return g;
    });
    L("trails");
    L("vehicles");
    this.drawFrame(L("frame"));
    this.drawLegend();
    this.setSlot(0);
  }

  /** Metre ticks along the area's south and west edges, the scale bar and the north arrow. */
  drawFrame(layer) {
    const u = this.unit;
    const font = 2.4 * u;
    const step = niceStep(Math.max(this.width, this.height) / 5);
    const label = (x, y, text, attrs = {}) => svg("text", { x, y, "font-size": font, ...attrs }, [text]);
    for (let x = 0; x <= this.width + 1e-9; x += step) {
      layer.append(svg("line", { class: "tick", "data-tick-x-m": x, x1: x, y1: this.height, x2: x, y2: this.height + 1.5 * u }));
      layer.append(label(x, this.height + 1.5 * u + font, `${Number(x.toPrecision(6))}`, { "text-anchor": "middle" }));
    }
    for (let y = 0; y <= this.height + 1e-9; y += step) {
      layer.append(svg("line", { class: "tick", "data-tick-y-m": y, x1: -1.5 * u, y1: this.y(y), x2: 0, y2: this.y(y) }));
      layer.append(label(-2 * u, this.y(y) + 0.35 * font, `${Number(y.toPrecision(6))}`, { "text-anchor": "end" }));
    }
    layer.append(label(this.width / 2, this.height + 1.5 * u + 2.3 * font, "east [m]", { "text-anchor": "middle", class: "axis-name" }));
    const wx = -2 * u - 2.6 * font;
    layer.append(label(wx, this.height / 2, "north [m]", {
      "text-anchor": "middle", class: "axis-name", transform: `rotate(-90 ${wx} ${this.height / 2})`,
    }));
    // the scale bar: a round length about a quarter of the area's width, above its west end
    const bar = niceStep(this.width / 4);
    const by = -3.5 * u;
    const scale = svg("g", { class: "scale-bar", "data-length-m": bar });
    scale.append(svg("path", { d: `M0,${by - u}V${by}H${bar}V${by - u}` }));
    scale.append(label(bar + u, by, `${bar} m`));
    layer.append(scale);
    // north is up: the arrow above the area's east end
    const nx = this.width - 2 * u;
    const north = svg("g", { class: "north", "aria-label": "north" });
    north.append(svg("path", { d: `M${nx},${-8 * u}L${nx + 1.3 * u},${-3.6 * u}L${nx},${-4.6 * u}L${nx - 1.3 * u},${-3.6 * u}Z` }));
    north.append(label(nx - 2.2 * u, -5 * u, "N", { "text-anchor": "end", "font-weight": 700 }));
    layer.append(north);
  }

  /** Labels of the UAVs and vehicles stacked apart where markers meet (one launch point). */
  layoutLabels() {
    const placed = [];
    for (const g of [...this.layers.uavs.children, ...this.layers.vehicles.children]) {
      const text = g.querySelector("text.label");
      if (!text) continue;
      const font = Number(text.getAttribute("font-size"));
      const x0 = Number(g.dataset.x) + Number(text.getAttribute("x"));
      const y0 = this.y(Number(g.dataset.y)) + Number(text.dataset.y0);
      const wide = 0.62 * font * text.textContent.length;
      const line = 1.3 * font;
      let box = null;
      for (let k = 0; k < 24; k++) {
        const y = y0 + k * line; // the baseline; a line reaches a font size above, a third below
        box = [x0, y - font, x0 + wide, y + 0.3 * font];
        if (!placed.some((b) => overlaps(b, box))) {
          text.setAttribute("y", String(Number(text.dataset.y0) + k * line));
          break;
        }
      }
      placed.push(box);
    }
  }

  drawTiles(layer, m) {
    if (!this.tiles) return;
    const box = { x0: -m.west, y0: -m.south, x1: this.width + m.east, y1: this.height + m.north };
    for (const t of tilesFor(box, this.origin)) {
      const href = this.tiles.url.replace("{z}", t.z).replace("{x}", t.x).replace("{y}", t.y);
      layer.append(svg("image", {
        class: "tile", href, x: t.west, y: this.y(t.north), width: t.east - t.west,
        height: t.north - t.south, preserveAspectRatio: "none",
      }));
    }
  }

  drawLegend() {
    const lg = clear(this.legend);
    const entry = (kind, text) => h("span", { "data-legend": kind }, [h("span", { class: `sw ${kind}` }), text]);
    for (const t of this.plan.trajectories) {
      const sw = h("span", { class: "sw" });
      sw.style.background = uavColour(t.uav);
      lg.append(h("span", { "data-legend": "uav" }, [sw, `UAV ${t.uav}`]));
    }
    lg.append(entry("track", "planned track (UAV's colour)"));
    lg.append(entry("trail", "flown track (live)"));
    lg.append(entry("waypoint", "waypoint"));
    lg.append(entry("edge", "graph edge"));
    lg.append(entry("link", "serves (at the shown slot)"));
    lg.append(entry("prio", "priority user"));
    lg.append(entry("user", "user"));
    lg.append(entry("ramp", "outage 0 → 1"));
    lg.append(entry("vehicle", "vehicle (live)"));
    if (this.tiles && this.tiles.attribution) lg.append(h("span", { class: "muted", text: this.tiles.attribution }));
  }

  get slots() {
    return this.plan ? this.plan.trajectories[0].positions_m.length - 1 : 0;
  }

  /** Show slot `t` (0 = the start, not evaluated; 1..T evaluated). */
  setSlot(t) {
    if (!this.plan) return;
    this.slot = t;
    const trajs = this.plan.trajectories;
    trajs.forEach((tr, i) => {
      const [x, y] = tr.positions_m[Math.min(t, tr.positions_m.length - 1)];
      const g = this.uavEls[i];
      g.setAttribute("transform", `translate(${x} ${this.y(y)})`);
      g.dataset.x = x.toFixed(1);
      g.dataset.y = y.toFixed(1);
    });
    const links = clear(this.layers.links);
    const r = this.replay;
    const row = r && t >= r.first_slot ? t - r.first_slot : null;
    const xy = this.plan.users.xy_m;
    const prio = this.plan.users.priority;
    this.userEls.forEach((el, k) => {
      const outage = row === null ? null : r.outage[row][k];
      const serving = row === null ? null : r.serving[row][k];
      el.setAttribute("fill", outageColour(outage));
      el.dataset.outage = outage === null ? "" : String(outage);
      el.dataset.serving = serving === null ? "" : String(serving);
      el.firstChild.textContent = `user ${k}${prio[k] ? " (priority)" : ""}` +
        (row === null ? "" : `: outage ${fmt(outage, 2)}, served by UAV ${serving}`);
      if (row !== null) {
        const [ux, uy] = trajs[serving].positions_m[t];
        links.append(svg("line", {
          class: "link", x1: xy[k][0], y1: this.y(xy[k][1]), x2: ux, y2: this.y(uy),
          stroke: uavColour(serving), "stroke-opacity": (0.15 + 0.5 * r.serving_share[row][k]).toFixed(2),
        }));
      }
    });
    const p = this.plan;
    this.desc.textContent = `${p.scenario.width_m} by ${p.scenario.height_m} m area, north up, ` +
      `${xy.length} users (${prio.filter(Boolean).length} priority), ${p.waypoints_m.length} waypoints, ` +
      `${trajs.length} UAV trajectories; slot ${t} of ${this.slots}.`;
    this.layoutLabels();
  }

  /** Live vehicles: a marker at each one's position (colour of the UAV it flies) and its trail. */
  setVehicles(vehicles, uavOf) {
    if (!this.plan) return;
    const layer = clear(this.layers.vehicles);
    const trails = clear(this.layers.trails);
    const seen = new Set();
    for (const v of vehicles) {
      if (!v.position) continue;
      seen.add(v.id);
      const [x, y] = toLocal(v.position.lat_deg, v.position.lon_deg, this.origin);
      const trail = this.trails.get(v.id) || [];
      const last = trail[trail.length - 1];
      if (!last || Math.hypot(last[0] - x, last[1] - y) > 0.5) trail.push([x, y]);
      if (trail.length > 2000) trail.shift();
      this.trails.set(v.id, trail);
      const uav = uavOf(v);
      const colour = uav === null ? "#12263f" : uavColour(uav);
      if (trail.length > 1) {
        trails.append(svg("polyline", {
          class: "trail", "data-vehicle": v.id, stroke: colour,
          points: trail.map(([a, b]) => `${a},${this.y(b)}`).join(" "),
        }));
      }
      const s = this.unit * 1.8;
      const g = svg("g", {
        class: "vehicle-marker", "data-vehicle": v.id, "data-x": x.toFixed(1), "data-y": y.toFixed(1),
        transform: `translate(${x} ${this.y(y)})`,
      });
      g.append(svg("path", { d: `M0,${-s}L${s * 0.8},${s * 0.7}L${-s * 0.8},${s * 0.7}Z`, fill: colour }));
      g.append(svg("text", { class: "label", x: s, y: s * 1.6, "data-y0": s * 1.6, "font-size": this.unit * 2.6 }, [v.name]));
      g.append(svg("title", {}, [`${v.name}: ${v.mode || "mode unknown"}, ${v.position.relative_alt_m.toFixed(0)} m, (${x.toFixed(0)}, ${y.toFixed(0)}) m`]));
      layer.append(g);
    }
    for (const id of [...this.trails.keys()]) if (!seen.has(id)) this.trails.delete(id);
    this.layoutLabels();
  }
}
