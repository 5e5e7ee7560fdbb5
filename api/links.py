"""One MAVLink link per registered vehicle, kept by the service for as long as it runs.

A :class:`VehicleLink` owns one UDP socket. The library's :class:`MissionClient` runs the mission
protocol on it (uploads, downloads) and sends the ground station's HEARTBEAT; every datagram it
receives is also handed to a :class:`~api.telemetry.TelemetryCodec` (a tee on the transport),
which keeps the vehicle's :class:`VehicleState`: heartbeat age, link up/lost, armed, flight mode,
position, mission current and reached items, STATUSTEXT, the plan ids it reports. Commands
(COMMAND_LONG) go out on the same socket and wait for their COMMAND_ACK.

A watchdog marks the link lost when no HEARTBEAT came for ``link_timeout_s`` and regained on the
next one; every change is told to the listener (the service's event stream).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from api import telemetry as tm
from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import Signing
from gcqap_mission.mavlink.transport import UdpTransport

_log = logging.getLogger(__name__)

#: (vehicle id, event name, data) -> None
LinkListener = Callable[[str, str, dict[str, Any]], None]


def _utc() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


@dataclass(slots=True)
class Position:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    ground_speed_m_s: float
    time: dt.datetime
    boot_s: float  # the vehicle's clock (time_boot_ms): simulated vehicles run it accelerated
    received_s: float  # our monotonic clock at receipt


@dataclass(slots=True)
class VehicleState:
    """What the service knows of a vehicle, from its telemetry (None: not heard yet)."""

    link: str = "connecting"  # connecting | up | lost
    link_since: dt.datetime = field(default_factory=lambda: _utc())  # when ``link`` last changed
    last_heartbeat: dt.datetime | None = None
    last_heartbeat_s: float | None = None  # monotonic
    armed: bool | None = None
    mode: str | None = None
    system_status: int | None = None
    landed_state: str | None = None
    position: Position | None = None
    mission_seq: int | None = None
    mission_total: int | None = None
    mission_state: int | None = None
    reported_ids: dict[str, int] | None = None  # mission / fence / rally plan ids, if reported
    reported_at_s: float | None = None  # monotonic time of the last MISSION_CURRENT
    reached: list[tuple[int, dt.datetime, float | None]] = field(default_factory=list)
    statustext: deque[tuple[dt.datetime, int, str]] = field(
        default_factory=lambda: deque(maxlen=20)
    )
    recent: deque[Position] = field(default_factory=lambda: deque(maxlen=30))

    def vehicle_time_s(self, now_s: float | None = None) -> float | None:
        """The vehicle's clock now, from the newest position's time_boot_ms advanced at the rate
        the vehicle's clock ran over the last positions (a simulation may run it faster)."""
        if not self.recent:
            return None
        first, last = self.recent[0], self.recent[-1]
        span = last.received_s - first.received_s
        rate = (last.boot_s - first.boot_s) / span if span > 0.2 else 1.0
        now = time.monotonic() if now_s is None else now_s
        return last.boot_s + max(0.0, now - last.received_s) * max(rate, 0.0)

    @property
    def link_since_text(self) -> str:
        """When ``link`` last changed, as the service writes times: ISO 8601, ms, ``Z``."""
        return self.link_since.isoformat(timespec="milliseconds").replace("+00:00", "Z")

    def heartbeat_age_s(self, now_s: float | None = None) -> float | None:
        if self.last_heartbeat_s is None:
            return None
        return (time.monotonic() if now_s is None else now_s) - self.last_heartbeat_s


@dataclass(frozen=True, slots=True)
class CommandResult:
    command: int
    accepted: bool
    result: str  # accepted, denied, unsupported, ..., or "timeout"


class _TeeTransport:
    def __init__(self, inner: UdpTransport, on_datagram: Callable[[bytes], None]) -> None:
        self.inner = inner
        self.on_datagram = on_datagram

    def send(self, data: bytes) -> None:
        self.inner.send(data)

    async def recv(self) -> bytes:
        data = await self.inner.recv()
        try:
            self.on_datagram(data)
        except Exception:
            _log.exception("telemetry of a datagram failed")
        return data

    def close(self) -> None:
        self.inner.close()


