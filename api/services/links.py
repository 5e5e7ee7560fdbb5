"""One MAVLink link per registered vehicle, kept by the service for as long as it runs.

A :class:`VehicleLink` owns one UDP socket. The library's :class:`MissionClient` runs the mission
protocol on it (uploads, downloads) and sends the ground station's HEARTBEAT; every datagram it
receives is also decoded by a second library :class:`~gcqap_mission.mavlink.codec.Codec` (a tee
on the transport; its signatures carry our own link id 1, so their timestamps never collide with
the mission client's stream) whose telemetry records keep the vehicle's :class:`VehicleState`:
heartbeat age, link up/lost, armed, flight mode, position, mission current and reached items,
STATUSTEXT, the plan ids it reports. Commands (COMMAND_LONG) go out through that codec on the same
socket and wait for their COMMAND_ACK.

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

from api.services import telemetry as tm
from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mavlink.codec import AUTOPILOT_COMPONENT_ID, Codec, Received, Signing
from gcqap_mission.mavlink.messages import (
    Command,
    ExtendedSysState,
    GlobalPosition,
    Heartbeat,
    ItemReached,
    StatusText,
)
from gcqap_mission.mavlink.protocol import CommandAck, Current
from gcqap_mission.mavlink.transport import UdpTransport
from gcqap_mission.mission.items import MavCmd, MavModeFlag, MavResult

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
        self._codec = Codec(
            signing=None if signing_key is None else Signing(key=signing_key, link_id=1)
        )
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
            self._transport,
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
        for received in self._codec.decode(data):
            if (
                received.src_system != self.system_id
                or received.src_component != AUTOPILOT_COMPONENT_ID
            ):
                continue
            self._on_message(received)

    def _on_message(self, msg: Received) -> None:  # noqa: C901 - one branch per message
        s = self.state
        event = msg.event
        if isinstance(event, Heartbeat):
            armed = bool(event.base_mode & MavModeFlag.SAFETY_ARMED)
            mode = tm.mode_name(event.custom_mode)
            changed: dict[str, Any] = {}
            if armed != s.armed:
                changed["armed"] = armed
            if mode != s.mode:
                changed["mode"] = mode
            s.armed, s.mode, s.system_status = armed, mode, event.system_status
            s.last_heartbeat, s.last_heartbeat_s = _utc(), time.monotonic()
            if s.link != "up":
                previous = s.link
                s.link, s.link_since = "up", _utc()
                self._emit("link_up" if previous == "connecting" else "link_regained", {})
            if changed:
                self._emit("state", changed)
        elif isinstance(event, GlobalPosition):
            pos = Position(
                lat_deg=event.lat_e7 * 1e-7,
                lon_deg=event.lon_e7 * 1e-7,
                alt_amsl_m=event.alt_mm / 1000.0,
                relative_alt_m=event.relative_alt_mm / 1000.0,
                ground_speed_m_s=math.hypot(event.vx_cm_s, event.vy_cm_s) / 100.0,
                time=_utc(),
                boot_s=event.time_boot_ms / 1000.0,
                received_s=time.monotonic(),
            )
            if s.recent and pos.boot_s < s.recent[-1].boot_s:
                s.recent.clear()  # the vehicle rebooted
            s.position = pos
            s.recent.append(pos)
            for cb in list(self._position_listeners):
                cb(pos)
        elif isinstance(event, Current):
            seq, total = event.seq, event.total
            if total == tm.NO_MISSION_TOTAL:
                total = 0  # the vehicle holds no mission: none of its items, not 65535 of them
            if seq != s.mission_seq:
                self._emit("mission_current", {"seq": seq, "total": total})
            s.mission_seq, s.mission_total, s.mission_state = seq, total, event.mission_state
            s.reported_at_s = time.monotonic()
            ids = {
                "mission": event.mission_id,
                "fence": event.fence_id,
                "rally": event.rally_points_id,
            }
            s.reported_ids = ids if any(ids.values()) else None
        elif isinstance(event, ItemReached):
            s.reached.append((event.seq, _utc(), s.vehicle_time_s()))
            self._emit("item_reached", {"seq": event.seq})
        elif isinstance(event, StatusText):
            s.statustext.append((_utc(), event.severity, event.text))
            self._emit("statustext", {"severity": event.severity, "text": event.text})
        elif isinstance(event, ExtendedSysState):
            landed = tm.landed_state_name(event.landed_state)
            if landed != s.landed_state:
                s.landed_state = landed
                self._emit("state", {"landed_state": landed})
        elif isinstance(event, CommandAck):
            fut = self._acks.get(event.command)
            if fut is not None and not fut.done() and event.result != MavResult.IN_PROGRESS:
                fut.set_result(event.result)

    # --- commands ------------------------------------------------------------------------------
    async def command(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        timeout_s: float = 1.0,
        attempts: int = 3,
    ) -> CommandResult:
        """Send COMMAND_LONG and wait for its COMMAND_ACK (resent with confirmation + 1)."""
        if self._transport is None:
            return CommandResult(command, False, "link closed")
        loop = asyncio.get_running_loop()
        for confirmation in range(attempts):
            fut: asyncio.Future[int] = loop.create_future()
            self._acks[command] = fut
            try:
                self._transport.send(
                    self._codec.encode(
                        Command(command=command, params=params, confirmation=confirmation),
                        target_system=self.system_id,
                        target_component=AUTOPILOT_COMPONENT_ID,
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
            return CommandResult(command, result == MavResult.ACCEPTED, tm.result_name(result))
        return CommandResult(command, False, "timeout")

    async def set_mode(self, sub_mode: str) -> CommandResult:
        base_mode = float(MavModeFlag.CUSTOM_MODE_ENABLED)
        return await self.command(
            MavCmd.DO_SET_MODE, (base_mode, float(tm.PX4_AUTO), float(tm.PX4_SUB_OF[sub_mode]))
        )


__all__ = ["CommandResult", "LinkListener", "Position", "VehicleLink", "VehicleState"]
