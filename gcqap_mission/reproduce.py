"""The letter's experiments, run as written and in the operational regime, with every claim checked.

:func:`run_reproduction` plans every (configuration, scheme, seed) cell with the oracle and the
mu_pr sweep of GC-QAP on the sweep engine (:mod:`gcqap_mission.sweep`), in worker processes when
asked (each plan single-threaded and a function of its cell alone, so the numbers do not depend on
the worker count). :func:`write_outputs` writes
the CSV of every number, the figures (Fig. 2a-d and Fig. 3 of the letter) and the report, which
puts each of the letter's claims beside the measured values with a verdict computed from them.

Configurations: ``letter`` (the letter as written), ``letter-rb`` (the letter's learner under
per-cell resource blocks, where placement matters) and ``operational`` (the default preset).
Seed s generates the users and seeds the plan of every cell of row s.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcqap_mission.planner import SCHEME_LABELS, SCHEMES
from gcqap_mission.presets import deep_merge, preset_scenario

# (name, preset, overrides): the configurations of the main table
# "uncoordinated": the operational model with cells that cannot share a block plan (each spreads
# its users over the band at random): the radio plan decides power and altitude only.
_UNCOORDINATED: dict[str, Any] = {"radio_plan": {"assignments": ["random"]}}
CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("letter", "letter", {}),
    ("letter-rb", "letter-rb", {}),
    ("operational", "operational", {}),
    ("uncoordinated", "operational", _UNCOORDINATED),
)
MU_PR_VALUES = (15.0, 30.0, 40.0, 60.0, 80.0)
# (name, preset, overrides) of the mu_pr sweep
MU_PR_CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("letter", "letter", {}),
    ("operational", "operational", {}),
    ("uncoordinated", "operational", _UNCOORDINATED),
)
MU_PR_PRESETS = tuple(name for name, _, _ in MU_PR_CONFIGS)
CLASSES = ("priority", "non_priority", "network")

# The letter's numbers (its simulation section and Fig. 2), GC-QAP / GC-k-means / GC-SNRP.
LETTER_NETWORK = {"qap": 0.15, "kmeans": 0.49, "snrp": 0.35}
LETTER_PRIORITY = {"qap": 0.10, "kmeans": 0.43, "snrp": 0.30}
LETTER_CONDENSATION_S = {"qap": 0.21, "kmeans": 1.14, "snrp": 2.06}
LETTER_MU_PR_PRIORITY = {15.0: 0.30, 60.0: 0.07}
LETTER_REWARD_RANGE = (200.0, 250.0)

# A scaled-down world for --quick (the test suite): same code path, seconds instead of minutes.
QUICK_OVERRIDES: dict[str, Any] = {
    "width_m": 600.0,
    "height_m": 600.0,
    "users": {"count": 40, "priority_fraction": 0.2},
    "num_waypoints": 12,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 40, "slots_per_episode": 20, "eval_rollouts": 3},
    "oracle": {"fading_samples": 16, "race_candidates": 8, "race_samples": 64},
}


@dataclass(frozen=True, slots=True)
class CellSpec:
    config: str
    preset: str
    overrides: Mapping[str, Any]
    scheme: str
    seed: int
    oracle: bool
    mu_pr: float | None = None  # set for the mu_pr sweep
    keep_paths: bool = False  # the drawn example (Fig. 2c, Fig. 3)


def reproduction_cells(
    seeds: Sequence[int], *, quick: bool = False, schemes: Sequence[str] = SCHEMES
) -> list[CellSpec]:
    """Every cell of the reproduction: the main table, then the mu_pr sweep (GC-QAP, no oracle)."""
    q = QUICK_OVERRIDES if quick else {}
    cells = [
        CellSpec(
            name, preset, deep_merge(dict(over), q), scheme, s, True, keep_paths=(s == seeds[0])
        )
        for name, preset, over in CONFIGS
        for s in seeds
        for scheme in schemes
    ]
    cells += [
        CellSpec(f"mu_pr/{name}", preset, deep_merge(dict(over), q), "qap", s, False, mu_pr=mu)
        for name, preset, over in MU_PR_CONFIGS
        for mu in MU_PR_VALUES
        for s in seeds
    ]
    return cells


def run_reproduction(
    seeds: Sequence[int],
    *,
    jobs: int = 1,
    quick: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Rows of every cell, in cell order, run on the sweep engine (:mod:`gcqap_mission.sweep`):
    ``jobs`` worker processes of one thread each, the same numbers for any ``jobs``."""
    from gcqap_mission.sweep import LocalBackend, run_cells, scenario_cells

    specs = reproduction_cells(seeds, quick=quick)
    groups: dict[tuple[str, str, float | None, bool], CellSpec] = {}
    for c in specs:  # one scenario per (configuration, mu_pr): its schemes x seeds are cells
        groups.setdefault((c.config, c.preset, c.mu_pr, c.oracle), c)
    cells, by_hash = [], {}
    for (config, preset, mu, oracle), c in groups.items():
        over = (
            dict(c.overrides)
            if mu is None
            else deep_merge(dict(c.overrides), {"radio": {"mu_pr": mu}})
        )
        sc = preset_scenario(preset, over)
        schemes = sorted({x.scheme for x in specs if (x.config, x.mu_pr) == (config, mu)})
        group = scenario_cells(
            sc,
            schemes=[s for s in SCHEMES if s in schemes],
            seeds=seeds,
            oracle=oracle,
            params={"config": config, "mu_pr_set": -1.0 if mu is None else mu},
            keep_plan=True,
        )
        for cell in group:
            by_hash[cell.hash] = sc
        cells += group
    with LocalBackend(jobs=jobs) as backend:
        outcome = run_cells(cells, backend=backend, progress=progress)
    outcome.raise_for_errors()
    rows = []
    first = seeds[0]
    for rec in outcome.rows.to_dict("records"):
        sc = by_hash[rec["hash"]]
        plan_d = json.loads(rec["plan_json"])
        row: dict[str, Any] = {
            "config": rec["config"],
            "preset": sc.preset,
            "scheme": rec["scheme"],
            "seed": int(rec["seed"]),
            "mu_pr": sc.radio.mu_pr,
            "interference": sc.radio.interference,
            "reward": sc.learning.reward,
            "episodes": sc.learning.episodes,
            "users": sc.num_users,
            "eval_rollouts": sc.learning.eval_rollouts,
            "slots": sc.learning.slots_per_episode,
            **{f: float(rec[f]) for f in _ROW_FIGURES},
            "condensation_s": float(rec["time_condensation_s"]),
            "training_s": float(rec["time_training_s"]),
            "oracle_waypoints": " ".join(map(str, (plan_d["oracle"] or {}).get("waypoints", []))),
            "_returns": plan_d["training_returns"],
        }
        if row["seed"] == first and not row["config"].startswith("mu_pr/"):
            row["_plan"] = plan_d
        rows.append(row)
    order = {(c.config, c.scheme, c.seed, c.mu_pr): i for i, c in enumerate(specs)}

    def position(r: dict[str, Any]) -> int:
        mu = r["mu_pr"] if r["config"].startswith("mu_pr/") else None
        return order[(r["config"], r["scheme"], r["seed"], mu)]

    return sorted(rows, key=position)


