"""The flight's clock: which lineage slot a vehicle is in, and the item of a version for it.

Slot s of the lineage starts ``s * slot_s`` after the vehicle reached its first waypoint; a
version with ``start_slot`` S has its slot j at lineage slot ``S + j``.
"""

from __future__ import annotations

from api.services.flights.record import Flight, FlightVehicle, Version
from api.services.flown import waypoint_seqs
from gcqap_mission.mission.convert import slot_runs


def base_slot(v: FlightVehicle) -> int:
    """The lineage slot of the flight's start (the first version's start slot)."""
    return v.segments[0].version.start_slot


def slot_zero_s(f: Flight, v: FlightVehicle) -> float | None:
    """Vehicle clock of the flight's first slot: when the vehicle reached the first waypoint of
    the first version it flew from before its first waypoint (less that version's offset)."""
    if v.t0_s is not None:
        return v.t0_s
    reached = v.link.state.reached
    slot_s = f.plan.scenario.slot_s
    for i, seg in enumerate(v.segments):
        first = waypoint_seqs(seg.version.missions[v.uav].mission)[0]
        if seg.item is not None and seg.item > first:
            continue
        end = v.segments[i + 1].reached_from if i + 1 < len(v.segments) else len(reached)
        for seq, _t, boot_s in reached[seg.reached_from : end]:
            if seq == first and boot_s is not None:
                v.t0_s = boot_s - (seg.version.start_slot - base_slot(v)) * slot_s
                return v.t0_s
    return None


def current_slot(f: Flight, v: FlightVehicle) -> int | None:
    """The lineage slot the vehicle is in now (None before its first waypoint)."""
    t0, now = slot_zero_s(f, v), v.link.state.vehicle_time_s()
    if t0 is None or now is None:
        return None
    return base_slot(v) + int((now - t0) // f.plan.scenario.slot_s)


def target_item(f: Flight, v: FlightVehicle, version: Version) -> tuple[int, int | None]:
    """(item of ``version``'s mission for the slot the vehicle is in, that lineage slot)."""
    mission = version.missions[v.uav].mission
    seqs = waypoint_seqs(mission)
    s = current_slot(f, v)
    if s is None:  # not at its first waypoint yet: go on with the item it flies (0 or 1)
        return min(v.link.state.mission_seq or 0, seqs[0]), None
    j = max(0, s - version.start_slot)
    for r, run in enumerate(slot_runs(version.plan.trajectories[v.uav].positions_m)):
        if j < run.first_slot + run.num_slots:
            return seqs[r], s
    return len(mission) - 1, s  # past the version's end: its end action


__all__ = ["base_slot", "current_slot", "slot_zero_s", "target_item"]
