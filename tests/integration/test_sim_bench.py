"""The vehicle benchmarks' command line: the capacity figure through its peer process."""

from __future__ import annotations

import re

import pytest

from sim_vehicle.bench import bench_capacity, main

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]


def test_capacity_counts_what_a_few_vehicles_send() -> None:
    figures = bench_capacity([3], window_s=0.5)
    per_n, best = figures
    assert per_n.name.startswith("N =    3 vehicles") and per_n.unit == "% of one core"
    assert per_n.value is not None and 0 < per_n.value < 100
    assert "of the 39/s due" in per_n.note  # 13 messages/s per vehicle
    # the peer, a separate process, heard the vehicles (how much of their rate depends on load)
    received = re.match(r"peer received (\d+) msg/s", per_n.note)
    assert received is not None and int(received.group(1)) > 0, per_n.note
    assert best.unit == "vehicles" and best.value in (0, 3)


def test_vehicles_command_prints_one_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicles", "--quick", "--skip-upload", "--skip-capacity"]) == 0
    assert capsys.readouterr().out == ""
    assert main(["vehicles", "--window", "0"]) == 2
    assert "--window" in capsys.readouterr().err
