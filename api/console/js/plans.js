// Plans: the list (status and progress live from the event stream), the new-plan form, and the
// plan view (map, slot slider replaying the plan, summary against the oracle, training curve,
// exports).

import { describeError, roleAtLeast, serialized } from "./api.js";
import { PlaceDrawing } from "./draw.js";
import { clear, fmt, h, keepingFocus, saveFile, shortId, svg } from "./svg.js";

const SCHEME_LABELS = { kmeans: "GC-k-means", snrp: "GC-SNRP", qap: "GC-QAP" };
const FINISHED = new Set(["done", "failed", "cancelled", "interrupted"]);
const STATUS_CLASS = { done: "ok", failed: "bad", cancelled: "warn", interrupted: "warn", running: "", queued: "" };

function schemeLabel(s) {
  return SCHEME_LABELS[s] || s;
}

function progressCell(job) {
  const { episodes_done: done, episodes: total } = job.progress;
  const bar = h("progress", { max: Math.max(total, 1), value: done, "aria-label": `plan ${shortId(job.id)} progress` });
  return h("td", {}, [bar, h("span", { class: "sr-only", text: `${done} of ${total} episodes` }),
    h("span", { class: "muted", text: ` ${done}/${total}` })]);
}

export class PlansPanel {
  constructor(ctx) {
    this.ctx = ctx;
    this.jobs = new Map();
    this.order = [];
    this.selected = null;
    this.submitted = null; // the plan this tab's form submitted last: its status line follows it
    // Answers can come back in another order than their requests went out: each plan shows
    // the answer of its latest request (a request's number is taken as it goes out).
    this.requests = 0;
    this.asked = new Map(); // plan id -> the number of the request its shown state came from
    this.tbody = document.querySelector("#plans-table tbody");
    this.form = document.getElementById("plan-form");
    this.load = serialized(() => this.loadList());
    if (this.form && roleAtLeast(ctx.role, "planner")) this.initForm();
  }

  /** Keep `job` as read by request number `n`, unless a later request's answer is kept. */
  take(job, n) {
    if ((this.asked.get(job.id) ?? -1) > n) return false;
    this.asked.set(job.id, n);
    this.jobs.set(job.id, job);
    return true;
  }

  async loadList() {
    const n = ++this.requests;
    const jobs = await this.ctx.api.get("/plans", { limit: 50 });
    const listed = new Set(jobs.map((j) => j.id));
    // plans read after this list went out and missing from it are newer: they stay, first
    const newer = this.order.filter((id) => !listed.has(id) && this.asked.get(id) > n);
    for (const id of [...this.jobs.keys()]) {
      if (!listed.has(id) && !newer.includes(id)) {
        this.jobs.delete(id);
        this.asked.delete(id);
      }
    }
    for (const j of jobs) this.take(j, n);
    this.order = [...newer, ...jobs.map((j) => j.id)];
    this.render();
  }

  render() {
    keepingFocus(this.tbody, "plan", () => this.draw());
    this.submittedStatus();
  }

  /** The form's line about the plan it submitted, as that plan is now (never "queued" after
   * it failed). */
  submittedStatus() {
    const j = this.submitted && this.jobs.get(this.submitted);
    if (!j) return;
    const status = document.getElementById("plan-form-status");
    status.className = j.status === "failed" ? "status error" : "status";
    status.textContent = `Plan ${shortId(j.id)} ${j.status}` +
      (j.error ? `: ${j.error.message}${j.error.field ? ` (field: ${j.error.field})` : ""}` : "") + ".";
  }

  draw() {
    const tb = clear(this.tbody);
    document.getElementById("plans-empty").hidden = this.order.length > 0;
    for (const id of this.order) {
      const j = this.jobs.get(id);
      const open = h("button", {
        type: "button", class: "link", text: `${shortId(j.id)} ${schemeLabel(j.scheme)} s${j.seed}`,
        "aria-label": `Plan ${j.id}, ${schemeLabel(j.scheme)}, seed ${j.seed}, ${j.status}`,
        onclick: () => this.select(j.id),
      });
      const tr = h("tr", { "data-plan": j.id, "data-status": j.status }, [
        h("td", {}, [open, h("div", { class: "muted", text: j.preset || "" })]),
        h("td", {}, [h("span", { class: `badge ${STATUS_CLASS[j.status] || ""}`, text: j.status })]),
        progressCell(j),
      ]);
      if (j.id === this.selected) tr.setAttribute("aria-current", "true");
      tb.append(tr);
    }
  }

