"""gcqap-mission sweep and size end to end: exit codes, files, a killed driver resumed."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from gcqap_mission.cli.app import run
from gcqap_mission.sweep import expand, read_rows, spec_from_dict
from gcqap_mission.sweep.sizing import size_fleet
from gcqap_mission.sweep.store import JOURNAL

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 4, "slots_per_episode": 20, "eval_rollouts": 4},
}
SPEC = {
    "preset": "letter",
    "scenario": SMALL,
    "grid": {"radio.mu_pr": [15, 60], "num_uavs": [2, 3]},
    "schemes": ["qap", "kmeans"],
    "seeds": 2,
}


def _write(tmp_path: Path, data: object, name: str = "spec.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({**SPEC, "grid": {"radio.mu_prr": [1]}}, "grid.radio.mu_prr"),
        ({**SPEC, "seeds": "five"}, "seeds"),
        ({**SPEC, "grid": {}}, "grid"),
        ({**SPEC, "grid": {"num_uavs": []}}, "grid.num_uavs"),
        (
            {
                **SPEC,
                "grid": {"radio.mu_pr": list(range(1000)), "num_uavs": list(range(1, 11))},
                "seeds": 1000,
            },
            "grid",
        ),
        ({**SPEC, "schemes": ["qaap"]}, "schemes.0"),
        ({**SPEC, "grid": {"num_uavs": ["x"]}}, "grid.num_uavs"),
    ],
)
def test_bad_spec_exits_2_naming_the_field(tmp_path, capsys, spec, needle):
    path = _write(tmp_path, spec)
    assert run(["sweep", str(path), "--results", str(tmp_path / "r.parquet")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {needle}: "), err
    assert not (tmp_path / "r.parquet").exists()


def test_ten_million_cells_say_yes(tmp_path, capsys):
    big = {
        **SPEC,
        "grid": {"radio.mu_pr": list(range(1000)), "num_uavs": list(range(1, 11))},
        "schemes": ["qap"],
        "seeds": 1000,
    }
    assert run(["sweep", str(_write(tmp_path, big)), "--results", str(tmp_path / "r")]) == 2
    assert "--yes" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
        (["--backend", "dask", "--scheduler", "nowhere"], "--scheduler"),
        (["--backend", "gpu"], "--backend"),
        (["--jobs", "0"], "--jobs"),
        (["--batch", "4"], "--batch"),
        (["--backend", "dask", "--batch", "0"], "--batch"),
        (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1", "--jobs", "2"], "--jobs"),
    ],
)
def test_bad_options_exit_2(tmp_path, capsys, args, needle):
    path = _write(tmp_path, SPEC)
    assert run(["sweep", str(path), "--results", str(tmp_path / "r.parquet"), *args]) == 2
    assert needle in capsys.readouterr().err


def test_sweep_writes_rows_and_the_summary_and_resumes(tmp_path, capsys):
    path = tmp_path / "spec.yaml"
    path.write_text(
        "preset: letter\n"
        f"scenario: {json.dumps(SMALL)}\n"
        "grid:\n  radio.mu_pr: [15, 60]\n  num_uavs: [2, 3]\n"
        "schemes: [qap, kmeans]\nseeds: 2\n"
    )
    res = tmp_path / "out.parquet"
    assert run(["sweep", str(path), "--results", str(res), "--jobs", "2"]) == 0
    captured = capsys.readouterr()
    assert "16 cells: 16 run now" in captured.err
    assert "mean [95 % confidence interval] over 2 seeds" in captured.out
    for head in ("outage_priority", "outage_network", "time_plan_s"):  # as REST and the console
        assert head in captured.out
    df = pd.read_parquet(res)
    assert len(df) == 16 and df["error"].isna().all()
    summary = pd.read_csv(tmp_path / "out.summary.csv")
    assert len(summary) == 8 and {
        "outage_priority_mean",
        "outage_priority_low",
        "outage_priority_high",
    } <= set(summary)
    assert (tmp_path / "out.summary.md").read_text().count("\n| letter |") == 8
    assert run(["sweep", str(path), "--results", str(res)]) == 0
    assert "16 cells: 0 run now" in capsys.readouterr().err


def test_killed_driver_resumes_without_running_a_cell_twice(tmp_path, capsys):
    """kill -9 of the driver mid-sweep, then the same command: every cell stored exactly once,
    the rerun runs only the cells the killed run had not finished."""
    spec = {
        **SPEC,
        "grid": {"num_uavs": [2, 3]},
        "schemes": ["qap", "kmeans"],
        "seeds": 30,
        "oracle": False,
    }
    path = _write(tmp_path, spec)
    cells = {c.hash for c in expand(spec_from_dict(spec))}
    res = tmp_path / "r.parquet"
    exe = str(Path(sys.executable).with_name("gcqap-mission"))
    proc = subprocess.Popen(
        [exe, "sweep", str(path), "--results", str(res)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    journal = res / JOURNAL
    try:
        while True:  # wait for the event: ten rows finished
            if journal.exists() and journal.read_text().count("\n") >= 10:
                break
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "no rows appeared"
            threading.Event().wait(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    before = read_rows(res)
    kept = set(before["hash"])
    assert 10 <= len(kept) < len(cells) and len(before) == len(kept)
    assert run(["sweep", str(path), "--results", str(res)]) == 0
    line = capsys.readouterr().err
    m = re.search(r"(\d+) cells: (\d+) run now .*?, (\d+) already stored", line)
    assert m, line
    total, ran, skipped = map(int, m.groups())
    assert (total, ran, skipped) == (len(cells), len(cells) - len(kept), len(kept))
    after = pd.read_parquet(res)
    assert len(after) == len(cells) and after["hash"].is_unique and set(after["hash"]) == cells
    first_run = before["run_id"].iloc[0]
    assert set(after.loc[after["run_id"] == first_run, "hash"]) == kept
    assert not journal.exists()


def test_size_finds_the_smallest_fleet_and_stops(tmp_path):
    rb = {**SMALL, "radio": {"interference": "rb"}}  # where placement and fleet size matter
    common = {"preset": "letter", "scenario": rb, "altitudes_m": [60, 100], "seeds": 3}
    # an unreachable target sweeps every size and reports the closest point
    never = size_fleet(target_priority_outage=0.0, max_uavs=3, **common)
    assert never.answer is None and len(never.points) == 6
    assert never.best is min(never.points, key=lambda p: p.excess)
    # the letter decides no altitude: each point flies the altitude it was given
    assert all(p.flown_altitude_m == p.altitude_m for p in never.points)
    # a target first met at some size: that size, the best altitude there, and nothing beyond
    highs = {(p.num_uavs, p.altitude_m): p.high["outage_priority"] for p in never.points}
    target = min(highs[(3, 60.0)], highs[(3, 100.0)])
    smallest = min(n for (n, _a), h in highs.items() if h <= target)
    found = size_fleet(target_priority_outage=target, max_uavs=3, **common)
    assert found.answer is not None and found.answer.num_uavs == smallest
    assert found.answer.high["outage_priority"] <= target
    assert max(p.num_uavs for p in found.points) == smallest
    for p in found.points:
        assert (
            p.high
            == never.points[
                never.points.index(
                    next(
                        q
                        for q in never.points
                        if (q.num_uavs, q.altitude_m) == (p.num_uavs, p.altitude_m)
                    )
                )
            ].high
        )


def test_size_cli_prints_the_curve_and_draws_it(tmp_path, capsys):
    sc = _write(tmp_path, SMALL, "small.json")
    png = tmp_path / "curve.png"
    args = [
        "size",
        "--target-priority-outage",
        "0",
        "--max-uavs",
        "2",
        "--seeds",
        "2",
        "--altitudes",
        "60,100",
        "--preset",
        "letter",
        "--scenario",
        str(sc),
        "--plot",
        str(png),
        "--jobs",
        "2",
    ]
    assert run(args) == 0
    out = capsys.readouterr().out
    assert "no fleet of 1 to 2 UAVs meets priority outage ≤ 0" in out and "closest:" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.count("\n") >= 5  # the table: 2 sizes x 2 altitudes


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--altitudes", "60,150"], "--altitudes"),  # above the letter's 120 m ceiling
        (["--altitudes", "60,x"], "--altitudes"),
        (["--seeds", "1"], "--seeds"),
        (["--max-uavs", "40"], "--max-uavs"),
        (["--target-network-outage", "2"], "--target-network-outage"),
        (["--preset", "paper"], "preset"),
    ],
)
def test_size_bad_input_exits_2(capsys, args, needle):
    assert run(["size", "--target-priority-outage", "0.1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_ctrl_c_keeps_the_finished_rows(tmp_path, capsys):
    """SIGINT (Ctrl-C) of a sweep on worker processes: exit 130, the finished rows in a part
    file, the workers gone, and the same command finishes the sweep."""
    psutil = pytest.importorskip("psutil")  # comes with the dask extra
    spec = {
        **SPEC,
        "grid": {"num_uavs": [2, 3]},
        "schemes": ["qap", "kmeans"],
        "seeds": 40,
        "oracle": False,
    }
    path = _write(tmp_path, spec)
    res = tmp_path / "r.parquet"
    exe = str(Path(sys.executable).with_name("gcqap-mission"))
    # As from a terminal: Ctrl-C at its default even when this suite runs with SIGINT ignored
    # (a background job of a non-interactive shell), which the sweep would inherit through exec.
    as_from_a_terminal = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
        "os.execv(sys.argv[1], sys.argv[1:])"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            as_from_a_terminal,
            exe,
            "sweep",
            str(path),
            "--results",
            str(res),
            "--jobs",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    journal = res / JOURNAL
    deadline = time.monotonic() + 120
    try:
        while not (journal.exists() and journal.read_text().count("\n") >= 5):
            assert proc.poll() is None, "the sweep ended before Ctrl-C"
            assert time.monotonic() < deadline, "no rows appeared"
            threading.Event().wait(0.02)
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert workers
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        _, alive = psutil.wait_procs(workers, timeout=30)
        assert not alive, alive
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted: the finished rows are in" in err and "Traceback" not in err
    kept = pd.read_parquet(res)  # in a part now, not only in the journal
    assert len(kept) >= 5 and kept["hash"].is_unique
    assert run(["sweep", str(path), "--results", str(res)]) == 0
    assert f"160 cells: {160 - len(kept)} run now" in capsys.readouterr().err
    assert len(pd.read_parquet(res)) == 160


def test_local_backend_needs_no_dask(tmp_path):
    """The base install (no dask extra) runs sweeps locally; --backend dask says what to install."""
    spec = _write(tmp_path, {**SPEC, "grid": {"num_uavs": [2]}, "seeds": 1, "oracle": False})
    code = (
        "import sys; sys.modules['dask'] = None; sys.modules['distributed'] = None\n"
        "from gcqap_mission.cli.app import run\n"
        "sys.exit(run(sys.argv[1:]))"
    )
    base = [sys.executable, "-c", code, "sweep", str(spec)]
    local = subprocess.run(
        [*base, "--results", str(tmp_path / "a"), "--jobs", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert local.returncode == 0, local.stderr
    assert len(pd.read_parquet(tmp_path / "a")) == 2
    dask = subprocess.run(
        [*base, "--results", str(tmp_path / "b"), "--backend", "dask"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert dask.returncode == 2
    assert "--backend: dask.distributed is not installed" in dask.stderr


def test_progress_off_a_terminal_logs_rate_and_time_left(capsys):
    from gcqap_mission.cli.sweep import plans_progress

    with plans_progress(10, "plans", log_every_s=0.0) as advance:
        for done in range(1, 11):
            advance(done, 10)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 10
    assert re.fullmatch(r"plans: 5/10, [\d.]+ plans/s, ~\d+ s left", err[4]), err[4]
