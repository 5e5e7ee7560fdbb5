// The plan's map in local metres (x east, y north; north up): the area, optional basemap tiles,
// graph edges, condensed waypoints, each UAV's trajectory, the users (priority users as
// diamonds, coloured by outage at the shown slot), which UAV serves whom, the UAVs at the shown
// slot and the live vehicles over the planned tracks.

import { tilesFor, toLocal } from "./geo.js";
import { clear, fmt, h, outageColour, svg, uavColour } from "./svg.js";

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
    const pad = 0.04 * Math.max(this.width, this.height);
    this.el.setAttribute("viewBox", `${-pad} ${-pad} ${this.width + 2 * pad} ${this.height + 2 * pad}`);
    this.unit = Math.max(this.width, this.height) / 100; // symbol size
    const L = (name) => {
      const g = svg("g", { class: name, id: `layer-${name}` });
      this.el.append(g);
      this.layers[name] = g;
      return g;
    };
    const base = L("basemap");
    this.drawTiles(base, pad);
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
      // later UAVs smaller and on top: UAVs at the same waypoint stay visible as rings
      const r = this.unit * (1.1 + 0.45 * Math.min(n - 1 - i, 4));
      const g = svg("g", { class: "uav-marker", "data-uav": t.uav });
      g.append(svg("circle", { r, fill: uavColour(t.uav) }));
      g.append(svg("text", { x: r + this.unit * 0.4, y: -r + this.unit * 0.6 * i, "font-size": this.unit * 2.6 }, [`UAV ${t.uav}`]));
      g.append(svg("title", {}, [`UAV ${t.uav}`]));
      uavs.append(g);
      return g;
    });
    L("trails");
    L("vehicles");
    this.drawLegend();
    this.setSlot(0);
  }

  drawTiles(layer, pad) {
    if (!this.tiles) return;
    const box = { x0: -pad, y0: -pad, x1: this.width + pad, y1: this.height + pad };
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
    for (const t of this.plan.trajectories) {
      const sw = h("span", { class: "sw" });
      sw.style.background = uavColour(t.uav);
      lg.append(h("span", {}, [sw, `UAV ${t.uav}`]));
    }
    lg.append(h("span", {}, [h("span", { class: "sw prio" }), "priority user"]));
    lg.append(h("span", {}, [h("span", { class: "sw user" }), "user"]));
    lg.append(h("span", {}, [h("span", { class: "sw ramp" }), "outage 0 → 1"]));
    lg.append(h("span", {}, [h("span", { class: "sw vehicle" }), "vehicle (live)"]));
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
    this.desc.textContent = `${p.scenario.width_m} by ${p.scenario.height_m} m area, ` +
      `${xy.length} users (${prio.filter(Boolean).length} priority), ${p.waypoints_m.length} waypoints, ` +
      `${trajs.length} UAV trajectories; slot ${t} of ${this.slots}.`;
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
      g.append(svg("text", { x: s, y: s * 1.6, "font-size": this.unit * 2.6 }, [v.name]));
      g.append(svg("title", {}, [`${v.name}: ${v.mode || "mode unknown"}, ${v.position.relative_alt_m.toFixed(0)} m, (${x.toFixed(0)}, ${y.toFixed(0)}) m`]));
      layer.append(g);
    }
    for (const id of [...this.trails.keys()]) if (!seen.has(id)) this.trails.delete(id);
  }
}
