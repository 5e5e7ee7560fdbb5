// Vehicles and flights: the registered vehicles (link, mode, in_sync, mission progress) drawn
// live on the plan's map, and for operators the upload, start and flight commands, each behind
// a confirmation dialog and answered with every vehicle's acknowledgement.

import { describeError, roleAtLeast, serialized } from "./api.js";
import { confirmAction } from "./dialog.js";
import { clear, fmt, h, shortId } from "./svg.js";

const POLL_MS = 1000; // the vehicles' positions and links; also the least gap between two reads
const FLIGHT_POLL_MS = 5000; // a flying flight's schedule lag and flown outage, between its events
const LINK_CLASS = { up: "ok", lost: "bad", connecting: "warn" };
const COMMANDS = [
  ["pause", "Pause", "Hold every chosen vehicle where it is."],
  ["resume", "Resume", "Continue the mission from the current item."],
  ["rtl", "RTL", "Return to launch."],
  ["land", "Land", "Land where they are."],
];

function flightLabel(f) {
  return `${shortId(f.id)} · ${f.status} · ${new Date(f.created).toLocaleTimeString()}`;
}

function ackList(entries) {
  return h("ul", { class: "acks" }, entries.map(([name, text, ok]) =>
    h("li", { class: ok ? "" : "error", "data-ack": name }, [`${name}: ${text}`])));
}

export class FleetPanel {
  constructor(ctx) {
    this.ctx = ctx;
    this.operator = roleAtLeast(ctx.role, "operator");
    this.vehicles = [];
    this.byId = new Map();
    this.plan = null;
    this.planId = null;
    this.upload = null; // the upload job being followed
    this.flight = null; // the flight shown
    this.flights = [];
    this.flightId = null; // the flight chosen (this.flight: its last answer)
    this.pollTimer = null;
    this.flightTimer = null;
    this.tbody = document.querySelector("#vehicles-table tbody");
    // polls and events: one read at a time, at most one a second, a burst of events sharing one
    this.loadVehicles = serialized(() => this.readVehicles(), { minGapMs: POLL_MS });
    this.loadFlight = serialized(() => this.readFlight(), { minGapMs: POLL_MS });
    if (this.operator) this.initOperator();
    document.getElementById("flight-pick").addEventListener("change", (e) => this.showFlight(e.target.value).catch(() => {}));
  }

  start() {
    const tick = async () => {
      try {
        await this.loadVehicles();
      } catch {
        // the next tick tries again
      }
      this.pollTimer = setTimeout(tick, document.hidden ? POLL_MS * 5 : POLL_MS);
    };
    tick();
  }

  name(id) {
    const v = this.byId.get(id);
    return v ? v.name : shortId(id);
  }

  async readVehicles() {
    this.vehicles = await this.ctx.api.get("/vehicles");
    this.byId = new Map(this.vehicles.map((v) => [v.id, v]));
    this.renderVehicles();
    this.ctx.map.setVehicles(this.vehicles, (v) => this.uavOf(v));
    if (this.flight) this.renderFlight(false); // the items the vehicles fly, as they report them
  }

  /** The UAV of the shown plan a vehicle flies (or holds), else null. */
  uavOf(v) {
    if (this.flight && this.flight.plan_id === this.planId) {
      const a = this.flight.assignments.find((x) => x.vehicle_id === v.id);
      if (a) return a.uav;
    }
    return v.holds && v.holds.plan_id === this.planId ? v.holds.uav : null;
  }

