"""The figure a researcher looks at first: the plan on the map and the training curve."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcqap_mission.condensation.base import CandidateGrid
from gcqap_mission.planner import SCHEME_LABELS, Plan


def plot_plan(p: Plan, path: str | Path) -> None:
    """Users (priority marked), candidate grid, waypoints and edges, trajectories, training curve;
    a real place's area outline and no-fly zones."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = p.scenario
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.1, 1]})
    grid = CandidateGrid.for_scenario(sc)
    ax.scatter(*grid.points_m.T, s=2, c="0.85", label=f"candidate grid |V| = {grid.size}")
    if sc.is_place:  # a real place: its area's outline and the no-fly zones that constrain it
        area = np.array([*sc.area_m(), sc.area_m()[0]])
        ax.plot(*area.T, c="0.3", lw=1.0, zorder=1, label="area")
        for i, zone in enumerate(sc.local_zones()):
            ax.fill(
                *np.array(zone.vertices_m).T,
                facecolor="tab:red",
                alpha=0.18,
                edgecolor="tab:red",
                zorder=1,
                label="no-fly zones" if i == 0 else None,
            )
    for a, b in p.graph.edges():
        ax.plot(*p.waypoints_m[[a, b]].T, c="0.7", lw=0.6, zorder=1)
    ax.scatter(
        *p.waypoints_m.T, s=28, c="tab:blue", zorder=3, label=f"waypoints M = {len(p.waypoints_m)}"
    )
    pr = p.is_priority
    ax.scatter(*p.user_xy_m[~pr].T, s=10, c="k", marker=".", zorder=2, label="users")
    ax.scatter(*p.user_xy_m[pr].T, s=60, c="tab:red", marker="*", zorder=2, label="priority users")
    colours = plt.get_cmap("tab10")
    launch = sc.launch_points()
    for t in p.trajectories:
        c = colours(t.uav % 10)
        pts = t.positions_m
        jitter = (t.uav - (len(p.trajectories) - 1) / 2) * 4.0  # keep overlapping paths visible
        ax.plot(
            pts[:, 0] + jitter,
            pts[:, 1] + jitter,
            c=c,
            lw=2.0,
            alpha=0.8,
            zorder=4,
            label=f"UAV {t.uav} trajectory",
        )
        ax.scatter(*launch[t.uav], marker="^", s=80, color=c, edgecolor="k", zorder=5)
        ax.scatter(*pts[-1], marker="s", s=50, color=c, edgecolor="k", zorder=5)
    ax.set_xlim(0, sc.width_m)
    ax.set_ylim(0, sc.height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    e = p.evaluation
    ax.set_title(
        f"{SCHEME_LABELS.get(p.scheme, p.scheme)}, seed {p.seed}: outage pr {e.outage_priority:.3f}, "
        f"nr {e.outage_non_priority:.3f}, net {e.outage_network:.3f}",
        fontsize=10,
    )
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ret = p.training_returns / sc.learning.slots_per_episode
    ax2.plot(np.arange(1, len(ret) + 1), ret, c="0.6", lw=0.8, label="per episode")
    if len(ret) >= 10:
        w = max(5, len(ret) // 20)
        smooth = np.convolve(ret, np.ones(w) / w, mode="valid")
        ax2.plot(np.arange(w, len(ret) + 1), smooth, c="tab:blue", lw=2, label=f"moving mean ({w})")
    ax2.set_xlabel("episode")
    ax2.set_ylabel("system reward per slot")
    ax2.set_title("training curve", fontsize=10)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_reproduction(
    rows: Sequence[Mapping[str, Any]],
    summary: Any,
    out_dir: Path,
    *,
    configs: Sequence[str],
    classes: Sequence[str],
    mu_values: Sequence[float],
    mu_presets: Sequence[str],
) -> dict[str, Path]:
    """The letter's Fig. 2a-d and Fig. 3 from the reproduction's rows; returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcqap_mission.model.radio import path_loss_db

    out: dict[str, Path] = {}
    colours = {"kmeans": "tab:orange", "snrp": "tab:green", "qap": "tab:blue"}

    # Fig. 2a: reward against episode, mean and band (one standard deviation) over seeds
    fig, axes = plt.subplots(1, len(configs), figsize=(5 * len(configs), 4), squeeze=False)
    for ax, name in zip(axes[0], configs, strict=True):
        for scheme in ("kmeans", "snrp", "qap"):
            curves = [r["_returns"] for r in rows if r["config"] == name and r["scheme"] == scheme]
            if not curves:
                continue
            a = np.asarray(curves, dtype=float)
            m, sd = a.mean(axis=0), a.std(axis=0)
            x = np.arange(1, a.shape[1] + 1)
            ax.plot(x, m, c=colours[scheme], label=SCHEME_LABELS[scheme])
            ax.fill_between(x, m - sd, m + sd, color=colours[scheme], alpha=0.2)
        ax.set_title(f"{name}: episode return (mean, band = 1 sd over seeds)", fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel("summed reward of the episode")
        ax.legend(fontsize=8)
    out["fig2a_reward"] = _save(fig, out_dir / "fig2a_reward.png")

    # Fig. 2b: outage per class, bars with 95 % CI; the oracle as a black tick
    fig, axes = plt.subplots(1, len(configs), figsize=(5 * len(configs), 4), squeeze=False)
    for ax, name in zip(axes[0], configs, strict=True):
        for j, scheme in enumerate(("kmeans", "snrp", "qap")):
            t = summary.table[(name, scheme)]
            xs = np.arange(len(classes)) + (j - 1) * 0.27
            means = [t[f"outage_{c}"][0] for c in classes]
            errs = [np.nan_to_num(t[f"outage_{c}"][1]) for c in classes]
            ax.bar(xs, means, 0.25, yerr=errs, color=colours[scheme], label=SCHEME_LABELS[scheme])
            ax.scatter(
                xs,
                [t[f"oracle_outage_{c}"][0] for c in classes],
                marker="_",
                s=200,
                c="k",
                zorder=3,
                label="oracle" if j == 0 else None,
            )
        ax.set_xticks(range(len(classes)), ["priority", "non-priority", "network"])
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{name}: outage (95 % CI), oracle as ticks", fontsize=9)
        ax.legend(fontsize=7)
    out["fig2b_outage"] = _save(fig, out_dir / "fig2b_outage.png")

    # Fig. 2c: UAV 0's trajectory under each scheme (the first seed)
    examples = [r for r in rows if "_plan" in r]
    shown = [n for n in ("letter", "operational") if any(r["config"] == n for r in examples)]
    if shown:
        fig, axes = plt.subplots(1, len(shown), figsize=(5.5 * len(shown), 5), squeeze=False)
        for ax, name in zip(axes[0], shown, strict=True):
            for r in (r for r in examples if r["config"] == name):
                plan_d = r["_plan"]
                users = np.asarray(plan_d["users"]["xy_m"])
                pr = np.asarray(plan_d["users"]["priority"], dtype=bool)
                pts = np.asarray(plan_d["trajectories"][0]["positions_m"])
                ax.plot(
                    *pts.T, "-o", ms=3, c=colours[r["scheme"]], label=SCHEME_LABELS[r["scheme"]]
                )
                ax.scatter(*pts[-1], marker="s", s=60, color=colours[r["scheme"]], edgecolor="k")
            ax.scatter(*users[~pr].T, s=6, c="k", marker=".")
            ax.scatter(*users[pr].T, s=40, c="tab:red", marker="*", label="priority users")
            ax.set_aspect("equal")
            ax.set_title(f"{name}: UAV 0's trajectory per scheme (seed {r['seed']})", fontsize=9)
            ax.legend(fontsize=7)
        out["fig2c_trajectory"] = _save(fig, out_dir / "fig2c_trajectory.png")

    # Fig. 2d: outage against mu_pr (GC-QAP)
    fig, axes = plt.subplots(1, len(mu_presets), figsize=(5 * len(mu_presets), 4), squeeze=False)
    for ax, preset in zip(axes[0], mu_presets, strict=True):
        for c, style in zip(classes, ("-o", "-s", "-^"), strict=True):
            m = [summary.mu_pr[(preset, mu)][f"outage_{c}"][0] for mu in mu_values]
            h = [np.nan_to_num(summary.mu_pr[(preset, mu)][f"outage_{c}"][1]) for mu in mu_values]
            ax.errorbar(mu_values, m, yerr=h, fmt=style, capsize=3, label=c.replace("_", "-"))
        ax.set_xlabel("mu_pr")
        ax.set_ylabel("outage")
        ax.set_title(f"{preset}: GC-QAP outage against mu_pr (95 % CI)", fontsize=9)
        ax.legend(fontsize=8)
    out["fig2d_mu_pr"] = _save(fig, out_dir / "fig2d_mu_pr.png")

    # Fig. 3: 3-D association of the operational GC-QAP example at its final placement
    ex = next((r for r in examples if r["config"] == "operational" and r["scheme"] == "qap"), None)
    if ex is not None:
        from gcqap_mission.model.scenario import Scenario

        plan_d = ex["_plan"]
        sc = Scenario.model_validate(plan_d["scenario"])
        users = np.asarray(plan_d["users"]["xy_m"])
        pr = np.asarray(plan_d["users"]["priority"], dtype=bool)
        uav = np.asarray([t["positions_m"][-1] for t in plan_d["trajectories"]])
        serving = np.argmin(
            path_loss_db(uav, users, altitude_m=sc.altitude_m, params=sc.radio), axis=0
        )
        fig = plt.figure(figsize=(7, 6))
        ax3 = fig.add_subplot(projection="3d")
        cmap = plt.get_cmap("tab10")
        for n, xy in enumerate(uav):
            ax3.scatter(*xy, sc.altitude_m, marker="^", s=120, color=cmap(n), edgecolor="k")
            for k in np.flatnonzero(serving == n):
                ax3.plot(
                    [users[k, 0], xy[0]],
                    [users[k, 1], xy[1]],
                    [0, sc.altitude_m],
                    c=cmap(n),
                    lw=0.4,
                    alpha=0.5,
                )
        ax3.scatter(*users[~pr].T, 0, s=8, c=[cmap(n) for n in serving[~pr]], marker="o")
        ax3.scatter(
            *users[pr].T, 0, s=60, c=[cmap(n) for n in serving[pr]], marker="*", edgecolor="k"
        )
        ax3.set_zlabel("altitude [m]")
        ax3.set_title(
            "operational GC-QAP: users and the UAV of their strongest mean link", fontsize=9
        )
        out["fig3_association"] = _save(fig, out_dir / "fig3_association.png")
    return out


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


__all__ = ["plot_plan", "plot_reproduction"]
