"""Flown against planned, from a plan and the tracks its vehicles flew (pure, no I/O).

- **Schedule.** Slot 0 starts when a vehicle reaches its first waypoint (vehicle clock ``t0``).
  The mission's holds make the vehicle leave waypoint ``j - 1`` at ``t0 + first_slot(j) * slot_s``
  and reach waypoint ``j`` ``reach_s(j)`` later (the converter's leg model); the lag of a waypoint
  is when it was reached (MISSION_ITEM_REACHED, on the vehicle's clock) less that planned time.
- **Outage.** At the middle of each slot ``t`` every vehicle's flown position is sampled from its
  track; the radio model (:func:`gcqap_mission.model.radio.evaluate_slots`) is evaluated at those
  positions and altitudes and, on the same fading draws, at the planned positions (row ``t`` of
  each trajectory, the plan's altitude), over the slots every vehicle has flown on its mission
  (samples after a vehicle left it for RTL or a landing do not count).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcqap_mission.mission.convert import slot_runs
from gcqap_mission.mission.geo import e7_to_local, geodetic_to_local, local_to_e7
from gcqap_mission.mission.items import MavCmd, MissionItem
from gcqap_mission.mission.limits import FlightLimits, reach_time_s
from gcqap_mission.model.radio import evaluate_slots, path_loss_db
from gcqap_mission.planner import Plan

FADING_DRAWS = 16


@dataclass(frozen=True, slots=True)
class TrackPoint:
    boot_s: float  # vehicle clock
    lat_deg: float
    lon_deg: float
    relative_alt_m: float


def waypoint_seqs(mission: Sequence[MissionItem]) -> list[int]:
    return [it.seq for it in mission if it.command == MavCmd.NAV_WAYPOINT]


def planned_reach_s(plan: Plan, uav: int, mission: Sequence[MissionItem]) -> list[float]:
    """Planned reach time of each waypoint after ``t0`` [s, vehicle clock]."""
    sc = plan.scenario
    runs = slot_runs(plan.trajectories[uav].positions_m)
    lat_e7, lon_e7 = local_to_e7(
        np.array([r.x_m for r in runs]), np.array([r.y_m for r in runs]), origin=sc.origin
    )
    xq, yq = e7_to_local(lat_e7, lon_e7, origin=sc.origin)
    legs = np.hypot(np.diff(xq), np.diff(yq))
    accel = FlightLimits.from_scenario(sc).max_accel_m_s2
    wps = [it for it in mission if it.command == MavCmd.NAV_WAYPOINT]
    speed = next(
        (it.param2 for it in mission if it.command == MavCmd.DO_CHANGE_SPEED), sc.v_max_m_s
    )
    out = []
    for j, run in enumerate(runs):
        reach = 0.0
        if j > 0:
            radius = wps[j].param2 if j < len(wps) else sc.mission.acceptance_radius_m
            reach = reach_time_s(
                float(legs[j - 1]), speed_m_s=float(speed), accel_m_s2=accel, radius_m=float(radius)
            )
        out.append(run.first_slot * sc.slot_s + reach)
    return out


def schedule_lag(
    plan: Plan,
    uav: int,
    mission: Sequence[MissionItem],
    reached: Sequence[tuple[int, float | None]],
) -> tuple[float | None, list[dict[str, Any]]]:
    """(t0, per waypoint: seq, planned_s, reached_s, lag_s) from (seq, vehicle time) reached."""
    seqs = waypoint_seqs(mission)
    when = {seq: t for seq, t in reached if t is not None}
    if not seqs or seqs[0] not in when:
        return None, []
    t0 = when[seqs[0]]
    planned = planned_reach_s(plan, uav, mission)
    rows = []
    for seq, p in zip(seqs, planned, strict=False):
        got = when.get(seq)
        rows.append(
            {
                "seq": seq,
                "planned_s": round(p, 3),
                "reached_s": None if got is None else round(got - t0, 3),
                "lag_s": None if got is None else round(got - t0 - p, 3),
            }
        )
    return t0, rows


def sample_track(track: Sequence[TrackPoint], t_s: float) -> TrackPoint | None:
    """The track at vehicle time ``t_s`` (linear between samples; None outside the track)."""
    if not track or t_s < track[0].boot_s or t_s > track[-1].boot_s:
        return None
    lo, hi = 0, len(track) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if track[mid].boot_s <= t_s:
            lo = mid
        else:
            hi = mid
    a, b = track[lo], track[hi]
    w = 0.0 if b.boot_s == a.boot_s else (t_s - a.boot_s) / (b.boot_s - a.boot_s)
    return TrackPoint(
        t_s,
        a.lat_deg + w * (b.lat_deg - a.lat_deg),
        a.lon_deg + w * (b.lon_deg - a.lon_deg),
        a.relative_alt_m + w * (b.relative_alt_m - a.relative_alt_m),
    )


def slot_samples(
    plan: Plan, t0: float | None, track: Sequence[TrackPoint], *, end_s: float | None = None
) -> list[TrackPoint | None]:
    """The flown position at the middle of every slot of the plan (None: not flown yet, or
    after ``end_s``, when the vehicle left its mission for RTL or a landing)."""
    slots = len(plan.trajectories[0].positions_m)
    if t0 is None:
        return [None] * slots
    dt = plan.scenario.slot_s
    out = []
    for t in range(slots):
        at = t0 + (t + 0.5) * dt
        out.append(None if end_s is not None and at > end_s else sample_track(track, at))
    return out


def _outage(
    plan: Plan, uav_xy: np.ndarray, alt: np.ndarray, rng_seed: int = 0
) -> dict[str, float | None]:
    # uav_xy (B, N, 2), alt (B, N)
    sc = plan.scenario
    params = sc.radio
    users, prio = plan.user_xy_m, plan.is_priority
    b, n = uav_xy.shape[:2]
    pl = np.stack(
        [
            path_loss_db(uav_xy[i], users, altitude_m=np.maximum(alt[i], 1.0), params=params)
            for i in range(b)
        ]
    )
    rng = np.random.default_rng(rng_seed)
    k = users.shape[0]
    fading = rng.standard_exponential((FADING_DRAWS * b, n, k))
    keys = rng.random((FADING_DRAWS * b, k)) if params.interference == "rb" else None
    batch = evaluate_slots(np.tile(pl, (FADING_DRAWS, 1, 1)), fading, prio, params, rb_keys=keys)

    def mean(x: np.ndarray) -> float | None:
        v = float(np.nanmean(x)) if np.isfinite(x).any() else math.nan
        return None if math.isnan(v) else round(v, 6)

    return {
        "priority": mean(batch.outage_priority),
        "non_priority": mean(batch.outage_non_priority),
        "network": mean(batch.outage_network),
    }


def flown_vs_planned(
    plan: Plan, samples: Mapping[int, Sequence[TrackPoint | None]]
) -> dict[str, Any]:
    """Outage per class at the flown and at the planned positions over the slots every UAV of
    ``samples`` (uav -> per-slot samples) has flown."""
    uavs = sorted(samples)
    if not uavs:
        return {"slots": 0, "flown": None, "planned": None}
    slots = [
        t for t in range(len(samples[uavs[0]])) if all(samples[u][t] is not None for u in uavs)
    ]
    if not slots:
        return {"slots": 0, "flown": None, "planned": None}
    sc = plan.scenario
    flown_xy = np.zeros((len(slots), len(uavs), 2))
    flown_alt = np.zeros((len(slots), len(uavs)))
    planned_xy = np.zeros_like(flown_xy)
    for i, t in enumerate(slots):
        for j, u in enumerate(uavs):
            p = samples[u][t]
            assert p is not None
            x, y = geodetic_to_local(p.lat_deg, p.lon_deg, origin=sc.origin)
            flown_xy[i, j] = (float(x), float(y))
            flown_alt[i, j] = p.relative_alt_m
            planned_xy[i, j] = plan.trajectories[u].positions_m[t]
    flown = _outage(plan, flown_xy, flown_alt)
    planned = _outage(plan, planned_xy, np.full_like(flown_alt, sc.altitude_m))
    off = np.hypot(*(flown_xy - planned_xy).transpose(2, 0, 1))
    return {
        "slots": len(slots),
        "uavs": uavs,
        "flown": flown,
        "planned": planned,
        "position_error_m": {
            "mean": round(float(off.mean()), 3),
            "max": round(float(off.max()), 3),
            "mean_per_uav": {str(u): round(float(off[:, j].mean()), 3) for j, u in enumerate(uavs)},
        },
        "fading_draws": FADING_DRAWS,
    }


__all__ = [
    "TrackPoint",
    "flown_vs_planned",
    "planned_reach_s",
    "sample_track",
    "schedule_lag",
    "slot_samples",
    "waypoint_seqs",
]