  renderVehicles() {
    const tb = clear(this.tbody);
    document.getElementById("vehicles-empty").hidden = this.vehicles.length > 0;
    for (const v of this.vehicles) {
      const m = v.mission;
      const mission = m.total
        ? [h("progress", { max: Math.max(m.total - 1, 1), value: m.current || 0, "aria-label": `${v.name} mission progress` }),
          h("span", { class: "muted", text: ` ${m.current ?? "–"}/${m.total}` })]
        : [h("span", { class: "muted", text: m.total === 0 ? "no mission" : "–" })];
      const sync = v.in_sync === null ? "–" : v.in_sync ? "yes" : "no";
      const held = v.holds ? `plan ${shortId(v.holds.plan_id)} · UAV ${v.holds.uav}` : "no plan";
      tb.append(h("tr", { "data-vehicle": v.id, "data-mode": v.mode || "" }, [
        h("td", {}, [h("strong", { text: v.name }), h("div", { class: "muted", text: held })]),
        h("td", {}, [h("span", { class: `badge ${LINK_CLASS[v.link] || ""}`, text: v.link })]),
        h("td", { text: `${v.mode || "–"}${v.armed ? " · armed" : ""}` }),
        h("td", { class: v.in_sync === false ? "error" : "", text: sync, title: v.in_sync_reason || "" }),
        h("td", {}, mission),
      ]));
    }
    if (this.operator) this.renderAssign();
  }

  onEvent(kind, e) {
    if (kind.startsWith("vehicle.")) {
      this.loadVehicles().catch(() => {});
    } else if (kind.startsWith("upload.") && this.upload && e.upload_id === this.upload.id) {
      this.followUpload();
    } else if (kind.startsWith("flight.")) {
      if (e.plan_id === this.planId && kind === "flight.flying") this.loadFlights(e.flight_id).catch(() => {});
      else if (this.flight && e.flight_id === this.flight.id) this.flightEvent(kind, e);
    }
  }

  /** An event of the flight shown: what it carries (a vehicle's slot or state) is drawn at
   * once; the rest (its end, commands, plan switches) is read, at most once a second. */
  flightEvent(kind, e) {
    const v = this.flight.vehicles.find((x) => x.vehicle_id === e.vehicle_id);
    if (kind === "flight.slot" && v) v.slot = e.data.slot;
    else if (kind === "flight.vehicle_state" && v) v.state = e.data.state;
    else if (kind === "flight.vehicle_lost" || kind === "flight.vehicle_regained") return; // and a vehicle_state
    else {
      this.loadFlight().catch(() => {});
      return;
    }
    this.renderFlight(false);
  }

  /** The plan view shows `plan` (null while a job is not done). */
  setPlan(plan, job) {
    this.plan = plan;
    this.planId = job ? job.id : null;
    if (this.operator) this.renderAssign();
    this.loadFlights().catch(() => {});
  }

