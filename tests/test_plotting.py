"""plan --plot on a real place draws the area's outline and the no-fly zones."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

from gcqap_mission.planner import plan
from gcqap_mission.plotting import plot_plan
from gcqap_mission.presets import preset_scenario

PLACE = Path(__file__).parent / "fixtures" / "place.json"


def test_a_place_plot_shows_the_area_and_the_zones(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sc = preset_scenario("letter", {**json.loads(PLACE.read_text()), "learning": {"episodes": 2}})
    p = plan(sc, seed=0, oracle=False)
    figures: list[Figure] = []
    save = Figure.savefig

    def keep(self: Figure, *args: Any, **kwargs: Any) -> None:
        figures.append(self)
        save(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    plot_plan(p, tmp_path / "place.png")
    ax = figures[0].axes[0]
    (outline,) = [line for line in ax.get_lines() if line.get_label() == "area"]
    assert np.allclose(outline.get_xydata()[:-1], np.array(sc.area_m()))
    zones = [z.vertices_m for z in sc.local_zones()]
    drawn = [patch.get_xy() for patch in ax.patches]
    assert len(drawn) == len(zones)
    for xy, zone in zip(drawn, zones, strict=True):
        assert np.allclose(xy[: len(zone)], np.array(zone))
