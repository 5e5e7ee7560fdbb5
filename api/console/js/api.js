// The REST API of the service (under /v1) with the signed-in key, and its event stream.
// The key travels in the Authorization header only, never in a URL.

export const ROLES = ["viewer", "planner", "operator", "admin"];

/** True when `role` has at least the rights of `needed`. */
export function roleAtLeast(role, needed) {
  return ROLES.indexOf(role) >= ROLES.indexOf(needed);
}

export class ApiError extends Error {
  constructor(status, body) {
    const b = body || {};
    super(b.message || `HTTP ${status}`);
    this.status = status;
    this.body = b;
    this.field = b.field || null;
  }
}

/** One line for a failed call: status, error class, message and the field to change. */
export function describeError(e) {
  if (!(e instanceof ApiError)) return `${e.message || e}`;
  const b = e.body;
  let text = `${e.status} ${b.error || "error"}: ${b.message || ""}`.trim();
  if (b.field) text += ` (field: ${b.field})`;
  if (b.reason) text += ` — ${b.reason}`;
  return text;
}

/** Throws the service's error body (ErrorOut) as an ApiError when `r` is not a success. */
async function failed(r) {
  if (r.ok) return;
  let detail = null;
  try {
    detail = await r.json();
  } catch {
    detail = { message: r.statusText };
  }
  throw new ApiError(r.status, detail);
}

const BUSY_RETRIES = 3; // a read refused as busy (429) is asked again this many times at most
const BUSY_WAIT_MAX_MS = 5000;

/** fetch(), where a GET refused with 429 (the service busy, or the key over its rate) is
 * asked again after its Retry-After: reads are safe to repeat, changes are never repeated. */
async function fetchRetryingReads(url, init) {
  for (let attempt = 0; ; attempt++) {
    const r = await fetch(url, init);
    if (r.status !== 429 || (init.method || "GET") !== "GET" || attempt >= BUSY_RETRIES) return r;
    const after = Number(r.headers.get("retry-after"));
    const ms = Number.isFinite(after) && after > 0 ? Math.min(after * 1000, BUSY_WAIT_MAX_MS) : 1000;
    await new Promise((done) => setTimeout(done, ms));
  }
}

export class Api {
  constructor(key) {
    this.key = key;
  }

  url(path, query) {
    const u = new URL(`/v1${path}`, window.location.origin);
    for (const [k, v] of Object.entries(query || {})) {
      if (v === undefined || v === null) continue;
      if (Array.isArray(v)) v.forEach((x) => u.searchParams.append(k, x));
      else u.searchParams.set(k, v);
    }
    return u;
  }

  headers(extra) {
    return { Authorization: `Bearer ${this.key}`, ...(extra || {}) };
  }

  async request(method, path, { body, query, signal } = {}) {
    const init = { method, headers: this.headers(), cache: "no-store", signal };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    const r = await fetchRetryingReads(this.url(path, query), init);
    await failed(r);
    if (r.status === 204) return null;
    const type = r.headers.get("content-type") || "";
    return type.includes("json") ? r.json() : r.text();
  }

  get(path, query, opts) {
    return this.request("GET", path, { query, ...(opts || {}) });
  }

  post(path, body, query) {
    return this.request("POST", path, { body, query });
  }

  /** A file answer (exports): its bytes and the name the service gives it. */
  async download(path, query) {
    const r = await fetchRetryingReads(this.url(path, query), { headers: this.headers(), cache: "no-store" });
    await failed(r);
    const disposition = r.headers.get("content-disposition") || "";
    const m = /filename="([^"]+)"/.exec(disposition);
    return { blob: await r.blob(), filename: m ? m[1] : "export" };
  }
}

/**
 * `load` run one call at a time: a call while one runs asks for one more run after it (the
 * calls in between share that run). The last run always starts after the last call, and
 * answers never land out of order, as overlapping requests' answers would. With `minGapMs`,
 * a run starts no sooner than that after the one before it started: a burst of events asks
 * for one read, not one read each.
 */
export function serialized(load, { minGapMs = 0 } = {}) {
  let running = null;
  let again = null;
  let started = -Infinity;
  const run = () => {
    started = performance.now();
    running = (async () => {
      try {
        return await load();
      } finally {
        running = null;
      }
    })();
    return running;
  };
  const waitMs = () => started + minGapMs - performance.now();
  return () => {
    if (again) return again;
    if (!running && waitMs() <= 0) return run();
    again = (async () => {
      if (running) await running.catch(() => {});
      const ms = waitMs();
      if (ms > 0) await new Promise((done) => setTimeout(done, ms));
      again = null;
      return run();
    })();
    return again;
  };
}

/**
 * Server-sent events from GET /v1/events, read with fetch() so that the key goes in the
 * Authorization header (EventSource cannot send headers). The first connection takes only the
 * events from then on (replay=false: the console reads the current state itself once the
 * stream is live); a reconnection sends Last-Event-ID, so nothing retained by the service is
 * missed across a dropped connection.
 */
export class EventStream {
  constructor(api, { onEvent, onState, query } = {}) {
    this.api = api;
    this.onEvent = onEvent || (() => {});
    this.onState = onState || (() => {});
    this.query = query || {};
    this.lastId = null;
    this.retryMs = 1000;
    this.stopped = true;
    this.controller = null;
  }

  start() {
    this.stopped = false;
    this.run();
  }

  stop() {
    this.stopped = true;
    if (this.controller) this.controller.abort();
  }

  async run() {
    while (!this.stopped) {
      this.controller = new AbortController();
      try {
        const headers = this.api.headers({ Accept: "text/event-stream" });
        const query = { ...this.query };
        if (this.lastId !== null) headers["Last-Event-ID"] = this.lastId;
        else query.replay = "false";
        const r = await fetch(this.api.url("/events", query), {
          headers, cache: "no-store", signal: this.controller.signal,
        });
        if (r.status === 401 || r.status === 403) {
          this.onState("refused");
          return;
        }
        if (!r.ok || !r.body) throw new Error(`HTTP ${r.status}`);
        this.onState("live");
        await this.read(r.body.getReader());
      } catch (e) {
        if (this.stopped) return;
      }
      if (this.stopped) return;
      this.onState("reconnecting");
      await new Promise((done) => setTimeout(done, this.retryMs));
    }
  }

  async read(reader) {
    const decoder = new TextDecoder();
    let buffer = "";
    let event = { id: null, kind: "message", data: [] };
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return;
      buffer += decoder.decode(value, { stream: true });
      let nl;
      while ((nl = buffer.indexOf("\n")) >= 0) {
        let line = buffer.slice(0, nl);
        buffer = buffer.slice(nl + 1);
        if (line.endsWith("\r")) line = line.slice(0, -1);
        if (line === "") {
          if (event.id !== null) this.lastId = event.id; // also a bare id: where to resume
          if (event.data.length) this.dispatch(event);
          event = { id: null, kind: "message", data: [] };
          continue;
        }
        if (line.startsWith(":")) continue; // keep-alive comment
        const colon = line.indexOf(":");
        const field = colon < 0 ? line : line.slice(0, colon);
        let val = colon < 0 ? "" : line.slice(colon + 1);
        if (val.startsWith(" ")) val = val.slice(1);
        if (field === "data") event.data.push(val);
        else if (field === "event") event.kind = val;
        else if (field === "id") event.id = val;
        else if (field === "retry" && /^\d+$/.test(val)) this.retryMs = Number(val);
      }
    }
  }

  dispatch(event) {
    let data;
    try {
      data = JSON.parse(event.data.join("\n"));
    } catch {
      return;
    }
    this.onEvent(event.kind, data);
  }
}
