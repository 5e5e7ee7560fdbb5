"""``gcqap-mission sim``: run N simulated vehicles in one process until interrupted.

Registered through the entry-point group ``gcqap_mission.commands`` (``sim =
"sim_vehicle.cli:register"``); ``python -m sim_vehicle`` runs the same command. Vehicle i listens on
``127.0.0.1:(base_port + i)`` with system id i + 1; ``--base-port 0`` picks free ports. Ctrl-C
(SIGINT) or SIGTERM stops the vehicles and exits with status 0. Bad input raises
:class:`~gcqap_mission.errors.ConfigError` naming the flag (the CLI turns it into exit status 2).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import signal
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from sim_vehicle.config import DEFAULT_ALLOW_UNSIGNED, VehicleConfig
from sim_vehicle.fleet import SimFleet

logger = logging.getLogger(__name__)

DEFAULT_BASE_PORT = 14540  # PX4 SITL's first vehicle port
_DEFAULT = VehicleConfig()  # the defaults of the flags, defined once there


class ParamNames(StrEnum):
    """Whose parameter names the vehicles answer with (``--param-names``, shown as choices)."""

    px4 = "px4"
    ardupilot = "ardupilot"


_DEFAULT_PARAM_NAMES = ParamNames(_DEFAULT.param_names)

# VehicleConfig field -> the flag that sets it, so errors name what the user typed.
_FLAG_OF = {
    "home": "--home",
    "speedup": "--speedup",
    "max_speed_m_s": "--max-speed",
    "cruise_speed_m_s": "--cruise-speed",
    "loss_in": "--loss",
    "loss_out": "--loss",
    "duplicate": "--duplicate",
    "reorder": "--reorder",
    "delay": "--delay",
    "delay_s": "--delay-s",
    "signing_key": "--signing-key",
    "max_items": "--max-items",
    "param_names": "--param-names",
}


def parse_home(text: str) -> tuple[float, float, float]:
    """``"LAT,LON,ALT"`` (degrees, degrees, metres AMSL) -> a tuple; ConfigError otherwise."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ConfigError(f"expected LAT,LON,ALT, got {text!r}", field="--home") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise ConfigError(f"{text!r} is not a WGS84 position", field="--home")
    return lat, lon, alt


def parse_key(text: str) -> bytes:
    """A 64-hex-digit signing key -> 32 bytes; ConfigError otherwise."""
    if len(text) != 64:
        raise ConfigError(f"needs 64 hex digits (32 bytes), got {len(text)}", field="--signing-key")
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise ConfigError("not hexadecimal", field="--signing-key") from None


def build_config(
    *,
    home: str | None,
    speedup: float,
    max_speed: float,
    cruise_speed: float,
    loss: float,
    duplicate: float,
    reorder: float,
    delay: float,
    delay_s: float,
    seed: int | None,
    signing_key: str | None,
    allow_unsigned: str,
    max_items: int,
    param_names: str = _DEFAULT.param_names,
) -> VehicleConfig:
    """The template VehicleConfig of the ``sim`` flags (errors name the flag)."""
    for flag, value in (
        ("--loss", loss),
        ("--duplicate", duplicate),
        ("--reorder", reorder),
        ("--delay", delay),
    ):
        if not 0.0 <= value <= 1.0:
            raise ConfigError(f"probability {value} not in [0, 1]", field=flag)
    lat, lon, alt = parse_home(home) if home else (None, None, None)
    names = frozenset(n.strip().upper() for n in allow_unsigned.split(",") if n.strip())
    unknown = sorted(n for n in names if not hasattr(mav2, f"MAVLINK_MSG_ID_{n}"))
    if unknown:
        raise ConfigError(f"unknown MAVLink messages {unknown}", field="--allow-unsigned")
    base = VehicleConfig()
    try:
        return dataclasses.replace(
            base,
            home_lat_deg=base.home_lat_deg if lat is None else lat,
            home_lon_deg=base.home_lon_deg if lon is None else lon,
            home_alt_m=base.home_alt_m if alt is None else alt,
            speedup=speedup,
            max_speed_m_s=max_speed,
            cruise_speed_m_s=min(cruise_speed, max_speed),
            loss_in=loss,
            loss_out=loss,
            duplicate=duplicate,
            reorder=reorder,
            delay=delay,
            delay_s=delay_s,
            fault_seed=seed,
            signing_key=parse_key(signing_key) if signing_key else None,
            allow_unsigned=names,
            max_items=max_items,
            param_names=param_names,
        )
    except ConfigError as exc:
        raise ConfigError(
            str(exc).split(": ", 1)[-1], field=_FLAG_OF.get(exc.field or "", exc.field)
        ) from None


