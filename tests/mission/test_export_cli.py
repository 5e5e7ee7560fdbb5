"""``gcqap-mission export`` on a real plan file: valid files, one per UAV, bad input exits 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from gcqap_mission.cli import app as cli_app
from gcqap_mission.cli import export
from gcqap_mission.mission.convert import plan_to_missions, slot_runs
from gcqap_mission.mission.limits import FlightLimits, validate_mission
from gcqap_mission.mission.qgc_plan import read_qgc_plan
from gcqap_mission.mission.wpl import read_wpl
from gcqap_mission.model.scenario import GeneratedUsers, LearningParams, Scenario
from gcqap_mission.planner import Plan, plan


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = Scenario(
        width_m=600,
        height_m=600,
        users=GeneratedUsers(count=20, seed=1),
        num_waypoints=8,
        grid_spacing_m=50.0,
        learning=LearningParams(episodes=5, slots_per_episode=10, eval_rollouts=1),
    )
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    plan(sc, scheme="kmeans", seed=1, oracle=False).save(path)
    return path


def _app() -> typer.Typer:
    app = typer.Typer()
    export.register(app)
    app.command("noop")(lambda: None)  # keep "export" a sub-command
    return app


def test_export_is_a_registered_command() -> None:
    assert "export" in cli_app.COMMAND_MODULES


def test_end_to_end_plan_to_missions_pass_the_validator(plan_file: Path) -> None:
    p = Plan.load(plan_file)
    missions = plan_to_missions(p)
    assert [m.uav for m in missions] == [t.uav for t in p.trajectories]
    limits = FlightLimits.from_scenario(p.scenario)
    for m, t in zip(missions, p.trajectories, strict=True):
        validate_mission(m.mission, limits=limits, origin=p.scenario.origin)
        assert len(m.waypoints) == len(slot_runs(t.positions_m))
        # the holds and the legs (flown until inside the acceptance radius) add up to the plan's
        # duration, T + 1 slots
        radius = p.scenario.mission.acceptance_radius_m
        total_s = sum(w.param1 for w in m.waypoints) + sum(
            max(0.0, float(np.hypot(*(b - a))) - radius) / m.speed_m_s
            for a, b in zip(t.positions_m, t.positions_m[1:], strict=False)
        )
        assert total_s == pytest.approx(len(t.positions_m) * p.scenario.slot_s, abs=0.05)


def test_export_qgc_plan_for_one_uav(plan_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "uav1.plan"
    result = CliRunner().invoke(
        _app(),
        [
            "export",
            "--plan",
            str(plan_file),
            "--uav",
            "1",
            "--format",
            "qgc-plan",
            "--output",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    back = read_qgc_plan(out)
    expected = plan_to_missions(Plan.load(plan_file))[1]
    assert (back.mission, back.fence, back.rally) == (
        expected.mission,
        expected.fence,
        expected.rally,
    )


def test_export_wpl_writes_one_file_per_uav_without_uav(plan_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.waypoints"
    result = CliRunner().invoke(
        _app(), ["export", "--plan", str(plan_file), "--format", "wpl", "--output", str(out)]
    )
    assert result.exit_code == 0, result.output
    missions = plan_to_missions(Plan.load(plan_file))
    for m in missions:
        path = tmp_path / f"m_uav{m.uav}.waypoints"
        assert str(path) in result.output
        assert read_wpl(path) == m.mission
    assert not out.exists()
    # the ArduPilot convention: home as line 0, our items after it
    ap = tmp_path / "ap.waypoints"
    result = CliRunner().invoke(
        _app(),
        [
            "export",
            "--plan",
            str(plan_file),
            "--uav",
            "0",
            "--format",
            "wpl",
            "--output",
            str(ap),
            "--autopilot",
            "ardupilot",
        ],
    )
    assert result.exit_code == 0, result.output
    assert read_wpl(ap, home_line=True) == missions[0].mission


def test_export_geojson_holds_every_uav(plan_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.geojson"
    result = CliRunner().invoke(
        _app(), ["export", "--plan", str(plan_file), "--format", "geojson", "--output", str(out)]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    uavs = {
        f["properties"]["uav"] for f in data["features"] if f["properties"]["kind"] == "trajectory"
    }
    assert uavs == {0, 1, 2}


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--uav", "7", "--format", "wpl"], "--uav"),
        (["--uav", "0", "--format", "wpl", "--speed", "99"], "--speed"),
        (["--uav", "0", "--format", "wpl", "--accel", "-1"], "--accel"),
    ],
)
def test_bad_input_is_a_config_error_naming_the_option(
    plan_file: Path, tmp_path: Path, args: list[str], field: str
) -> None:
    app = _app()
    command = typer.main.get_command(app)
    with pytest.raises(cli_app.ConfigError) as err:
        command.main(
            args=["export", "--plan", str(plan_file), "--output", str(tmp_path / "x"), *args],
            prog_name="gcqap-mission",
            standalone_mode=False,
        )
    assert err.value.field == field


def test_cli_run_exits_2_with_one_line(
    plan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli_app.run(
        [
            "export",
            "--plan",
            str(plan_file),
            "--uav",
            "9",
            "--format",
            "qgc-plan",
            "--output",
            str(tmp_path / "x.plan"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("error: --uav:") and "no UAV 9" in err[-1]
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert (
        cli_app.run(
            ["export", "--plan", str(bad), "--format", "wpl", "--output", str(tmp_path / "y")]
        )
        == 2
    )
    assert "gcqap plan" in capsys.readouterr().err
    assert (
        cli_app.run(
            ["export", "--plan", str(tmp_path / "none.json"), "--format", "wpl", "--output", "z"]
        )
        == 2
    )
    assert "--plan" in capsys.readouterr().err
    assert (
        cli_app.run(["export", "--plan", str(plan_file), "--format", "kmz", "--output", "z"]) == 2
    )
