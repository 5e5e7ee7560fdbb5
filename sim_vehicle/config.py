"""Per-vehicle settings: one frozen, validated :class:`VehicleConfig` used by library, fleet and CLI.

Home follows the PX4 convention: home is *not* mission item 0 (ArduPilot keeps it there); it is
reported in HOME_POSITION only, and mission altitudes in ``GLOBAL_RELATIVE_ALT`` frames are metres
above it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from gcqap_mission.errors import ConfigError

#: Messages a signing vehicle accepts unsigned unless told otherwise (MAVLink signing spec:
#: HEARTBEAT may be allowed so that unsigned GCSs are still seen, but never obeyed).
DEFAULT_ALLOW_UNSIGNED = frozenset({"HEARTBEAT"})


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleConfig:
    """Settings of one simulated vehicle.

    Attributes:
        sysid: MAVLink system id (1..255); the component id is always 1 (MAV_COMP_ID_AUTOPILOT1).
        home_lat_deg, home_lon_deg: Home position, WGS84 degrees (default: PX4 SITL's Zurich).
        home_alt_m: Home altitude AMSL, metres.
        speedup: Simulated seconds per wall-clock second (time acceleration), > 0.
        max_speed_m_s: Horizontal speed the vehicle never exceeds (also caps DO_CHANGE_SPEED).
        cruise_speed_m_s: Default horizontal mission speed (PX4 MPC_XY_CRUISE is 5 m/s).
        max_climb_m_s, max_descent_m_s: Vertical speed bounds (PX4 MPC_Z_VEL_MAX_UP/DN 3 / 1.5).
        max_accel_m_s2, max_vert_accel_m_s2: Horizontal / vertical acceleration bounds.
        acceptance_radius_m: Waypoint acceptance radius when an item's param2 is 0.
        takeoff_alt_m: Takeoff altitude when a takeoff command gives none.
        rtl_alt_m: RTL climbs to at least this height above home before returning.
        position_rate_hz: Default GLOBAL_POSITION_INT rate (SET_MESSAGE_INTERVAL may change it).
        loss_in, loss_out: Probability of dropping an incoming / outgoing datagram.
        duplicate: Probability of sending an outgoing datagram (or handling an incoming one) twice.
        reorder: Probability of holding a datagram back until the next one has passed.
        delay: Probability of delaying a datagram by ``delay_s``.
        delay_s: Delay applied to delayed datagrams, wall-clock seconds.
        fault_seed: Seed of the fault-injection random stream (None: fresh entropy).
        signing_key: 32-byte MAVLink 2 signing key; None disables signing.
        allow_unsigned: Message names accepted unsigned while signing is on.
        signing_link_id: Link id put in the vehicle's signatures.
        max_items: Largest plan (per mission type) accepted; bigger uploads get NO_SPACE.
        mission_item_timeout_s: Re-request interval during uploads (spec: 0.25 s).
        mission_max_retries: Re-requests of one item before the upload is cancelled (spec: 5).
        mission_final_ack_repeats: Repeats of an upload's final ACK until the GCS is heard again
            (MAVSDK fails an upload whose final ACK is lost; it never resends the last item).
        first_plan_id: Plan id of the first accepted plan (None: random, so restarts differ).
        state_path: JSON file holding the stored plans and the signing streams' last timestamps
            across restarts (see :mod:`sim_vehicle.store`); None keeps them in memory only.
        param_names: Whose parameter names (and units) the vehicle answers parameter reads
            with: "px4" (MPC_XY_VEL_MAX [m/s] ...) or "ardupilot" (WPNAV_SPEED [cm/s] ...).
    """

    sysid: int = 1
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    speedup: float = 1.0
    # What plans command by default (the scenario's v_max_m_s); a stock PX4 flies at most 12
    # (MPC_XY_VEL_MAX): a vehicle slower than its plan falls behind the schedule on every leg.
    max_speed_m_s: float = 15.0
    cruise_speed_m_s: float = 5.0
    max_climb_m_s: float = 3.0
    max_descent_m_s: float = 1.5
    max_accel_m_s2: float = 3.0
    max_vert_accel_m_s2: float = 2.0
    acceptance_radius_m: float = 2.0
    takeoff_alt_m: float = 10.0
    rtl_alt_m: float = 30.0
    position_rate_hz: float = 10.0
    loss_in: float = 0.0
    loss_out: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.1
    fault_seed: int | None = None
    signing_key: bytes | None = None
    allow_unsigned: frozenset[str] = field(default=DEFAULT_ALLOW_UNSIGNED)
    signing_link_id: int = 0
    max_items: int = 1000
    mission_item_timeout_s: float = 0.25
    mission_max_retries: int = 5
    mission_final_ack_repeats: int = 3
    first_plan_id: int | None = None
    state_path: Path | None = None
    param_names: str = "px4"

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ConfigError(f"system id {self.sysid} not in 1..255", field="sysid")
        if not -90.0 <= self.home_lat_deg <= 90.0 or not -180.0 <= self.home_lon_deg <= 180.0:
            raise ConfigError(
                f"home {self.home_lat_deg}, {self.home_lon_deg} is not a WGS84 position",
                field="home",
            )
        positive = [
            "speedup",
            "max_speed_m_s",
            "cruise_speed_m_s",
            "max_climb_m_s",
            "max_descent_m_s",
            "max_accel_m_s2",
            "max_vert_accel_m_s2",
            "acceptance_radius_m",
            "takeoff_alt_m",
            "rtl_alt_m",
            "position_rate_hz",
            "mission_item_timeout_s",
        ]
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"must be a positive number, got {value}", field=name)
        if self.cruise_speed_m_s > self.max_speed_m_s:
            raise ConfigError(
                f"cruise speed {self.cruise_speed_m_s} above max speed {self.max_speed_m_s}",
                field="cruise_speed_m_s",
            )
        for name in ("loss_in", "loss_out", "duplicate", "reorder", "delay"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"probability {value} not in [0, 1]", field=name)
        if self.delay_s < 0.0:
            raise ConfigError(f"delay {self.delay_s} s is negative", field="delay_s")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ConfigError(
                f"signing key has {len(self.signing_key)} bytes, needs 32", field="signing_key"
            )
        if not 0 <= self.signing_link_id <= 255:
            raise ConfigError("link id not in 0..255", field="signing_link_id")
        if not 1 <= self.max_items <= 65535:
            raise ConfigError(f"max items {self.max_items} not in 1..65535", field="max_items")
        if self.mission_max_retries < 0:
            raise ConfigError("retries must be >= 0", field="mission_max_retries")
        if self.param_names not in ("px4", "ardupilot"):
            raise ConfigError(f"{self.param_names!r} is not px4 or ardupilot", field="param_names")
        if self.mission_final_ack_repeats < 0:
            raise ConfigError("repeats must be >= 0", field="mission_final_ack_repeats")


__all__ = ["DEFAULT_ALLOW_UNSIGNED", "VehicleConfig"]
