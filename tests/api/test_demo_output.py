"""What ``gcqap-mission demo`` prints: units stay beside their numbers, slots read sanely."""

from __future__ import annotations

import io

from rich.console import Console

from api.demo import _summary_table, _table, slot_text


def _rendered(table: object) -> str:
    out = Console(width=200, record=True, file=io.StringIO())
    out.print(table)
    return out.export_text()


def test_units_in_brackets_are_printed_not_taken_for_markup():
    """rich took "[s]" for a style tag: the demo printed "planning time 5.79" and "max lag"."""
    job = {
        "id": "0123456789",
        "preset": "operational",
        "summary": {
            "scheme_label": "GC-QAP",
            "seed": 0,
            "num_uavs": 3,
            "num_users": 100,
            "num_priority_users": 20,
            "candidate_count": 400,
            "waypoints": 33,
            "graph_edges": 80,
            "outage": {"priority": 0.1, "non_priority": 0.2, "network": 0.18},
            "timings_s": {"condensation": 1.25, "training": 4.5, "total": 5.75},
        },
    }
    text = _rendered(_summary_table(job))
    assert "planning time [s]" in text and "5.75" in text
    text = _rendered(_table("flight", ("max lag [s]", "position error [m]")))
    assert "max lag [s]" in text and "position error [m]" in text


def test_slots_read_as_a_place_in_the_plan():
    """Once "slot None/100" before the first waypoint and "slot 105/100" after the last."""
    assert slot_text(None, 101) == "to its first waypoint"
    assert slot_text(0, 101) == "slot 1 of 101"
    assert slot_text(100, 101) == "slot 101 of 101"
    assert slot_text(105, 101) == "all 101 slots flown"
