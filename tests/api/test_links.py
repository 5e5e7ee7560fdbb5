"""A vehicle's link as the service reads its telemetry (no socket: frames handed in decoded)."""

from __future__ import annotations

from typing import Any

from api.services import links
from api.services import telemetry as tm
from gcqap_mission.mavlink.codec import AUTOPILOT_COMPONENT_ID, Received
from gcqap_mission.mavlink.protocol import Current


def _link(events: list[tuple[str, dict[str, Any]]]) -> links.VehicleLink:
    # never opened: it sends nothing anywhere
    return links.VehicleLink(
        "v1",
        "udpout:127.0.0.1:9",
        1,
        signing_key=None,
        link_timeout_s=1.0,
        upload_timeout_s=1.0,
        listener=lambda _vid, kind, data: events.append((kind, data)),
    )


def _mission_current(seq: int, total: int) -> Received:
    return Received(
        src_system=1,
        src_component=AUTOPILOT_COMPONENT_ID,
        target_system=None,
        target_component=None,
        event=Current(seq=seq, total=total),
        signed=False,
    )


def test_no_mission_sentinel_reads_as_no_items() -> None:
    """MISSION_CURRENT.total is UINT16_MAX when the vehicle holds no mission: the service says 0
    items (the console showed ``0/65535`` as a mission of 65535 items)."""
    events: list[tuple[str, dict[str, Any]]] = []
    link = _link(events)
    link._on_message(_mission_current(0, tm.NO_MISSION_TOTAL))
    assert link.state.mission_total == 0 and link.state.mission_seq == 0
    link._on_message(_mission_current(3, 7))
    assert link.state.mission_total == 7
    assert events[-1] == ("mission_current", {"seq": 3, "total": 7})
    link._on_message(_mission_current(0, tm.NO_MISSION_TOTAL))  # cleared on the vehicle
    assert link.state.mission_total == 0
    assert events[-1] == ("mission_current", {"seq": 0, "total": 0})
