"""``QGC WPL 110`` text files (Mission Planner, MAVProxy ``wp load``): export and import.

One header line ``QGC WPL 110``, then one tab-separated line per item::

    index  current  frame  command  p1  p2  p3  p4  x/lat  y/lon  z/alt  autocontinue

Home line. ArduPilot keeps home as item 0 of its mission, so files written *for ArduPilot* start
with a home line; PX4 (and this project's simulated vehicles) do not. pymavlink's loader (used by
MAVProxy ``wp load``) gives line 0 no special meaning (it only rewrites a command-0 line 0, which we
never write), so by default our files hold exactly our items, line i = seq i. ``home=`` adds an
ArduPilot home line (command NAV_WAYPOINT, frame GLOBAL, AMSL altitude) and shifts the items to
lines 1..n; read such a file back with ``home_line=True``.

Exactness. Parameters and altitude are written as the shortest decimal of their float32 value
(``repr``) and read back exactly (NaN is ``nan``). Latitude/longitude of global frames are written
with 9 decimals as ``(lat_e7 + 0.25 * sign) * 1e-7`` (an exact decimal, 2.8 mm off the integer
point): MAVProxy converts a loaded line with ``int(lat * 1e7)``, which *truncates*, so a plain
7-decimal latitude such as 47.3977447 (473977446.99999994 after float parsing) would upload as
473977446. With the quarter-step offset, truncation (MAVProxy) and rounding (our importer, QGC)
both give back ``lat_e7`` exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from gcqap_mission.errors import FormatError
from gcqap_mission.mission.geo import E7
from gcqap_mission.mission.items import MavCmd, MavFrame, MissionItem, MissionType
from gcqap_mission.mission.qgc_plan import GLOBAL_FRAMES

HEADER = "QGC WPL 110"


def _fmt_float(value: float) -> str:
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def _fmt_deg(value_e7: int) -> str:
    """``value_e7`` plus a quarter step away from zero, in degrees, as an exact 9-decimal string."""
    nano = abs(value_e7) * 100 + (25 if value_e7 != 0 else 0)  # units of 1e-9 degree
    sign = "-" if value_e7 < 0 else ""
    return f"{sign}{nano // 1_000_000_000}.{nano % 1_000_000_000:09d}"


def _line(index: int, it: MissionItem) -> str:
    if it.frame in GLOBAL_FRAMES:
        x, y = _fmt_deg(it.x), _fmt_deg(it.y)
    else:
        x, y = str(it.x), str(it.y)
    fields = [
        str(index),
        str(it.current),
        str(it.frame),
        str(it.command),
        _fmt_float(it.param1),
        _fmt_float(it.param2),
        _fmt_float(it.param3),
        _fmt_float(it.param4),
        x,
        y,
        _fmt_float(it.z),
        str(it.autocontinue),
    ]
    return "\t".join(fields)


def dumps_wpl(items: Sequence[MissionItem], *, home: tuple[int, int, float] | None = None) -> str:
    """WPL text of MISSION items; ``home=(lat_e7, lon_e7, amsl_m)`` adds an ArduPilot home line."""
    lines = [HEADER]
    offset = 0
    if home is not None:
        lat_e7, lon_e7, amsl_m = home
        lines.append(
            _line(
                0,
                MissionItem(
                    seq=0,
                    command=MavCmd.NAV_WAYPOINT,
                    frame=MavFrame.GLOBAL,
                    x=lat_e7,
                    y=lon_e7,
                    z=amsl_m,
                    current=1,
                ),
            )
        )
        offset = 1
    for i, it in enumerate(items):
        if it.mission_type != MissionType.MISSION:
            raise FormatError(f"item {it.seq}: WPL files hold MISSION items only")
        if it.seq != i:
            raise FormatError(f"item at position {i} has seq {it.seq}")
        lines.append(_line(i + offset, it))
    return "\n".join(lines) + "\n"


def write_wpl(
    path: str | Path, items: Sequence[MissionItem], *, home: tuple[int, int, float] | None = None
) -> None:
    Path(path).write_text(dumps_wpl(items, home=home))


def _parse_int(text: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            raise FormatError(f"{where}: {text!r} is not a number") from None
        if not value.is_integer():
            raise FormatError(f"{where}: {text!r} is not an integer") from None
        return int(value)


def _parse_float(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise FormatError(f"{where}: {text!r} is not a number") from None


def loads_wpl(text: str, *, home_line: bool = False) -> tuple[MissionItem, ...]:
    """Parse WPL text into MISSION items; ``home_line=True`` drops line 0 (ArduPilot home).

    Raises:
        FormatError: Wrong header, a line without 12 fields, a bad number, or indices not
            running 0, 1, ...
    """
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        first = lines[0].strip() if lines else ""
        raise FormatError(f"not a WPL file: header {first[:40]!r} is not {HEADER!r}")
    items: list[MissionItem] = []
    expected = 0
    for n, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        where = f"line {n}"
        if len(fields) != 12:
            raise FormatError(f"{where}: {len(fields)} fields, a WPL 110 line has 12")
        index = _parse_int(fields[0], f"{where} index")
        if index != expected:
            raise FormatError(f"{where}: index {index}, expected {expected}")
        expected += 1
        frame = _parse_int(fields[2], f"{where} frame")
        p = [_parse_float(f, f"{where} field {k + 5}") for k, f in enumerate(fields[4:8])]
        if frame in GLOBAL_FRAMES:
            lat, lon = (_parse_float(f, f"{where} lat/lon") for f in fields[8:10])
            if not (abs(lat) < 91 and abs(lon) < 181):  # inf/nan fail too
                raise FormatError(f"{where}: {lat}, {lon} is not a latitude/longitude")
            x, y = round(lat * E7), round(lon * E7)
            if abs(x) > 90 * E7 or abs(y) > 180 * E7:
                raise FormatError(f"{where}: {lat}, {lon} is not a latitude/longitude")
        else:
            x, y = (_parse_int(f, f"{where} x/y") for f in fields[8:10])
        items.append(
            MissionItem(
                seq=index,
                current=_parse_int(fields[1], f"{where} current"),
                frame=frame,
                command=_parse_int(fields[3], f"{where} command"),
                param1=p[0],
                param2=p[1],
                param3=p[2],
                param4=p[3],
                x=x,
                y=y,
                z=_parse_float(fields[10], f"{where} altitude"),
                autocontinue=_parse_int(fields[11], f"{where} autocontinue"),
            )
        )
    if home_line:
        if not items:
            raise FormatError("home_line=True but the file holds no line 0")
        items = [it.replace(seq=it.seq - 1) for it in items[1:]]
    return tuple(items)


def read_wpl(path: str | Path, *, home_line: bool = False) -> tuple[MissionItem, ...]:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{path} is not a text file") from None
    return loads_wpl(text, home_line=home_line)


__all__ = ["HEADER", "dumps_wpl", "loads_wpl", "read_wpl", "write_wpl"]
