"""A vehicle's persistent state: its stored plans and its signing streams, in one JSON file.

Like an autopilot's mission storage, a restarted simulated vehicle comes back with the plans it held
and with the last accepted signing timestamp of every stream ``(link_id, sysid, compid)``. The
signing spec asks for the latter: without it, a signed frame captured before a restart (e.g. a
MISSION_CLEAR_ALL) would be accepted again afterwards.

Writes are atomic (a temporary file next to the state file, fsync, ``os.replace``), so a vehicle
killed at any point leaves either the previous state or the new one, never a half-written file;
a plan is only ever replaced whole.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.items import MissionItem

FORMAT_VERSION = 1
_ITEM_FIELDS = tuple(f.name for f in dataclasses.fields(MissionItem) if f.init)


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleState:
    """What survives a restart.

    Attributes:
        plans: Mission type -> (plan id, items) of every non-empty stored plan.
        next_plan_id: Plan id the next accepted plan gets (0: let the vehicle choose).
        signing_streams: ``"link_id/sysid/compid"`` -> last accepted signing timestamp.
    """

    plans: dict[int, tuple[int, tuple[MissionItem, ...]]] = field(default_factory=dict)
    next_plan_id: int = 0
    signing_streams: dict[str, int] = field(default_factory=dict)


def load_state(path: Path) -> VehicleState:
    """The state in ``path``; an empty state when the file does not exist yet."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return VehicleState()
    try:
        data = json.loads(text)
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"format version {data.get('version')!r}, expected {FORMAT_VERSION}")
        plans = {
            int(kind): (
                int(entry["plan_id"]),
                tuple(MissionItem(**item) for item in entry["items"]),
            )
            for kind, entry in data["plans"].items()
        }
        return VehicleState(
            plans=plans,
            next_plan_id=int(data["next_plan_id"]),
            signing_streams={str(k): int(v) for k, v in data["signing_streams"].items()},
        )
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"unreadable vehicle state {path}: {exc}", field="state_path") from None


def save_state(path: Path, state: VehicleState) -> None:
    """Write ``state`` to ``path`` atomically (temporary file, fsync, rename)."""
    data = {
        "version": FORMAT_VERSION,
        "plans": {
            str(kind): {
                "plan_id": plan_id,
                "items": [{name: getattr(item, name) for name in _ITEM_FIELDS} for item in items],
            }
            for kind, (plan_id, items) in sorted(state.plans.items())
        },
        "next_plan_id": state.next_plan_id,
        "signing_streams": dict(sorted(state.signing_streams.items())),
    }
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as handle:
        json.dump(data, handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


__all__ = ["VehicleState", "load_state", "save_state"]
