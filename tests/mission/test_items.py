"""MissionItem: what a MISSION_ITEM_INT carries, and nothing it cannot."""

from __future__ import annotations

import pytest

from gcqap_mission.errors import ConfigError
from gcqap_mission.mission.items import MavCmd, MissionItem


@pytest.mark.parametrize("name", ["param1", "param2", "param3", "param4", "z"])
def test_a_value_float32_cannot_carry_is_a_config_error_naming_it(name: str) -> None:
    item = MissionItem(seq=3, command=MavCmd.NAV_WAYPOINT)
    with pytest.raises(ConfigError, match="float32") as err:
        item.replace(**{name: 1e40})
    assert err.value.field == name
    assert "mission item 3" in str(err.value)


def test_the_largest_float32_and_nan_are_carried() -> None:
    item = MissionItem(seq=0, command=MavCmd.NAV_WAYPOINT, param1=3.4e38, param4=float("nan"))
    assert item.param1 == pytest.approx(3.4e38, rel=1e-6)
    assert item == item.replace()
