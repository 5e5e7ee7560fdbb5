// The console's entry point: sign in with an API key (kept in sessionStorage, for this tab's
// session only), learn the key's role, offer only what the role may do, follow the event stream.

import { Api, ApiError, EventStream, describeError, roleAtLeast } from "./api.js";
import { FleetPanel } from "./fleet.js";
import { PlanMap } from "./map.js";
import { PlanView, PlansPanel } from "./plans.js";

const KEY_SLOT = "gcqap.console.key";

async function openapi(api) {
  if (!openapi.doc) openapi.doc = api.get("/openapi.json");
  return openapi.doc;
}

/** Presets and schemes, and the ones a plan gets when it names none, as the service's OpenAPI
 * document lists them (they cannot drift from the API's and the CLI's). */
async function planOptions(api) {
  const doc = await openapi(api);
  const props = ((doc.components || {}).schemas || {}).PlanIn?.properties || {};
  const values = (p) => (p && (p.enum || (p.anyOf || []).flatMap((x) => x.enum || []))) || [];
  return {
    presets: values(props.preset), schemes: values(props.scheme),
    preset: props.preset?.default, scheme: props.scheme?.default,
  };
}

function setupTabs() {
  const tabs = [...document.querySelectorAll('#views [role="tab"]')];
  const choose = (tab) => {
    for (const t of tabs) {
      const on = t === tab;
      t.setAttribute("aria-selected", String(on));
      t.tabIndex = on ? 0 : -1;
      document.getElementById(t.getAttribute("aria-controls")).hidden = !on;
    }
    tab.dispatchEvent(new CustomEvent("tab-shown"));
  };
  for (const t of tabs) {
    t.addEventListener("click", () => choose(t));
    t.addEventListener("keydown", (e) => {
      if (e.key !== "ArrowRight" && e.key !== "ArrowLeft") return;
      const shown = tabs.filter((x) => !x.hidden);
      const i = shown.indexOf(t);
      const next = shown[(i + (e.key === "ArrowRight" ? 1 : shown.length - 1)) % shown.length];
      next.focus();
      choose(next);
    });
  }
}

async function start(key) {
  const api = new Api(key);
  const me = await api.get("/whoami");
  const settings = await api.get("/console/settings");
  sessionStorage.setItem(KEY_SLOT, key);
  document.getElementById("sign-in").hidden = true;
  // what the role may not do is not offered at all
  for (const el of document.querySelectorAll("[data-min-role]")) {
    if (!roleAtLeast(me.role, el.dataset.minRole)) el.remove();
  }
  document.getElementById("who-text").textContent = `${me.name} (${me.role})`;
  document.body.dataset.role = me.role;
  document.getElementById("who").hidden = false;
  document.getElementById("views").hidden = false;
  document.getElementById("view-ops").hidden = false;
  setupTabs();

  const map = new PlanMap(document.getElementById("map"), document.getElementById("map-legend"),
    document.getElementById("map-desc"));
  // this service's own tiles are read with the key (a tile server's load as images)
  map.setTiles(settings, async (url) => {
    const { blob } = await api.download(url.replace(/^\/v1/, ""));
    return new Promise((done, fail) => {
      const reader = new FileReader();
      reader.onload = () => done(reader.result);
      reader.onerror = () => fail(reader.error);
      reader.readAsDataURL(blob);
    });
  });
  const ctx = { api, role: me.role, map, planOptions: () => planOptions(api) };
  const view = new PlanView(ctx);
  const fleet = new FleetPanel(ctx);
  ctx.onSelect = (id) => view.show(id).catch((e) => {
    document.getElementById("plan-status").textContent = describeError(e);
  });
  ctx.onJob = (job) => view.update(job).catch(() => {});
  ctx.followSlot = (t) => view.goTo(t);
  ctx.onPlan = (plan, job) => {
    fleet.setPlan(plan, job);
    if (plan) fleet.loadVehicles().catch(() => {});
  };
  const plans = new PlansPanel(ctx);
  ctx.plans = plans;
  // The state is read once the event stream is live, and again at every reconnection and
  // after a gap: no change falls between what was read and what the stream tells.
  let loaded = false;
  const loadPlans = async () => {
    await plans.load();
    const first = plans.order.find((id) => plans.jobs.get(id).status === "done");
    if (first && !plans.selected) plans.select(first);
  };
  const resync = () => {
    loadPlans().catch(() => {});
    fleet.loadVehicles().catch(() => {});
    if (ctx.sweeps) ctx.sweeps.resync();
  };
  let live;
  const firstLive = new Promise((resolve) => { live = resolve; });
  const badge = document.getElementById("stream-state");
  const stream = new EventStream(api, {
    onEvent: (kind, e) => {
      if (kind === "gap") resync();
      plans.onEvent(kind, e);
      fleet.onEvent(kind, e);
    },
    onState: (state) => {
      badge.textContent = state === "live" ? "live" : state;
      badge.dataset.state = state;
      if (state !== "live") return;
      if (loaded) resync();
      live();
    },
  });
  stream.start();
  // without a stream (a proxy holding it back), the console still shows the state
  await Promise.race([firstLive, new Promise((done) => setTimeout(done, 3000))]);
  loaded = true;
  try {
    await loadPlans();
  } catch (e) {
    stream.stop();
    throw e;
  }
  fleet.start();
  window.gcqapConsole = { stream, plans, view, fleet, map }; // for debugging in the browser

  addSweeps(ctx, stream).catch((e) => {
    badge.textContent = `sweeps unavailable: ${describeError(e)}`;
  });
}

/** The Sweeps tab, only where the service has the sweeps routes. */
async function addSweeps(ctx, stream) {
  const doc = await openapi(ctx.api);
  if (!doc.paths || !doc.paths["/v1/sweeps"]) return;
  const mod = await import("./sweeps.js");
  const tab = document.getElementById("tab-sweeps");
  tab.hidden = false;
  const sweeps = new mod.SweepsView(ctx, document.getElementById("view-sweeps"));
  ctx.sweeps = sweeps;
  tab.addEventListener("tab-shown", () => sweeps.show().catch((e) => {
    document.getElementById("view-sweeps").prepend(document.createTextNode(describeError(e)));
  }));
  const forward = stream.onEvent;
  stream.onEvent = (kind, e) => {
    forward(kind, e);
    sweeps.onEvent(kind, e);
  };
}

function signOut() {
  sessionStorage.removeItem(KEY_SLOT);
  window.location.reload();
}

function init() {
  document.getElementById("sign-out").addEventListener("click", signOut);
  const form = document.getElementById("sign-in-form");
  const error = document.getElementById("sign-in-error");
  const attempt = async (key) => {
    error.textContent = "";
    try {
      await start(key);
    } catch (e) {
      sessionStorage.removeItem(KEY_SLOT);
      error.textContent = e instanceof ApiError && e.status === 401
        ? "Unknown or revoked API key." : describeError(e);
      document.getElementById("api-key").focus();
    }
  };
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const key = document.getElementById("api-key").value.trim();
    document.getElementById("api-key").value = "";
    if (key) attempt(key);
  });
  const saved = sessionStorage.getItem(KEY_SLOT);
  if (saved) attempt(saved);
  else document.getElementById("api-key").focus();
}

init();
