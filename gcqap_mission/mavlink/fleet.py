"""Fleet upload: one :class:`MissionClient` per vehicle, every vehicle at once, a report each.

:func:`upload_vehicle` uploads one target's mission, then its fence, then its rally points over the
vehicle's own link (stopping at the first plan that is not accepted, so a vehicle never flies a new
fence with an old mission); :func:`upload_fleet` runs it for every target in parallel. A vehicle
that fails shows up in its own :class:`VehicleReport`; the others are not affected.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from gcqap_mission.errors import MavlinkError, MissionTimeout
from gcqap_mission.mavlink.client import (
    MIN_TRANSFER_S,
    ClientOptions,
    MissionClient,
    UploadResult,
)
from gcqap_mission.mission.items import MissionItem, MissionType


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleTarget:
    """One vehicle of a fleet upload: where it is and what it gets (None = leave that plan)."""

    uav: int
    url: str
    system_id: int = 1
    mission: tuple[MissionItem, ...] = ()
    fence: tuple[MissionItem, ...] | None = None
    rally: tuple[MissionItem, ...] | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleReport:
    """One vehicle's outcome in a fleet upload."""

    uav: int
    url: str
    system_id: int
    results: tuple[UploadResult, ...] = ()
    error: MavlinkError | None = None  # link failure before / outside the uploads
    duration_s: float = 0.0

    @property
    def accepted(self) -> bool:
        return self.error is None and all(r.accepted for r in self.results)


@dataclass(frozen=True, slots=True, kw_only=True)
class FleetReport:
    """Every vehicle's report, in target order."""

    vehicles: tuple[VehicleReport, ...] = field(default_factory=tuple)
    duration_s: float = 0.0

    @property
    def accepted(self) -> bool:
        return all(v.accepted for v in self.vehicles)


async def upload_vehicle(
    target: VehicleTarget,
    *,
    options: ClientOptions | None = None,
    deadline_s: float | None = None,
) -> VehicleReport:
    """Upload a target's mission (then fence, then rally) over its own link and client.

    Args:
        target: Where and what.
        options: Client settings.
        deadline_s: Budget of everything (every plan, its read-back); None = each upload has its
            own (``options.deadline_s`` or by size). Plans not started in time are not uploaded.
    """
    start_s = time.monotonic()
    end_s = None if deadline_s is None else start_s + deadline_s
    results: list[UploadResult] = []
    try:
        client = await MissionClient.connect(
            target.url, target_system=target.system_id, options=options
        )
        async with client:
            plans = [(MissionType.MISSION, target.mission)]
            if target.fence is not None:
                plans.append((MissionType.FENCE, target.fence))
            if target.rally is not None:
                plans.append((MissionType.RALLY, target.rally))
            for index, (kind, items) in enumerate(plans):
                budget = None
                if end_s is not None:
                    # Share what is left between the plans still to go, by size.
                    sizes = [max(1, len(p)) for _, p in plans[index:]]
                    left = end_s - time.monotonic()
                    budget = left * sizes[0] / sum(sizes)
                    if budget < MIN_TRANSFER_S:
                        raise MissionTimeout(
                            f"no time left for the {MissionType(kind).name} plan "
                            f"within the {deadline_s:.1f} s deadline"
                        )
                result = await client.upload(items, kind, deadline_s=budget)
                results.append(result)
                if not result.accepted:
                    break  # do not fly a new fence with an old mission, or the reverse
    except MavlinkError as exc:
        return VehicleReport(
            uav=target.uav,
            url=target.url,
            system_id=target.system_id,
            results=tuple(results),
            error=exc,
            duration_s=time.monotonic() - start_s,
        )
    return VehicleReport(
        uav=target.uav,
        url=target.url,
        system_id=target.system_id,
        results=tuple(results),
        duration_s=time.monotonic() - start_s,
    )


async def upload_fleet(
    targets: Sequence[VehicleTarget],
    *,
    options: ClientOptions | None = None,
    deadline_s: float | None = None,
) -> FleetReport:
    """Upload to every vehicle in parallel; each vehicle's result is reported separately.

    Args:
        targets: One entry per UAV.
        options: Client settings (signing, timeouts, ...), the same for all.
        deadline_s: Budget of each vehicle's whole upload (see :func:`upload_vehicle`).
    """
    start_s = time.monotonic()
    reports = await asyncio.gather(
        *(upload_vehicle(t, options=options, deadline_s=deadline_s) for t in targets)
    )
    return FleetReport(vehicles=tuple(reports), duration_s=time.monotonic() - start_s)


__all__ = ["FleetReport", "VehicleReport", "VehicleTarget", "upload_fleet", "upload_vehicle"]
