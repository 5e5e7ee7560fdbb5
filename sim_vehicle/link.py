"""One vehicle on the wire: an asyncio UDP endpoint on 127.0.0.1:PORT around a SimAutopilot.

The endpoint replies to whoever talks to it: it remembers the address each ground station
(sysid, compid) last wrote from, sends addressed messages there, and sends broadcasts (HEARTBEAT,
telemetry) to every address heard from in the last :data:`PEER_TIMEOUT_S`. Before anyone has
talked to it, it sends nothing. Messages whose ``target_system`` is neither the vehicle's nor 0, or
whose ``target_component`` is neither 1 nor 0, are ignored (a MAVSDK instance sends everything to
every vehicle). Each message goes out in its own datagram, encoded with the link's own
``mav2.MAVLink`` (component 1; signed when a key is set).

Incoming frames are checked by the library's :class:`~gcqap_mission.mavlink.signing.SignatureGuard`
when signing is on,
then decoded by a second, key-less ``mav2.MAVLink`` (so pymavlink's own signature check, which can
be blocked by forgeries, never runs). The outgoing signing timestamp follows the wall clock (it is
raised to it before every frame, never lowered).

With ``config.state_path`` set, the vehicle restores its plans and the signing streams' last
timestamps at start and writes them back (atomically): on every plan change (before its ACK is
sent), *before* acting on
a signed frame that can change state (anything but heartbeats and the read-only or in-upload
mission messages, so a captured command is a replay after any restart, even a kill), at most once
a second for the rest, and on close. Faults (loss, duplication, reordering, delay) are applied to
datagrams in both directions by :class:`~sim_vehicle.faults.FaultInjector`.

The link does not run a timer of its own: the fleet calls :meth:`VehicleLink.tick` for all its
vehicles from one loop, which is what lets one process hold many vehicles.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, cast

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import LinkError
from gcqap_mission.mavlink.codec import message_id, pack_frame, split_frames
from gcqap_mission.mavlink.signing import SignatureGuard, signing_timestamp_at
from gcqap_mission.mission.items import MissionItem
from sim_vehicle.autopilot import COMPONENT_ID, SimAutopilot
from sim_vehicle.config import VehicleConfig
from sim_vehicle.faults import Fate, FaultInjector, injectors
from sim_vehicle.mission_server import Peer
from sim_vehicle.store import VehicleState, load_state, save_state
from sim_vehicle.vehicle import FlightMode, LogEntry, MissionState, Position

logger = logging.getLogger(__name__)

HOST = "127.0.0.1"
PEER_TIMEOUT_S = 30.0
REORDER_MAX_HOLD_S = 0.05  # a held datagram goes anyway after this long

Address = tuple[str, int]

#: Signed messages whose replay after a restart cannot change anything: their streams' timestamps
#: are persisted at most once a second; any other accepted signed message is persisted first.
_REPLAY_HARMLESS = frozenset(
    {
        mav2.MAVLINK_MSG_ID_HEARTBEAT,
        mav2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mav2.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mav2.MAVLINK_MSG_ID_MISSION_REQUEST,
        mav2.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mav2.MAVLINK_MSG_ID_MISSION_ITEM,
        mav2.MAVLINK_MSG_ID_MISSION_ACK,
    }
)
STATE_SAVE_PERIOD_S = 1.0


def _frame_msgid(frame: bytes) -> int:
    if frame[0] == mav2.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


class _Direction:
    """Carries out fault fates for one direction of one link."""

    def __init__(self, injector: FaultInjector, deliver: Callable[[bytes, Address], None]) -> None:
        self.injector = injector
        self._deliver = deliver
        self._held: list[tuple[bytes, Address]] = []
        self._timers: set[asyncio.TimerHandle] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self.enabled = True
        self.closed = False

    def close(self) -> None:
        """Drop every datagram still held or delayed: they die with the link."""
        self.closed = True
        self._held.clear()
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()

    def push(self, data: bytes, addr: Address) -> None:
        if self.closed:
            return
        if not (self.enabled and self.injector.active):
            self._deliver(data, addr)
            return
        fate: Fate = self.injector.decide()
        if fate.copies == 0:
            return
        loop = self._loop or asyncio.get_running_loop()
        self._loop = loop
        for _ in range(fate.copies):
            if fate.hold:
                self._held.append((data, addr))
                self._later(loop, REORDER_MAX_HOLD_S, self._flush)
            elif fate.delay_s > 0:
                self._later(loop, fate.delay_s, self._deliver_then_flush, data, addr)
            else:
                self._deliver_then_flush(data, addr)

    def _later(
        self, loop: asyncio.AbstractEventLoop, delay_s: float, fn: Callable[..., None], *args: Any
    ) -> None:
        timer: asyncio.TimerHandle | None = None

        def fire() -> None:
            self._timers.discard(timer)
            fn(*args)

        timer = loop.call_later(delay_s, fire)
        self._timers.add(timer)

    def _deliver_then_flush(self, data: bytes, addr: Address) -> None:
        if self.closed:
            return
        self._deliver(data, addr)
        self._flush()

    def _flush(self) -> None:
        held, self._held = self._held, []
        for data, addr in held:
            if self.closed:
                return
            self._deliver(data, addr)


class VehicleLink(asyncio.DatagramProtocol):
    """A simulated vehicle listening on ``127.0.0.1:port``.

    Args:
        config: The vehicle's settings.
        port: UDP port to bind (0: any free port; see :attr:`port` after :meth:`open`).
        first_plan_id: Plan id of the first accepted plan.
        clock: Monotonic clock in seconds (injected for tests).
        wall_clock: Unix time in seconds, for signing timestamps (injected for tests).
    """

    def __init__(
        self,
        config: VehicleConfig,
        *,
        port: int = 0,
        first_plan_id: int = 1,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self._requested_port = port
        self._clock = clock
        self._wall_clock = wall_clock
        self.autopilot = SimAutopilot(config, now_s=clock(), first_plan_id=first_plan_id)
        self._transport: asyncio.DatagramTransport | None = None
        self._peers: dict[Peer, Address] = {}
        self._addresses: dict[Address, float] = {}  # address -> last heard (monotonic s)
        self._last_addr: Address | None = None
        self._tx = mav2.MAVLink(None, srcSystem=config.sysid, srcComponent=COMPONENT_ID)
        self._rx = mav2.MAVLink(None)
        self._guard: SignatureGuard | None = None
        if config.signing_key is not None:
            self._tx.signing.secret_key = config.signing_key
            self._tx.signing.sign_outgoing = True
            self._tx.signing.link_id = config.signing_link_id
            self._tx.signing.timestamp = signing_timestamp_at(wall_clock())
            self._guard = SignatureGuard(
                config.signing_key,
                allow_ids=frozenset(message_id(n) for n in config.allow_unsigned),
                wall_clock=wall_clock,
            )
        self._saved_version = 0
        self._saved_at = -float("inf")
        self._dead = False  # closed or killed: handles and writes nothing more
        if config.state_path is not None:
            self._restore(load_state(config.state_path))
            # Persist every accepted plan change before its ACK goes out (as autopilots do).
            on_changed = self.autopilot.mission.on_plan_changed

            def changed_then_save(mission_type: int) -> None:
                if on_changed is not None:
                    on_changed(mission_type)
                self.save_state()

            self.autopilot.mission.on_plan_changed = changed_then_save
        rx_faults, tx_faults = injectors(
            seed=config.fault_seed,
            loss_in=config.loss_in,
            loss_out=config.loss_out,
            duplicate=config.duplicate,
            reorder=config.reorder,
            delay=config.delay,
            delay_s=config.delay_s,
        )
        self._in = _Direction(rx_faults, self._handle_datagram)
        self._out = _Direction(tx_faults, self._sendto)
        self.stats: Counter[str] = Counter()

    # ---- lifecycle -------------------------------------------------------------------------------

    async def open(self) -> None:
        """Bind the UDP socket (raises LinkError when the port is taken)."""
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: self, local_addr=(HOST, self._requested_port)
            )
        except OSError as exc:
            raise LinkError(f"cannot bind udp {HOST}:{self._requested_port}: {exc}") from exc
        self._transport = cast(asyncio.DatagramTransport, transport)

    def close(self) -> None:
        """Stop cleanly: drop what the fault queues still hold, close the socket, save the state."""
        self._in.close()
        self._out.close()
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        self.save_state()
        self._dead = True

    def abort(self) -> None:
        """Die like a killed process: close the socket, handle nothing more, write nothing more
        (datagrams still held back by the delay or reorder faults die with the vehicle)."""
        self._dead = True
        self._in.close()
        self._out.close()
        if self._transport is not None:
            self._transport.abort()
            self._transport = None

    def set_faults(self, enabled: bool) -> None:
        """Switch the configured link faults on or off (e.g. to read a plan back cleanly)."""
        self._in.enabled = self._out.enabled = enabled

    # ---- persistence -----------------------------------------------------------------------------

    def _restore(self, state: VehicleState) -> None:
        for kind, (plan_id, items) in state.plans.items():
            self.autopilot.mission.restore(kind, items, plan_id)
        if state.next_plan_id:
            self.autopilot.mission.next_plan_id = state.next_plan_id
        if self._guard is not None and state.signing_streams:
            self._guard.restore_streams(state.signing_streams)
            self._saved_version = self._guard.version
            if self._tx.signing.timestamp <= max(state.signing_streams.values()):
                # Our own stream too must never go back, even if the clock did.
                self._tx.signing.timestamp = max(state.signing_streams.values()) + 1

    def save_state(self) -> None:
        """Write plans and signing streams to ``config.state_path`` (no-op without one)."""
        path = self.config.state_path
        if path is None or self._dead:
            return
        mission = self.autopilot.mission
        plans = {
            kind: (mission.plan_id(kind), mission.plan(kind))
            for kind in (0, 1, 2)
            if mission.plan(kind)
        }
        streams = self._guard.export_streams() if self._guard is not None else {}
        save_state(
            path,
            VehicleState(plans=plans, next_plan_id=mission.next_plan_id, signing_streams=streams),
        )
        self._saved_version = self._guard.version if self._guard is not None else 0
        self._saved_at = self._clock()
        self.stats["state_saves"] += 1

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable after a GCS went away: normal on loopback.
        self.stats["socket_errors"] += 1

    @property
    def port(self) -> int:
        """The bound UDP port."""
        if self._transport is None:
            return self._requested_port
        return int(self._transport.get_extra_info("sockname")[1])

    @property
    def sysid(self) -> int:
        return self.config.sysid

    @property
    def url(self) -> str:
        """MAVSDK connection URL for a ground station talking to this vehicle."""
        return f"udpout://{HOST}:{self.port}"

    @property
    def pymavlink_url(self) -> str:
        """pymavlink / MAVProxy connection string."""
        return f"udpout:{HOST}:{self.port}"

    # ---- state accessors (safe to read from another thread: tuples replaced whole) ---------------

    def plan(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored plan of ``mission_type`` (MISSION, FENCE or RALLY)."""
        return self.autopilot.plan(mission_type)

    def plan_id(self, mission_type: int) -> int:
        """The plan id (opaque_id) of the stored plan of ``mission_type``; 0 when empty."""
        return self.autopilot.plan_id(mission_type)

    @property
    def armed(self) -> bool:
        return self.autopilot.vehicle.armed

    @property
    def mode(self) -> FlightMode:
        return self.autopilot.vehicle.mode

    @property
    def position(self) -> Position:
        return self.autopilot.vehicle.position

    @property
    def current_seq(self) -> int:
        return self.autopilot.vehicle.current_seq

    @property
    def mission_state(self) -> MissionState:
        return self.autopilot.vehicle.mission_state

    @property
    def flight_log(self) -> tuple[LogEntry, ...]:
        return self.autopilot.vehicle.flight_log

    @property
    def signing_counts(self) -> dict[str, int]:
        """Verdicts of the signature guard so far (empty when signing is off)."""
        return {} if self._guard is None else {v.value: n for v, n in self._guard.counts.items()}

    # ---- I/O -------------------------------------------------------------------------------------

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.stats["rx_datagrams"] += 1
        self._in.push(data, (addr[0], addr[1]))

    def tick(self, now_s: float | None = None) -> None:
        """Advance the autopilot and send what is due (called by the fleet loop)."""
        now = self._clock() if now_s is None else now_s
        out = self.autopilot.tick(now)
        if out:
            self._send_all(out)
        if (
            self.config.state_path is not None
            and self._guard is not None
            and self._guard.version != self._saved_version
            and now - self._saved_at >= STATE_SAVE_PERIOD_S
        ):
            self.save_state()

    def _handle_datagram(self, data: bytes, addr: Address) -> None:
        if self._dead:
            return
        now = self._clock()
        for frame in split_frames(data):
            if self._guard is not None:
                if not self._guard.check(frame).accepted:
                    self.stats["rx_rejected"] += 1
                    continue
                if (
                    self.config.state_path is not None
                    and self._guard.version != self._saved_version
                    and _frame_msgid(frame) not in _REPLAY_HARMLESS
                ):
                    self.save_state()  # write-ahead: a replay after any restart stays a replay
            try:
                msg = self._rx.decode(bytearray(frame))
            except mav2.MAVError:
                self.stats["rx_bad"] += 1
                continue
            self._dispatch(msg, addr, now)

    def _dispatch(self, msg: mav2.MAVLink_message, addr: Address, now: float) -> None:
        if msg.get_type() == "BAD_DATA" or msg.get_type() == "UNKNOWN":
            return
        peer = Peer(msg.get_srcSystem(), msg.get_srcComponent())
        if peer.system == self.sysid and peer.component == COMPONENT_ID:
            return  # our own echo
        self._peers[peer] = addr
        is_new = addr not in self._addresses
        self._addresses[addr] = now
        self._last_addr = addr
        if is_new:
            # Greet a new ground station at once instead of at the next 1 Hz heartbeat.
            data = self._encode(self.autopilot.heartbeat())
            self._out.push(data, addr)
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        if getattr(msg, "target_component", 0) not in (0, COMPONENT_ID):
            return
        self.stats["rx_messages"] += 1
        out = self.autopilot.receive(msg, peer=peer, now_s=now)
        if out:
            self._send_all(out)

    def _send_all(self, msgs: list[mav2.MAVLink_message]) -> None:
        if self._transport is None or self._last_addr is None:
            return
        now = self._clock()
        for addr, seen in list(self._addresses.items()):
            if now - seen > PEER_TIMEOUT_S and addr != self._last_addr:
                del self._addresses[addr]
        for msg in msgs:
            data = self._encode(msg)
            target = getattr(msg, "target_system", 0)
            if target:
                self._out.push(data, self._address_of(target, getattr(msg, "target_component", 0)))
            else:
                for addr in self._addresses:
                    self._out.push(data, addr)

    def _encode(self, msg: mav2.MAVLink_message) -> bytes:
        unix_s = self._wall_clock() if self._guard is not None else None
        return pack_frame(self._tx, msg, unix_s=unix_s)

    def _address_of(self, system: int, component: int) -> Address:
        """Where (system, component) last wrote from; else that system; else the last peer."""
        exact = self._peers.get(Peer(system, component))
        if exact is not None:
            return exact
        for peer, addr in self._peers.items():
            if peer.system == system:
                return addr
        assert self._last_addr is not None  # checked by the caller
        return self._last_addr

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is not None:
            self.stats["tx_datagrams"] += 1
            self._transport.sendto(data, addr)


__all__ = ["HOST", "VehicleLink"]
