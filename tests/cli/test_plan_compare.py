from __future__ import annotations

import json

import pytest

from gcqap_mission import Plan
from gcqap_mission.cli.app import run


@pytest.fixture
def scenario_file(tmp_path, small_scenario):
    path = tmp_path / "scenario.json"
    path.write_text(small_scenario.to_json())
    return path


def test_plan_writes_plan_and_plot(tmp_path, scenario_file, capsys):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    code = run(
        [
            "plan",
            "--scenario",
            str(scenario_file),
            "--scheme",
            "snrp",
            "--seed",
            "4",
            "--output",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    for needle in (
        "outage priority",
        "outage non-priority",
        "condensation time",
        "training time",
        "oracle",
    ):
        assert needle in text
    p = Plan.load(out)
    assert p.scheme == "snrp" and p.seed == 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_plan_episodes_override(tmp_path, scenario_file):
    out = tmp_path / "plan.json"
    assert (
        run(
            [
                "plan",
                "--scenario",
                str(scenario_file),
                "--episodes",
                "3",
                "--no-oracle",
                "--output",
                str(out),
            ]
        )
        == 0
    )
    p = Plan.load(out)
    assert len(p.training_returns) == 3 and p.oracle is None


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["plan", "--seed", "-1"], "--seed"),
        (["plan", "--scheme", "magic"], "--scheme"),
        (["plan", "--episodes", "0"], "--episodes"),
        (["plan", "--scenario", "/no/such/file.json"], "scenario"),
        (["plan", "--bogus"], "--bogus"),
        (["compare", "--seeds", "0"], "--seeds"),
        (["plan", "--max-accel", "-1"], "--max-accel"),
        (["compare", "--max-accel", "0"], "--max-accel"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle, capsys):
    assert run(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and needle in err[-1]


def test_bad_scenario_content_names_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"radio": {"noise_dbm": "loud"}}))
    assert run(["plan", "--scenario", str(bad)]) == 2
    assert "radio.noise_dbm" in capsys.readouterr().err
    bad.write_text(json.dumps({"v_max_m_s": 1.0, "num_waypoints": 10}))
    assert run(["plan", "--scenario", str(bad), "--no-oracle"]) == 2
    assert "v_max_m_s" in capsys.readouterr().err


def test_compare_prints_mean_and_std_per_scheme(tmp_path, scenario_file, capsys):
    raw = tmp_path / "raw.json"
    assert (
        run(
            [
                "compare",
                "--seeds",
                "2",
                "--scenario",
                str(scenario_file),
                "--episodes",
                "3",
                "--json",
                str(raw),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    for label in ("GC-k-means", "GC-SNRP", "GC-QAP"):
        assert label in text
    assert "±" in text
    data = json.loads(raw.read_text())
    assert len(data["results"]["qap"]["outage_network"]) == 2


def test_help_explains_every_option(capsys):
    assert run(["plan", "--help"]) == 0
    text = capsys.readouterr().out
    for opt in (
        "--scenario",
        "--scheme",
        "--seed",
        "--episodes",
        "--output",
        "--plot",
        "--interference",
        "--reward",
    ):
        assert opt in text


def test_compare_jobs_gives_the_same_figures(small_scenario):
    """Worker processes change how long a sweep takes, never what it measures."""
    from gcqap_mission.cli.compare import run_compare

    sc = small_scenario.with_updates(
        learning={**small_scenario.learning.model_dump(), "episodes": 3}
    )
    serial = run_compare(sc, seeds=2, first_seed=5, jobs=1)
    parallel = run_compare(sc, seeds=2, first_seed=5, jobs=2)
    for scheme, figures in serial.items():
        for key, values in figures.items():
            if not key.endswith("_s"):  # timings differ
                assert parallel[scheme][key] == values, (scheme, key)


def test_compare_jobs_error_in_a_worker_exits_2(tmp_path, capsys):
    """A plan that fails in a worker (infeasible graph) is still one line naming the field."""
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"v_max_m_s": 1.0, "num_waypoints": 10}))
    assert run(["compare", "--seeds", "1", "--jobs", "2", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and "v_max_m_s" in err[-1]


def test_plan_max_accel_keeps_only_edges_flown_within_a_slot(tmp_path, scenario_file):
    """--max-accel a: the scenario records it, and no graph edge is longer than a vehicle
    accelerating at a (rest to rest, capped at v_max) covers in one slot."""
    out = tmp_path / "plan.json"
    args = ["plan", "--scenario", str(scenario_file), "--episodes", "2", "--no-oracle"]
    assert run([*args, "--max-accel", "10", "--output", str(out)]) == 0
    p = Plan.load(out)
    assert p.scenario.max_accel_m_s2 == 10.0
    v, dt, a = p.scenario.v_max_m_s, p.scenario.slot_s, 10.0
    rest_to_rest_m = v * (dt - v / a)  # v_max reached: accelerate, cruise, brake
    assert p.scenario.step_limit_m == pytest.approx(rest_to_rest_m)
    assert p.graph.step_limit_m == pytest.approx(rest_to_rest_m)


def test_compare_workers_run_one_thread_each():
    """N workers x the libraries' own threads would oversubscribe the cores (and skew timings)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from threadpoolctl import threadpool_info

    from gcqap_mission.sweep.worker import local_worker_init  # compare runs on the sweep engine

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=local_worker_init) as pool:
        info = pool.submit(threadpool_info).result()
    assert info, "numpy's BLAS should be loaded in the worker"
    assert all(lib["num_threads"] == 1 for lib in info), info


def test_plan_without_output_says_the_plan_was_not_written(
    tmp_path, scenario_file, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    before = sorted(tmp_path.iterdir())
    args = ["plan", "--scenario", str(scenario_file), "--episodes", "2", "--no-oracle"]
    assert run(args) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "plan not written: add --output plan.json" in text
    assert sorted(tmp_path.iterdir()) == before
