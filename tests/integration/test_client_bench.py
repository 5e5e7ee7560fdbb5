"""The upload benchmark runs against simulated vehicles and reports each figure with its condition."""

from __future__ import annotations

import dataclasses

import pytest

from gcqap_mission.mavlink.bench import BenchVehicle, bench_plan, main, run_upload_bench
from gcqap_mission.mavlink.client import ClientOptions
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]


def test_bench_ours_beside_mavsdk_small() -> None:
    base = VehicleConfig(mission_item_timeout_s=0.05, position_rate_hz=1.0)
    configs = [base, dataclasses.replace(base, sysid=2, loss_in=0.2, loss_out=0.2, fault_seed=3)]
    with SimFleet(configs).running() as fleet:
        vehicles = [
            BenchVehicle(label="0% loss", url=fleet.vehicles[0].pymavlink_url, system_id=1),
            BenchVehicle(label="20% loss", url=fleet.vehicles[1].pymavlink_url, system_id=2),
        ]
        report = run_upload_bench(
            vehicles,
            sizes=(10,),
            trials=2,
            trial_items=10,
            options=ClientOptions(timeout_s=0.3, item_timeout_s=0.05),
        )
        assert fleet.vehicles[1].plan(0)[0].command == bench_plan(10)[0].command
    clients = {(f.client, f.condition) for f in report.figures}
    assert {("ours", "0% loss"), ("ours (verified)", "0% loss"), ("MAVSDK", "0% loss")} <= clients
    assert ("MAVSDK", "20% loss x2") in clients
    lossless = [f for f in report.figures if f.condition == "0% loss"]
    assert all(f.successes == 1 and f.seconds is not None and f.seconds < 5 for f in lossless)
    assert any(
        line.startswith("success rate at 20% loss, 10 items: ours ") for line in report.lines()
    )
    ours_trials = next(
        f for f in report.figures if f.condition == "20% loss x2" and f.client != "MAVSDK"
    )
    assert ours_trials.successes == 2


def test_bench_main_without_mavsdk(capsys: pytest.CaptureFixture[str]) -> None:
    with SimFleet(1, config=VehicleConfig(position_rate_hz=1.0)).running() as fleet:
        url = fleet.vehicles[0].pymavlink_url
        assert main([f"lossless={url}@1", "--sizes", "5", "--trials", "0", "--no-mavsdk"]) == 0
    out = capsys.readouterr().out
    assert "ours             lossless        5 items" in out
    assert "ours (verified)  lossless        5 items" in out
