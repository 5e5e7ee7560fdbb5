// A place drawn on the map or read from a GeoJSON file, for the new-plan form: the area and the
// no-fly zones as GeoJSON Polygons ([lon, lat], RFC 7946), the users as a FeatureCollection of
// Points. Drawing: a click on the map adds a corner (or "Add map centre", after moving the map
// with the arrow keys), Backspace or "Undo corner" takes the last one back, Enter or "Finish
// shape" closes the polygon, Escape or "Cancel drawing" drops it. The scenario field of the form
// holds the place (one home): this module draws what it holds and tells it what was drawn.

import * as L from "../leaflet/leaflet-src.esm.js";

const DIGITS = 7; // 1e-7 degree: about a centimetre, as MAVLink's degE7
const DRAFT_PANE = "draft";

function round(v) {
  return Number(v.toFixed(DIGITS));
}

/** A closed ring of [lon, lat] positions, counter-clockwise (RFC 7946), from Leaflet LatLngs. */
export function closedRing(latlngs) {
  const ring = latlngs.map((p) => [round(p.lng), round(p.lat)]);
  let twice = 0; // twice the signed area (lon, lat as plane coordinates): < 0 is clockwise
  for (let i = 0; i < ring.length; i++) {
    const [x0, y0] = ring[i];
    const [x1, y1] = ring[(i + 1) % ring.length];
    twice += x0 * y1 - x1 * y0;
  }
  if (twice < 0) ring.reverse();
  return [...ring, [...ring[0]]];
}

function polygonOf(geometry, where) {
  if (!geometry || geometry.type !== "Polygon" || !Array.isArray(geometry.coordinates)) {
    throw new Error(`${where}: a GeoJSON Polygon ({"type": "Polygon", "coordinates": [[[lon, lat], ...]]})`);
  }
  return { type: "Polygon", coordinates: geometry.coordinates };
}

/** A no-fly zone (GeoJSON Polygon and its optional name, floor_m, ceiling_m) of a Feature. */
function zoneOf(feature, where) {
  const zone = polygonOf(feature.geometry, where);
  const props = feature.properties || {};
  for (const key of ["name", "floor_m", "ceiling_m"]) {
    if (props[key] !== undefined && props[key] !== null) zone[key] = props[key];
  }
  return zone;
}

/**
 * The place a GeoJSON file holds: {area?, no_fly_zones?, users?, ignored}. A FeatureCollection
 * (as `export --format geojson` writes it): Polygon features of `kind` "area" and "no_fly_zone",
 * or without a kind the first the area and the others zones; Point features of kind "user" or
 * without a kind the users (property `priority`); other kinds (waypoints, tracks, fences) are
 * counted in `ignored`. A Polygon alone is the area; an object with `area`, `no_fly_zones` or
 * `users` (a scenario) gives those fields as they are. Throws an Error saying what is wrong.
 */
export function placeFromGeoJson(data, source) {
  if (data && data.type === "Polygon") return { area: polygonOf(data, source), ignored: 0 };
  if (data && data.type === "Feature") data = { type: "FeatureCollection", features: [data] };
  if (data && data.type === "FeatureCollection") {
    if (!Array.isArray(data.features)) throw new Error(`${source}: a FeatureCollection's "features" is a list`);
    const place = { ignored: 0 };
    const zones = [];
    const users = [];
    const loose = []; // polygons without a kind
    data.features.forEach((f, i) => {
      const where = `${source}: feature ${i}`;
      const kind = (f && f.properties && f.properties.kind) || null;
      const type = f && f.geometry && f.geometry.type;
      if (type === "Polygon" && kind === "area") {
        if (place.area) throw new Error(`${where}: a second area (a place has one; the others are no-fly zones)`);
        place.area = polygonOf(f.geometry, where);
      } else if (type === "Polygon" && kind === "no_fly_zone") {
        zones.push(zoneOf(f, where));
      } else if (type === "Polygon" && kind === null) {
        loose.push([f, where]);
      } else if (type === "Point" && (kind === "user" || kind === null)) {
        const props = f.properties || {};
        users.push({ type: "Feature", geometry: { type: "Point", coordinates: f.geometry.coordinates },
          properties: { priority: props.priority === true } });
      } else if (type === "MultiPolygon" && (kind === null || kind === "area" || kind === "no_fly_zone")) {
        throw new Error(`${where}: a MultiPolygon; give each polygon as a feature of its own`);
      } else {
        place.ignored += 1;
      }
    });
    for (const [f, where] of loose) {
      if (!place.area) place.area = polygonOf(f.geometry, where);
      else zones.push(zoneOf(f, where));
    }
    if (zones.length) place.no_fly_zones = zones;
    if (users.length) place.users = { type: "FeatureCollection", features: users };
    if (!place.area && !zones.length && !users.length) {
      throw new Error(`${source}: no area, no-fly zone or user among its features (Polygons and Points)`);
    }
    return place;
  }
  if (data && typeof data === "object" && !Array.isArray(data)
      && ["area", "no_fly_zones", "users"].some((k) => k in data)) {
    const place = { ignored: 0 };
    for (const k of ["area", "no_fly_zones", "users"]) if (k in data) place[k] = data[k];
    return place;
  }
  throw new Error(`${source}: a GeoJSON FeatureCollection (an area polygon, no-fly zone polygons, ` +
    "user points), a Polygon, or a scenario with area, no_fly_zones or users");
}

