"""Commands to a flying flight: pause (hold), resume (the mission from its current item), rtl or
land, to every vehicle or the listed ones; each acknowledged or reported failed per vehicle."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

from api.services.flights.context import FlightsContext
from api.services.flights.record import (
    COMMANDS,
    Command,
    CommandOutcome,
    CommandRecord,
    utc_now_text,
)
from api.services.links import CommandResult, VehicleLink
from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.items import MavCmd


async def command(
    ctx: FlightsContext, flight_id: str, command: Command, vehicles: Sequence[str] | None
) -> list[CommandOutcome]:
    """Send ``command`` to the flight's vehicles (all when ``vehicles`` is None).

    Raises:
        UnknownResource: No such flight (404).
        Conflict: The flight is not flying (409).
        ConfigError: A vehicle not in the flight, or an unknown command (422).
    """
    f = await ctx.flying_flight(flight_id, "commands")
    targets = list(f.vehicles) if vehicles is None else list(vehicles)
    for i, vid in enumerate(targets):
        if vid not in f.vehicles:
            raise ConfigError(f"vehicle {vid} is not in this flight", field=f"vehicles.{i}")
    if command not in COMMANDS:
        raise ConfigError(f"command must be one of {', '.join(sorted(COMMANDS))}", field="command")

    async def one(vid: str) -> CommandOutcome:
        r = await _send(f.vehicles[vid].link, command)
        return CommandOutcome(vehicle_id=vid, command=command, accepted=r.accepted, result=r.result)

    results = list(await asyncio.gather(*(one(v) for v in targets)))
    f.doc.commands.append(CommandRecord(time=utc_now_text(), command=command, results=results))
    ctx.bus.publish(
        "flight.command",
        {"command": command, "results": [r.model_dump() for r in results]},
        flight_id=f.id,
    )
    return results


async def _send(link: VehicleLink, command: Command) -> CommandResult:
    if command == "pause":
        return await link.set_mode("hold")
    if command == "resume":
        return await link.set_mode("mission")
    if command == "rtl":
        return await link.command(MavCmd.NAV_RETURN_TO_LAUNCH)
    return await link.command(MavCmd.NAV_LAND)


__all__ = ["command"]
