"""``gcqap-mission upload``: one UAV's mission, geofence and rally points of a plan to a vehicle.

Like ``POST /v1/plans/{id}/uploads`` and the console, it sends every plan the plan file holds
(the fence and rally points unless the scenario's ``mission.include_fence`` / ``include_rally``
left them out); ``--no-fence`` / ``--no-rally`` leave one out.

Every upload is verified by reading the plan back; the report says what the vehicle holds.
Exit 0 when everything was accepted, 1 when the vehicle did not answer or refused (one-line
reason), 2 for bad arguments (e.g. ``--url``, ``--signing-key``).

``--timeout`` bounds the whole command (every plan, its read-back); without it the bound is
15 s + 1 s per item of each plan. The command exits within the bound plus :data:`EXIT_MARGIN_S`.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Annotated

import typer

from gcqap_mission.errors import ConfigError, MavlinkError, MissionTimeout
from gcqap_mission.mavlink.client import ClientOptions, UploadResult
from gcqap_mission.mavlink.codec import Signing
from gcqap_mission.mavlink.fleet import VehicleReport, VehicleTarget, upload_vehicle
from gcqap_mission.mavlink.transport import UdpUrl
from gcqap_mission.mission.convert import mission_for_uav
from gcqap_mission.mission.items import MissionType
from gcqap_mission.planner import Plan

#: Time allowed past the deadline for closing the link and printing the report.
EXIT_MARGIN_S = 1.0


def _line(result: UploadResult) -> str:
    kind = MissionType(result.mission_type).name
    if result.accepted:
        note = ", final ACK lost, verified by read-back" if result.ack_lost else ""
        if result.rounds > 1:
            note += (
                f", uploaded {result.rounds} times (the read-back after the vehicle accepted was "
                "not the plan sent)"
            )
        return (
            f"{kind}: accepted {len(result.items)} items, plan id {result.plan_id}, "
            f"{result.duration_s:.2f} s, {result.retries} resends, {result.attempts} attempt(s)"
            f"{note}"
        )
    held = (
        "unknown (no read-back)"
        if result.vehicle_items is None
        else f"{len(result.vehicle_items)} items, plan id {result.vehicle_plan_id}"
    )
    return f"{kind}: NOT accepted ({result.error}); the vehicle holds {held}"


async def _bounded(
    target: VehicleTarget, options: ClientOptions, deadline_s: float
) -> VehicleReport:
    """The vehicle's report, or MissionTimeout once the deadline (plus margin) has passed."""
    try:
        return await asyncio.wait_for(
            upload_vehicle(target, options=options, deadline_s=deadline_s),
            deadline_s + EXIT_MARGIN_S / 2,
        )
    except TimeoutError:
        raise MissionTimeout(
            f"upload to system {target.system_id} did not finish within {deadline_s:.1f} s"
        ) from None


def register(app: typer.Typer) -> None:
    @app.command("upload")
    def upload_cmd(
        plan: Annotated[Path, typer.Option("--plan", help="plan JSON written by 'plan'")],
        uav: Annotated[int, typer.Option("--uav", min=0, help="UAV index in the plan")],
        url: Annotated[str, typer.Option("--url", help="udpout:HOST:PORT or udpin:HOST:PORT")],
        system_id: Annotated[
            int, typer.Option("--system-id", min=1, max=255, help="the vehicle's system id")
        ] = 1,
        fence: Annotated[
            bool, typer.Option("--fence/--no-fence", help="upload the plan's geofence too")
        ] = True,
        rally: Annotated[
            bool, typer.Option("--rally/--no-rally", help="upload the plan's rally points too")
        ] = True,
        signing_key: Annotated[
            str | None, typer.Option("--signing-key", help="MAVLink 2 signing key, 64 hex digits")
        ] = None,
        timeout: Annotated[
            float | None,
            typer.Option(
                "--timeout",
                min=0.1,
                help="deadline of the whole command, every plan and its read-back [s] "
                "(default: 15 s + 1 s per item of each plan)",
            ),
        ] = None,
    ) -> None:
        """Upload a UAV's mission to a vehicle and verify it by reading it back."""
        UdpUrl.parse(url, field="--url")
        signing = Signing.from_hex(signing_key) if signing_key is not None else None
        loaded = Plan.load(plan)
        try:
            missions = mission_for_uav(loaded, uav)
        except ConfigError as exc:
            raise ConfigError(str(exc).split(": ", 1)[-1], field="--uav") from None
        # what REST uploads: the plan's fence and rally points, where its scenario includes them
        fence_plan = missions.fence if fence and missions.fence else None
        rally_plan = missions.rally if rally and missions.rally else None
        target = VehicleTarget(
            uav=uav,
            url=url,
            system_id=system_id,
            mission=missions.mission,
            fence=fence_plan,
            rally=rally_plan,
        )
        plans = [p for p in (missions.mission, fence_plan, rally_plan) if p is not None]
        deadline_s = timeout if timeout is not None else sum(15.0 + len(p) for p in plans)
        options = ClientOptions(signing=signing, deadline_s=deadline_s)
        report = asyncio.run(_bounded(target, options, deadline_s))
        typer.echo(f"UAV {uav} -> system {system_id} at {url}")
        for result in report.results:
            typer.echo("  " + _line(result))
        for asked, sent, kind, setting in (
            (fence, fence_plan, "FENCE", "include_fence"),
            (rally, rally_plan, "RALLY", "include_rally"),
        ):
            if not asked:
                typer.echo(f"  {kind}: not sent (--no-{kind.lower()})")
            elif sent is None:
                typer.echo(
                    f"  {kind}: none in the plan (its scenario's mission.{setting} is false)"
                )
        if report.accepted:
            return
        failed = next((r for r in report.results if not r.accepted), None)
        error = report.error or (failed.error if failed is not None else None)
        if error is None:  # pragma: no cover - a not-accepted report always carries an error
            error = MavlinkError("upload not accepted")
        if isinstance(error, MissionTimeout) and len(plans) > 1:
            raise MissionTimeout(
                f"{error} (its share of the command's {deadline_s:.1f} s deadline)"
            ) from None
        raise error


__all__ = ["register"]