  // --- upload and start ---
  initOperator() {
    document.getElementById("register-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.register();
    });
    document.getElementById("upload-btn").addEventListener("click", () => this.doUpload());
    document.getElementById("start-btn").addEventListener("click", () => this.doStart());
  }

  async register() {
    const status = document.getElementById("register-status");
    const body = {
      name: document.getElementById("rv-name").value.trim(),
      url: document.getElementById("rv-url").value.trim(),
      system_id: Number(document.getElementById("rv-sysid").value || 1),
    };
    try {
      const v = await this.ctx.api.post("/vehicles", body);
      status.className = "status";
      status.textContent = `Registered ${v.name}.`;
      await this.loadVehicles();
    } catch (e) {
      status.className = "status error";
      status.textContent = describeError(e);
    }
  }

  renderAssign() {
    const box = document.getElementById("assign");
    box.hidden = !this.plan;
    if (!this.plan) return;
    const rows = document.getElementById("assign-rows");
    // the operator's own choices stay; the rest follow the vehicles (the one holding the UAV)
    const previous = new Map([...rows.querySelectorAll("select[data-touched]")].map((s) => [s.dataset.uav, s.value]));
    const samePlan = rows.dataset.plan === this.planId;
    clear(rows);
    rows.dataset.plan = this.planId;
    if (!this.vehicles.length) rows.append(h("p", { class: "muted", text: "Register a vehicle to upload to." }));
    this.plan.trajectories.forEach((t, i) => {
      const id = `assign-uav-${t.uav}`;
      const sel = h("select", { id, "data-uav": t.uav }, [h("option", { value: "", text: "— none —" })]);
      const holder = this.vehicles.find((v) => v.holds && v.holds.plan_id === this.planId && v.holds.uav === t.uav);
      const fallback = this.vehicles[i] ? this.vehicles[i].id : "";
      const want = samePlan && previous.has(String(t.uav)) ? previous.get(String(t.uav)) : holder ? holder.id : fallback;
      for (const v of this.vehicles) sel.append(h("option", { value: v.id, text: v.name, selected: v.id === want }));
      if (samePlan && previous.has(String(t.uav))) sel.dataset.touched = "1";
      sel.addEventListener("change", () => { sel.dataset.touched = "1"; });
      rows.append(h("div", { class: "row" }, [h("label", { for: id, text: `UAV ${t.uav}` }), sel]));
    });
  }

  assignments() {
    return [...document.querySelectorAll("#assign-rows select")]
      .filter((s) => s.value)
      .map((s) => ({ uav: Number(s.dataset.uav), vehicle_id: s.value }));
  }

  /** The assignments, or null (and why, in `out`) when no UAV has a vehicle. */
  chosenAssignments(out) {
    const list = this.assignments();
    if (list.length) return list;
    out.className = "result error";
    out.textContent = "Choose a vehicle for at least one UAV.";
    return null;
  }

  assignmentText(list) {
    return h("ul", {}, list.map((a) => h("li", { text: `UAV ${a.uav} → ${this.name(a.vehicle_id)}` })));
  }

  async doUpload() {
    const out = document.getElementById("assign-result");
    const list = this.chosenAssignments(out);
    if (!list) return;
    const fence = document.getElementById("up-fence").checked;
    const rally = document.getElementById("up-rally").checked;
    const ok = await confirmAction({
      title: `Upload plan ${shortId(this.planId)}?`,
      body: [`Each vehicle gets its mission${fence ? ", fence" : ""}${rally ? ", rally points" : ""}, read back and compared:`, this.assignmentText(list)],
      confirm: "Upload",
    });
    if (!ok) return;
    out.className = "result";
    out.textContent = "Uploading…";
    try {
      this.upload = await this.ctx.api.post(`/plans/${this.planId}/uploads`, { assignments: list, fence, rally });
      this.renderUpload();
      this.followUpload();
    } catch (e) {
      out.className = "result error";
      out.textContent = describeError(e);
    }
  }

  async followUpload() {
    clearTimeout(this.uploadTimer); // an event and the poll: one read goes on following it
    if (!this.upload) return;
    const id = this.upload.id;
    const u = await this.ctx.api.get(`/uploads/${id}`);
    if (!this.upload || this.upload.id !== id) return; // a flight's start took the place since
    this.upload = u;
    this.renderUpload();
    if (this.upload.status === "running") {
      clearTimeout(this.uploadTimer);
      this.uploadTimer = setTimeout(() => this.followUpload().catch(() => {}), POLL_MS);
    } else {
      this.loadVehicles().catch(() => {});
    }
  }

  renderUpload() {
    const u = this.upload;
    const out = clear(document.getElementById("assign-result"));
    out.className = u.status === "failed" ? "result error" : "result";
    out.append(h("p", { text: `Upload ${shortId(u.id)}: ${u.status}${u.accepted === null || u.accepted === undefined ? "" : u.accepted ? ", accepted" : ", not accepted"}` }));
    out.append(ackList(u.vehicles.map((v) => {
      const err = v.error ? ` — ${v.error.message || v.error.error}` : "";
      const parts = v.results.map((r) => `${r.mission_type} ${r.accepted ? "accepted" : "refused"}`).join(", ");
      return [this.name(v.vehicle_id), `UAV ${v.uav} ${v.status}${v.step ? ` (${v.step})` : ""}${parts ? `: ${parts}` : ""}${err}`, v.status !== "failed"];
    })));
  }

  async doStart() {
    const out = document.getElementById("assign-result");
    const list = this.chosenAssignments(out);
    if (!list) return;
    const ok = await confirmAction({
      title: `Start flying plan ${shortId(this.planId)}?`,
      body: ["The service checks every vehicle first (link up, holds this plan's UAV in sync, disarmed, position known); " +
        "only if all are ready does it arm them and start every mission.", this.assignmentText(list)],
      confirm: "Arm and start",
    });
    if (!ok) return;
    // the place tells of the flight from now on: the upload shown there is no longer followed
    clearTimeout(this.uploadTimer);
    this.upload = null;
    clear(out);
    out.className = "result";
    out.textContent = "Starting…";
    try {
      const f = await this.ctx.api.post("/flights", { plan_id: this.planId, assignments: list });
      const st = f.start;
      clear(out);
      // the flight's status here follows the flight (renderFlight), it does not stay "flying"
      out.append(h("p", {}, [`Flight ${shortId(f.id)}: `, h("span", { "data-flight-status": f.id, text: f.status }),
        st.start_spread_s !== undefined ? `, started within ${(st.start_spread_s * 1000).toFixed(0)} ms` : ""]));
      out.append(ackList(list.map((a) => {
        const arm = (st.arm || {})[a.vehicle_id];
        const go = (st.mission_start || {})[a.vehicle_id];
        return [this.name(a.vehicle_id), `arm ${arm || "–"}, mission start ${go || "–"}`, arm === "accepted" && go === "accepted"];
      })));
      await this.loadFlights(f.id);
    } catch (e) {
      clear(out);
      out.className = "result error";
      out.append(h("p", { text: describeError(e) }));
      const errors = e.body && e.body.errors;
      if (errors) {
        out.append(ackList(errors.map((x) => [this.name(x.vehicle_id), x.ready ? "ready" : `not ready: ${x.reasons.join("; ")}`, x.ready])));
      }
    }
  }

  // --- flights ---
  async loadFlights(pick) {
    const box = document.getElementById("flight");
    if (!this.planId) {
      box.hidden = true;
      this.flight = null;
      return;
    }
    const planId = this.planId;
    const flights = await this.ctx.api.get("/flights", { plan_id: planId, limit: 20 });
    if (planId !== this.planId) return;
    this.flights = flights;
    box.hidden = flights.length === 0;
    const sel = clear(document.getElementById("flight-pick"));
    const chosen = pick || (this.flight && flights.some((f) => f.id === this.flight.id) ? this.flight.id : flights[0] && flights[0].id);
    for (const f of flights) {
      sel.append(h("option", { value: f.id, text: flightLabel(f), selected: f.id === chosen }));
    }
    if (chosen) await this.showFlight(chosen);
    else {
      this.flight = null;
      this.flightId = null;
    }
  }

  /** Show flight `id` (chosen, or the one to follow): read now, or as soon as a read may go. */
  showFlight(id) {
    this.flightId = id;
    return this.loadFlight();
  }

  async readFlight() {
    const id = this.flightId;
    if (!id) return;
    clearTimeout(this.flightTimer);
    const f = await this.ctx.api.get(`/flights/${id}`);
    if (id !== this.flightId) return; // another flight was chosen meanwhile: its read follows
    const changed = !this.flight || this.flight.id !== f.id;
    this.flight = f;
    this.renderFlight(changed);
    if (f.status === "flying") {
      this.flightTimer = setTimeout(() => this.loadFlight().catch(() => {}), FLIGHT_POLL_MS);
    }
  }

  renderFlight(changed) {
    const f = this.flight;
    // every label of this flight says its status now (the picker, the start's answer)
    const option = [...document.getElementById("flight-pick").options].find((o) => o.value === f.id);
    if (option) option.textContent = flightLabel(f);
    for (const el of document.querySelectorAll(`[data-flight-status="${CSS.escape(f.id)}"]`)) el.textContent = f.status;
    const body = clear(document.getElementById("flight-body"));
    body.append(h("p", { "data-flight": f.id, "data-status": f.status, text: `Flight ${shortId(f.id)}: ${f.status}` }));
    const prev = new Map([...document.querySelectorAll("#flight-commands input[data-target]")].map((c) => [c.dataset.target, c.checked]));
    const table = h("table", { class: "list" }, [
      h("caption", { class: "sr-only", text: "Vehicles of the flight" }),
      h("thead", {}, [h("tr", {}, ["Vehicle", "State", "Slot", "Item", "Lag"].map((t) => h("th", { scope: "col", text: t })))]),
      h("tbody", {}, f.vehicles.map((v) => h("tr", { "data-vehicle": v.vehicle_id, "data-state": v.state }, [
        h("td", { text: `${this.name(v.vehicle_id)} (UAV ${v.uav})` }),
        h("td", { text: v.state }),
        h("td", { text: v.slot === null ? "–" : `${Math.min(v.slot, v.slots - 1)}/${v.slots - 1}` }),
        h("td", { text: `${this.currentItem(v) ?? "–"}/${v.items}` }),
        h("td", { text: v.max_lag_s === null ? "–" : `${v.max_lag_s.toFixed(1)} s` }),
      ]))),
    ]);
    body.append(h("div", { class: "table-wrap" }, [table]));
    const slots = f.vehicles.map((v) => v.slot).filter((x) => x !== null);
    if (f.status === "flying" && slots.length && f.plan_id === this.planId && document.getElementById("follow-flight").checked) {
      this.ctx.followSlot(Math.min(...slots));
    }
    const r = f.result;
    if (r && r.flown) {
      body.append(h("p", { class: "muted", text: `Outage over ${r.slots} flown slots, at the flown positions against the planned ones: ` +
        `network ${fmt(r.flown.network)} / ${fmt(r.planned.network)}, priority ${fmt(r.flown.priority)} / ${fmt(r.planned.priority)}` }));
    }
    const cmds = document.getElementById("flight-commands");
    if (!this.operator || !cmds) return;
    if (f.status !== "flying") {
      clear(cmds);
      return;
    }
    if (!changed && cmds.childElementCount) return; // keep focus and choices while flying
    clear(cmds);
    const targets = h("fieldset", {}, [h("legend", { text: "Command to" })]);
    for (const v of f.vehicles) {
      const cid = `cmd-to-${v.vehicle_id}`;
      const cb = h("input", { type: "checkbox", id: cid, "data-target": v.vehicle_id, checked: prev.has(v.vehicle_id) ? prev.get(v.vehicle_id) : true });
      targets.append(h("span", { class: "check" }, [cb, h("label", { for: cid, text: this.name(v.vehicle_id) })]));
    }
    cmds.append(targets);
    for (const [command, label, what] of COMMANDS) {
      cmds.append(h("button", { type: "button", class: command === "rtl" || command === "land" ? "danger" : "",
        "data-command": command, text: `${label}…`, onclick: () => this.command(command, label, what) }));
    }
  }

  /** The item a vehicle of the flight flies to: while it flies, as the vehicle reports it
   * (read each second), else as the flight recorded it. */
  currentItem(v) {
    const live = this.flight.status === "flying" ? this.byId.get(v.vehicle_id) : null;
    return (live && live.mission.current) ?? v.current_item;
  }

  async command(command, label, what) {
    const f = this.flight;
    const chosen = [...document.querySelectorAll("#flight-commands input[data-target]")].filter((c) => c.checked).map((c) => c.dataset.target);
    const out = clear(document.getElementById("flight-acks"));
    if (!chosen.length) {
      out.className = "result error";
      out.textContent = "Choose at least one vehicle.";
      return;
    }
    const all = chosen.length === f.vehicles.length;
    const ok = await confirmAction({
      title: `${label}: ${all ? "every vehicle of the flight" : `${chosen.length} vehicle(s)`}?`,
      body: [what, h("ul", {}, chosen.map((id) => h("li", { text: this.name(id) })))],
      confirm: label,
    });
    if (!ok) return;
    out.className = "result";
    out.textContent = `Sending ${label}…`;
    try {
      const results = await this.ctx.api.post(`/flights/${f.id}/commands`, all ? { command } : { command, vehicles: chosen });
      clear(out);
      out.append(h("p", { text: `${label} at ${new Date().toLocaleTimeString()}:` }));
      out.append(ackList(results.map((r) => [this.name(r.vehicle_id), r.result, r.accepted])));
      this.showFlight(f.id).catch(() => {});
    } catch (e) {
      out.className = "result error";
      out.textContent = describeError(e);
    }
  }
}
