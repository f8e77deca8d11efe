// SPEC §4 geodesy for drawing on a latitude/longitude map: scenario units -> east/north/up metres
// (rotation, unit_m, vertical_unit_m) -> WGS-84 through ECEF, as pymap3d's enu2geodetic does
// (the service's mission conversion); no flat-earth shortcut.

const A = 6378137.0; // WGS-84 semi-major axis, m
const F = 1 / 298.257223563;
const E2 = F * (2 - F);
const RAD = Math.PI / 180;

/** The scenario's geo with SPEC §1's defaults filled in. */
export function geoOf(scenario) {
  const geo = scenario.geo || {};
  const origin = geo.origin || {};
  return {
    given: Boolean(scenario.geo && scenario.geo.origin),
    lat: origin.lat ?? -35.363261,
    lon: origin.lon ?? 149.16523,
    alt: origin.alt_amsl_m ?? 584.0,
    unit: geo.unit_m ?? 100.0,
    vertical: geo.vertical_unit_m ?? 100.0,
    rotation: geo.rotation_deg ?? 0.0,
  };
}

function ecef(latDeg, lonDeg, h) {
  const lat = latDeg * RAD;
  const lon = lonDeg * RAD;
  const n = A / Math.sqrt(1 - E2 * Math.sin(lat) ** 2);
  return [
    (n + h) * Math.cos(lat) * Math.cos(lon),
    (n + h) * Math.cos(lat) * Math.sin(lon),
    (n * (1 - E2) + h) * Math.sin(lat),
  ];
}

function geodetic(x, y, z) {
  const lon = Math.atan2(y, x);
  const p = Math.hypot(x, y);
  let lat = Math.atan2(z, p * (1 - E2));
  let h = 0;
  for (let i = 0; i < 8; i += 1) {
    const n = A / Math.sqrt(1 - E2 * Math.sin(lat) ** 2);
    h = p / Math.cos(lat) - n;
    lat = Math.atan2(z, p * (1 - (E2 * n) / (n + h)));
  }
  return [lat / RAD, lon / RAD, h];
}

/** East/north/up metres around (lat0, lon0, h0) -> [lat, lon, h]. */
export function enuToGeodetic(e, n, u, lat0, lon0, h0) {
  const phi = lat0 * RAD;
  const lam = lon0 * RAD;
  const t = Math.cos(phi) * u - Math.sin(phi) * n;
  const w = Math.sin(phi) * u + Math.cos(phi) * n;
  const dx = Math.cos(lam) * t - Math.sin(lam) * e;
  const dy = Math.sin(lam) * t + Math.cos(lam) * e;
  const [x0, y0, z0] = ecef(lat0, lon0, h0);
  return geodetic(x0 + dx, y0 + dy, z0 + w);
}

/** [lat, lon, h] -> east/north/up metres around (lat0, lon0, h0). */
export function geodeticToEnu(lat, lon, h, lat0, lon0, h0) {
  const [x, y, z] = ecef(lat, lon, h);
  const [x0, y0, z0] = ecef(lat0, lon0, h0);
  const dx = x - x0;
  const dy = y - y0;
  const dz = z - z0;
  const phi = lat0 * RAD;
  const lam = lon0 * RAD;
  const t = Math.cos(lam) * dx + Math.sin(lam) * dy;
  const e = -Math.sin(lam) * dx + Math.cos(lam) * dy;
  const u = Math.cos(phi) * t + Math.sin(phi) * dz;
  const n = -Math.sin(phi) * t + Math.cos(phi) * dz;
  return [e, n, u];
}

/** A scenario point (units) -> [lat, lon] (degrees), SPEC §4. */
export function toLatLon(x, y, z, geo) {
  const th = geo.rotation * RAD;
  const e = (x * Math.cos(th) - y * Math.sin(th)) * geo.unit;
  const n = (x * Math.sin(th) + y * Math.cos(th)) * geo.unit;
  const [lat, lon] = enuToGeodetic(e, n, (z || 0) * geo.vertical, geo.lat, geo.lon, geo.alt);
  return [lat, lon];
}

/** [lat, lon] -> scenario [x, y] (units), the inverse of toLatLon at z = 0 (as the library's
 * geodetic_to_scenario: the ellipsoidal height that point has, found in a few steps). */
export function fromLatLon(lat, lon, geo) {
  let height = geo.alt;
  let e = 0;
  let n = 0;
  for (let i = 0; i < 3; i += 1) {
    [e, n] = geodeticToEnu(lat, lon, height, geo.lat, geo.lon, geo.alt);
    [, , height] = enuToGeodetic(e, n, 0, geo.lat, geo.lon, geo.alt);
  }
  const th = geo.rotation * RAD;
  const xr = e / geo.unit;
  const yr = n / geo.unit;
  return [xr * Math.cos(th) + yr * Math.sin(th), -xr * Math.sin(th) + yr * Math.cos(th)];
}

/** A length for people: "850 m", "1.2 km". */
export function metres(m) {
  const a = Math.abs(m);
  if (a >= 10000) return `${(m / 1000).toFixed(0)} km`;
  if (a >= 1000) return `${(m / 1000).toFixed(1)} km`;
  if (a >= 100) return `${m.toFixed(0)} m`;
  if (a >= 1) return `${m.toFixed(1)} m`;
  return `${m.toFixed(2)} m`;
}
