// Small helpers to build SVG and HTML without innerHTML (no markup from data is ever parsed).

const SVG_NS = "http://www.w3.org/2000/svg";

export function svg(tag, attrs = {}, children = []) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v !== undefined && v !== null) el.setAttribute(k, String(v));
  }
  for (const c of children) el.append(c);
  return el;
}

export function h(tag, attrs = {}, children = []) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "text") el.textContent = v;
    else if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (v === true) el.setAttribute(k, "");
    else el.setAttribute(k, String(v));
  }
  for (const c of children) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export function clear(el) {
  while (el.firstChild) el.removeChild(el.firstChild);
  return el;
}

/** Redraw `box` with `draw()`, a keyboard user's focus kept on the button of the same row
 * (rows told apart by their `data-<key>` attribute). */
export function keepingFocus(box, key, draw) {
  const active = document.activeElement;
  const row = box.contains(active) ? active.closest(`tr[data-${key}]`) : null;
  const id = row ? row.getAttribute(`data-${key}`) : null;
  draw();
  if (id !== null) box.querySelector(`tr[data-${key}="${CSS.escape(id)}"] button`)?.focus();
}

// Okabe-Ito colours (distinguishable with colour-vision deficiencies), then further hues.
const PALETTE = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#7F3C8D", "#000000"];

export function uavColour(i) {
  if (i < PALETTE.length) return PALETTE[i];
  return `hsl(${(i * 137.508) % 360}, 65%, 40%)`;
}

const RAMP = [[0x1a, 0x98, 0x50], [0xfe, 0xe0, 0x8b], [0xd7, 0x30, 0x27]];

/** Outage fraction (0..1) as a colour from green through yellow to red; grey when unknown. */
export function outageColour(v) {
  if (v === null || v === undefined || Number.isNaN(v)) return "#a0a8b0";
  const t = Math.max(0, Math.min(1, v)) * 2;
  const i = Math.min(1, Math.floor(t));
  const f = t - i;
  const c = RAMP[i].map((a, j) => Math.round(a + (RAMP[i + 1][j] - a) * f));
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}

export function fmt(v, digits = 3) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  return Number(v).toFixed(digits);
}

export function shortId(id) {
  return id ? String(id).slice(0, 8) : "–";
}

/** Hand a downloaded file to the browser (a temporary object URL and a download link). */
export function saveFile(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = h("a", { href: url, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