  select(id) {
    this.selected = id;
    this.render();
    this.ctx.onSelect(id);
  }

  async refresh(id) {
    const n = ++this.requests;
    const job = await this.ctx.api.get(`/plans/${id}`);
    if (!this.take(job, n)) return this.jobs.get(id); // a later answer is shown already
    if (!this.order.includes(id)) this.order.unshift(id);
    this.render();
    return job;
  }

  onEvent(kind, e) {
    const id = e.plan_id;
    if (!id || !kind.startsWith("plan.")) return;
    const job = this.jobs.get(id);
    if (kind === "plan.progress" && job) {
      if (FINISHED.has(job.status)) return; // sent before the plan's end, read after it
      job.progress = { episodes_done: e.data.episodes_done, episodes: e.data.episodes };
      job.status = "running";
      this.render();
      this.ctx.onJob(job);
      return;
    }
    this.refresh(id).then((j) => this.ctx.onJob(j)).catch(() => {});
  }

  // --- the new-plan form ---
  async initForm() {
    const { presets, schemes, preset, scheme } = await this.ctx.planOptions();
    const ps = document.getElementById("pf-preset");
    for (const p of presets) ps.append(h("option", { value: p, text: p, selected: p === preset }));
    const ss = document.getElementById("pf-scheme");
    for (const s of schemes) ss.append(h("option", { value: s, text: schemeLabel(s), selected: s === scheme }));
    const radios = this.form.querySelectorAll('input[name="users"]');
    const sync = () => {
      const v = this.form.querySelector('input[name="users"]:checked').value;
      document.getElementById("pf-gen").hidden = v !== "generated";
      document.getElementById("pf-file-box").hidden = v !== "file";
    };
    radios.forEach((r) => r.addEventListener("change", sync));
    this.initPlace();
    this.form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.submit();
    });
  }

  // --- the place: drawn on the map or read from a file, held by the scenario field ---
  initPlace() {
    const el = (id) => document.getElementById(id);
    const field = el("pf-overrides");
    const status = el("draw-status");
    this.drawing = new PlaceDrawing(this.ctx.map, {
      els: { area: el("draw-area"), zone: el("draw-zone"), tools: el("draw-tools"), centre: el("draw-centre"),
        undo: el("draw-undo"), finish: el("draw-finish"), cancel: el("draw-cancel"), file: el("pf-geojson"), status },
      onShape: (kind, polygon) => this.editScenario((sc) => {
        if (kind === "area") sc.area = polygon;
        else {
          const zones = Array.isArray(sc.no_fly_zones) ? sc.no_fly_zones : [];
          sc.no_fly_zones = [...zones, { ...polygon, name: `zone ${zones.length + 1}` }];
        }
      }),
      onFile: (place) => this.editScenario((sc) => {
        for (const k of ["area", "no_fly_zones", "users"]) if (k in place) sc[k] = place[k];
        // the file's users go with its place: the form keeps them (neither generated nor a file)
        if ("users" in place) {
          el("pf-users-preset").checked = true;
          el("pf-users-preset").dispatchEvent(new Event("change"));
        }
      }),
    });
    el("place-clear").addEventListener("click", () => {
      const cleared = this.editScenario((sc) => {
        delete sc.area;
        delete sc.no_fly_zones;
      });
      if (!cleared) return;
      status.className = "status";
      status.textContent = "The place is cleared: the preset's area.";
    });
    field.addEventListener("input", () => this.drawing.show(this.fieldScenario()));
  }

  /** The scenario field's object, or null when it is empty or not a JSON object. */
  fieldScenario() {
    const text = document.getElementById("pf-overrides").value.trim();
    if (!text) return {};
    try {
      const sc = JSON.parse(text);
      return sc && typeof sc === "object" && !Array.isArray(sc) ? sc : null;
    } catch {
      return null;
    }
  }

  /** Change the scenario field's object with `change(scenario)` and draw its place; false when
   * the field holds no JSON object (it is left as it is). */
  editScenario(change) {
    const field = document.getElementById("pf-overrides");
    const sc = this.fieldScenario();
    if (sc === null) {
      const status = document.getElementById("draw-status");
      status.className = "status error";
      status.textContent = "More scenario fields: not a JSON object; the place was not added (correct or empty it).";
      return false;
    }
    change(sc);
    const formStatus = document.getElementById("plan-form-status");
    if (formStatus.classList.contains("error") && !this.submitted) formStatus.textContent = ""; // of another place
    // a field per line, each value on one line: the place stays readable and editable
    const lines = Object.entries(sc).map(([k, v]) => `  ${JSON.stringify(k)}: ${JSON.stringify(v)}`);
    field.value = lines.length ? `{\n${lines.join(",\n")}\n}` : "";
    field.rows = Math.min(Math.max(3, lines.length + 2), 12);
    this.drawing.show(sc);
    return true;
  }

  async body() {
    const val = (id) => document.getElementById(id).value.trim();
    let scenario = {};
    const extra = val("pf-overrides");
    if (extra) {
      try {
        scenario = JSON.parse(extra);
      } catch (e) {
        throw new Error(`More scenario fields: not JSON (${e.message})`);
      }
      if (typeof scenario !== "object" || Array.isArray(scenario) || scenario === null) {
        throw new Error("More scenario fields: a JSON object, e.g. {\"num_waypoints\": 20}");
      }
    }
    const users = this.form.querySelector('input[name="users"]:checked').value;
    if (users === "generated") {
      scenario.users = {
        count: Number(val("pf-count")), priority_fraction: Number(val("pf-prio")), seed: Number(val("pf-layout")),
      };
    } else if (users === "file") {
      const file = document.getElementById("pf-file").files[0];
      if (!file) throw new Error("Users: choose a JSON file");
      let data;
      try {
        data = JSON.parse(await file.text());
      } catch (e) {
        throw new Error(`Users file ${file.name}: not JSON (${e.message})`);
      }
      const list = Array.isArray(data) ? data : data && data.users;
      if (!list) throw new Error(`Users file ${file.name}: a list of users, or an object with "users"`);
      scenario.users = list;
    }
    if (val("pf-uavs")) scenario.num_uavs = Number(val("pf-uavs"));
    if (val("pf-episodes")) scenario.learning = { ...(scenario.learning || {}), episodes: Number(val("pf-episodes")) };
    return {
      preset: val("pf-preset"), scheme: val("pf-scheme"), seed: Number(val("pf-seed") || 0),
      oracle: document.getElementById("pf-oracle").checked, scenario,
    };
  }

  async submit() {
    const status = document.getElementById("plan-form-status");
    status.className = "status";
    status.textContent = "Submitting…";
    try {
      const job = await this.ctx.api.post("/plans", await this.body());
      this.jobs.set(job.id, job);
      if (!this.order.includes(job.id)) this.order.unshift(job.id);
      this.submitted = job.id;
      this.select(job.id);
    } catch (e) {
      this.submitted = null;
      status.className = "status error";
      status.textContent = describeError(e);
    }
  }
}

