"""KML of a plan's GeoJSON: one Placemark per feature, in order, with the same coordinates."""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.geojson import missions_geojson, place_features
from gcqap_mission.mission.kml import KML_NS, geojson_to_kml
from gcqap_mission.model.scenario import scenario_from_dict

PLACE = Path(__file__).parents[1] / "fixtures" / "place.json"
NS = {"k": KML_NS}


def test_every_feature_is_a_placemark_with_its_coordinates() -> None:
    sc = scenario_from_dict(json.loads(PLACE.read_text()))
    xy, priority = sc.user_layout()
    m = trajectory_to_mission(np.array([[240.0, 150.0], [250.0, 250.0]]), scenario=sc, uav=0)
    data = missions_geojson([m], place=place_features(sc, user_xy_m=xy, is_priority=priority))
    root = ET.fromstring(geojson_to_kml(data))
    marks = root.findall("k:Document/k:Placemark", NS)
    assert len(marks) == len(data["features"])
    for mark, feature in zip(marks, data["features"], strict=True):
        geometry = feature["geometry"]
        text = mark.find(".//k:coordinates", NS)
        assert text is not None and text.text is not None
        got = [[float(c) for c in p.split(",")] for p in text.text.split()]
        want = {
            "Point": lambda g: [g["coordinates"]],
            "LineString": lambda g: g["coordinates"],
            "Polygon": lambda g: [p[:2] for p in g["coordinates"][0]],
        }[geometry["type"]](geometry)
        assert got == [[float(c) for c in p] for p in want]
        kind = mark.find("k:ExtendedData/k:Data[@name='kind']/k:value", NS)
        assert kind is not None and kind.text == feature["properties"]["kind"]
    names = [m.findtext("k:name", namespaces=NS) for m in marks]
    assert "no_fly_zone helipad" in names and "trajectory uav 0" in names
