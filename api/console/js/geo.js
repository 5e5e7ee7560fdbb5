// A plan's local frame (x east, y north, metres) is the ENU tangent plane at the scenario's
// origin (gcqap_mission/mission/geo.py). These are the same WGS84 formulas, for drawing vehicle
// positions (latitude/longitude) and basemap tiles on the plan's map.

const A = 6378137.0; // WGS84 semi-major axis [m]
const F = 1 / 298.257223563;
const E2 = F * (2 - F);
const RAD = Math.PI / 180;

function ecef(latDeg, lonDeg, h) {
  const lat = latDeg * RAD;
  const lon = lonDeg * RAD;
  const s = Math.sin(lat);
  const n = A / Math.sqrt(1 - E2 * s * s);
  return [
    (n + h) * Math.cos(lat) * Math.cos(lon),
    (n + h) * Math.cos(lat) * Math.sin(lon),
    (n * (1 - E2) + h) * s,
  ];
}

/** Local [x east, y north] metres of a latitude/longitude around `origin` ({lat_deg, lon_deg, alt_m}). */
export function toLocal(latDeg, lonDeg, origin) {
  const [x0, y0, z0] = ecef(origin.lat_deg, origin.lon_deg, origin.alt_m);
  const [x, y, z] = ecef(latDeg, lonDeg, origin.alt_m);
  const dx = x - x0;
  const dy = y - y0;
  const dz = z - z0;
  const lat = origin.lat_deg * RAD;
  const lon = origin.lon_deg * RAD;
  const e = -Math.sin(lon) * dx + Math.cos(lon) * dy;
  const n = -Math.sin(lat) * Math.cos(lon) * dx - Math.sin(lat) * Math.sin(lon) * dy + Math.cos(lat) * dz;
  return [e, n];
}

/** Latitude/longitude of a local point (the inverse of toLocal, by fixed-point correction). */
export function toGeodetic(xM, yM, origin) {
  let lat = origin.lat_deg + yM / 111320;
  let lon = origin.lon_deg + xM / (111320 * Math.cos(origin.lat_deg * RAD));
  for (let i = 0; i < 5; i += 1) {
    const [e, n] = toLocal(lat, lon, origin);
    lat += (yM - n) / 111320;
    lon += (xM - e) / (111320 * Math.cos(lat * RAD));
  }
  return [lat, lon];
}

// --- slippy-map tiles (Web Mercator) ---
export function tileX(lonDeg, z) {
  return ((lonDeg + 180) / 360) * 2 ** z;
}

export function tileY(latDeg, z) {
  const lat = latDeg * RAD;
  return ((1 - Math.log(Math.tan(lat) + 1 / Math.cos(lat)) / Math.PI) / 2) * 2 ** z;
}

export function tileLon(x, z) {
  return (x / 2 ** z) * 360 - 180;
}

export function tileLat(y, z) {
  const n = Math.PI - (2 * Math.PI * y) / 2 ** z;
  return (180 / Math.PI) * Math.atan(Math.sinh(n));
}

/** Tiles covering the local box [x0, x1] x [y0, y1] at about `across` tiles over its width. */
export function tilesFor(box, origin, { across = 4, maxTiles = 64 } = {}) {
  const [la0, lo0] = toGeodetic(box.x0, box.y0, origin);
  const [la1, lo1] = toGeodetic(box.x1, box.y1, origin);
  const widthM = box.x1 - box.x0;
  const earth = 40075016.686 * Math.cos(origin.lat_deg * RAD);
  let z = Math.round(Math.log2((earth * across) / Math.max(widthM, 1)));
  z = Math.max(1, Math.min(19, z));
  for (;;) {
    const xa = Math.floor(tileX(Math.min(lo0, lo1), z));
    const xb = Math.floor(tileX(Math.max(lo0, lo1), z));
    const ya = Math.floor(tileY(Math.max(la0, la1), z));
    const yb = Math.floor(tileY(Math.min(la0, la1), z));
    if ((xb - xa + 1) * (yb - ya + 1) <= maxTiles || z <= 1) {
      const out = [];
      for (let x = xa; x <= xb; x += 1) {
        for (let y = ya; y <= yb; y += 1) {
          const [west, north] = toLocal(tileLat(y, z), tileLon(x, z), origin);
          const [east, south] = toLocal(tileLat(y + 1, z), tileLon(x + 1, z), origin);
          out.push({ z, x, y, west, east, north: north, south: south });
        }
      }
      return out;
    }
    z -= 1;
  }
}
