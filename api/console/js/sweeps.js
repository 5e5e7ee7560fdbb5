// Sweeps (shown where the service has /v1/sweeps): their progress live from the event stream,
// the summary over seeds per cell and the stored rows; planners submit, cancel and resume.

import { describeError, roleAtLeast, serialized } from "./api.js";
import { clear, fmt, h, keepingFocus, saveFile, shortId } from "./svg.js";

const ROW_COLUMNS = ["scheme", "seed", "outage_priority", "outage_non_priority", "outage_network",
  "oracle_outage_network", "time_plan_s", "error"];
const SUMMARY_FIGURES = ["outage_priority", "outage_non_priority", "outage_network", "oracle_outage_network"];
const ROWS_SHOWN = 200;

function cell(v) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : fmt(v, 4);
  return String(v);
}

function table(caption, head, rows) {
  return h("div", { class: "table-wrap" }, [h("table", { class: "list" }, [
    h("caption", { class: "sr-only", text: caption }),
    h("thead", {}, [h("tr", {}, head.map((c) => h("th", { scope: "col", text: c })))]),
    h("tbody", {}, rows.map((r) => h("tr", {}, r.map((c) => h("td", { text: cell(c) }))))),
  ])]);
}

export class SweepsView {
  constructor(ctx, el) {
    this.ctx = ctx;
    this.el = el;
    this.sweeps = [];
    this.selected = null;
    this.built = false;
    this.load = serialized(() => this.loadAll());
    this.details = 0; // detail requests sent: only the latest one's answers are drawn
  }

  build() {
    this.built = true;
    const el = clear(this.el);
    el.append(h("h2", { id: "sweeps-title", text: "Sweeps" }));
    if (roleAtLeast(this.ctx.role, "planner")) {
      const status = h("p", { id: "sweep-form-status", class: "status", role: "status", "aria-live": "polite" });
      const spec = h("textarea", { id: "sweep-spec", rows: 4, spellcheck: "false" });
      spec.value = JSON.stringify({ preset: "letter", scenario: { learning: { episodes: 50 } },
        grid: { num_uavs: [2, 3] }, schemes: ["qap"], seeds: 3, oracle: false });
      const form = h("form", { id: "sweep-form" }, [
        h("div", { class: "row stack" }, [h("label", { for: "sweep-spec", text: "SPEC (JSON, as gcqap-mission sweep takes it)" }), spec]),
        h("button", { type: "submit", text: "Run sweep" }), status,
      ]);
      form.addEventListener("submit", (ev) => {
        ev.preventDefault();
        this.submit(spec.value, status);
      });
      el.append(h("details", { class: "new-plan" }, [h("summary", { text: "New sweep" }), form]));
    }
    el.append(h("div", { id: "sweeps-list" }));
    el.append(h("section", { id: "sweep-detail", "aria-live": "polite" }));
  }

  async show() {
    if (!this.built) this.build();
    await this.load();
  }

  /** The stream reconnected or skipped events: read again what is shown. */
  resync() {
    if (this.built) this.load().catch(() => {});
  }

  async loadAll() {
    this.sweeps = await this.ctx.api.get("/sweeps", { limit: 50 });
    this.renderList();
    if (!this.selected && this.sweeps.length) this.selected = this.sweeps[0].id;
    if (this.selected) await this.detail(this.selected);
  }

  onEvent(kind, e) {
    if (!kind.startsWith("sweep.") || !this.built) return;
    clearTimeout(this.soon);
    this.soon = setTimeout(() => this.load().catch(() => {}), kind === "sweep.progress" ? 300 : 0);
  }

  renderList() {
    const list = document.getElementById("sweeps-list");
    keepingFocus(list, "sweep", () => this.drawList(list));
  }

  drawList(list) {
    const box = clear(list);
    if (!this.sweeps.length) {
      box.append(h("p", { class: "muted", text: "No sweeps yet." }));
      return;
    }
    box.append(h("div", { class: "table-wrap" }, [h("table", { class: "list", id: "sweeps-table" }, [
      h("caption", { class: "sr-only", text: "Sweeps, newest first" }),
      h("thead", {}, [h("tr", {}, ["Sweep", "Status", "Cells", "Rate"].map((t) => h("th", { scope: "col", text: t })))]),
      h("tbody", {}, this.sweeps.map((s) => {
        const c = s.cells;
        const tr = h("tr", { "data-sweep": s.id, "data-status": s.status }, [
          h("td", {}, [h("button", { type: "button", class: "link", text: shortId(s.id), "aria-label": `Sweep ${s.id}, ${s.status}`,
            onclick: () => { this.selected = s.id; this.renderList(); this.detail(s.id); } })]),
          h("td", { text: s.status + (s.error ? ` (${s.error})` : "") }),
          h("td", {}, [h("progress", { max: Math.max(c.total, 1), value: c.done, "aria-label": `sweep ${shortId(s.id)} cells done` }),
            h("span", { class: "muted", text: ` ${c.done}/${c.total}${c.failed ? `, ${c.failed} failed` : ""}` })]),
          h("td", { text: s.progress ? `${fmt(s.progress.cells_per_s, 2)} cells/s${s.progress.time_left_s === null ? "" : `, ${Math.round(s.progress.time_left_s)} s left`}` : "–" }),
        ]);
        if (s.id === this.selected) tr.setAttribute("aria-current", "true");
        return tr;
      })),
    ])]));
  }

