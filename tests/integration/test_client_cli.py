"""``gcqap-mission upload`` end to end against a simulated vehicle over 127.0.0.1."""

from __future__ import annotations

import asyncio
import socket
import time
from pathlib import Path

import pytest

from gcqap_mission.cli.app import run
from gcqap_mission.mission.convert import mission_for_uav
from gcqap_mission.planner import Plan
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

KEY_HEX = "ab" * 32


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from gcqap_mission import GeneratedUsers, LearningParams, Scenario

    scenario = Scenario(
        users=GeneratedUsers(count=40, priority_fraction=0.2, seed=3),
        num_waypoints=16,
        v_max_m_s=20.0,
        grid_spacing_m=50.0,
        learning=LearningParams(episodes=5, slots_per_episode=20, eval_rollouts=1),
    )
    folder = tmp_path_factory.mktemp("upload")
    (folder / "scenario.json").write_text(scenario.to_json())
    out = folder / "plan.json"
    code = run(
        ["plan", "--scenario", str(folder / "scenario.json"), "--no-oracle", "--output", str(out)]
    )
    assert code == 0 and out.exists()
    return out


async def test_upload_mission_fence_rally_signed(
    plan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = Plan.load(plan_file)
    expected = mission_for_uav(plan, 1)
    config = VehicleConfig(signing_key=bytes.fromhex(KEY_HEX))
    async with SimFleet(1, config=config) as fleet:
        v = fleet.vehicles[0]
        argv = [
            "upload",
            "--plan",
            str(plan_file),
            "--uav",
            "1",
            "--url",
            v.pymavlink_url,
            "--system-id",
            str(v.sysid),
            "--signing-key",
            KEY_HEX,
        ]  # fence and rally points by default, as REST and the console upload them
        code = await asyncio.to_thread(run, argv)
        out = capsys.readouterr().out
        assert code == 0, out
        assert v.plan(0) == expected.mission
        assert expected.fence and expected.rally  # the scenario includes both (the default)
        assert v.plan(1) == expected.fence
        assert v.plan(2) == expected.rally
        assert f"MISSION: accepted {len(expected.mission)} items, plan id {v.plan_id(0)}" in out
        assert "FENCE: accepted" in out and "RALLY: accepted" in out


async def test_upload_wrong_key_fails_with_one_line(
    plan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = VehicleConfig(signing_key=bytes.fromhex(KEY_HEX))
    async with SimFleet(1, config=config) as fleet:
        v = fleet.vehicles[0]
        argv = [
            "upload",
            "--plan",
            str(plan_file),
            "--uav",
            "0",
            "--url",
            v.pymavlink_url,
            "--signing-key",
            "cd" * 32,
            "--timeout",
            "3",
        ]
        code = await asyncio.to_thread(run, argv)
        captured = capsys.readouterr()
        assert code == 1
        assert v.plan(0) == ()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: MissionTimeout")


@pytest.mark.parametrize("extra", [["--no-fence", "--no-rally"], []], ids=["mission", "all_plans"])
async def test_upload_without_a_key_to_a_signed_vehicle_ends_within_its_deadline(
    plan_file: Path, capsys: pytest.CaptureFixture[str], extra: list[str]
) -> None:
    from gcqap_mission.cli.upload import EXIT_MARGIN_S

    config = VehicleConfig(signing_key=bytes.fromhex(KEY_HEX))
    async with SimFleet(1, config=config) as fleet:
        v = fleet.vehicles[0]
        argv = ["upload", "--plan", str(plan_file), "--uav", "0", "--url", v.pymavlink_url]
        start = time.monotonic()
        code = await asyncio.to_thread(run, [*argv, "--timeout", "3.5", *extra])
        elapsed = time.monotonic() - start
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 1
        assert elapsed <= 3.5 + EXIT_MARGIN_S, elapsed
        assert len(err) == 1 and err[0].startswith("error: MissionTimeout"), err
        assert "no signing key" in err[0]
        assert v.plan(0) == ()


def test_upload_to_a_vehicle_that_does_not_answer(
    plan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))  # a port that is bound but never answers
        port = sock.getsockname()[1]
        code = run(
            ["upload", "--plan", str(plan_file), "--uav", "0", "--url", f"udpout:127.0.0.1:{port}"]
        )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "MissionTimeout" in err[0]
    assert "heard nothing at all (no HEARTBEAT, no reply)" in err[0], err  # what it heard


async def test_upload_to_the_wrong_system_id_says_which_systems_it_heard(
    plan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    async with SimFleet(1) as fleet:
        v = fleet.vehicles[0]
        argv = [
            "upload",
            "--plan",
            str(plan_file),
            "--uav",
            "0",
            "--url",
            v.pymavlink_url,
            "--system-id",
            "7",
            "--timeout",
            "3",
        ]
        code = await asyncio.to_thread(run, argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "MissionTimeout" in err[0], err
    assert "heard nothing from system 7, only from system(s) 1" in err[0], err


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--url", "udpout:127.0.0.1"], "--url"),
        (["--url", "serial:/dev/ttyUSB0:57600"], "--url"),
        (["--url", "udpout:127.0.0.1:5760", "--signing-key", "abc"], "--signing-key"),
        (["--url", "udpout:127.0.0.1:5760", "--signing-key", "zz" * 32], "--signing-key"),
    ],
)
def test_bad_arguments_exit_2(
    plan_file: Path, capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    code = run(["upload", "--plan", str(plan_file), "--uav", "0", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {field}: ")


def test_unknown_uav_exit_2(plan_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = run(
        ["upload", "--plan", str(plan_file), "--uav", "99", "--url", "udpout:127.0.0.1:5760"]
    )
    assert code == 2 and "--uav" in capsys.readouterr().err


async def test_upload_no_fence_no_rally_sends_the_mission_alone(
    plan_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = Plan.load(plan_file)
    async with SimFleet(1) as fleet:
        v = fleet.vehicles[0]
        argv = [
            "upload",
            "--plan",
            str(plan_file),
            "--uav",
            "0",
            "--url",
            v.pymavlink_url,
            "--system-id",
            str(v.sysid),
            "--no-fence",
            "--no-rally",
        ]
        code = await asyncio.to_thread(run, argv)
        out = capsys.readouterr().out
        assert code == 0, out
        assert v.plan(0) == mission_for_uav(plan, 0).mission
        assert v.plan(1) == () and v.plan(2) == ()
        assert "FENCE: not sent (--no-fence)" in out and "RALLY: not sent (--no-rally)" in out