class VehicleLink:
    """The link to one vehicle (open with :meth:`open`, close with :meth:`close`)."""

    def __init__(
        self,
        vehicle_id: str,
        url: str,
        system_id: int,
        *,
        signing_key: bytes | None,
        link_timeout_s: float,
        upload_timeout_s: float,
        listener: LinkListener | None = None,
    ) -> None:
        self.vehicle_id, self.url, self.system_id = vehicle_id, url, system_id
        self.state = VehicleState()
        self.link_timeout_s = link_timeout_s
        self._listener = listener
        self._codec = tm.TelemetryCodec(key=signing_key)
        signing = None if signing_key is None else Signing(key=signing_key, link_id=0)
        self._options = ClientOptions(signing=signing, deadline_s=upload_timeout_s)
        self.client: MissionClient | None = None
        self._transport: _TeeTransport | None = None
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._watchdog: asyncio.Task[None] | None = None
        self._position_listeners: list[Callable[[Position], None]] = []

    # --- lifecycle -----------------------------------------------------------------------------
    async def open(self) -> None:
        inner = await UdpTransport.open(self.url)
        self.state.link_since = _utc()  # connecting from now on
        self._transport = _TeeTransport(inner, self._on_datagram)
        self.client = MissionClient(
            self._transport,  # type: ignore[arg-type]
            target_system=self.system_id,
            options=self._options,
        )
        self.client.start()
        self._watchdog = asyncio.create_task(self._watch(), name=f"link-{self.vehicle_id}")

    async def close(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watchdog
        if self.client is not None:
            await self.client.aclose()
        for fut in self._acks.values():
            fut.cancel()

    def _emit(self, event: str, data: dict[str, Any]) -> None:
        if self._listener is not None:
            try:
                self._listener(self.vehicle_id, event, data)
            except Exception:
                _log.exception("link listener failed")

    async def _watch(self) -> None:
        while True:
            await asyncio.sleep(min(0.2, self.link_timeout_s / 4))
            age = self.state.heartbeat_age_s()
            if self.state.link == "up" and age is not None and age > self.link_timeout_s:
                self.state.link, self.state.link_since = "lost", _utc()
                self._emit("link_lost", {"heartbeat_age_s": round(age, 3)})

    # --- telemetry -----------------------------------------------------------------------------
    def on_position(self, callback: Callable[[Position], None]) -> Callable[[], None]:
        """Call ``callback`` with every new position; returns the function that stops it."""
        self._position_listeners.append(callback)
        return lambda: self._position_listeners.remove(callback)

    def _on_datagram(self, data: bytes) -> None:
        for msg in self._codec.parse(data):
            if msg.src_system != self.system_id or msg.src_component != tm.AUTOPILOT_COMPONENT:
                continue
            self._on_message(msg)

    def _on_message(self, msg: tm.Message) -> None:  # noqa: C901 - one branch per message
        s = self.state
        f = msg.fields
        if msg.msgid == tm.HEARTBEAT:
            custom_mode, _type, _autopilot, base_mode, status, _version = f
            armed = bool(int(base_mode) & tm.MAV_MODE_FLAG_SAFETY_ARMED)  # type: ignore[call-overload]
            mode = tm.mode_name(int(custom_mode))  # type: ignore[call-overload]
            changed: dict[str, Any] = {}
            if armed != s.armed:
                changed["armed"] = armed
            if mode != s.mode:
                changed["mode"] = mode
            s.armed, s.mode, s.system_status = armed, mode, int(status)  # type: ignore[call-overload]
            s.last_heartbeat, s.last_heartbeat_s = _utc(), time.monotonic()
            if s.link != "up":
                previous = s.link
                s.link, s.link_since = "up", _utc()
                self._emit("link_up" if previous == "connecting" else "link_regained", {})
            if changed:
                self._emit("state", changed)
        elif msg.msgid == tm.GLOBAL_POSITION_INT:
            boot_ms, lat, lon, alt, rel, vx, vy, _vz, _hdg = f
            pos = Position(
                lat_deg=int(lat) * 1e-7,  # type: ignore[call-overload]
                lon_deg=int(lon) * 1e-7,  # type: ignore[call-overload]
                alt_amsl_m=int(alt) / 1000.0,  # type: ignore[call-overload]
                relative_alt_m=int(rel) / 1000.0,  # type: ignore[call-overload]
                ground_speed_m_s=math.hypot(int(vx), int(vy)) / 100.0,  # type: ignore[call-overload]
                time=_utc(),
                boot_s=int(boot_ms) / 1000.0,  # type: ignore[call-overload]
                received_s=time.monotonic(),
            )
            if s.recent and pos.boot_s < s.recent[-1].boot_s:
                s.recent.clear()  # the vehicle rebooted
            s.position = pos
            s.recent.append(pos)
            for cb in list(self._position_listeners):
                cb(pos)
        elif msg.msgid == tm.MISSION_CURRENT:
            seq, total, state, _mode, mission_id, fence_id, rally_id = (int(x) for x in f)  # type: ignore[call-overload]
            if total == tm.NO_MISSION_TOTAL:
                total = 0  # the vehicle holds no mission: none of its items, not 65535 of them
            if seq != s.mission_seq:
                self._emit("mission_current", {"seq": seq, "total": total})
            s.mission_seq, s.mission_total, s.mission_state = seq, total, state
            s.reported_at_s = time.monotonic()
            if mission_id or fence_id or rally_id:
                s.reported_ids = {"mission": mission_id, "fence": fence_id, "rally": rally_id}
            else:
                s.reported_ids = None
        elif msg.msgid == tm.MISSION_ITEM_REACHED:
            seq = int(f[0])  # type: ignore[call-overload]
            s.reached.append((seq, _utc(), s.vehicle_time_s()))
            self._emit("item_reached", {"seq": seq})
        elif msg.msgid == tm.STATUSTEXT:
            severity, raw = int(f[0]), bytes(f[1])  # type: ignore[call-overload, arg-type]
            text = raw.split(b"\x00", 1)[0].decode("utf-8", "replace")
            s.statustext.append((_utc(), severity, text))
            self._emit("statustext", {"severity": severity, "text": text})
        elif msg.msgid == tm.EXTENDED_SYS_STATE:
            landed = tm.LANDED_STATES.get(int(f[1]), "undefined")  # type: ignore[call-overload]
            if landed != s.landed_state:
                s.landed_state = landed
                self._emit("state", {"landed_state": landed})
        elif msg.msgid == tm.COMMAND_ACK:
            command, result = int(f[0]), int(f[1])  # type: ignore[call-overload]
            fut = self._acks.get(command)
            if fut is not None and not fut.done() and result != 5:  # 5: in progress
                fut.set_result(result)

    # --- commands ------------------------------------------------------------------------------
    async def command(
        self, command: int, params: tuple[float, ...] = (), *, timeout_s: float = 1.0,
        attempts: int = 3,
    ) -> CommandResult:  # fmt: skip
        """Send COMMAND_LONG and wait for its COMMAND_ACK (resent with confirmation + 1)."""
        if self._transport is None:
            return CommandResult(command, False, "link closed")
        loop = asyncio.get_running_loop()
        for confirmation in range(attempts):
            fut: asyncio.Future[int] = loop.create_future()
            self._acks[command] = fut
            try:
                self._transport.send(
                    self._codec.command_long(
                        self.system_id, command, params, confirmation=confirmation
                    )
                )
            except OSError as exc:
                return CommandResult(command, False, f"send failed: {exc}")
            try:
                result = await asyncio.wait_for(fut, timeout_s)
            except TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
            name = tm.MAV_RESULTS.get(result, str(result))
            return CommandResult(command, result == 0, name)
        return CommandResult(command, False, "timeout")

    async def set_mode(self, sub_mode: str) -> CommandResult:
        return await self.command(
            tm.MAV_CMD_DO_SET_MODE,
            (float(tm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(tm.PX4_AUTO),
             float(tm.PX4_SUB_OF[sub_mode])),
        )  # fmt: skip


__all__ = ["CommandResult", "LinkListener", "Position", "VehicleLink", "VehicleState"]