  async detail(id) {
    const asked = ++this.details;
    const [sweep, summary, rows] = await Promise.all([
      this.ctx.api.get(`/sweeps/${id}`), this.ctx.api.get(`/sweeps/${id}/summary`),
      this.ctx.api.get(`/sweeps/${id}/rows`, { limit: ROWS_SHOWN }),
    ]);
    if (id !== this.selected || asked !== this.details) return; // a later one is on its way
    const box = clear(document.getElementById("sweep-detail"));
    box.append(h("h3", { text: `Sweep ${shortId(id)}: ${sweep.status}` }));
    box.append(h("p", { class: "muted", text: `grid ${JSON.stringify(sweep.spec.grid)}; schemes ${(sweep.spec.schemes || []).join(", ")}; ` +
      `${(sweep.spec.seeds || []).length} seeds; ${sweep.backend || ""}` }));
    const actions = h("div", { class: "actions" });
    if (roleAtLeast(this.ctx.role, "planner")) {
      if (sweep.status === "queued" || sweep.status === "running") {
        actions.append(h("button", { type: "button", class: "secondary", text: "Cancel sweep", onclick: () => this.act(id, "cancel") }));
      } else if (sweep.status !== "done") {
        actions.append(h("button", { type: "button", class: "secondary", text: "Resume sweep", onclick: () => this.act(id, "resume") }));
      }
    }
    for (const [format, label] of [["csv", "Summary CSV"], ["markdown", "Summary Markdown"]]) {
      actions.append(h("button", { type: "button", class: "secondary", text: label, onclick: () => this.save(`/sweeps/${id}/summary`, { format }, `${id}.summary.${format === "csv" ? "csv" : "md"}`) }));
    }
    box.append(actions);
    const keys = summary.keys;
    const figs = SUMMARY_FIGURES.filter((f) => summary.figures.includes(f));
    box.append(h("h3", { text: `Summary: mean [${Math.round(summary.confidence * 100)} % confidence interval] over seeds` }));
    box.append(table("Summary per cell", ["preset", "scheme", ...keys, "seeds", ...figs],
      summary.cells.map((c) => [c.preset, c.scheme, ...keys.map((k) => c[k]), c.seeds,
        ...figs.map((f) => (c[`${f}_mean`] === null ? null : c[`${f}_low`] === null ? fmt(c[`${f}_mean`], 4)
          : `${fmt(c[`${f}_mean`], 4)} [${fmt(c[`${f}_low`], 4)}, ${fmt(c[`${f}_high`], 4)}]`))])));
    box.append(h("h3", { text: `Rows (${Math.min(rows.total, ROWS_SHOWN)} of ${rows.total})` }));
    const cols = [...keys, ...ROW_COLUMNS];
    box.append(table("Stored rows", cols, rows.rows.map((r) => cols.map((c) => r[c]))));
  }

  async act(id, verb) {
    try {
      await this.ctx.api.post(`/sweeps/${id}/${verb}`);
    } catch (e) {
      document.getElementById("sweep-detail").prepend(h("p", { class: "error", text: describeError(e) }));
    }
    await this.load();
  }

  async save(path, query, name) {
    const { blob } = await this.ctx.api.download(path, query);
    saveFile(blob, name);
  }

  async submit(text, status) {
    status.className = "status";
    let spec;
    try {
      spec = JSON.parse(text);
    } catch (e) {
      status.className = "status error";
      status.textContent = `SPEC: not JSON (${e.message})`;
      return;
    }
    try {
      const s = await this.ctx.api.post("/sweeps", spec);
      status.textContent = `Sweep ${shortId(s.id)} ${s.status}, ${s.cells.total} cells.`;
      this.selected = s.id;
      await this.load();
    } catch (e) {
      status.className = "status error";
      status.textContent = describeError(e);
    }
  }
}
