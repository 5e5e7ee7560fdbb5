"""The record's view of a flight: each vehicle's report (slot, reached items, schedule lag) and
the flown-against-planned result (:mod:`api.services.flown`), over every version it flew."""

from __future__ import annotations

import math
from typing import Any

from api.services.flights.clock import base_slot, current_slot, slot_zero_s
from api.services.flights.record import (
    Flight,
    FlightVehicle,
    LagRow,
    ReachedItem,
    SegmentReport,
    VehicleReport,
    Version,
)
from api.services.flown import (
    TrackPoint,
    flown_vs_planned,
    planned_reach_s,
    slot_samples,
    waypoint_seqs,
)
from gcqap_mission.planner import Plan


def vehicle_reports(f: Flight) -> list[VehicleReport]:
    out = []
    for v in f.vehicles.values():
        s = v.link.state
        t0 = slot_zero_s(f, v)
        lag = _lag(f, v, t0)
        lags = [r.lag_s for r in lag if r.lag_s is not None]
        reached = s.reached[v.segments[0].reached_from :]
        version = v.version
        out.append(
            VehicleReport(
                vehicle_id=v.vehicle_id,
                uav=v.uav,
                state=v.state,
                current_item=s.mission_seq,
                items=len(v.mission.mission),
                slot=current_slot(f, v),
                slots=version.start_slot + len(version.plan.trajectories[v.uav].positions_m),
                reached=[
                    ReachedItem(seq=q, time=t.isoformat().replace("+00:00", "Z"))
                    for q, t, _b in reached
                ],
                schedule_lag=lag,
                max_lag_s=None if not lags else max(lags, key=abs),
                mean_lag_s=None if not lags else round(sum(lags) / len(lags), 3),
                track_points=len(v.track),
                t0_s=t0,
                plan_id=version.id,
                version=version.number,
                segments=[
                    SegmentReport(
                        plan_id=g.version.id,
                        version=g.version.number,
                        start_slot=g.version.start_slot,
                        item=g.item,
                        since_s=g.since_s,
                    )
                    for g in v.segments
                ],
            )
        )
    return out


def _lag(f: Flight, v: FlightVehicle, t0: float | None) -> list[LagRow]:
    """Per waypoint of every segment: planned and reached time after the flight's slot 0
    (the planned time of a version's waypoint is its own plus its start slot)."""
    reached = v.link.state.reached
    slot_s = f.plan.scenario.slot_s
    rows: list[LagRow] = []
    for i, seg in enumerate(v.segments):
        last = i + 1 == len(v.segments)
        end = len(reached) if last else v.segments[i + 1].reached_from
        mission = seg.version.missions[v.uav].mission
        when = {q: b for q, _t, b in reached[seg.reached_from : end] if b is not None}
        offset_s = (seg.version.start_slot - base_slot(v)) * slot_s
        planned = planned_reach_s(seg.version.plan, v.uav, mission)
        for seq, p in zip(waypoint_seqs(mission), planned, strict=False):
            got = when.get(seq)
            if (seg.item is not None and seq < seg.item) or (got is None and not last):
                continue  # before the item it took over at, or left for the next version
            at = None if got is None or t0 is None else got - t0
            rows.append(
                LagRow(
                    seq=seq,
                    plan_id=seg.version.id,
                    version=seg.version.number,
                    planned_s=round(offset_s + p, 3),
                    reached_s=None if at is None else round(at, 3),
                    lag_s=None if at is None else round(at - offset_s - p, 3),
                )
            )
    return rows


def analysis(f: Flight) -> dict[str, Any]:
    """Flown against planned over the first version's slots (until a vehicle left it), and,
    after swaps, the same for each version swapped in (``versions``)."""
    order: list[Version] = []
    for v in f.vehicles.values():
        for g in v.segments:
            if all(g.version.id != o.id for o in order):
                order.append(g.version)
    per_version = []
    out: dict[str, Any] = {}
    for k, version in enumerate(order):
        samples = {}
        for v in f.vehicles.values():
            flown = _samples(f, v, version)
            if flown is not None:
                samples[v.uav] = flown
        result = {**flown_vs_planned(version.plan, samples), "predicted": _predicted(version.plan)}
        if k == 0:
            tracks = {
                v.vehicle_id: [
                    None
                    if p is None
                    else [round(p.lat_deg, 7), round(p.lon_deg, 7), round(p.relative_alt_m, 2)]
                    for p in samples[v.uav]
                ]
                for v in f.vehicles.values()
                if v.uav in samples
            }
            out = {**result, "tracks": tracks}
        else:
            per_version.append(
                {
                    "plan_id": version.id,
                    "version": version.number,
                    "start_slot": version.start_slot,
                    **result,
                }
            )
    if per_version:
        out = {**out, "versions": per_version}
    return out


def _samples(f: Flight, v: FlightVehicle, version: Version) -> list[TrackPoint | None] | None:
    """The vehicle's flown position mid-slot for every slot of ``version``, where it flew that
    version (None: it never flew it)."""
    t0 = slot_zero_s(f, v)
    spans = []
    for i, g in enumerate(v.segments):
        if g.version.id == version.id:
            until = v.segments[i + 1].since_s if i + 1 < len(v.segments) else None
            spans.append(
                (
                    -math.inf if g.since_s is None else g.since_s,
                    math.inf if until is None else until,
                )
            )
    if not spans:
        return None
    slot_s = f.plan.scenario.slot_s
    start = None if t0 is None else t0 + (version.start_slot - base_slot(v)) * slot_s
    per_slot = slot_samples(version.plan, start, v.track, end_s=v.left_mission_s)
    if start is None:
        return per_slot
    return [
        p if any(lo <= start + (t + 0.5) * slot_s < hi for lo, hi in spans) else None
        for t, p in enumerate(per_slot)
    ]


def _predicted(plan: Plan) -> dict[str, float]:
    e = plan.evaluation
    return {
        "priority": e.outage_priority,
        "non_priority": e.outage_non_priority,
        "network": e.outage_network,
    }


__all__ = ["analysis", "vehicle_reports"]