async def serve(fleet: SimFleet) -> None:
    """Start ``fleet``, print where each vehicle listens, run until SIGINT/SIGTERM, stop."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await fleet.start()
        try:
            for i, v in enumerate(fleet.vehicles):
                typer.echo(
                    f"vehicle {i}: sysid {v.sysid} listening on udp 127.0.0.1:{v.port}"
                    f" (MAVSDK {v.url}, MAVProxy --master={v.pymavlink_url})"
                )
            typer.echo(f"{len(fleet.vehicles)} vehicle(s) running; Ctrl-C to stop")
            await stop.wait()
        finally:
            await fleet.stop()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    typer.echo("stopped")


def sim(
    vehicles: Annotated[int, typer.Option(help="Number of vehicles (sysids 1..N).")] = 1,
    base_port: Annotated[
        int, typer.Option(help="Port of vehicle 0; vehicle i uses base + i. 0: free ports.")
    ] = DEFAULT_BASE_PORT,
    home: Annotated[
        str | None, typer.Option(help="Home as LAT,LON,ALT (deg, deg, m AMSL).")
    ] = None,
    speedup: Annotated[float, typer.Option(help="Simulated seconds per wall second.")] = 1.0,
    max_speed: Annotated[
        float,
        typer.Option(
            help="Maximum horizontal speed, m/s (default: what plans command; a stock PX4 flies "
            "at most 12). Read back as MPC_XY_VEL_MAX (or WPNAV_SPEED)."
        ),
    ] = _DEFAULT.max_speed_m_s,
    cruise_speed: Annotated[
        float, typer.Option(help="Default mission speed, m/s.")
    ] = _DEFAULT.cruise_speed_m_s,
    param_names: Annotated[
        ParamNames,
        typer.Option(
            help="Answer parameter reads with PX4's names (px4: MPC_XY_VEL_MAX, MPC_ACC_HOR in "
            "m/s, m/s^2) or ArduPilot's (ardupilot: WPNAV_SPEED, WPNAV_ACCEL in cm/s, cm/s^2)."
        ),
    ] = _DEFAULT_PARAM_NAMES,
    loss: Annotated[float, typer.Option(help="Packet loss probability, each way.")] = 0.0,
    duplicate: Annotated[float, typer.Option(help="Duplication probability.")] = 0.0,
    reorder: Annotated[float, typer.Option(help="Reordering probability.")] = 0.0,
    delay: Annotated[float, typer.Option(help="Delay probability.")] = 0.0,
    delay_s: Annotated[float, typer.Option(help="Delay of delayed packets, s.")] = 0.1,
    seed: Annotated[int | None, typer.Option(help="Fault-injection seed.")] = None,
    signing_key: Annotated[
        str | None, typer.Option(help="MAVLink 2 signing key, 64 hex digits.")
    ] = None,
    allow_unsigned: Annotated[
        str, typer.Option(help="Messages accepted unsigned when signing (comma separated).")
    ] = ",".join(sorted(DEFAULT_ALLOW_UNSIGNED)),
    max_items: Annotated[int, typer.Option(help="Largest plan accepted per mission type.")] = 1000,
    state_dir: Annotated[
        Path | None,
        typer.Option(
            help="Keep each vehicle's plans and signing timestamps across restarts in "
            "DIR/vehicle-SYSID.json (created if missing)."
        ),
    ] = None,
    log_level: Annotated[str, typer.Option(help="Python logging level.")] = "WARNING",
) -> None:
    """Run simulated MAVLink vehicles (MAVSDK / MAVProxy / QGC compatible) until Ctrl-C."""
    level = logging.getLevelName(log_level.upper())
    if not isinstance(level, int):
        raise ConfigError(f"unknown level {log_level!r}", field="--log-level")
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if base_port < 0:
        raise ConfigError(f"{base_port} is negative", field="--base-port")
    config = build_config(
        home=home,
        speedup=speedup,
        max_speed=max_speed,
        cruise_speed=cruise_speed,
        loss=loss,
        duplicate=duplicate,
        reorder=reorder,
        delay=delay,
        delay_s=delay_s,
        seed=seed,
        signing_key=signing_key,
        allow_unsigned=allow_unsigned,
        max_items=max_items,
        param_names=param_names.value,
    )
    fleet_spec: int | list[VehicleConfig] = vehicles
    if state_dir is not None:
        try:
            state_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create {state_dir}: {exc}", field="--state-dir") from None
        fleet_spec = [
            dataclasses.replace(config, sysid=i + 1, state_path=state_dir / f"vehicle-{i + 1}.json")
            for i in range(max(1, min(vehicles, 255)))
        ]
        if not 1 <= vehicles <= 255:
            fleet_spec = vehicles  # let SimFleet name the bad count
    try:
        fleet = SimFleet(fleet_spec, config=config, base_port=base_port or None)
    except ConfigError as exc:
        flag = {"vehicles": "--vehicles", "base_port": "--base-port"}.get(exc.field or "")
        raise ConfigError(str(exc).split(": ", 1)[-1], field=flag or exc.field) from None
    asyncio.run(serve(fleet))


def register(app: typer.Typer) -> None:
    """Add the ``sim`` command to the gcqap-mission CLI."""
    app.command("sim")(sim)


__all__ = ["ParamNames", "build_config", "parse_home", "parse_key", "register", "serve", "sim"]
