"""KML 2.2 (OGC 07-147r2) of a plan's GeoJSON: the same features, for Google Earth and GIS tools.

One ``Placemark`` per GeoJSON Feature of :func:`gcqap_mission.mission.geojson.missions_geojson`, in
its order, named by its kind (and UAV, zone name or index), with every property as ``ExtendedData``.
KML coordinates are ``lon,lat[,alt]`` like GeoJSON's; tracks and waypoints carry the altitude above
home with ``altitudeMode`` ``relativeToGround`` (the mission's frame, home on the ground), polygons
and users are clamped to the ground.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any
from xml.etree import ElementTree as ET

KML_NS = "http://www.opengis.net/kml/2.2"


def _coords(positions: Sequence[Sequence[float]]) -> str:
    return " ".join(",".join(repr(float(c)) for c in p) for p in positions)


def _name(props: dict[str, Any]) -> str:
    kind = str(props.get("kind", "feature"))
    if props.get("name"):
        return f"{kind} {props['name']}"
    for key in ("uav", "index", "seq"):
        if key in props:
            return f"{kind} {key} {props[key]}"
    return kind


def _geometry(parent: ET.Element, geometry: dict[str, Any], *, relative: bool) -> None:
    kind = geometry["type"]
    mode = "relativeToGround" if relative else "clampToGround"
    if kind == "Point":
        el = ET.SubElement(parent, "Point")
        ET.SubElement(el, "altitudeMode").text = mode
        ET.SubElement(el, "coordinates").text = _coords([geometry["coordinates"]])
    elif kind == "LineString":
        el = ET.SubElement(parent, "LineString")
        ET.SubElement(el, "altitudeMode").text = mode
        ET.SubElement(el, "coordinates").text = _coords(geometry["coordinates"])
    elif kind == "Polygon":
        el = ET.SubElement(parent, "Polygon")
        ET.SubElement(el, "altitudeMode").text = "clampToGround"
        rings = geometry["coordinates"]
        for i, ring in enumerate(rings):
            boundary = ET.SubElement(el, "outerBoundaryIs" if i == 0 else "innerBoundaryIs")
            linear = ET.SubElement(ET.SubElement(boundary, "LinearRing"), "coordinates")
            linear.text = _coords([p[:2] for p in ring])
    else:
        raise ValueError(f"no KML for a GeoJSON {kind}")


def geojson_to_kml(collection: dict[str, Any], *, name: str = "gcqap-mission plan") -> str:
    """The KML document of a GeoJSON FeatureCollection of Points, LineStrings and Polygons."""
    ET.register_namespace("", KML_NS)
    root = ET.Element("kml", xmlns=KML_NS)
    doc = ET.SubElement(root, "Document")
    ET.SubElement(doc, "name").text = name
    for feature in collection["features"]:
        props: dict[str, Any] = feature.get("properties") or {}
        mark = ET.SubElement(doc, "Placemark")
        ET.SubElement(mark, "name").text = _name(props)
        data = ET.SubElement(mark, "ExtendedData")
        for key, value in props.items():
            item = ET.SubElement(data, "Data", name=str(key))
            ET.SubElement(item, "value").text = "" if value is None else str(value)
        relative = props.get("kind") in ("trajectory", "waypoint", "rally")
        _geometry(mark, feature["geometry"], relative=relative)
    ET.indent(root)
    body: str = ET.tostring(root, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body + "\n"


__all__ = ["KML_NS", "geojson_to_kml"]
