"""sim_vehicle against MAVProxy driven non-interactively: ``wp load`` of a QGC WPL 110 file, then
``wp list`` / ``wp save`` shows the same items the vehicle holds."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gcqap_mission.mission.items import MavCmd, MavFrame, MissionType
from sim_vehicle import SimFleet, VehicleConfig, wait_until

pytestmark = pytest.mark.integration

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
SYSID = 2
TIMEOUT_S = 30.0

# (command, p1, p2, p3, p4, lat, lon, alt): a takeoff, a speed change and waypoints.
ROWS = [
    (MavCmd.NAV_TAKEOFF, 0.0, 0.0, 0.0, 0.0, 47.3977420, 8.5455940, 15.0),
    (MavCmd.DO_CHANGE_SPEED, 1.0, 6.5, -1.0, 0.0, 0.0, 0.0, 0.0),
    *[
        (
            MavCmd.NAV_WAYPOINT,
            1.0 * (i % 2),
            2.5,
            0.0,
            0.0,
            47.3977420 + 0.00012345 * i,
            8.5455940 - 0.00006789 * i,
            20.0 + i,
        )
        for i in range(1, 9)
    ],
]


def _write_wpl(path: Path) -> None:
    lines = ["QGC WPL 110"]
    for i, (cmd, p1, p2, p3, p4, lat, lon, alt) in enumerate(ROWS):
        frame = MavFrame.MISSION if cmd == MavCmd.DO_CHANGE_SPEED else MavFrame.GLOBAL_RELATIVE_ALT
        lines.append(
            "\t".join(
                [
                    str(i),
                    "1" if i == 0 else "0",
                    str(int(frame)),
                    str(int(cmd)),
                    f"{p1:.6f}",
                    f"{p2:.6f}",
                    f"{p3:.6f}",
                    f"{p4:.6f}",
                    f"{lat:.8f}",
                    f"{lon:.8f}",
                    f"{alt:.6f}",
                    "1",
                ]
            )
        )
    path.write_text("\n".join(lines) + "\n")


def _read_wpl(path: Path) -> list[list[float]]:
    lines = path.read_text().splitlines()
    assert lines[0].strip() == "QGC WPL 110"
    return [[float(f) for f in line.split("\t")] for line in lines[1:] if line.strip()]


def _wait_line(lines: queue.Queue[str], needle: str, deadline: float) -> str:
    while (left := deadline - time.monotonic()) > 0:
        try:
            line = lines.get(timeout=left)
        except queue.Empty:
            break
        if needle in line:
            return line
    pytest.fail(f"MAVProxy never printed {needle!r}")


def test_mavproxy_wp_load_and_list(tmp_path: Path) -> None:
    src, out = tmp_path / "mission.txt", tmp_path / "saved.txt"
    _write_wpl(src)
    with SimFleet([VehicleConfig(sysid=SYSID)]).running() as fleet:
        v = fleet.vehicles[0]
        proc = subprocess.Popen(
            [
                sys.executable,
                str(MAVPROXY),
                f"--master={v.pymavlink_url}",
                f"--target-system={SYSID}",
                "--target-component=1",
                "--no-state",
                "--default-modules=wp,misc",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
        )
        assert proc.stdin is not None and proc.stdout is not None
        lines: queue.Queue[str] = queue.Queue()
        reader = threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True)  # type: ignore[union-attr]
        reader.start()
        deadline = time.monotonic() + TIMEOUT_S
        try:
            _wait_line(lines, f"Detected vehicle {SYSID}:1", deadline)
            proc.stdin.write(f"wp load {src}\n")
            proc.stdin.flush()
            assert wait_until(
                lambda: len(v.plan(MissionType.MISSION)) == len(ROWS),
                timeout_s=deadline - time.monotonic(),
            )
            proc.stdin.write(f"wp list\nwp save {out}\n")
            proc.stdin.flush()
            _wait_line(lines, f"Saved {len(ROWS)} waypoints", deadline)
            proc.stdin.close()
            proc.wait(timeout=max(1.0, deadline - time.monotonic()))  # exits (status 1) at EOF
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            reader.join(5.0)
            proc.stdout.close()
            if not proc.stdin.closed:
                proc.stdin.close()
        stored = v.plan(MissionType.MISSION)
    # The vehicle holds what the file says (MAVProxy truncates degrees * 1e7 to an int: +-1).
    for row, it in zip(ROWS, stored, strict=True):
        cmd, p1, p2, p3, p4, lat, lon, alt = row
        assert (it.command, it.param1, it.param2, it.param3, it.param4) == (cmd, p1, p2, p3, p4)
        assert abs(it.x - lat * 1e7) <= 1 and abs(it.y - lon * 1e7) <= 1 and it.z == alt
        assert it.current == (1 if it.seq == 0 else 0) and it.autocontinue == 1
    # And MAVProxy's `wp list` read back the same items.
    saved = _read_wpl(out)
    assert len(saved) == len(ROWS)
    for line, it in zip(saved, stored, strict=True):
        assert int(line[0]) == it.seq and int(line[2]) == it.frame and int(line[3]) == it.command
        assert line[4:8] == pytest.approx([it.param1, it.param2, it.param3, it.param4], abs=1e-6)
        assert line[8] == pytest.approx(it.x * 1e-7, abs=1.5e-6)  # MAVProxy saves 6 decimals
        assert line[9] == pytest.approx(it.y * 1e-7, abs=1.5e-6)
        assert line[10] == pytest.approx(it.z, abs=1e-5)
