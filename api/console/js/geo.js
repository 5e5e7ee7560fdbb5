// A plan's local frame (x east, y north, metres) is the ENU tangent plane at the scenario's
// origin (gcqap_mission/mission/geo.py). These are the same WGS84 formulas, for drawing vehicle
// positions (latitude/longitude) and the plan's local metres on the plan's map.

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
