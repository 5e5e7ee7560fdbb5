"""Simulated MAVLink 2 vehicles on pymavlink that MAVSDK 4.x and MAVProxy accept.

Usage (blocking, e.g. with MAVSDK)::

    from gcqap_mission.mission.items import MissionType
    from sim_vehicle import SimFleet, VehicleConfig, wait_until

    with SimFleet(2, config=VehicleConfig(speedup=20.0)).running() as fleet:
        v = fleet.vehicles[0]             # sysid 1, listening on 127.0.0.1:v.port
        mavsdk.add_any_connection(v.url)  # "udpout://127.0.0.1:PORT"
        ...  # upload with MissionRaw
        wait_until(lambda: len(v.plan(MissionType.MISSION)) == 100, timeout_s=5)
        v.plan_id(MissionType.MISSION)    # the opaque_id the vehicle reported

or ``async with SimFleet(...) as fleet:`` inside a running event loop. From a shell:
``gcqap-mission sim --vehicles 3 --base-port 14540`` or ``python -m sim_vehicle ...``.

Stable API (other packages' tests rely on these names):

- :class:`SimFleet` ``(vehicles: int | Sequence[VehicleConfig], *, config=None, base_port=None)``:
  ``start()`` / ``stop()``, ``async with``, ``running()`` (sync context manager, loop in a thread),
  ``restart(i, kill=True)`` (vehicle i killed or closed, then back on its port), ``ports`` (list of
  int), ``vehicles`` (list of :class:`VehicleLink`), ``configs``.
- :class:`VehicleLink` (``fleet.vehicles[i]``): ``port``, ``sysid``, ``url`` (MAVSDK),
  ``pymavlink_url``, ``plan(mission_type)`` -> tuple of
  :class:`gcqap_mission.mission.items.MissionItem` (seq, frame, command, current, autocontinue,
  param1..4, x, y, z, mission_type), ``plan_id(mission_type)`` (0 = empty), ``armed``, ``mode``
  (:class:`FlightMode`), ``position`` (:class:`Position`: lat_deg, lon_deg, alt_m above home),
  ``current_seq``, ``mission_state`` (:class:`MissionState`), ``flight_log`` (tuple of
  :class:`LogEntry`: t_s simulated, lat_deg, lon_deg, alt_m, seq), ``signing_counts``, ``stats``.
- :class:`VehicleConfig`: sysid, home_lat_deg / home_lon_deg / home_alt_m (PX4 convention: home is
  not mission item 0), speedup, max_speed_m_s, cruise_speed_m_s, climb/descent/acceleration
  bounds, loss_in / loss_out / duplicate / reorder / delay (probabilities), delay_s, fault_seed,
  signing_key (32 bytes), allow_unsigned (message names), max_items, mission_item_timeout_s,
  mission_max_retries, first_plan_id, state_path (plans and signing timestamps kept across
  restarts, :mod:`sim_vehicle.store`).
- In-flight uploads (PX4's rule): the old mission is flown until the new one is accepted whole,
  which then goes on at the item flagged ``current`` (none flagged: the same index); a
  MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT to the item already current leaves it alone.
- :func:`wait_until` (predicate, timeout_s) for polling vehicle state from sync tests;
  :class:`RawGcs`, a message-by-message pymavlink ground station for protocol tests.
"""

from __future__ import annotations

from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet, wait_until
from sim_vehicle.gcs import RawGcs
from sim_vehicle.link import VehicleLink
from sim_vehicle.vehicle import FlightMode, LogEntry, MissionState, Position

__all__ = [
    "FlightMode",
    "LogEntry",
    "MissionState",
    "Position",
    "RawGcs",
    "SimFleet",
    "VehicleConfig",
    "VehicleLink",
    "wait_until",
]