/**
 * The training curve as the CLI's plot draws it (gcqap_mission/plotting.py): each episode's
 * return divided by its slots, the system reward per slot (light), and from ten episodes on
 * its moving mean over max(5, episodes / 20) episodes, drawn from the first full window.
 */
function drawCurve(el, returns, slotsPerEpisode) {
  clear(el);
  const desc = svg("desc", { id: "curve-desc" });
  el.append(desc);
  const w = Math.max(el.clientWidth || 600, 200);
  const hgt = 180;
  el.setAttribute("viewBox", `0 0 ${w} ${hgt}`);
  if (!returns.length) {
    desc.textContent = "No training returns.";
    return;
  }
  const perSlot = returns.map((r) => r / slotsPerEpisode);
  const left = 84;
  const top = 22;
  const bottom = hgt - 30;
  const lo = Math.min(...perSlot);
  const hi = Math.max(...perSlot);
  const span = hi - lo || 1;
  const X = (i) => left + ((w - left - 8) * i) / Math.max(perSlot.length - 1, 1);
  const Y = (v) => top + ((bottom - top) * (hi - v)) / span;
  const win = perSlot.length >= 10 ? Math.max(5, Math.floor(perSlot.length / 20)) : 0;
  const mean = [];
  for (let i = win - 1; win && i < perSlot.length; i++) {
    mean.push([i, perSlot.slice(i - win + 1, i + 1).reduce((a, x) => a + x, 0) / win]);
  }
  const pts = (pairs) => pairs.map(([i, v]) => `${X(i).toFixed(1)},${Y(v).toFixed(1)}`).join(" ");
  el.append(svg("line", { class: "axis", x1: left, y1: bottom, x2: w - 8, y2: bottom }));
  el.append(svg("line", { class: "axis", x1: left, y1: top, x2: left, y2: bottom }));
  el.append(svg("polyline", { class: "raw", points: pts(perSlot.map((v, i) => [i, v])) }));
  if (mean.length) el.append(svg("polyline", { class: "line", points: pts(mean) }));
  el.append(svg("text", { x: left - 4, y: top + 4, "text-anchor": "end" }, [hi.toPrecision(3)]));
  el.append(svg("text", { x: left - 4, y: bottom, "text-anchor": "end" }, [lo.toPrecision(3)]));
  el.append(svg("text", { x: left, y: bottom + 14 }, ["1"]));
  el.append(svg("text", { x: w - 8, y: bottom + 14, "text-anchor": "end" }, [`${perSlot.length}`]));
  el.append(svg("text", { class: "axis-label", x: (left + w) / 2, y: hgt - 4, "text-anchor": "middle" }, ["episode"]));
  const mid = (top + bottom) / 2;
  el.append(svg("text", { class: "axis-label", id: "curve-y-label", x: 12, y: mid, "text-anchor": "middle",
    transform: `rotate(-90 12 ${mid})` }, ["system reward per slot"]));
  const key = svg("g", { class: "key", transform: `translate(${left + 8} 12)` });
  key.append(svg("line", { class: "raw", x1: 0, y1: -4, x2: 18, y2: -4 }));
  key.append(svg("text", { x: 22, y: 0 }, ["per episode"]));
  if (mean.length) {
    key.append(svg("line", { class: "line", x1: 110, y1: -4, x2: 128, y2: -4 }));
    key.append(svg("text", { x: 132, y: 0 }, [`moving mean (${win})`]));
  }
  el.append(key);
  const last = mean.length ? `; last ${win}-episode mean ${mean[mean.length - 1][1].toPrecision(3)}` : "";
  desc.textContent = `System reward per slot of each training episode (its return over ${slotsPerEpisode} ` +
    `slots), ${perSlot.length} episodes, from ${lo.toPrecision(3)} to ${hi.toPrecision(3)}${last}.`;
}

