"""The upload benchmark runs against simulated vehicles and reports each figure with its condition."""

from __future__ import annotations

import dataclasses

import pytest

from gcqap_mission.bench.figures import Figure
from gcqap_mission.bench.mavlink import BenchVehicle, bench_plan, run_upload_bench
from gcqap_mission.mavlink.client import ClientOptions
from sim_vehicle.bench import main
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]


def _by_name(figures: list[Figure]) -> dict[str, Figure]:
    names = [f.name for f in figures]
    assert len(set(names)) == len(names), names
    return {f.name: f for f in figures}


def test_bench_ours_beside_mavsdk_small() -> None:
    base = VehicleConfig(mission_item_timeout_s=0.05, position_rate_hz=1.0)
    configs = [base, dataclasses.replace(base, sysid=2, loss_in=0.2, loss_out=0.2, fault_seed=3)]
    with SimFleet(configs).running() as fleet:
        vehicles = [
            BenchVehicle(label="0% loss", url=fleet.vehicles[0].pymavlink_url, system_id=1),
            BenchVehicle(label="20% loss", url=fleet.vehicles[1].pymavlink_url, system_id=2),
        ]
        figures = run_upload_bench(
            vehicles,
            sizes=(10,),
            trials=2,
            trial_items=10,
            options=ClientOptions(timeout_s=0.3, item_timeout_s=0.05),
        )
        assert fleet.vehicles[1].plan(0)[0].command == bench_plan(10)[0].command
    by_name = _by_name(figures)
    lossless = [by_name[f"{c}, 0% loss, 10 items"] for c in ("ours", "ours (verified)", "MAVSDK")]
    assert all(f.note == "1/1 ok" and f.value is not None and f.value < 5 for f in lossless)
    assert all(f.unit == "s" and f.ok is None for f in lossless)
    assert "MAVSDK, 20% loss x2, 10 items" in by_name
    assert by_name["ours (verified), 20% loss x2, 10 items"].note == "2/2 ok"
    ours_rate = by_name["success rate, 20% loss, 10 items: ours"]
    assert (ours_rate.value, ours_rate.unit, ours_rate.note) == (100.0, "%", "2/2")
    assert "success rate, 20% loss, 10 items: MAVSDK" in by_name


def test_bench_uploads_command_on_given_vehicles(capsys: pytest.CaptureFixture[str]) -> None:
    with SimFleet(1, config=VehicleConfig(position_rate_hz=1.0)).running() as fleet:
        url = fleet.vehicles[0].pymavlink_url
        argv = ["uploads", "--vehicle", f"lossless={url}@1", "--sizes", "5", "--trials", "0"]
        assert main([*argv, "--no-mavsdk"]) == 0
    out = capsys.readouterr().out
    assert "ours, lossless, 5 items " in out
    assert "ours (verified), lossless, 5 items " in out
    assert "(1/1 ok)" in out
    assert "MAVSDK" not in out


def test_bench_uploads_command_names_a_bad_vehicle(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["uploads", "--vehicle", "no-url-here", "--no-mavsdk"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --vehicle: expected LABEL=URL[@SYSID]")
