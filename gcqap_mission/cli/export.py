"""``gcqap-mission export``: a plan's missions as QGroundControl .plan, QGC WPL 110, GeoJSON or
KML."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from gcqap_mission.errors import ConfigError, LimitViolation
from gcqap_mission.mission.convert import UavMission, mission_for_uav, plan_to_missions
from gcqap_mission.mission.geojson import missions_geojson, place_features, write_geojson
from gcqap_mission.mission.kml import geojson_to_kml
from gcqap_mission.mission.qgc_plan import FIRMWARE_ARDUPILOT, FIRMWARE_PX4, write_qgc_plan
from gcqap_mission.mission.wpl import write_wpl
from gcqap_mission.planner import Plan

HELP = """Write a plan's missions in a ground-station format.

qgc-plan (QGroundControl .plan: mission, geofence, rally points) and wpl (QGC WPL 110, mission
items only) hold one UAV per file, as ground stations expect: with --uav I the file is OUTPUT;
without --uav one file per UAV is written, OUTPUT with "_uav<I>" before its suffix (out.plan ->
out_uav0.plan, out_uav1.plan, ...). geojson holds the area, the no-fly zones, the users (with
priority), then the trajectories, waypoints, fence and rally points of every UAV in one file, or of
UAV I with --uav I; kml holds the same features as KML 2.2 placemarks.

With --autopilot ardupilot, WPL files start with ArduPilot's home line (item 0) and .plan files
say firmwareType ArduPilot; the default (px4) writes the items exactly as planned.
"""


class FormatOpt(StrEnum):
    qgc_plan = "qgc-plan"
    wpl = "wpl"
    geojson = "geojson"
    kml = "kml"


class AutopilotOpt(StrEnum):
    px4 = "px4"
    ardupilot = "ardupilot"


def per_uav_path(output: Path, uav: int) -> Path:
    """``out.plan`` -> ``out_uav3.plan``."""
    return output.with_name(f"{output.stem}_uav{uav}{output.suffix}")


def _missions(
    plan: Plan, uav: int | None, speed_m_s: float | None, accel_m_s2: float | None
) -> tuple[UavMission, ...]:
    try:
        if uav is None:
            return plan_to_missions(plan, speed_m_s=speed_m_s, max_accel_m_s2=accel_m_s2)
        return (mission_for_uav(plan, uav, speed_m_s=speed_m_s, max_accel_m_s2=accel_m_s2),)
    except ConfigError as exc:
        option = {"uav": "--uav", "speed_m_s": "--speed", "max_accel_m_s2": "--accel"}.get(
            exc.field or "", exc.field
        )
        raise ConfigError(str(exc).split(": ", 1)[-1], field=option) from None
    except LimitViolation as exc:
        raise LimitViolation(
            f"the plan's mission breaks the flight limits: {exc}", seq=exc.seq, reason=exc.reason
        ) from None


def register(app: typer.Typer) -> None:
    @app.command("export", help=HELP)
    def export_cmd(
        plan: Annotated[Path, typer.Option(help="plan JSON file (from 'gcqap-mission plan')")],
        output: Annotated[Path, typer.Option(help="file to write (see above for several UAVs)")],
        fmt: Annotated[FormatOpt, typer.Option("--format", help="file format")],
        uav: Annotated[int | None, typer.Option(help="UAV index (default: every UAV)")] = None,
        speed: Annotated[
            float | None,
            typer.Option(help="commanded ground speed [m/s] (default: the scenario's v_max)"),
        ] = None,
        accel: Annotated[
            float | None,
            typer.Option(
                help="vehicle horizontal acceleration [m/s^2] for leg times, e.g. 3 (PX4 "
                "MPC_ACC_HOR); default: the commanded speed is reached at once"
            ),
        ] = None,
        autopilot: Annotated[
            AutopilotOpt, typer.Option(help="home-item convention of the target autopilot")
        ] = AutopilotOpt.px4,
    ) -> None:
        if not plan.is_file():
            raise ConfigError(f"no plan file at {plan}", field="--plan")
        p = Plan.load(plan)
        if uav is not None and uav not in {int(t.uav) for t in p.trajectories}:
            have = ", ".join(str(int(t.uav)) for t in p.trajectories)
            raise ConfigError(f"the plan has no UAV {uav} (it has {have})", field="--uav")
        missions = _missions(p, uav, speed, accel)
        written: list[Path] = []
        try:
            if fmt in (FormatOpt.geojson, FormatOpt.kml):
                place = place_features(p.scenario, user_xy_m=p.user_xy_m, is_priority=p.is_priority)
                props = {"scheme": p.scheme, "seed": p.seed}
                if fmt is FormatOpt.geojson:
                    write_geojson(output, missions, properties=props, place=place)
                else:
                    data = missions_geojson(missions, properties=props, place=place)
                    output.write_text(geojson_to_kml(data))
                written.append(output)
            else:
                for m in missions:
                    path = output if uav is not None else per_uav_path(output, m.uav)
                    if fmt is FormatOpt.qgc_plan:
                        firmware = (
                            FIRMWARE_ARDUPILOT
                            if autopilot is AutopilotOpt.ardupilot
                            else FIRMWARE_PX4
                        )
                        write_qgc_plan(path, m, firmware_type=firmware)
                    else:
                        home = (
                            (m.home_lat_e7, m.home_lon_e7, m.home_amsl_m)
                            if autopilot is AutopilotOpt.ardupilot
                            else None
                        )
                        write_wpl(path, m.mission, home=home)
                    written.append(path)
        except OSError as exc:
            raise ConfigError(
                f"cannot write {exc.filename}: {exc.strerror}", field="--output"
            ) from None
        for path in written:
            typer.echo(str(path))


__all__ = ["AutopilotOpt", "FormatOpt", "per_uav_path", "register"]
