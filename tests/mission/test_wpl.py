"""QGC WPL 110: exact round trips, pymavlink's loader (MAVProxy's) reads our files to our items,
MAVProxy ``wp load`` uploads them unchanged to a simulated vehicle, bad files."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission.errors import FormatError
from gcqap_mission.mission.convert import trajectory_to_mission
from gcqap_mission.mission.items import MissionItem, MissionType
from gcqap_mission.mission.wpl import dumps_wpl, loads_wpl, read_wpl, write_wpl
from gcqap_mission.model.scenario import Scenario
from tests.support.conversion_cases import mission_items_lists

_HAS_LOCATION_FRAMES = (0, 3, 5, 6, 10, 11)


def _example():
    pos = np.array([[150.0, 50.0], [150.0, 50.0], [400.0, 50.0], [400.0, 300.0], [700.0, 300.0]])
    return trajectory_to_mission(pos, scenario=Scenario(), uav=0)


def _any_current(items, data) -> tuple:
    return tuple(it.replace(current=data.draw(st.integers(0, 1))) for it in items)


@settings(max_examples=150, deadline=None)
@given(items=mission_items_lists(), data=st.data(), home=st.booleans())
def test_wpl_round_trip_is_exact(items, data, home: bool) -> None:
    items = _any_current(items, data)  # WPL carries `current`
    text = dumps_wpl(items, home=(473977420, 85455940, 488.0) if home else None)
    assert loads_wpl(text, home_line=home) == items
    if home:
        first = text.splitlines()[1].split("\t")
        assert first[:4] == ["0", "1", "0", "16"] and float(first[10]) == 488.0


def test_wpl_layout(tmp_path: Path) -> None:
    m = _example()
    path = tmp_path / "uav0.waypoints"
    write_wpl(path, m.mission)
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    assert len(lines) == len(m.mission) + 1
    fields = lines[1].split("\t")
    assert len(fields) == 12 and fields[:4] == ["0", "1", "6", "22"]
    assert len(fields[8].split(".")[1]) >= 7  # at least 7 decimals of latitude
    assert read_wpl(path) == m.mission


def _pymavlink_items(path: Path) -> tuple[MissionItem, ...]:
    """Load with pymavlink's MAVWPLoader (what MAVProxy's ``wp load`` calls) and convert each
    line the way MAVProxy does before sending MISSION_ITEM_INT: ``int(x * 1e7)`` for items with a
    location."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    count = loader.load(str(path))
    out = []
    for k in range(count):
        w = loader.wp(k)
        global_frame = w.frame in _HAS_LOCATION_FRAMES
        out.append(
            MissionItem(
                seq=w.seq,
                command=w.command,
                frame=w.frame,
                param1=w.param1,
                param2=w.param2,
                param3=w.param3,
                param4=w.param4,
                x=int(w.x * 1.0e7) if global_frame else int(w.x),
                y=int(w.y * 1.0e7) if global_frame else int(w.y),
                z=w.z,
                current=w.current,
                autocontinue=w.autocontinue,
            )
        )
    return tuple(out)


@settings(max_examples=60, deadline=None)
@given(items=mission_items_lists(), data=st.data())
def test_pymavlink_loader_reads_our_wpl_to_our_items(tmp_path_factory, items, data) -> None:
    items = _any_current(items, data)
    if items[0].command == 0:  # pymavlink turns a command-0 line 0 (Mission Planner home) into 16
        items = (items[0].replace(command=16), *items[1:])
    path = tmp_path_factory.mktemp("wpl") / "m.waypoints"
    write_wpl(path, items)
    assert _pymavlink_items(path) == items


def test_naive_seven_decimals_would_not_survive_mavproxy_truncation() -> None:
    # why the quarter-step offset: 473977447 written with 7 decimals truncates to ...446
    assert int(float("47.3977447") * 1e7) == 473977446
    text = dumps_wpl([MissionItem(seq=0, command=16, x=473977447, y=85455941, z=100.0)])
    lat = text.splitlines()[1].split("\t")[8]
    assert int(float(lat) * 1e7) == 473977447 and round(float(lat) * 1e7) == 473977447


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "header"),
        ("QGC WPL 100\n", "header"),
        ("QGC WPL 110\n0\t1\t6\t16\t0\t0\t0\t0\t47.1\t8.5\t100\n", "11 fields"),
        ("QGC WPL 110\n1\t1\t6\t16\t0\t0\t0\t0\t47.1\t8.5\t100\t1\n", "index 1"),
        ("QGC WPL 110\n0\t1\t6\t16\tx\t0\t0\t0\t47.1\t8.5\t100\t1\n", "not a number"),
        ("QGC WPL 110\n0\t1\t6\t16\t0\t0\t0\t0\t147.1\t8.5\t100\t1\n", "latitude"),
        ("QGC WPL 110\n0\t1\t2\t178\t1\t15\t-1\t0\t0.5\t0\t0\t1\n", "not an integer"),
    ],
)
def test_bad_wpl_files_raise_format_error(text: str, message: str) -> None:
    with pytest.raises(FormatError, match=message):
        loads_wpl(text)


def test_wpl_refuses_what_it_cannot_hold(tmp_path: Path) -> None:
    m = _example()
    with pytest.raises(FormatError, match="MISSION items only"):
        dumps_wpl(m.fence)
    with pytest.raises(FormatError, match="seq"):
        dumps_wpl(m.mission[1:])
    with pytest.raises(FormatError, match="cannot read"):
        read_wpl(tmp_path / "missing.waypoints")
    with pytest.raises(FormatError, match="no line 0"):
        loads_wpl("QGC WPL 110\n", home_line=True)


# ----------------------------------------------------------------- MAVProxy against a vehicle
@pytest.mark.integration
def test_mavproxy_wp_load_uploads_our_wpl_unchanged(tmp_path: Path) -> None:
    sim_vehicle = pytest.importorskip("sim_vehicle")
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    m = _example()
    path = tmp_path / "uav0.waypoints"
    write_wpl(path, m.mission)
    with sim_vehicle.SimFleet(1).running() as fleet:
        v = fleet.vehicles[0]
        proc = subprocess.Popen(
            [
                sys.executable,
                str(mavproxy),
                f"--master=udpout:127.0.0.1:{v.port}",
                f"--target-system={v.sysid}",
                "--target-component=1",
                "--no-state",
                "--default-modules=wp",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            cwd=tmp_path,
            text=True,
        )
        lines: list[str] = []
        detected = threading.Event()

        def read_output() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                lines.append(line)
                if "Detected vehicle" in line:  # MAVProxy heard its heartbeat (after a prompt too)
                    detected.set()

        reader = threading.Thread(target=read_output, daemon=True)
        reader.start()
        try:
            assert detected.wait(90.0), "".join(lines)[-2000:]
            assert proc.stdin is not None
            proc.stdin.write(f"wp load {path}\n")
            proc.stdin.flush()
            sim_vehicle.wait_until(
                lambda: len(v.plan(MissionType.MISSION)) == len(m.mission), timeout_s=20.0
            )
        finally:
            if proc.stdin is not None:
                proc.stdin.close()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            reader.join(timeout=10)
            if proc.stdout is not None:
                proc.stdout.close()
        out = "".join(lines)
        held = v.plan(MissionType.MISSION)
    diffs = {
        it.seq: it.differences(ours) for it, ours in zip(held, m.mission, strict=True) if it != ours
    }
    assert held == m.mission, (diffs, out[-2000:])
    assert math.isnan(held[0].param4)