/** A GeoJSON Polygon's first ring as Leaflet's [lat, lon] (null when it is not one). */
function latlngs(polygon) {
  const ring = polygon && Array.isArray(polygon.coordinates) && polygon.coordinates[0];
  if (!Array.isArray(ring)) return null;
  const out = ring.filter((p) => Array.isArray(p) && p.length >= 2 && p.every(Number.isFinite))
    .map(([lon, lat]) => [lat, lon]);
  return out.length >= 3 ? out : null;
}

export class PlaceDrawing {
  /**
   * `planMap` the console's PlanMap; `onShape(kind, polygon)` hears of a finished shape (kind
   * "area" or "zone", a GeoJSON Polygon), `onFile(place, file)` of a file's place (each false
   * when the place could not be taken, having said why), `els` the form's controls (buttons,
   * file input, status line) by role.
   */
  constructor(planMap, { onShape, onFile, els }) {
    this.map = planMap.map;
    this.container = this.map.getContainer();
    this.onShape = onShape;
    this.onFile = onFile;
    this.els = els;
    this.mode = null; // "area" | "zone" while drawing
    this.corners = [];
    if (!this.map.getPane(DRAFT_PANE)) this.map.createPane(DRAFT_PANE).style.zIndex = "630";
    this.shown = L.layerGroup().addTo(this.map); // the place the form holds
    this.sketch = L.layerGroup().addTo(this.map); // the shape being drawn
    this.map.on("click", (e) => {
      if (this.mode) this.add(e.latlng);
    });
    this.container.addEventListener("keydown", (e) => {
      if (!this.mode) return;
      const act = { Enter: () => this.finish(), Escape: () => this.cancel(), Backspace: () => this.undo() }[e.key];
      if (!act) return;
      e.preventDefault();
      act();
    });
    els.area.addEventListener("click", () => this.start("area"));
    els.zone.addEventListener("click", () => this.start("zone"));
    els.centre.addEventListener("click", () => this.add(this.map.getCenter()));
    els.undo.addEventListener("click", () => this.undo());
    els.finish.addEventListener("click", () => this.finish());
    els.cancel.addEventListener("click", () => this.cancel());
    els.file.addEventListener("change", () => {
      const file = els.file.files[0];
      if (file) this.read(file);
      els.file.value = ""; // the same file chosen again is read again
    });
    for (const type of ["dragenter", "dragover"]) {
      this.container.addEventListener(type, (e) => {
        if (![...(e.dataTransfer?.types || [])].includes("Files")) return;
        e.preventDefault();
        e.dataTransfer.dropEffect = "copy";
        this.container.classList.add("drop-target");
      });
    }
    this.container.addEventListener("dragleave", () => this.container.classList.remove("drop-target"));
    this.container.addEventListener("drop", (e) => {
      this.container.classList.remove("drop-target");
      const file = e.dataTransfer?.files?.[0];
      if (!file) return;
      e.preventDefault();
      this.read(file);
    });
  }

  say(text, error = false) {
    this.els.status.className = error ? "status error" : "status";
    this.els.status.textContent = text;
  }

  start(mode) {
    this.mode = mode;
    this.corners = [];
    this.container.classList.add("drawing");
    this.map.doubleClickZoom.disable();
    this.els.tools.hidden = false;
    this.els.area.setAttribute("aria-pressed", String(mode === "area"));
    this.els.zone.setAttribute("aria-pressed", String(mode === "zone"));
    this.redrawSketch();
    this.say(`Drawing ${mode === "area" ? "the area" : "a no-fly zone"}: click the map at each corner ` +
      "(or move the map with the arrow keys and add its centre); finish with Enter, undo a corner " +
      "with Backspace, cancel with Escape.");
  }

