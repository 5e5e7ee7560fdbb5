// The plan's map in WGS84 (Leaflet, served by the service from the installed xstatic-leaflet
// package): the basemap (this service's MBTiles tiles, a tile server's, or a blank background
// with a graticule), the area, its no-fly zones, graph edges, condensed waypoints, each UAV's
// trajectory, the users (priority users as diamonds, coloured by outage at the shown slot), which
// UAV serves whom, the UAVs at the shown slot and the live vehicles with their flown tracks, each
// kind a layer the operator may hide; a scale bar, the pointer's coordinates, north, and a
// legend of every kind of mark. A plan's local metres (x east, y north from the scenario's
// origin, the area's south-west corner) become latitude and longitude through geo.js.

import * as L from "../leaflet/leaflet-src.esm.js";
import { toGeodetic, toLocal } from "./geo.js";
import { clear, fmt, h, outageColour, svg, uavColour } from "./svg.js";

/** A round length near `v` (1, 2 or 5 times a power of ten): the graticule's step. */
export function niceStep(v) {
  const p = 10 ** Math.floor(Math.log10(v));
  const f = v / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

/** "52.51234° N" / "13.40012° E" at `digits` decimals. */
export function formatLat(lat, digits = 5) {
  return `${Math.abs(lat).toFixed(digits)}° ${lat < 0 ? "S" : "N"}`;
}

export function formatLon(lon, digits = 5) {
  return `${Math.abs(lon).toFixed(digits)}° ${lon < 0 ? "W" : "E"}`;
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

/** A GeoJSON Polygon's rings ([lon, lat] positions) as Leaflet's [lat, lon] rings. */
function rings(polygon) {
  return polygon.coordinates.map((ring) => ring.map(([lon, lat]) => [lat, lon]));
}

/** Tiles read from this service with the signed-in key (an <img> cannot send it): each one
 * fetched, then shown from a data: URL (the page's policy allows those and nothing else). */
const KeyedTiles = L.TileLayer.extend({
  createTile(coords, done) {
    const img = document.createElement("img");
    img.alt = "";
    img.setAttribute("role", "presentation");
    img.dataset.tile = `${coords.z}/${coords.x}/${coords.y}`;
    this.options.read(this.getTileUrl(coords)).then((src) => {
      img.onload = () => done(null, img);
      img.onerror = (e) => done(e, img);
      img.src = src;
    }, (e) => done(e, img));
    return img;
  },
});

/** Lines of latitude and longitude at a round step of the view, labelled at the map's edges. */
const Graticule = L.LayerGroup.extend({
  onAdd(map) {
    L.LayerGroup.prototype.onAdd.call(this, map);
    this._map = map;
    map.on("moveend zoomend resize", this.redraw, this);
    this.redraw();
  },
  onRemove(map) {
    map.off("moveend zoomend resize", this.redraw, this);
    L.LayerGroup.prototype.onRemove.call(this, map);
  },
  redraw() {
    const map = this._map;
    if (!map) return;
    this.clearLayers();
    const b = map.getBounds();
    const step = niceStep(Math.max(b.getNorth() - b.getSouth(), b.getEast() - b.getWest(), 1e-6) / 5);
    const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    const line = { pane: "graticule", className: "graticule", interactive: false, weight: 1 };
    const label = (ll, text, cls, attrs) => {
      const m = L.marker(ll, { pane: "graticule", interactive: false, keyboard: false,
        icon: L.divIcon({ className: `graticule-label ${cls}`, html: h("span", { text }), iconSize: null }) });
      this.addLayer(m);
      for (const [k, v] of Object.entries(attrs)) m.getElement().dataset[k] = v;
    };
    const south = b.getSouth();
    const west = b.getWest();
    const size = map.getSize();
    // labels clear of the corners' controls and of each other (the north row, the west column)
    const at = (lat, lon) => map.latLngToContainerPoint([lat, lon]);
    for (let lat = Math.ceil(south / step) * step; lat <= b.getNorth(); lat += step) {
      const p = L.polyline([[lat, west - 1], [lat, b.getEast() + 1]], line);
      this.addLayer(p);
      p.getElement()?.setAttribute("data-lat", lat.toFixed(digits));
      const y = at(lat, west).y;
      if (y > 26 && y < size.y - 110) label([lat, west], formatLat(lat, digits), "lat", { lat: lat.toFixed(digits) });
    }
    for (let lon = Math.ceil(west / step) * step; lon <= b.getEast(); lon += step) {
      const p = L.polyline([[south - 1, lon], [b.getNorth() + 1, lon]], line);
      this.addLayer(p);
      p.getElement()?.setAttribute("data-lon", lon.toFixed(digits));
      const x = at(south, lon).x;
      if (x > 76 && x < size.x - 130) label([b.getNorth(), lon], formatLon(lon, digits), "lon", { lon: lon.toFixed(digits) });
    }
  },
});

/** The pointer's latitude and longitude (the map's centre when the pointer is elsewhere). */
const Coordinates = L.Control.extend({
  options: { position: "bottomright" },
  onAdd(map) {
    const el = h("div", { class: "leaflet-control map-coords", id: "map-coords", "aria-live": "off" });
    const show = (ll) => {
      el.textContent = `${formatLat(ll.lat)}, ${formatLon(ll.lng)}`;
      el.dataset.lat = ll.lat.toFixed(6);
      el.dataset.lon = ll.lng.toFixed(6);
    };
    map.on("mousemove", (e) => show(e.latlng));
    map.on("mouseout moveend", () => show(map.getCenter()));
    show(map.getCenter());
    return el;
  },
});

/** North is up (Web Mercator): the arrow says so. */
const North = L.Control.extend({
  options: { position: "topright" },
  onAdd() {
    const el = h("div", { class: "leaflet-control north", "aria-label": "north is up" });
    const s = svg("svg", { viewBox: "0 0 20 30", width: 20, height: 30, "aria-hidden": "true" });
    s.append(svg("path", { d: "M10,2L17,22L10,17L3,22Z" }));
    s.append(svg("text", { x: 10, y: 30, "text-anchor": "middle", "font-size": 9, "font-weight": 700 }, ["N"]));
    el.append(s);
    return el;
  },
});

export class PlanMap {
  constructor(el, legendEl, descEl) {
    this.el = el;
    this.legend = legendEl;
    this.desc = descEl;
    this.plan = null;
    this.replay = null;
    this.slot = 0;
    this.tiles = null; // the service's ConsoleSettingsOut when it names tiles
    this.trails = new Map(); // vehicle id -> [[lat, lon], ...]
    this.map = L.map(el, { zoomSnap: 0.25, attributionControl: false, zoomControl: false })
      .setView([0, 0], 2);
    // the corners: zoom and scale south-west, coordinates south-east, north and the layers'
    // switch north-east; the graticule's labels along the west and north edges
    L.control.zoom({ position: "bottomleft" }).addTo(this.map);
    for (const [name, z] of [["graticule", 250], ["users", 450], ["uavs", 620], ["vehicles", 640]]) {
      this.map.createPane(name).style.zIndex = String(z);
    }
    this.map.getPane("graticule").style.pointerEvents = "none";
    this.scale = L.control.scale({ metric: true, imperial: false, maxWidth: 160 }).addTo(this.map);
    new Coordinates().addTo(this.map);
    new North().addTo(this.map);
    this.layers = {};
    this.control = null; // the layers' switch
    this.map.on("zoomend moveend", () => this.layoutLabels());
  }

  /** The basemap: `settings` as GET /v1/console/settings answers, `read(url)` a tile's data:
   * URL read with the key (the service's own tiles). */
  setTiles(settings, read) {
    this.tiles = settings && settings.tile_url ? settings : null;
    this.readTile = read;
  }

  basemap() {
    const t = this.tiles;
    if (!t) return new Graticule();
    if (t.tile_source === "mbtiles") {
      const [w, s, e, n] = t.tile_bounds_deg || [-180, -85.0511, 180, 85.0511];
      return new KeyedTiles(t.tile_url, {
        read: this.readTile, minNativeZoom: t.tile_min_zoom, maxNativeZoom: t.tile_max_zoom,
        maxZoom: 22, bounds: [[s, w], [n, e]], className: "basemap-tiles",
      });
    }
    return L.tileLayer(t.tile_url, { maxZoom: 22, maxNativeZoom: 19, className: "basemap-tiles" });
  }

  ll(xM, yM) {
    return toGeodetic(xM, yM, this.origin);
  }

  clearPlan() {
    this.plan = null;
    this.replay = null;
    this.trails.clear();
    for (const layer of Object.values(this.layers)) layer.remove();
    this.layers = {};
    if (this.control) this.control.remove();
    this.control = null;
    this.el.dataset.plan = "";
    this.desc.textContent = "No plan shown.";
    clear(this.legend);
  }

  /** A vector layer with `data-*` attributes on its SVG element (the tests and tools find it). */
  mark(layer, group, data) {
    layer.addTo(group);
    const el = layer.getElement && layer.getElement();
    if (el) for (const [k, v] of Object.entries(data)) el.setAttribute(`data-${k}`, String(v));
    return layer;
  }

  /** A marker of HTML (`node`) in `pane`, its element classed `cls` and carrying `data`. */
  htmlMarker(ll, node, cls, pane) {
    return L.marker(ll, { pane, keyboard: false, interactive: false,
      icon: L.divIcon({ className: cls, html: node, iconSize: null }) });
  }

  showPlan(plan, replay) {
    this.clearPlan();
    this.plan = plan;
    this.replay = replay;
    const sc = plan.scenario;
    this.origin = sc.origin;
    this.map.invalidateSize();
    const group = (name) => {
      const g = L.layerGroup().addTo(this.map);
      this.layers[name] = g;
      return g;
    };
    // the area: the scenario's polygon, or its rectangle east and north of the origin; the view
    // is the area's before any tile is asked for
    const area = sc.area ? rings(sc.area)
      : [[this.ll(0, 0), this.ll(sc.width_m, 0), this.ll(sc.width_m, sc.height_m), this.ll(0, sc.height_m)]];
    const areaLayer = L.polygon(area, { className: this.tiles ? "area tiled" : "area", interactive: false });
    this.map.fitBounds(areaLayer.getBounds(), { padding: [28, 28], animate: false });
    group("basemap").addLayer(this.basemap());
    this.mark(areaLayer, group("area"), { area: sc.area ? "polygon" : "rectangle" });
    const zones = group("zones");
    (sc.no_fly_zones || []).forEach((z, i) => {
      const p = this.mark(L.polygon(rings(z), { className: "zone", color: "#b42318", weight: 2 }), zones, { zone: i });
      const floor = z.floor_m === null || z.floor_m === undefined ? "the ground" : `${z.floor_m} m`;
      const ceiling = z.ceiling_m === null || z.ceiling_m === undefined ? "any height" : `${z.ceiling_m} m`;
      p.getElement()?.append(svg("title", {}, [`no-fly zone ${z.name ? `'${z.name}'` : i}: from ${floor} to ${ceiling}`]));
    });
    const wps = plan.waypoints_m;
    const wll = wps.map(([x, y]) => this.ll(x, y));
    const edges = group("edges");
    for (const [a, b] of plan.edges) {
      this.mark(L.polyline([wll[a], wll[b]], { className: "edge", interactive: false, weight: 1 }), edges, { edge: `${a}-${b}` });
    }
    const tracks = group("tracks");
    for (const t of plan.trajectories) {
      const path = condensed(t.positions_m);
      const moves = path.length - 1;
      const line = this.mark(L.polyline(path.map(([x, y]) => this.ll(x, y)), {
        className: "track", color: uavColour(t.uav), weight: 3, opacity: 0.85,
      }), tracks, { uav: t.uav });
      line.getElement()?.append(svg("title", {}, [`UAV ${t.uav}: ${t.positions_m.length - 1} slots, ${moves} moves`]));
      if (moves === 0) { // a UAV that holds one waypoint: a ring around it
        this.mark(L.circleMarker(this.ll(...path[0]), {
          className: "hold", radius: 12, color: uavColour(t.uav), fill: false, weight: 3, dashArray: "5 4",
        }), tracks, { uav: t.uav });
      }
    }
    group("links");
    const wpl = group("waypoints");
    wps.forEach(([x, y], j) => {
      const c = this.mark(L.circleMarker(wll[j], { className: "waypoint", radius: 4, weight: 1.5 }), wpl, { waypoint: j });
      const [lat, lon] = wll[j];
      c.getElement()?.append(svg("title", {}, [`waypoint ${j}: ${formatLat(lat)}, ${formatLon(lon)} ` +
        `(${x.toFixed(0)}, ${y.toFixed(0)}) m`]));
    });
    const users = group("users");
    const prio = plan.users.priority;
    this.userEls = plan.users.xy_m.map(([x, y], k) => {
      const m = this.htmlMarker(this.ll(x, y), h("span"), prio[k] ? "user priority" : "user", "users").addTo(users);
      const el = m.getElement();
      el.dataset.user = String(k);
      el.style.background = outageColour(null);
      return el;
    });
    const uavs = group("uavs");
    const n = plan.trajectories.length;
    this.uavMarkers = plan.trajectories.map((t, i) => {
      // later UAVs smaller and on top: UAVs at one waypoint stay visible as rings (their labels
      // are stacked apart by layoutLabels)
      const d = Math.round(11 + 5 * Math.min(n - 1 - i, 4));
      const dot = h("span", { class: "dot" });
      dot.style.cssText = `width:${d}px;height:${d}px;margin:${-d / 2}px 0 0 ${-d / 2}px;background:${uavColour(t.uav)}`;
      const label = h("span", { class: "label", text: `UAV ${t.uav}` });
      label.style.left = `${d / 2 + 3}px`;
      const node = h("span", { title: `UAV ${t.uav}` }, [dot, label]);
      const m = this.htmlMarker(this.ll(...t.positions_m[0]), node, "uav-marker", "uavs").addTo(uavs);
      m.setZIndexOffset(i);
      m.getElement().dataset.uav = String(t.uav);
      return m;
    });
    group("trails");
    group("vehicles");
    this.control = L.control.layers(null, {
      "Area": this.layers.area, "No-fly zones": this.layers.zones, "Graph edges": this.layers.edges,
      "Planned tracks": this.layers.tracks, "Serves": this.layers.links, "Waypoints": this.layers.waypoints,
      "Users": this.layers.users, "UAVs (replay)": this.layers.uavs, "Flown tracks": this.layers.trails,
      "Vehicles (live)": this.layers.vehicles,
    }, { collapsed: true, position: "topright" }).addTo(this.map);
    this.el.dataset.plan = "shown";
    this.drawLegend();
    this.setSlot(0);
  }

  /** Labels of the UAVs and vehicles stacked apart where markers meet (one launch point), and
   * clear of the UAVs' and vehicles' own marks (a label under another UAV's dot is unread). */
  layoutLabels() {
    if (!this.plan) return;
    const labels = [...this.el.querySelectorAll(".uav-marker .label, .vehicle-marker .label")];
    for (const l of labels) l.style.transform = "";
    const marks = this.el.querySelectorAll(".uav-marker .dot, .vehicle-marker .arrow");
    const placed = [...marks].map((m) => {
      const r = m.getBoundingClientRect();
      return [r.left + 1, r.top + 1, r.right - 1, r.bottom - 1];
    });
    for (const l of labels) {
      const r = l.getBoundingClientRect();
      const line = r.height * 1.05;
      let box = null;
      for (let k = 0; k < 24; k++) {
        box = [r.left, r.top + k * line, r.right, r.bottom + k * line];
        if (!placed.some((b) => overlaps(b, box))) {
          l.style.transform = k ? `translateY(${(k * line).toFixed(1)}px)` : "";
          break;
        }
      }
      placed.push(box);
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
    lg.append(entry("area", "area"));
    if ((this.plan.scenario.no_fly_zones || []).length) lg.append(entry("zone", "no-fly zone"));
    lg.append(entry("track", "planned track (UAV's colour)"));
    lg.append(entry("trail", "flown track (live)"));
    lg.append(entry("waypoint", "waypoint"));
    lg.append(entry("edge", "graph edge"));
    lg.append(entry("link", "serves (at the shown slot)"));
    lg.append(entry("prio", "priority user"));
    lg.append(entry("user", "user"));
    lg.append(entry("ramp", "outage 0 → 1"));
    lg.append(entry("vehicle", "vehicle (live)"));
    if (!this.tiles) lg.append(entry("graticule", "latitude, longitude [°]"));
    if (this.tiles && this.tiles.tile_attribution) lg.append(h("span", { class: "muted", "data-legend": "attribution", text: this.tiles.tile_attribution }));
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
      const m = this.uavMarkers[i];
      const [lat, lon] = this.ll(x, y);
      m.setLatLng([lat, lon]);
      const el = m.getElement();
      Object.assign(el.dataset, { x: x.toFixed(1), y: y.toFixed(1), lat: lat.toFixed(7), lon: lon.toFixed(7) });
    });
    const links = this.layers.links.clearLayers();
    const r = this.replay;
    const row = r && t >= r.first_slot ? t - r.first_slot : null;
    const xy = this.plan.users.xy_m;
    const prio = this.plan.users.priority;
    this.userEls.forEach((el, k) => {
      const outage = row === null ? null : r.outage[row][k];
      const serving = row === null ? null : r.serving[row][k];
      el.style.background = outageColour(outage);
      el.dataset.outage = outage === null ? "" : String(outage);
      el.dataset.serving = serving === null ? "" : String(serving);
      el.title = `user ${k}${prio[k] ? " (priority)" : ""}` +
        (row === null ? "" : `: outage ${fmt(outage, 2)}, served by UAV ${serving}`);
      if (row !== null) {
        const [ux, uy] = trajs[serving].positions_m[t];
        this.mark(L.polyline([this.ll(...xy[k]), this.ll(ux, uy)], {
          className: "link", interactive: false, weight: 1, color: uavColour(serving),
          opacity: 0.15 + 0.5 * r.serving_share[row][k],
        }), links, { user: k });
      }
    });
    const p = this.plan;
    const o = p.scenario.origin;
    this.desc.textContent = `${p.scenario.width_m.toFixed(0)} by ${p.scenario.height_m.toFixed(0)} m area, ` +
      `south-west corner at ${formatLat(o.lat_deg)}, ${formatLon(o.lon_deg)}, north up, ` +
      `${(p.scenario.no_fly_zones || []).length} no-fly zones, ` +
      `${xy.length} users (${prio.filter(Boolean).length} priority), ${p.waypoints_m.length} waypoints, ` +
      `${trajs.length} UAV trajectories; slot ${t} of ${this.slots}.`;
    this.layoutLabels();
  }

  /** Live vehicles: a marker at each one's position (colour of the UAV it flies) and its trail. */
  setVehicles(vehicles, uavOf) {
    if (!this.plan) return;
    const layer = this.layers.vehicles.clearLayers();
    const trails = this.layers.trails.clearLayers();
    const seen = new Set();
    for (const v of vehicles) {
      if (!v.position) continue;
      seen.add(v.id);
      const { lat_deg: lat, lon_deg: lon } = v.position;
      const trail = this.trails.get(v.id) || [];
      const last = trail[trail.length - 1];
      if (!last || this.map.distance(last, [lat, lon]) > 0.5) trail.push([lat, lon]);
      if (trail.length > 2000) trail.shift();
      this.trails.set(v.id, trail);
      const uav = uavOf(v);
      const colour = uav === null ? "#12263f" : uavColour(uav);
      if (trail.length > 1) {
        this.mark(L.polyline(trail, { className: "trail", color: colour, weight: 2, dashArray: "4 3", interactive: false }),
          trails, { vehicle: v.id });
      }
      const arrow = svg("svg", { viewBox: "-10 -10 20 20", width: 20, height: 20, class: "arrow", "aria-hidden": "true" });
      arrow.append(svg("path", { d: "M0,-9L7,6L-7,6Z", fill: colour }));
      const node = h("span", {
        title: `${v.name}: ${v.mode || "mode unknown"}, ${v.position.relative_alt_m.toFixed(0)} m, ` +
          `${formatLat(lat)}, ${formatLon(lon)}`,
      }, [arrow, h("span", { class: "label", text: v.name })]);
      const m = this.htmlMarker([lat, lon], node, "vehicle-marker", "vehicles").addTo(layer);
      const el = m.getElement();
      const [x, y] = this.local(lat, lon);
      Object.assign(el.dataset, { vehicle: v.id, lat: lat.toFixed(7), lon: lon.toFixed(7), x: x.toFixed(1), y: y.toFixed(1) });
    }
    for (const id of [...this.trails.keys()]) if (!seen.has(id)) this.trails.delete(id);
    this.layoutLabels();
  }

  /** Local [x east, y north] metres of a latitude/longitude in the plan's frame. */
  local(lat, lon) {
    return toLocal(lat, lon, this.origin);
  }
}
