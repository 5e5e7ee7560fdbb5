"""``gcqap-mission replan-study``: the table, the per-seed JSON, bad options exit 2."""

from __future__ import annotations

import json

import pytest

from gcqap_mission.cli.app import run

SMALL = {
    "users": {"count": 30},
    "num_waypoints": 12,
    "v_max_m_s": 20,
    "grid_spacing_m": 50,
    "learning": {"episodes": 20, "slots_per_episode": 10, "eval_rollouts": 2},
}


@pytest.fixture
def scenario_file(tmp_path):
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(SMALL))
    return path


def test_replan_study_prints_every_strategy_and_writes_seeds(tmp_path, scenario_file, capsys):
    out = tmp_path / "study.json"
    argv = [
        "replan-study",
        "--preset",
        "letter",
        "--scenario",
        str(scenario_file),
        "--seeds",
        "1",
        "--horizon",
        "9",
        "--every",
        "4,6",
        "--cold",
        "--json",
        str(out),
    ]
    assert run(argv) == 0
    text = capsys.readouterr().out
    for needle in (
        "no re-planning",
        "every 4 slots",
        "every 6 slots",
        "every 4 slots, cold",
        "per-slot oracle",
        "1.5 m/s",
        "9 slots",
    ):
        assert needle in text
    data = json.loads(out.read_text())["results"]
    assert len(data["every 4 slots"]["outage_network"]) == 1
    assert data["every 4 slots"]["replans"] == [2.0]
    assert data["every 6 slots"]["replans"] == [1.0]
    assert run([*argv[:-2], "--no-oracle"]) == 0
    assert "per-slot oracle" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "field"),
    [(["--every", "0"], "every"), (["--every", "x"], "every"), (["--speed", "0"], "speed")],
)
def test_replan_study_bad_options_exit_2(scenario_file, capsys, extra, field):
    argv = ["replan-study", "--scenario", str(scenario_file), "--seeds", "1", *extra]
    assert run(argv) == 2
    assert field in capsys.readouterr().err
