"""The figure a researcher looks at first: the plan on the map and the training curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcqap_mission.condensation.base import CandidateGrid
from gcqap_mission.planner import SCHEME_LABELS, Plan


def plot_plan(p: Plan, path: str | Path) -> None:
    """Users (priority marked), candidate grid, waypoints and edges, trajectories, training curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = p.scenario
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.1, 1]})
    grid = CandidateGrid.for_scenario(sc)
    ax.scatter(*grid.points_m.T, s=2, c="0.85", label=f"candidate grid |V| = {grid.size}")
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


__all__ = ["plot_plan"]