function summaryTable(s) {
  const rows = [["priority", "priority"], ["non-priority", "non_priority"], ["network", "network"]];
  const o = s.oracle ? s.oracle.outage : null;
  const table = h("table", { class: "summary" }, [
    h("caption", { class: "sr-only", text: "Outage per user class, learned against the oracle" }),
    h("thead", {}, [h("tr", {}, [h("th", { scope: "col", text: "outage" }), h("th", { scope: "col", text: "learned" }),
      h("th", { scope: "col", text: "± std" }), h("th", { scope: "col", text: "oracle" }), h("th", { scope: "col", text: "vs oracle" })])]),
    h("tbody", {}, rows.map(([label, key]) => {
      const mine = s.outage[key];
      const best = o ? o[key] : null;
      const gap = mine !== null && best ? `${((100 * (mine - best)) / best).toFixed(1)} %` : "–";
      return h("tr", {}, [h("th", { scope: "row", text: label }), h("td", { text: fmt(mine, 4) }),
        h("td", { text: fmt(s.outage[`${key}_std`], 4) }), h("td", { text: o ? fmt(best, 4) : "–" }), h("td", { text: o ? gap : "–" })]);
    })),
  ]);
  const t = s.timings_s || {};
  const facts = h("p", { class: "muted" }, [
    `${s.scheme_label}, seed ${s.seed}: ${s.num_uavs} UAVs, ${s.num_users} users (${s.num_priority_users} priority), ` +
    `${s.waypoints} waypoints of ${s.candidate_count} candidates, ${s.graph_edges} edges; ` +
    `${s.condensation_cost_name} ${fmt(s.condensation_cost, 1)}; ` +
    `mean rate per user ${s.mean_rate_bps === null ? "–" : `${(s.mean_rate_bps / 1e3).toFixed(1)} kbit/s`}; ` +
    `planned in ${fmt(t.total, 2)} s` + (s.oracle ? `; oracle ${s.oracle.exhaustive ? "exhaustive" : "local search"}, ` +
      `${s.oracle.tuples_scored} placements scored` : "; no oracle"),
  ]);
  const out = [table, facts];
  if (s.above_oracle) {
    out.unshift(h("p", { class: "warning", role: "status", "data-testid": "above-oracle", text:
      `This plan's network outage is ${(100 * s.oracle_excess).toFixed(1)} % above its oracle's ` +
      "(more than 5 %): a better placement exists on this graph." }));
  }
  const flown = s.radio_plan && s.radio_plan.oracle_flown;
  if (flown && s.oracle) {
    out.push(h("p", { class: "muted", "data-testid": "oracle-flown", text:
      `The oracle holds its placement from the first slot; flown there from the launch points, as a plan flies, ` +
      `it reaches ${fmt(flown.priority, 4)} priority and ${fmt(flown.network, 4)} network outage.` }));
  }
  const r = s.radio_plan;
  if (r) {
    const how = (name) => (r.decided.includes(name) ? "decided" : "given");
    const st = r.setting;
    out.push(h("p", { class: "muted", "data-testid": "radio-plan", text:
      `Radio plan: P0 ${st.p0_dbm} dBm, alpha ${st.alpha_ol} (${how("power_control")}); ` +
      (st.p0_priority_offset_db
        ? `priority users' P0 ${st.p0_priority_offset_db > 0 ? "+" : ""}${st.p0_priority_offset_db} dB (${how("priority_power")}); `
        : "") +
      `blocks ${st.block_assignment}${st.priority_first ? ", priority first" : ""} (${how("block_plan")}); ` +
      `altitude ${st.altitude_m} m (${how("altitude")}); objective ${fmt(r.objective_given, 3)} at the ` +
      `scenario's own settings, ${fmt(r.objective, 3)} planned.` }));
  }
  return out;
}

