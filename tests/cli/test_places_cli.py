"""A real place through the command line: a GeoJSON area and zone, users from a CSV, the plan, and its
GeoJSON and .plan exports checked with shapely on the exported files alone."""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from shapely.geometry import LineString, Point, shape

from gcqap_mission import Plan
from gcqap_mission.cli.app import run
from gcqap_mission.mission.kml import KML_NS

EXAMPLES = Path(__file__).parents[2] / "docs" / "examples"


def _corner_zone(area: list[list[float]]) -> dict[str, object]:
    """A triangle cut off the area's first corner (a convex area): no leg between points beyond it
    can cross it, whatever the plan, so the export's check holds for any planner."""
    v, nxt, prev = area[0], area[1], area[-2]
    a = [v[0] + 0.3 * (nxt[0] - v[0]), v[1] + 0.3 * (nxt[1] - v[1])]
    b = [v[0] + 0.3 * (prev[0] - v[0]), v[1] + 0.3 * (prev[1] - v[1])]
    return {"type": "Polygon", "name": "corner", "coordinates": [[v, a, b, v]]}


@pytest.fixture
def place(tmp_path: Path) -> tuple[Path, Path]:
    data = json.loads((EXAMPLES / "zurich-place.json").read_text())
    data["no_fly_zones"] = [_corner_zone(data["area"]["coordinates"][0])]
    scenario = tmp_path / "place.json"
    scenario.write_text(json.dumps(data))
    users = tmp_path / "users.csv"
    users.write_text(
        "lat,lon,priority\n47.3960,8.5420,true\n47.4010,8.5480,false\n47.3990,8.5500,1\n"
    )
    return scenario, users


def test_a_place_plans_and_exports_with_its_zone_and_users(
    tmp_path: Path, place: tuple[Path, Path]
) -> None:
    scenario, users = place
    plan_json = tmp_path / "plan.json"
    args = ["plan", "--scenario", str(scenario), "--users", str(users), "--episodes", "3"]
    assert run([*args, "--no-oracle", "--output", str(plan_json)]) == 0
    p = Plan.load(plan_json)
    assert p.scenario.area is not None and p.is_priority.tolist() == [True, False, True]

    out = tmp_path / "plan.geojson"
    assert (
        run(["export", "--plan", str(plan_json), "--format", "geojson", "--output", str(out)]) == 0
    )
    by_kind: dict[str, list[dict[str, object]]] = {}
    for f in json.loads(out.read_text())["features"]:
        by_kind.setdefault(f["properties"]["kind"], []).append(f)
    area = shape(by_kind["area"][0]["geometry"])
    (zone,) = [shape(f["geometry"]) for f in by_kind["no_fly_zone"]]
    assert [f["properties"]["priority"] for f in by_kind["user"]] == [True, False, True]
    assert len(by_kind["trajectory"]) == p.scenario.num_uavs
    for f in by_kind["trajectory"]:
        track = LineString([c[:2] for c in f["geometry"]["coordinates"]])
        assert area.buffer(1e-7).contains(track) and not zone.intersects(track)
    for f in by_kind["waypoint"]:
        point = Point(f["geometry"]["coordinates"][:2])
        assert area.contains(point) and not zone.contains(point)

    kml = tmp_path / "plan.kml"
    assert run(["export", "--plan", str(plan_json), "--format", "kml", "--output", str(kml)]) == 0
    marks = ET.parse(kml).getroot().findall(f"{{{KML_NS}}}Document/{{{KML_NS}}}Placemark")
    assert len(marks) == sum(len(v) for v in by_kind.values())

    qgc = tmp_path / "out.plan"
    assert (
        run(
            [
                "export",
                "--plan",
                str(plan_json),
                "--format",
                "qgc-plan",
                "--uav",
                "0",
                "--output",
                str(qgc),
            ]
        )
        == 0
    )
    polygons = json.loads(qgc.read_text())["geoFence"]["polygons"]
    assert [(q["inclusion"], len(q["polygon"])) for q in polygons] == [(True, 5), (False, 3)]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("lat,lon,priority\n47.396,8.542,true\n47.401,8.548,maybe\n", "line 3: priority 'maybe'"),
        ("latitude,lon\n47.396,8.542\n", "lacks lat"),
        ("lat,lon\n47.396,8.542\n47.5,8.6\n", "user 1"),
    ],
)
def test_a_bad_users_file_exits_2_naming_the_option(
    tmp_path: Path,
    place: tuple[Path, Path],
    capsys: pytest.CaptureFixture[str],
    text: str,
    words: str,
) -> None:
    scenario, _ = place
    users = tmp_path / "bad.csv"
    users.write_text(text)
    assert run(["plan", "--scenario", str(scenario), "--users", str(users)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