_ROW_FIGURES = (
    "outage_priority",
    "outage_non_priority",
    "outage_network",
    "objective",
    "mean_rate_bps",
    "mean_system_reward",
    "final_return_per_slot",
    "oracle_outage_priority",
    "oracle_outage_non_priority",
    "oracle_outage_network",
    "oracle_objective",
    "oracle_objective_se",
)


# ------------------------------------------------------------------------ statistics
def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t over the values)."""
    a = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    if a.size == 1:
        return float(a[0]), math.nan
    from scipy.stats import t as student_t

    half = float(student_t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size))
    return float(a.mean()), half


def _fmt(m: float, h: float, digits: int = 3) -> str:
    if math.isnan(m):
        return "n/a"
    return f"{m:.{digits}f}" if math.isnan(h) else f"{m:.{digits}f} ± {h:.{digits}f}"


def _select(rows: Sequence[Mapping[str, Any]], **match: Any) -> list[Mapping[str, Any]]:
    return [r for r in rows if all(r[k] == v for k, v in match.items())]


@dataclass
class Summary:
    """What the report and the figures read."""

    seeds: list[int]
    world: str = ""
    table: dict[tuple[str, str], dict[str, tuple[float, float]]] = field(default_factory=dict)
    paired: dict[tuple[str, str, str], tuple[float, float]] = field(default_factory=dict)
    mu_pr: dict[tuple[str, float], dict[str, tuple[float, float]]] = field(default_factory=dict)


def summarise(rows: Sequence[Mapping[str, Any]]) -> Summary:
    seeds = sorted({int(r["seed"]) for r in rows})
    first = rows[0]
    out = Summary(
        seeds,
        world=f"{first['users']} users, outage over {first['eval_rollouts']} greedy rollouts x "
        f"{first['slots']} slots",
    )
    figures = (
        *(f"outage_{c}" for c in CLASSES),
        *(f"oracle_outage_{c}" for c in CLASSES),
        "objective",
        "oracle_objective",
        "condensation_s",
        "training_s",
        "final_return_per_slot",
    )
    for name, _, _ in CONFIGS:
        for scheme in SCHEMES:
            sel = _select(rows, config=name, scheme=scheme)
            out.table[(name, scheme)] = {f: mean_ci95([r[f] for r in sel]) for f in figures}
        for base in ("kmeans", "snrp"):  # GC-QAP minus the baseline, paired by seed
            for c in ("network", "priority"):
                q = {r["seed"]: r[f"outage_{c}"] for r in _select(rows, config=name, scheme="qap")}
                b = {r["seed"]: r[f"outage_{c}"] for r in _select(rows, config=name, scheme=base)}
                out.paired[(name, base, c)] = mean_ci95([q[s] - b[s] for s in q if s in b])
    for preset in MU_PR_PRESETS:
        for mu in MU_PR_VALUES:
            sel = _select(rows, config=f"mu_pr/{preset}", mu_pr=mu)
            out.mu_pr[(preset, mu)] = {
                f"outage_{c}": mean_ci95([r[f"outage_{c}"] for r in sel]) for c in CLASSES
            }
    return out


# ------------------------------------------------------------------------ outputs
def write_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    cols = [k for k in rows[0] if not k.startswith("_")]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in cols})


def _verdict(claim: float, m: float, h: float) -> str:
    if math.isnan(m):
        return "not measured"
    if not math.isnan(h) and abs(claim - m) <= h:
        return "holds (within the 95 % CI)"
    return "does not hold"


def report_markdown(s: Summary, *, command: str, figures: Mapping[str, str]) -> str:
    """docs/REPRODUCTION.md: the tables, the figures and the claims with their verdicts."""
    n = len(s.seeds)
    lines = [
        "# Reproducing the letter",
        "",
        f"Produced by `{command}` ({n} seeds: {s.seeds[0]}..{s.seeds[-1]}). Every number is what",
        "the code measures (docs/MODEL.md; never tuned towards the letter's values). Seed s",
        "generates the users (20 % priority) and seeds the plan of every cell of its row.",
        f"World: {s.world}, fresh fading; `±` is the half-width of the 95 % confidence",
        "interval of the mean over seeds (Student t). The oracle",
        "is the best static placement on each scheme's own graph (docs/MODEL.md section 5).",
        "Configurations: `letter` (the letter as written: full reuse, each UAV's own reward),",
        "`letter-rb` (the letter's radio with per-cell resource blocks on the lowest blocks,",
        "the expected-reward learner, 3 m/s^2 vehicles), `operational` (the default preset: an",
        "LTE-like uplink whose radio plan (power control, block plan, altitude) the planner",
        "decides with the placement) and `uncoordinated` (operational with cells that spread",
        "their blocks at random and cannot coordinate them).",
        "",
        "## Outage per class and scheme (Fig. 2b)",
        "",
    ]
    for name, _, _ in CONFIGS:
        lines += [
            f"### {name}",
            "",
            "| scheme | priority | non-priority | network | oracle priority | oracle network "
            "| learned / oracle network |",
            "|---|---|---|---|---|---|---|",
        ]
        for scheme in SCHEMES:
            t = s.table[(name, scheme)]
            best = t["oracle_outage_network"][0]
            ratio = f"{t['outage_network'][0] / best:.3f}" if best > 0 else "- (oracle 0)"
            lines.append(
                f"| {SCHEME_LABELS[scheme]} | {_fmt(*t['outage_priority'])} | "
                f"{_fmt(*t['outage_non_priority'])} | {_fmt(*t['outage_network'])} | "
                f"{_fmt(*t['oracle_outage_priority'])} | {_fmt(*t['oracle_outage_network'])} | "
                f"{ratio} |"
            )
        lines.append("")
        lines.append("Paired by seed, GC-QAP minus the baseline (negative: GC-QAP better):")
        lines.append("")
        for base in ("kmeans", "snrp"):
            net = s.paired[(name, base, "network")]
            pr = s.paired[(name, base, "priority")]
            lines.append(
                f"- vs {SCHEME_LABELS[base]}: network {_fmt(*net, 4)}, priority {_fmt(*pr, 4)}"
            )
        lines.append("")
    lines += [
        "## Outage against the priority weight mu_pr (Fig. 2d, GC-QAP, no oracle)",
        "",
        "| preset | mu_pr | priority | non-priority | network |",
        "|---|---|---|---|---|",
    ]
    for preset in MU_PR_PRESETS:
        for mu in MU_PR_VALUES:
            t = s.mu_pr[(preset, mu)]
            lines.append(
                f"| {preset} | {mu:g} | {_fmt(*t['outage_priority'])} | "
                f"{_fmt(*t['outage_non_priority'])} | {_fmt(*t['outage_network'])} |"
            )
    lines += [
        "",
        "## Condensation time (s, mean over seeds, this machine)",
        "",
        "| scheme | letter's | ours (letter) | ours (operational) |",
        "|---|---|---|---|",
    ]
    for scheme in SCHEMES:
        lines.append(
            f"| {SCHEME_LABELS[scheme]} | {LETTER_CONDENSATION_S[scheme]} | "
            f"{s.table[('letter', scheme)]['condensation_s'][0]:.3f} | "
            f"{s.table[('operational', scheme)]['condensation_s'][0]:.3f} |"
        )
    lines += [
        "",
        "## The letter's claims",
        "",
        "| claim | measured | verdict and why |",
        "|---|---|---|",
    ]
    lines += _claims(s)
    lines += ["", "## Figures", ""]
    for title, path in figures.items():
        lines.append(f"![{title}]({path})")
        lines.append("")
    return "\n".join(lines) + "\n"


def _claims(s: Summary) -> list[str]:
    out = []
    lt, op, rb = "letter", "operational", "letter-rb"
    why_full = (
        ": with full reuse about 67 interferers reach every UAV and almost every user is in "
        "outage whatever the plan (docs/MODEL.md section 2)"
    )
    for figure, claimed, label in (
        ("outage_network", LETTER_NETWORK, "mean outage"),
        ("outage_priority", LETTER_PRIORITY, "priority outage"),
    ):
        for scheme in ("qap", "kmeans", "snrp"):
            m, h = s.table[(lt, scheme)][figure]
            m2, h2 = s.table[(op, scheme)][figure]
            v = _verdict(claimed[scheme], m, h)
            out.append(
                f"| {label} of {SCHEME_LABELS[scheme]} {claimed[scheme]} | letter {_fmt(m, h)}; "
                f"operational {_fmt(m2, h2)} | {v} under the letter's model"
                f"{why_full if v == 'does not hold' and m > 0.8 else ''} |"
            )
    for name in (lt, rb, op):
        net_k, net_s = s.paired[(name, "kmeans", "network")], s.paired[(name, "snrp", "network")]
        better = all(m + h < 0 for m, h in (net_k, net_s) if not math.isnan(h))
        worse = any(m - h > 0 for m, h in (net_k, net_s) if not math.isnan(h))
        verdict = (
            "holds: GC-QAP lower than both, the 95 % CI of the paired difference below 0"
            if better
            else "does not hold: GC-QAP worse than a baseline beyond the 95 % CI"
            if worse
            else "does not hold: no difference beyond the 95 % CI; the three condensations give "
            "graphs of about the same quality, compare their oracles"
        )
        out.append(
            f"| GC-QAP has the lowest outage ({name}) | paired network difference vs "
            f"GC-k-means {_fmt(*net_k, 4)}, vs GC-SNRP {_fmt(*net_s, 4)} | {verdict} |"
        )
    for preset in MU_PR_PRESETS:
        lo, hi = (
            s.mu_pr[(preset, 15.0)]["outage_priority"],
            s.mu_pr[(preset, 60.0)]["outage_priority"],
        )
        falls = not math.isnan(lo[1]) and lo[0] - lo[1] > hi[0] + hi[1]
        at = [
            _verdict(LETTER_MU_PR_PRIORITY[mu], *v).startswith("holds")
            for mu, v in ((15.0, lo), (60.0, hi))
        ]
        if falls and all(at):
            v = "holds"
        else:
            reasons = (
                []
                if falls
                else [
                    "no fall beyond the 95 % CIs: a few UAVs on a fixed graph leave the weight "
                    "little to trade"
                ]
            )
            reasons += [
                f"{claimed} is outside the CI at mu_pr = {mu:g}"
                for ok, mu, claimed in zip(at, (15.0, 60.0), ("0.30", "0.07"), strict=True)
                if not ok
            ]
            v = "does not hold: " + "; ".join(reasons)
        out.append(
            f"| priority outage 0.30 -> 0.07 as mu_pr 15 -> 60 ({preset}) | {_fmt(*lo)} -> "
            f"{_fmt(*hi)} | {v} |"
        )
    fr = s.table[(lt, "qap")]["final_return_per_slot"]
    out.append(
        f"| GC-QAP's reward converges to {LETTER_REWARD_RANGE[0]:g}-{LETTER_REWARD_RANGE[1]:g} | "
        f"letter: {_fmt(*fr, 1)} per slot over the last 20 episodes | cannot hold: eq. (M9) is "
        f"a sum of penalties, never positive; the letter's reward curve is of another reward |"
    )
    t = {sch: s.table[(lt, sch)]["condensation_s"][0] for sch in SCHEMES}
    fastest = min(t, key=lambda k: t[k])
    out.append(
        "| GC-QAP condenses fastest (0.21 s vs 1.14 s and 2.06 s) | "
        + ", ".join(f"{SCHEME_LABELS[k]} {v:.3f} s" for k, v in t.items())
        + f" | {'holds' if fastest == 'qap' else 'does not hold'}: {SCHEME_LABELS[fastest]} is "
        "the fastest here; all three take well under the letter's times |"
    )
    return out


def write_outputs(
    rows: Sequence[Mapping[str, Any]], out_dir: Path, *, report: Path | None, command: str
) -> dict[str, Path]:
    """CSV, PNGs and the report; returns what was written."""
    from gcqap_mission.plotting import plot_reproduction

    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"csv": out_dir / "reproduction.csv"}
    write_csv(rows, written["csv"])
    s = summarise(rows)
    figs = plot_reproduction(
        rows,
        s,
        out_dir,
        configs=[c for c, _, _ in CONFIGS],
        classes=CLASSES,
        mu_values=MU_PR_VALUES,
        mu_presets=MU_PR_PRESETS,
    )
    written.update(figs)
    if report is not None:
        rel = {k: os.path.relpath(v, report.parent) for k, v in figs.items()}
        report.parent.mkdir(parents=True, exist_ok=True)
        report.write_text(report_markdown(s, command=command, figures=rel))
        written["report"] = report
    return written


__all__ = [
    "CONFIGS",
    "MU_PR_CONFIGS",
    "CellSpec",
    "MU_PR_VALUES",
    "Summary",
    "mean_ci95",
    "report_markdown",
    "reproduction_cells",
    "run_reproduction",
    "summarise",
    "write_outputs",
]