export class PlanView {
  constructor(ctx) {
    this.ctx = ctx;
    this.id = null;
    this.job = null;
    this.plan = null;
    this.replay = null;
    this.timer = null;
    this.slider = document.getElementById("slot");
    this.slider.addEventListener("input", () => this.setSlot(Number(this.slider.value)));
    document.getElementById("slot-prev").addEventListener("click", () => this.step(-1));
    document.getElementById("slot-next").addEventListener("click", () => this.step(1));
    document.getElementById("slot-play").addEventListener("click", () => this.togglePlay());
    for (const b of document.querySelectorAll("[data-export]")) {
      b.addEventListener("click", () => this.export(b.dataset.export));
    }
  }

  async show(id) {
    if (id === this.id && this.showing) return this.showing; // chosen again while it loads or shows
    this.stopPlay();
    this.id = id;
    this.showing = (async () => {
      this.job = await this.ctx.api.get(`/plans/${id}`);
      await this.render();
    })();
    try {
      await this.showing;
    } catch (e) {
      this.showing = null;
      throw e;
    }
    return this.showing;
  }

  /** A job changed (event stream): redraw when its status changed. */
  async update(job) {
    if (job.id !== this.id) return;
    const was = this.job ? this.job.status : null;
    this.job = job;
    if (was !== job.status) await this.render();
    else this.status();
  }

  status() {
    const j = this.job;
    const el = document.getElementById("plan-status");
    el.className = j.status === "failed" ? "error" : "muted";
    let text = `${j.status}`;
    if (j.status === "running" || j.status === "queued") {
      text += ` — ${j.progress.episodes_done} of ${j.progress.episodes} episodes`;
    }
    if (j.error) text += ` — ${j.error.message}${j.error.field ? ` (field: ${j.error.field})` : ""}`;
    if (j.status === "done" && this.plan) text += ` — ${this.plan.scenario.preset || "custom"} preset, created ${new Date(j.created).toLocaleString()}`;
    el.textContent = text;
  }

  async render() {
    const j = this.job;
    document.getElementById("plan-title").textContent = `Plan ${shortId(j.id)} · ${schemeLabel(j.scheme)} · seed ${j.seed}`;
    this.actions();
    if (j.status !== "done") {
      this.plan = null;
      this.replay = null;
      this.ctx.map.clearPlan();
      document.getElementById("replay").hidden = true;
      document.getElementById("plan-details").hidden = true;
      this.status();
      this.ctx.onPlan(null, j);
      return;
    }
    const [plan, replay] = await Promise.all([
      this.ctx.api.get(`/plans/${j.id}/plan`), this.ctx.api.get(`/plans/${j.id}/replay`),
    ]);
    if (this.id !== j.id) return; // another plan was chosen meanwhile
    this.plan = plan;
    this.replay = replay;
    this.ctx.map.showPlan(plan, replay);
    const slots = this.ctx.map.slots;
    this.slider.max = String(slots);
    this.slider.value = "0";
    document.getElementById("replay").hidden = false;
    this.setSlot(0);
    document.getElementById("plan-details").hidden = false;
    const sum = clear(document.getElementById("summary"));
    for (const node of summaryTable(j.summary)) sum.append(node);
    drawCurve(document.getElementById("curve"), plan.training_returns, plan.scenario.learning.slots_per_episode);
    const sel = clear(document.getElementById("export-uav"));
    for (const t of plan.trajectories) sel.append(h("option", { value: t.uav, text: `UAV ${t.uav}` }));
    document.getElementById("export-status").textContent = "";
    this.status();
    this.ctx.onPlan(plan, j);
  }

