"""The ``sim`` command: a subprocess on free ports that prints where it listens, answers a
heartbeat and exits 0 on SIGINT; bad input exits 2 with a one-line reason naming the flag."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

import click
import pytest
import typer
from pymavlink.dialects.v20 import common as mav2
from typer.testing import CliRunner

from gcqap_mission.cli.app import run as cli_run
from gcqap_mission.errors import ConfigError
from sim_vehicle import RawGcs
from sim_vehicle.__main__ import main
from sim_vehicle.cli import build_config

pytestmark = pytest.mark.integration

LISTEN = re.compile(r"vehicle (\d+): sysid (\d+) listening on udp 127\.0\.0\.1:(\d+)")


GCQAP_MISSION = str(Path(sys.executable).with_name("gcqap-mission"))


@pytest.mark.parametrize(
    "launcher",
    [[sys.executable, "-m", "sim_vehicle"], [GCQAP_MISSION, "sim"]],
    ids=["python-m", "gcqap-mission"],
)
def test_sim_runs_answers_and_stops_on_sigint(launcher: list[str]) -> None:
    key = "ab" * 32
    proc = subprocess.Popen(
        [
            *launcher,
            "--vehicles",
            "3",
            "--base-port",
            "0",
            "--speedup",
            "5",
            "--home",
            "47.0,8.0,400",
            "--signing-key",
            key,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        found: dict[int, int] = {}
        deadline = time.monotonic() + 20.0
        while len(found) < 3 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if m := LISTEN.search(line):
                assert int(m.group(2)) == int(m.group(1)) + 1
                found[int(m.group(2))] = int(m.group(3))
        assert sorted(found) == [1, 2, 3] and len(set(found.values())) == 3
        for sysid, port in found.items():
            with RawGcs(port, signing_key=bytes.fromhex(key)) as gcs:
                gcs.heartbeat()
                hb = gcs.expect("HEARTBEAT", timeout_s=3.0)
                assert hb.get_srcSystem() == sysid and hb.get_srcComponent() == 1
                gcs.send(mav2.MAVLink_command_long_message(sysid, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
                home = gcs.expect("HOME_POSITION", timeout_s=3.0)
                assert home.latitude == 470_000_000 and home.altitude == 400_000
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10.0)
        assert proc.returncode == 0, err
        assert "stopped" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--home", "47.0,8.0"], "--home"),
        (["--home", "95,8,0"], "--home"),
        (["--loss", "-0.1"], "--loss"),
        (["--signing-key", "abcd"], "--signing-key"),
        (["--signing-key", "zz" * 32], "--signing-key"),
        (["--speedup", "0"], "--speedup"),
        (["--vehicles", "0"], "--vehicles"),
        (["--allow-unsigned", "HEARTBEAT,NOPE"], "--allow-unsigned"),
        (["--base-port", "65535", "--vehicles", "3"], "--base-port"),
    ],
)
def test_bad_input_exits_2_naming_the_flag(
    args: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"error: {flag}:")


@pytest.mark.parametrize("args", [["--vehicles", "abc"], ["--no-such-flag"]])
def test_usage_errors_exit_2_on_one_line(
    args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    assert err.endswith("(see 'python -m sim_vehicle --help')")


def test_main_cli_maps_sim_config_errors_to_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_run(["sim", "--signing-key", "12"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--signing-key" in err


def test_port_in_use_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    with RawGcs(1) as blocker:  # any bound UDP socket on 127.0.0.1
        port = blocker.sock.getsockname()[1]
        assert main(["--base-port", str(port)]) == 1
    assert "LinkError" in capsys.readouterr().err


def test_entry_point_registers_sim_on_the_main_cli() -> None:
    (ep,) = [ep for ep in entry_points(group="gcqap_mission.commands") if ep.name == "sim"]
    assert ep.value == "sim_vehicle.cli:register"
    app = typer.Typer()
    app.command("other")(lambda: None)  # with two commands, sim is a subcommand as in the CLI
    ep.load()(app)
    result = CliRunner().invoke(app, ["sim", "--help"])
    assert result.exit_code == 0 and "--signing-key" in result.output
    result = CliRunner().invoke(app, ["sim", "--home", "x"])
    assert isinstance(result.exception, ConfigError) and result.exception.field == "--home"
    assert not isinstance(result.exception, click.UsageError)


def test_build_config_maps_flags() -> None:
    cfg = build_config(
        home="1.5,2.5,30",
        speedup=3.0,
        max_speed=9.0,
        cruise_speed=12.0,
        loss=0.1,
        duplicate=0.0,
        reorder=0.0,
        delay=0.0,
        delay_s=0.1,
        seed=4,
        signing_key="00" * 32,
        allow_unsigned="heartbeat,radio_status",
        max_items=10,
    )
    assert (cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m) == (1.5, 2.5, 30.0)
    assert cfg.loss_in == cfg.loss_out == 0.1 and cfg.cruise_speed_m_s == 9.0
    assert cfg.signing_key == bytes(32) and cfg.allow_unsigned == {"HEARTBEAT", "RADIO_STATUS"}


def test_state_dir_keeps_each_vehicle_state(tmp_path: Path) -> None:
    state = tmp_path / "state"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_vehicle",
            "--vehicles",
            "2",
            "--base-port",
            "0",
            "--state-dir",
            str(state),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        seen = 0
        deadline = time.monotonic() + 20.0
        while seen < 2 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen += bool(LISTEN.search(line))
        assert seen == 2
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10.0)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert sorted(p.name for p in state.iterdir()) == ["vehicle-1.json", "vehicle-2.json"]


def test_state_dir_that_is_a_file_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = cli_run(["sim", "--state-dir", str(blocker / "sub")])
    assert code == 2 and "--state-dir" in capsys.readouterr().err
