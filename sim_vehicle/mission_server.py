"""Vehicle side of the MAVLink mission protocol for MISSION, FENCE and RALLY, sans-IO.

:class:`MissionServer` is handed decoded pymavlink messages with the sender (:class:`Peer`) and the
time ``now_s`` and returns the messages to send (each addressed to a peer through its
``target_system`` / ``target_component``). :meth:`MissionServer.poll` drives the vehicle's own
re-requests: MAVSDK only resends an item when asked, so the vehicle re-requests the expected item
every ``item_timeout_s`` and, after ``max_retries`` re-requests without progress, cancels the
transfer with ``MAV_MISSION_OPERATION_CANCELLED``.

Behaviour (mavlink.io "Mission Protocol", PX4's two-buffer upload):

- Upload: ``MISSION_COUNT`` -> ``MISSION_REQUEST_INT(0..n-1)`` -> ``MISSION_ACK`` with a new plan id
  (``opaque_id``). A COUNT resent before the first item is answered with the request again; a
  COUNT from the same GCS after items have arrived restarts the upload. Items are taken in order only. A duplicate (seq below the expected one) is
  ignored; an item ahead of the expected one is ignored and the expected one re-requested; a seq
  beyond the count ends the transfer with ``INVALID_SEQUENCE``. Uploads are atomic: the new plan is
  kept in a separate buffer and replaces the stored one only when the last item is accepted.
  An error ACK, a cancel, an early ACK from the GCS or running out of retries leaves the stored plan
  and its plan id untouched.
- A second GCS (other sysid/compid) that starts an upload or a clear during a transfer gets
  ``DENIED``; the running transfer goes on.
- Download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT(opaque_id)``; each ``MISSION_REQUEST_INT``
  or (deprecated) ``MISSION_REQUEST`` is answered with ``MISSION_ITEM_INT`` from a snapshot taken
  at the list request, so an upload landing meanwhile cannot mix two plans in one download.
  A seq outside the plan gets ``INVALID_SEQUENCE``.
- Clear: ``MISSION_CLEAR_ALL`` (255 = all types) or an upload of count 0 -> ``ACCEPTED``; an empty
  plan has plan id 0 ("no plan"), as MISSION_CURRENT specifies.
- Error codes: ``NO_SPACE`` (count above ``max_items``), ``UNSUPPORTED`` (a command this plan type
  does not take, or mission_type 255 in an upload), ``UNSUPPORTED_FRAME``, ``INVALID_PARAM5_X`` /
  ``INVALID_PARAM6_Y`` (latitude / longitude out of range), ``INVALID_PARAM1`` (a fence polygon
  whose vertex count is inconsistent), ``INVALID_SEQUENCE``, ``DENIED``, ``OPERATION_CANCELLED``.

Legacy ``MISSION_ITEM`` uploads (float lat/lon, e.g. from MAVProxy) are stored as
``MISSION_ITEM_INT`` would carry them (degrees * 1e7, rounded).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.codec import MissionAckMsg, MissionCountMsg, item_to_message
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionResult, MissionType

logger = logging.getLogger(__name__)

PLAN_TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)

_GLOBAL_FRAMES = frozenset(
    {
        MavFrame.GLOBAL,
        MavFrame.GLOBAL_RELATIVE_ALT,
        MavFrame.GLOBAL_INT,
        MavFrame.GLOBAL_RELATIVE_ALT_INT,
    }
)

#: Frames each plan type takes. MAV_FRAME_MISSION (2) is what GCSs use for DO_ commands.
SUPPORTED_FRAMES: dict[int, frozenset[int]] = {
    MissionType.MISSION: _GLOBAL_FRAMES | {MavFrame.MISSION},
    MissionType.FENCE: _GLOBAL_FRAMES,
    MissionType.RALLY: _GLOBAL_FRAMES,
}

#: Commands each plan type takes. The vehicle flies 16, 19, 20, 21, 22 and 178 (see vehicle.py);
#: the other MISSION commands are common PX4 mission commands it accepts and skips in flight.
SUPPORTED_COMMANDS: dict[int, frozenset[int]] = {
    MissionType.MISSION: frozenset(
        {
            *(int(c) for c in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME)),
            int(MavCmd.NAV_RETURN_TO_LAUNCH),
            int(MavCmd.NAV_LAND),
            int(MavCmd.NAV_TAKEOFF),
            int(MavCmd.DO_CHANGE_SPEED),
            int(MavCmd.DO_FENCE_ENABLE),
            17,  # NAV_LOITER_UNLIM
            18,  # NAV_LOITER_TURNS
            93,  # NAV_DELAY
            112,  # CONDITION_DELAY
            115,  # CONDITION_YAW
            177,  # DO_JUMP
            183,  # DO_SET_SERVO
            189,  # DO_LAND_START
            195,  # DO_SET_ROI_LOCATION
            197,  # DO_SET_ROI_NONE
            205,  # DO_MOUNT_CONTROL
            206,  # DO_SET_CAM_TRIGG_DIST
            2000,  # IMAGE_START_CAPTURE
            2001,  # IMAGE_STOP_CAPTURE
        }
    ),
    MissionType.FENCE: frozenset(
        int(c)
        for c in (
            MavCmd.NAV_FENCE_RETURN_POINT,
            MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
            MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
        )
    ),
    MissionType.RALLY: frozenset({int(MavCmd.NAV_RALLY_POINT)}),
}

_POLYGON_CMDS = frozenset(
    {MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
)


class Peer(NamedTuple):
    """The sender of a message: MAVLink system and component id."""

    system: int
    component: int


@dataclass(kw_only=True)
class _Upload:
    peer: Peer
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    retries: int = 0
    deadline_s: float = 0.0


@dataclass(frozen=True, slots=True)
class StoredPlan:
    """One accepted plan: its items and plan id (0 = empty plan)."""

    items: tuple[MissionItem, ...] = ()
    plan_id: int = 0


@dataclass(kw_only=True)
class MissionServer:
    """The vehicle-side mission protocol state machine (one per vehicle).

    Attributes:
        max_items: Largest plan (per type) accepted; a bigger count gets NO_SPACE.
        item_timeout_s: Re-request interval while items are being requested (spec: 250 ms).
        max_retries: Re-requests of one item without progress before the upload is cancelled
            (spec: at most 5).
        download_timeout_s: A download snapshot is dropped after this long without a request.
        final_ack_repeats: The final ACK of an upload is repeated this many times, every
            ``item_timeout_s``, until the GCS sends anything (a lost final ACK fails MAVSDK).
        first_plan_id: Plan id given to the first accepted plan; later ones count up (mod 2**32,
            skipping 0). Pass a random value so a restarted vehicle does not repeat ids.
        on_plan_changed: Called with the mission type after an accepted upload or clear.
    """

    max_items: int = 1000
    item_timeout_s: float = 0.25
    max_retries: int = 5
    download_timeout_s: float = 5.0
    first_plan_id: int = 1
    final_ack_repeats: int = 3
    on_plan_changed: Callable[[int], None] | None = None
    _plans: dict[int, StoredPlan] = field(init=False)
    _upload: _Upload | None = field(init=False, default=None)
    _snapshots: dict[tuple[Peer, int], tuple[StoredPlan, float]] = field(init=False)
    _next_plan_id: int = field(init=False)
    _last_done: tuple[Peer, int, int, mav2.MAVLink_message] | None = field(init=False, default=None)
    _final_ack: tuple[Peer, mav2.MAVLink_message, float, int] | None = field(
        init=False, default=None
    )

    def __post_init__(self) -> None:
        self._plans = {int(t): StoredPlan() for t in PLAN_TYPES}
        self._snapshots = {}
        self._next_plan_id = self.first_plan_id & 0xFFFFFFFF or 1

    # ---- state readers -------------------------------------------------------------------------

    def plan(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored plan of ``mission_type`` (a tuple, replaced whole on each accepted change)."""
        return self._plans[int(mission_type)].items

    def plan_id(self, mission_type: int) -> int:
        """The plan id of the stored plan of ``mission_type`` (0 when empty)."""
        return self._plans[int(mission_type)].plan_id

    @property
    def busy(self) -> bool:
        """Whether an upload is in progress."""
        return self._upload is not None

    def set_plan(self, mission_type: int, items: Sequence[MissionItem]) -> int:
        """Store a plan directly (tests, start-up plans); returns its new plan id."""
        return self._commit(int(mission_type), tuple(items))

    def restore(self, mission_type: int, items: Sequence[MissionItem], plan_id: int) -> None:
        """Put back a plan held before a restart, with its plan id (no new id is drawn)."""
        self._plans[int(mission_type)] = StoredPlan(tuple(items), plan_id if items else 0)
        if self.on_plan_changed is not None:
            self.on_plan_changed(int(mission_type))

    @property
    def next_plan_id(self) -> int:
        """The plan id the next accepted non-empty plan gets."""
        return self._next_plan_id

    @next_plan_id.setter
    def next_plan_id(self, value: int) -> None:
        self._next_plan_id = value & 0xFFFFFFFF or 1

    # ---- protocol --------------------------------------------------------------------------------

    def receive(
        self, msg: mav2.MAVLink_message, *, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        """Handle one decoded message from ``peer``; returns the messages to send."""
        handler = _HANDLERS.get(msg.get_type())
        if handler is None:
            return []
        if self._final_ack is not None and self._final_ack[0] == peer:
            self._final_ack = None  # the GCS has moved on: it got the ACK (or gave up)
        return handler(self, msg, peer, now_s)

    def poll(self, now_s: float) -> list[mav2.MAVLink_message]:
        """Re-request on timeout, cancel after ``max_retries``; drop stale download snapshots."""
        for key, (_, seen_s) in list(self._snapshots.items()):
            if now_s - seen_s > self.download_timeout_s:
                del self._snapshots[key]
        final = self._final_ack
        if final is not None and now_s >= final[2]:
            peer, ack, _, left = final
            self._final_ack = (
                (peer, ack, now_s + self.item_timeout_s, left - 1) if left > 1 else None
            )
            return [ack]
        up = self._upload
        if up is None or now_s < up.deadline_s:
            return []
        if up.retries >= self.max_retries:
            logger.info(
                "upload of type %d from %s: no item %d, cancelling",
                up.mission_type,
                up.peer,
                len(up.items),
            )
            self._upload = None
            return [self._ack(up.peer, up.mission_type, MissionResult.OPERATION_CANCELLED)]
        up.retries += 1
        return [self._request(up, now_s)]

    # ---- handlers --------------------------------------------------------------------------------

    def _on_count(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        mission_type = int(msg.mission_type)
        up = self._upload
        if up is not None and up.peer != peer:
            return [self._ack(peer, mission_type, MissionResult.DENIED)]
        if mission_type not in self._plans:
            return [self._ack(peer, mission_type, MissionResult.UNSUPPORTED)]
        count = int(msg.count)
        if (
            up is not None
            and up.mission_type == mission_type
            and up.count == count
            and not up.items
        ):
            # A resent COUNT (our first request was lost): ask again. Once items have come, the
            # same GCS sending COUNT again has started over (e.g. MAVSDK retrying): restart.
            return [self._request(up, now_s)]
        if count > self.max_items:
            self._upload = None
            return [self._ack(peer, mission_type, MissionResult.NO_SPACE)]
        if count == 0:
            self._upload = None
            self._commit(mission_type, ())
            return [self._ack(peer, mission_type, MissionResult.ACCEPTED)]
        self._upload = _Upload(peer=peer, mission_type=mission_type, count=count)
        self._last_done = None
        return [self._request(self._upload, now_s)]

    def _on_item(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        up = self._upload
        if up is None:
            done = self._last_done
            if done is not None and done[:3] == (peer, int(msg.mission_type), int(msg.seq) + 1):
                # The last item again: our final ACK was lost. Repeat it (as PX4 does).
                return [done[3]]
            return []
        if up.peer != peer or int(msg.mission_type) != up.mission_type:
            return []  # not part of our transfer: a late duplicate, or another GCS
        seq = int(msg.seq)
        expected = len(up.items)
        if seq < expected:
            return []  # duplicate of an item we hold; the pending request stands
        if seq >= up.count:
            self._upload = None
            return [self._ack(peer, up.mission_type, MissionResult.INVALID_SEQUENCE)]
        if seq > expected:
            return [self._request(up, now_s)]  # out of order: ask for the expected one again
        item, result = _to_item(msg, up.mission_type)
        if result is not MissionResult.ACCEPTED:
            self._upload = None
            return [self._ack(peer, up.mission_type, result)]
        up.items.append(item)
        up.retries = 0
        if len(up.items) < up.count:
            return [self._request(up, now_s)]
        self._upload = None
        plan = tuple(up.items)
        result = validate_plan(up.mission_type, plan)
        if result is MissionResult.ACCEPTED:
            self._commit(up.mission_type, plan)
        ack = self._ack(peer, up.mission_type, result)
        self._last_done = (peer, up.mission_type, up.count, ack)
        if self.final_ack_repeats > 0:
            # MAVSDK never resends the last item, so a lost final ACK would fail its upload:
            # repeat the ACK until the GCS is heard from again.
            self._final_ack = (peer, ack, now_s + self.item_timeout_s, self.final_ack_repeats)
        return [ack]

    def _on_ack(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        up = self._upload
        if up is not None and up.peer == peer:
            # The GCS ended our upload (cancel, its own error, or an early ACK): drop the buffer.
            logger.info(
                "upload of type %d ended by %s with result %d", up.mission_type, peer, msg.type
            )
            self._upload = None
        self._snapshots.pop((peer, int(msg.mission_type)), None)
        return []

    def _on_request_list(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        mission_type = int(msg.mission_type)
        if mission_type not in self._plans:
            return [self._ack(peer, mission_type, MissionResult.UNSUPPORTED)]
        plan = self._plans[mission_type]
        if plan.items:
            self._snapshots[(peer, mission_type)] = (plan, now_s)
        return [
            MissionCountMsg(
                peer.system, peer.component, len(plan.items), mission_type, plan.plan_id
            )
        ]

    def _on_request(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        mission_type = int(msg.mission_type)
        if mission_type not in self._plans:
            return [self._ack(peer, mission_type, MissionResult.UNSUPPORTED)]
        key = (peer, mission_type)
        plan = self._snapshots[key][0] if key in self._snapshots else self._plans[mission_type]
        seq = int(msg.seq)
        if not 0 <= seq < len(plan.items):
            return [self._ack(peer, mission_type, MissionResult.INVALID_SEQUENCE)]
        if key in self._snapshots:
            self._snapshots[key] = (plan, now_s)
        it = plan.items[seq]
        return [item_to_message(it, target_system=peer.system, target_component=peer.component)]

    def _on_clear(
        self, msg: mav2.MAVLink_message, peer: Peer, now_s: float
    ) -> list[mav2.MAVLink_message]:
        mission_type = int(msg.mission_type)
        up = self._upload
        if up is not None and up.peer != peer:
            return [self._ack(peer, mission_type, MissionResult.DENIED)]
        if mission_type == MissionType.ALL:
            targets: Iterable[int] = list(self._plans)
        elif mission_type in self._plans:
            targets = [mission_type]
        else:
            return [self._ack(peer, mission_type, MissionResult.UNSUPPORTED)]
        self._upload = None
        for t in targets:
            if self._plans[t].items:
                self._commit(t, ())
        return [self._ack(peer, mission_type, MissionResult.ACCEPTED)]

    # ---- helpers ---------------------------------------------------------------------------------

    def _request(self, up: _Upload, now_s: float) -> mav2.MAVLink_message:
        up.deadline_s = now_s + self.item_timeout_s
        return mav2.MAVLink_mission_request_int_message(
            up.peer.system, up.peer.component, len(up.items), up.mission_type
        )

    def _ack(self, peer: Peer, mission_type: int, result: MissionResult) -> mav2.MAVLink_message:
        opaque_id = (
            self.plan_id(mission_type)
            if result is MissionResult.ACCEPTED and mission_type in self._plans
            else 0
        )
        return MissionAckMsg(peer.system, peer.component, int(result), mission_type, opaque_id)

    def _commit(self, mission_type: int, items: tuple[MissionItem, ...]) -> int:
        if items:
            plan_id = self._next_plan_id
            self._next_plan_id = (plan_id + 1) & 0xFFFFFFFF or 1
        else:
            plan_id = 0
        self._plans[mission_type] = StoredPlan(items, plan_id)
        # Downloads already under way keep their snapshot; new list requests see the new plan.
        if self.on_plan_changed is not None:
            self.on_plan_changed(mission_type)
        return plan_id


def _to_item(msg: mav2.MAVLink_message, mission_type: int) -> tuple[MissionItem, MissionResult]:
    """The stored record of an uploaded item, or the error result that rejects it."""
    frame = int(msg.frame)
    command = int(msg.command)
    if command not in SUPPORTED_COMMANDS[mission_type]:
        return _EMPTY, MissionResult.UNSUPPORTED
    if frame not in SUPPORTED_FRAMES[mission_type]:
        return _EMPTY, MissionResult.UNSUPPORTED_FRAME
    if msg.get_type() == "MISSION_ITEM" and frame in _GLOBAL_FRAMES:
        # Legacy float item: store it as MISSION_ITEM_INT carries it.
        if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            return _EMPTY, MissionResult.INVALID_PARAM5_X
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    elif msg.get_type() == "MISSION_ITEM":
        x, y = msg.x, msg.y  # non-global frame: params 5/6 as they are (int on MISSION_ITEM_INT)
        x = round(x) if math.isfinite(x) else 0
        y = round(y) if math.isfinite(y) else 0
    else:
        x, y = int(msg.x), int(msg.y)
    if frame in _GLOBAL_FRAMES:
        if not -900_000_000 <= x <= 900_000_000:
            return _EMPTY, MissionResult.INVALID_PARAM5_X
        if not -1_800_000_000 <= y <= 1_800_000_000:
            return _EMPTY, MissionResult.INVALID_PARAM6_Y
    item = MissionItem(
        seq=int(msg.seq),
        command=command,
        frame=frame,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=x,
        y=y,
        z=msg.z,
        mission_type=mission_type,
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
    )
    return item, MissionResult.ACCEPTED


_EMPTY = MissionItem(seq=0, command=0)

_HANDLERS: dict[str, Callable[..., list[mav2.MAVLink_message]]] = {
    "MISSION_COUNT": MissionServer._on_count,
    "MISSION_ITEM_INT": MissionServer._on_item,
    "MISSION_ITEM": MissionServer._on_item,
    "MISSION_ACK": MissionServer._on_ack,
    "MISSION_REQUEST_LIST": MissionServer._on_request_list,
    "MISSION_REQUEST_INT": MissionServer._on_request,
    "MISSION_REQUEST": MissionServer._on_request,
    "MISSION_CLEAR_ALL": MissionServer._on_clear,
}


def validate_plan(mission_type: int, items: tuple[MissionItem, ...]) -> MissionResult:
    """Whole-plan checks: fence polygons must come as runs of ``param1`` (>= 3) vertices."""
    if mission_type != MissionType.FENCE:
        return MissionResult.ACCEPTED
    i = 0
    while i < len(items):
        item = items[i]
        if item.command not in _POLYGON_CMDS:
            i += 1
            continue
        n = int(item.param1)
        run = items[i : i + n]
        if (
            n < 3
            or len(run) < n
            or any(v.command != item.command or int(v.param1) != n for v in run)
        ):
            return MissionResult.INVALID_PARAM1
        i += n
    return MissionResult.ACCEPTED


__all__ = [
    "PLAN_TYPES",
    "SUPPORTED_COMMANDS",
    "SUPPORTED_FRAMES",
    "MissionServer",
    "Peer",
    "StoredPlan",
    "validate_plan",
]