  actions() {
    const box = clear(document.getElementById("plan-actions"));
    if (!roleAtLeast(this.ctx.role, "planner")) return;
    const j = this.job;
    if (!FINISHED.has(j.status)) {
      box.append(h("button", { type: "button", class: "secondary", text: "Cancel plan", onclick: () => this.cancel() }));
    } else {
      box.append(h("button", { type: "button", class: "secondary", text: "Re-run plan", onclick: () => this.rerun() }));
    }
  }

  async cancel() {
    try {
      this.job = await this.ctx.api.post(`/plans/${this.id}/cancel`);
      await this.render();
    } catch (e) {
      document.getElementById("plan-status").textContent = describeError(e);
    }
  }

  async rerun() {
    try {
      const job = await this.ctx.api.post(`/plans/${this.id}/rerun`);
      await this.ctx.plans.refresh(job.id);
      this.ctx.plans.select(job.id);
    } catch (e) {
      document.getElementById("plan-status").textContent = describeError(e);
    }
  }

  setSlot(t) {
    this.ctx.map.setSlot(t);
    const out = document.getElementById("slot-out");
    const slots = this.ctx.map.slots;
    let text = `Slot ${t} of ${slots}`;
    const r = this.replay;
    if (t === 0) text += " — the start (not evaluated)";
    else if (r) {
      const i = t - r.first_slot;
      const counts = new Map();
      r.serving[i].forEach((u) => counts.set(u, (counts.get(u) || 0) + 1));
      const served = [...counts.entries()].sort((a, b) => a[0] - b[0]).map(([u, n]) => `UAV ${u}: ${n}`).join(", ");
      text += ` — outage network ${fmt(r.outage_network[i], 3)}, priority ${fmt(r.outage_priority[i], 3)}, ` +
        `non-priority ${fmt(r.outage_non_priority[i], 3)} (${r.rollouts} draws); users served by ${served}`;
    }
    out.textContent = text;
    this.slider.setAttribute("aria-valuetext", text);
  }

  /** Show slot `t` of the plan (clamped), as the slider would. */
  goTo(t) {
    if (!this.plan) return;
    const slot = Math.max(0, Math.min(Number(this.slider.max), t));
    if (String(slot) === this.slider.value) return;
    this.slider.value = String(slot);
    this.setSlot(slot);
  }

  step(d) {
    const t = Math.max(0, Math.min(Number(this.slider.max), Number(this.slider.value) + d));
    this.slider.value = String(t);
    this.setSlot(t);
  }

  togglePlay() {
    if (this.timer) this.stopPlay();
    else {
      if (Number(this.slider.value) >= Number(this.slider.max)) this.slider.value = "0";
      const b = document.getElementById("slot-play");
      b.setAttribute("aria-pressed", "true");
      b.textContent = "Pause";
      this.timer = setInterval(() => {
        if (Number(this.slider.value) >= Number(this.slider.max)) this.stopPlay();
        else this.step(1);
      }, 500);
    }
  }

  stopPlay() {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    const b = document.getElementById("slot-play");
    b.setAttribute("aria-pressed", "false");
    b.textContent = "Play";
  }

  async export(format) {
    const status = document.getElementById("export-status");
    const uav = document.getElementById("export-uav").value;
    const query = { format };
    if (format !== "geojson") query.uav = uav;
    try {
      const { blob, filename } = await this.ctx.api.download(`/plans/${this.id}/export`, query);
      saveFile(blob, filename);
      status.className = "status";
      status.textContent = `Saved ${filename} (${blob.size} bytes).`;
    } catch (e) {
      status.className = "status error";
      status.textContent = describeError(e);
    }
  }
}