  stop() {
    this.mode = null;
    this.corners = [];
    this.container.classList.remove("drawing");
    this.map.doubleClickZoom.enable();
    this.els.tools.hidden = true;
    this.els.area.setAttribute("aria-pressed", "false");
    this.els.zone.setAttribute("aria-pressed", "false");
    this.redrawSketch();
  }

  add(latlng) {
    if (!this.mode) return;
    this.corners.push(L.latLng(latlng.lat, latlng.lng));
    this.redrawSketch();
    const n = this.corners.length;
    this.say(`${n} corner${n === 1 ? "" : "s"}: ${latlng.lat.toFixed(6)}, ${latlng.lng.toFixed(6)} last` +
      (n < 3 ? ` (${3 - n} more to close a polygon).` : "; Enter or Finish shape closes it."));
  }

  undo() {
    if (!this.mode || !this.corners.length) return;
    this.corners.pop();
    this.redrawSketch();
    this.say(`${this.corners.length} corners.`);
  }

  cancel() {
    if (!this.mode) return;
    const what = this.mode === "area" ? "area" : "no-fly zone";
    this.stop();
    this.say(`Drawing the ${what} cancelled.`);
  }

  finish() {
    if (!this.mode) return;
    if (this.corners.length < 3) {
      this.say(`A polygon needs 3 corners at least; ${this.corners.length} so far.`, true);
      return;
    }
    const kind = this.mode;
    const polygon = { type: "Polygon", coordinates: [closedRing(this.corners)] };
    const n = this.corners.length;
    this.stop();
    if (!this.onShape(kind, polygon)) return;
    this.say(`${kind === "area" ? "The area" : "A no-fly zone"} of ${n} corners is in the scenario field.`);
  }

  async read(file) {
    let data;
    try {
      data = JSON.parse(await file.text());
    } catch (e) {
      this.say(`${file.name}: not JSON (${e.message})`, true);
      return;
    }
    let place;
    try {
      place = placeFromGeoJson(data, file.name);
    } catch (e) {
      this.say(e.message, true);
      return;
    }
    if (!this.onFile(place, file)) return;
    const parts = [];
    if (place.area) parts.push("the area");
    if (place.no_fly_zones) parts.push(`${place.no_fly_zones.length} no-fly zone${place.no_fly_zones.length === 1 ? "" : "s"}`);
    const users = place.users && (place.users.features || place.users);
    if (Array.isArray(users)) parts.push(`${users.length} user${users.length === 1 ? "" : "s"}`);
    this.say(`${file.name}: ${parts.join(", ")} in the scenario field` +
      (place.ignored ? ` (${place.ignored} other feature${place.ignored === 1 ? "" : "s"} left out).` : "."));
    const b = this.shown.getLayers().length ? L.featureGroup(this.shown.getLayers()).getBounds() : null;
    if (b && b.isValid()) this.map.fitBounds(b, { padding: [28, 28], animate: false });
  }

  /** Draw the place the form holds (`scenario` its parsed scenario field, or null). */
  show(scenario) {
    this.shown.clearLayers();
    if (!scenario || typeof scenario !== "object") return;
    const area = latlngs(scenario.area);
    if (area) this.draft(L.polygon(area, { className: "draft-area", pane: DRAFT_PANE, interactive: false }), this.shown, "area");
    (Array.isArray(scenario.no_fly_zones) ? scenario.no_fly_zones : []).forEach((z, i) => {
      const ring = latlngs(z);
      if (ring) this.draft(L.polygon(ring, { className: "draft-zone", pane: DRAFT_PANE, interactive: false }), this.shown, `zone-${i}`);
    });
  }

  draft(layer, group, name) {
    layer.addTo(group);
    layer.getElement()?.setAttribute("data-draft", name);
  }

  redrawSketch() {
    this.sketch.clearLayers();
    if (!this.mode || !this.corners.length) return;
    const cls = this.mode === "area" ? "sketch sketch-area" : "sketch sketch-zone";
    const opts = { className: cls, pane: DRAFT_PANE, interactive: false };
    const shape = this.corners.length >= 3 ? L.polygon(this.corners, opts) : L.polyline(this.corners, opts);
    this.draft(shape, this.sketch, "sketch");
    for (const c of this.corners) {
      this.draft(L.circleMarker(c, { className: "sketch-corner", pane: DRAFT_PANE, radius: 4, interactive: false }),
        this.sketch, "corner");
    }
  }
}
