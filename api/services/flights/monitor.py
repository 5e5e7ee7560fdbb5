"""Following a flight: each vehicle's state, slot and track until every vehicle has landed or is
lost; the periodic re-plans are started from here."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from api.services.flights.clock import current_slot
from api.services.flights.context import FlightsContext
from api.services.flights.periodic import maybe_replan
from api.services.flights.record import (
    Flight,
    FlightVehicle,
    VehicleState,
)
from api.services.flights.report import analysis, vehicle_reports
from api.services.flown import TrackPoint
from api.services.links import Position

#: Track points kept per vehicle (a bound on a flight's memory).
MAX_TRACK_POINTS = 200_000
#: How often the monitor looks at the vehicles, and stores the record at the latest [s].
POLL_S = 0.1
SAVE_EVERY_S = 2.0
#: HEARTBEAT mode of an armed vehicle -> its state in the flight.
_MODE_STATE: dict[str, VehicleState] = {"hold": "paused", "rtl": "rtl", "land": "landing"}


def recorder(v: FlightVehicle) -> Callable[[Position], None]:
    """A position callback appending to the vehicle's track."""

    def record(p: Position) -> None:
        if len(v.track) < MAX_TRACK_POINTS:
            v.track.append(TrackPoint(p.boot_s, p.lat_deg, p.lon_deg, p.relative_alt_m))

    return record


def detach(f: Flight) -> None:
    """Stop recording the flight's tracks."""
    for v in f.vehicles.values():
        if v.stop is not None:
            v.stop()
            v.stop = None


def _next_state(v: FlightVehicle) -> VehicleState:
    s = v.link.state
    if s.link == "lost":
        return "lost"
    if s.armed:
        v.was_armed = True
        return _MODE_STATE.get(s.mode or "", "flying")
    if v.was_armed and s.armed is False:
        return "landed"
    return v.state


async def monitor(ctx: FlightsContext, f: Flight) -> None:
    """Follow the flight until it is done; publishes the vehicles' states and slots."""
    last_saved = 0.0
    while True:
        await asyncio.sleep(POLL_S)
        changed = False
        for v in f.vehicles.values():
            new = _next_state(v)
            if new in ("rtl", "landing") and v.left_mission_s is None:
                v.left_mission_s = v.link.state.vehicle_time_s()
            if new != v.state:
                if new == "lost" or v.state == "lost":
                    kind = "flight.vehicle_lost" if new == "lost" else "flight.vehicle_regained"
                    ctx.bus.publish(
                        kind, {"vehicle_id": v.vehicle_id}, flight_id=f.id, vehicle_id=v.vehicle_id
                    )
                v.state = new
                changed = True
                ctx.bus.publish(
                    "flight.vehicle_state", {"state": new}, flight_id=f.id, vehicle_id=v.vehicle_id
                )
        for v in f.vehicles.values():
            slot = current_slot(f, v)
            if slot is not None and slot != v.slot:
                v.slot = slot
                ctx.bus.publish(
                    "flight.slot", {"slot": slot}, flight_id=f.id, vehicle_id=v.vehicle_id
                )
        done = all(v.state in ("landed", "lost") for v in f.vehicles.values())
        if not done:
            maybe_replan(ctx, f)
        now = time.monotonic()
        if changed or done or now - last_saved > SAVE_EVERY_S:
            last_saved = now
            f.doc.vehicles = vehicle_reports(f)
            if done:
                f.doc.result = await asyncio.to_thread(analysis, f)
                detach(f)
            await ctx.save(f, status="done" if done else f.status, finished=done)
            if done:  # stored first: a reader never sees "done" before it is
                f.status = "done"
                ctx.active.pop(f.id, None)
                states = {v.vehicle_id: v.state for v in f.vehicles.values()}
                ctx.bus.publish(
                    "flight.done", {"vehicles": states}, flight_id=f.id, plan_id=f.plan_id
                )
                return


__all__ = ["detach", "monitor", "recorder"]
