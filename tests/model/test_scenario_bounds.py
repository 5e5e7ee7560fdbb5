"""Every scenario number that reaches a mission item is bounded at the door, physically and so
that the item can always be packed (MAVLink carries params and altitudes as float32)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.errors import ConfigError
from gcqap_mission.mavlink.codec import item_to_message
from gcqap_mission.mission.convert import plan_to_missions
from gcqap_mission.model.scenario import Scenario, scenario_from_dict
from gcqap_mission.planner import plan

_FLOAT32_MAX = 3.4028234663852886e38

# (JSON override, the field the error must name): one past each bound, and a float32-overflowing
# value that validated before the bounds existed.
TOO_BIG = [
    ({"max_alt_m": 1e40}, "max_alt_m"),
    ({"max_alt_m": 10_001.0}, "max_alt_m"),
    ({"min_alt_m": 1e40, "max_alt_m": 1e41}, "min_alt_m"),
    ({"altitude_m": 1e39, "max_alt_m": 1e40}, "altitude_m"),
    ({"v_max_m_s": 1e39}, "v_max_m_s"),
    ({"v_max_m_s": 101.0}, "v_max_m_s"),
    ({"slot_s": 1e39}, "slot_s"),
    ({"slot_s": 3601.0}, "slot_s"),
    ({"max_accel_m_s2": 1e39}, "max_accel_m_s2"),
    ({"mission": {"acceptance_radius_m": 1e39}}, "mission.acceptance_radius_m"),
    ({"width_m": 1e39}, "width_m"),
]


@pytest.mark.parametrize(("override", "field"), TOO_BIG)
def test_a_number_past_its_bound_is_refused_naming_the_field(override: dict, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(override)
    assert err.value.field == field, err.value


def test_a_scenario_at_every_bound_gives_missions_that_pack(small_scenario: Scenario) -> None:
    """The largest values the scenario accepts still pack into MISSION_ITEM_INT frames."""
    edge = small_scenario.with_updates(
        altitude_m=10_000.0,
        min_alt_m=10_000.0 - 1.0,
        max_alt_m=10_000.0,
        v_max_m_s=100.0,
        slot_s=3600.0,
        max_accel_m_s2=100.0,
        mission={"acceptance_radius_m": 1000.0},
    )
    missions = plan_to_missions(plan(edge, scheme="kmeans", seed=1, oracle=False))
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    for m in missions:
        for item in (*m.mission, *m.fence, *m.rally):
            for name in ("param1", "param2", "param3", "param4", "z"):
                value = getattr(item, name)
                assert value != value or abs(value) <= _FLOAT32_MAX, (item, name)
            item_to_message(item, target_system=1, target_component=1).pack(mav)
    assert max(m.mission[1].param2 for m in missions) <= 100.0
