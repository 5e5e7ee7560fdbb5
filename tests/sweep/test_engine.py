"""The engine: rows per cell, a resumable results file, failures recorded, the summary."""

from __future__ import annotations

import json
import math
import os
import re
import threading

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from gcqap_mission.errors import ConfigError
from gcqap_mission.sweep import (
    TIMING_COLUMNS,
    aggregate,
    expand,
    read_rows,
    run_cells,
    run_sweep,
    scenario_cells,
    spec_from_dict,
    write_summary,
)
from gcqap_mission.sweep.aggregate import mean_ci
from gcqap_mission.sweep.store import JOURNAL

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 4, "slots_per_episode": 20, "eval_rollouts": 4},
}


def _spec(**over):
    data = {
        "preset": "letter",
        "scenario": SMALL,
        "grid": {"num_uavs": [2, 3]},
        "schemes": ["qap", "kmeans"],
        "seeds": 2,
        "oracle": True,
    }
    data.update(over)
    return spec_from_dict(data)


def _figures(df: pd.DataFrame) -> pd.DataFrame:
    keep = [c for c in df.columns if c not in TIMING_COLUMNS]
    return df[keep].sort_values("hash").reset_index(drop=True)


def test_rows_carry_every_figure_and_the_cell(tmp_path):
    res = tmp_path / "r.parquet"
    out = run_sweep(_spec(), results=res)
    assert (out.total, out.ran, out.skipped, out.failed) == (8, 8, 0, 0)
    df = pd.read_parquet(res)  # the results directory opens as one table
    assert len(df) == 8 and set(df["hash"]) == {c.hash for c in expand(_spec())}
    for col in (
        "outage_priority",
        "outage_non_priority",
        "outage_network",
        "oracle_outage_priority",
        "oracle_outage_non_priority",
        "oracle_outage_network",
        "mean_rate_bps",
        "time_training_s",
        "time_plan_s",
        "num_uavs",
        "seed",
        "preset",
        "scheme",
        "code_version",
        "error",
    ):
        assert col in df.columns, col
    assert df["error"].isna().all()
    assert df["outage_network"].between(0, 1).all()
    assert (df["preset"] == "letter").all()
    # the file is sorted by the cell's parameters, scheme and seed after a complete sweep
    assert list(df["num_uavs"]) == [2, 2, 2, 2, 3, 3, 3, 3]
    # the figures are those of the plan itself
    from gcqap_mission.planner import plan

    row = df.iloc[0]
    cell = next(c for c in expand(_spec()) if c.hash == row["hash"])
    p = plan(cell.scenario(), scheme=cell.scheme, seed=cell.seed, oracle=True)
    assert row["outage_priority"] == p.evaluation.outage_priority
    assert row["oracle_outage_network"] == p.oracle.evaluation.outage_network
    assert json.loads(row["params"]) == {"num_uavs": int(row["num_uavs"])}


def test_rerun_skips_stored_cells_and_extends_a_grown_sweep(tmp_path):
    res = tmp_path / "r.parquet"
    first = run_sweep(_spec(), results=res)
    again = run_sweep(_spec(), results=res)
    assert (again.ran, again.skipped) == (0, 8)
    pd.testing.assert_frame_equal(first.rows, again.rows)
    grown = run_sweep(_spec(grid={"num_uavs": [2, 3, 4]}), results=res)
    assert (grown.ran, grown.skipped, grown.total) == (4, 8, 12)
    df = pd.read_parquet(res)
    assert len(df) == 12 and df["hash"].is_unique


def test_failing_cell_is_recorded_and_the_sweep_goes_on(tmp_path):
    res = tmp_path / "r.parquet"
    out = run_sweep(_spec(grid={"num_uavs": [2, 20]}), results=res)  # 20 UAVs > 16 waypoints
    assert (out.ran, out.failed) == (8, 4)
    bad = out.rows[out.rows["num_uavs"] == 20]
    assert bad["error"].str.contains("num_waypoints").all()
    assert (bad["error_type"] == "ConfigError").all()
    assert bad["outage_network"].isna().all()
    good = out.rows[out.rows["num_uavs"] == 2]
    assert good["error"].isna().all() and good["outage_network"].notna().all()
    # a rerun keeps the failure (a deterministic failure fails again); --retry-failed reruns it
    assert run_sweep(_spec(grid={"num_uavs": [2, 20]}), results=res).ran == 0
    retried = run_sweep(_spec(grid={"num_uavs": [2, 20]}), results=res, retry_failed=True)
    assert (retried.ran, retried.failed) == (4, 4)
    assert len(pd.read_parquet(res)) == 8  # the retried failures replaced, not added


def test_same_rows_in_memory_and_on_disk(tmp_path):
    mem = run_sweep(_spec())
    disk = run_sweep(_spec(), results=tmp_path / "r.parquet")
    assert mem.results is None
    pd.testing.assert_frame_equal(_figures(mem.rows), _figures(disk.rows))


def test_every_finished_row_is_journalled_before_the_parts(tmp_path):
    """Rows reach the journal as plans complete; a driver killed before any part was written
    leaves them there, and the next run moves them into a part (a cut last line is dropped)."""
    res = tmp_path / "r.parquet"
    spec = _spec()
    cancel = threading.Event()
    seen = []

    def progress(done, total):
        seen.append(done)
        lines = (res / JOURNAL).read_text().splitlines()
        assert len(lines) == done  # journalled at once, no part written yet
        if done == 3:
            cancel.set()

    out = run_sweep(spec, results=res, progress=progress, cancel=cancel, flush_s=3600)
    assert out.cancelled and out.ran == 3
    # as a kill -9 would leave it: the rows only in the journal, the last line cut short
    df = read_rows(res)
    assert len(df) == 3
    for part in res.glob("part-*.parquet"):
        part.unlink()
    journal = res / JOURNAL
    journal.write_text(
        "\n".join(
            df.assign(finished_at=df["finished_at"].astype(str)).apply(
                lambda r: json.dumps(
                    {
                        k: (None if isinstance(v, float) and math.isnan(v) else v)
                        for k, v in r.items()
                    },
                    default=str,
                ),
                axis=1,
            )
        )
        + '\n{"hash": "ab'
    )
    assert len(read_rows(res)) == 3
    rest = run_sweep(spec, results=res)
    assert (rest.skipped, rest.ran) == (3, 5)
    final = pd.read_parquet(res)
    assert len(final) == 8 and final["hash"].is_unique
    assert not (res / JOURNAL).exists()


def test_results_of_another_grid_are_refused(tmp_path):
    res = tmp_path / "r.parquet"
    run_sweep(_spec(seeds=1), results=res)
    with pytest.raises(ConfigError) as err:
        run_sweep(_spec(grid={"radio.mu_pr": [15]}, seeds=1), results=res)
    assert err.value.field == "results"
    f = tmp_path / "file.parquet"
    f.write_text("x")
    with pytest.raises(ConfigError) as err:
        run_sweep(_spec(seeds=1), results=f)
    assert err.value.field == "results"


def test_scenario_cells_give_compare_s_figures(small_scenario):
    """compare's table is a sweep of one scenario: the engine's rows are its figures."""
    from gcqap_mission.cli.compare import run_compare
    from gcqap_mission.planner import SCHEMES

    sc = small_scenario.with_updates(
        learning={**small_scenario.learning.model_dump(), "episodes": 3}
    )
    table = run_compare(sc, seeds=2, first_seed=5)
    out = run_cells(scenario_cells(sc, schemes=SCHEMES, seeds=[5, 6], oracle=True))
    for scheme in SCHEMES:
        rows = out.rows[out.rows["scheme"] == scheme].sort_values("seed")
        for key in ("outage_priority", "outage_network", "oracle_outage_priority"):
            assert list(rows[key]) == table[scheme][key], (scheme, key)


def test_summary_is_mean_and_t_interval_over_seeds_within_the_range(tmp_path):
    res = tmp_path / "r.parquet"
    out = run_sweep(_spec(seeds=4, schemes=["qap"]), results=res)
    summary = aggregate(out.rows, keys=out.param_names)
    assert len(summary) == 2
    for _, line in summary.iterrows():
        values = out.rows[out.rows["num_uavs"] == line["num_uavs"]]["outage_network"].to_numpy()
        half = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
        assert line["outage_network_mean"] == pytest.approx(values.mean())
        assert line["outage_network_low"] == pytest.approx(max(0.0, values.mean() - half))
        assert line["outage_network_high"] == pytest.approx(min(1.0, values.mean() + half))
        times = out.rows[out.rows["num_uavs"] == line["num_uavs"]]["time_plan_s"].to_numpy()
        assert times.min() <= line["time_plan_s_low"] <= line["time_plan_s_mean"]
        assert line["time_plan_s_mean"] <= line["time_plan_s_high"] <= times.max()
        assert line["seeds"] == 4 and line["failed"] == 0
    csv_path, md_path = write_summary(summary, res, keys=out.param_names)
    assert csv_path.name == "r.summary.csv" and md_path.name == "r.summary.md"
    assert len(pd.read_csv(csv_path)) == 2
    md = md_path.read_text()
    assert "| num_uavs |" in md.replace("| preset | scheme ", "")
    assert re.search(r"\| 0\.\d{4} \[0\.\d{4}, [01]\.\d{4}\] \|", md), md
    assert mean_ci([0.5])[1] != mean_ci([0.5])[1]  # one seed: no interval (nan)
    assert mean_ci([math.nan, 0.2, 0.4])[2] == 2


def test_raise_for_errors_gives_the_plan_s_own_error(small_scenario):
    """What a table that needs every plan (compare) does with a failed cell: the same error,
    field included, as planning it directly."""
    bad = small_scenario.with_updates(v_max_m_s=1.0, num_waypoints=10)  # graph falls apart
    out = run_cells(scenario_cells(bad, schemes=["qap"], seeds=[0]))
    assert out.failed == 1
    from gcqap_mission.planner import plan

    with pytest.raises(ConfigError) as direct:
        plan(bad, scheme="qap", seed=0)
    with pytest.raises(ConfigError) as via:
        out.raise_for_errors()
    assert via.value.field == direct.value.field == "v_max_m_s"
    assert str(via.value) == str(direct.value)
    run_cells(scenario_cells(small_scenario, schemes=["kmeans"], seeds=[0])).raise_for_errors()


def test_public_surface_is_sorted_and_complete():
    from inspect import ismodule

    import gcqap_mission.sweep as pkg

    assert pkg.__all__ == sorted(pkg.__all__)
    assert pkg.__all__ == sorted(n for n, v in vars(pkg).items() if n[0] != "_" and not ismodule(v))


def test_one_driver_at_a_time_per_results_directory(tmp_path):
    from gcqap_mission.sweep.store import ResultsStore, results_schema

    res = tmp_path / "r.parquet"
    first = ResultsStore(res, results_schema({}))
    with pytest.raises(ConfigError) as err:
        ResultsStore(res, results_schema({}))
    assert err.value.field == "results" and f"pid {os.getpid()}" in str(err.value)
    first.close()
    ResultsStore(res, results_schema({})).close()  # free again


def test_rows_hold_the_objectives_and_on_request_the_whole_plan(small_scenario):
    from gcqap_mission.planner import Plan, plan, plans_equal

    cells = scenario_cells(small_scenario, schemes=["qap"], seeds=[0, 1], keep_plan=[1])
    out = run_cells(cells)
    kept = out.rows.set_index("seed")
    assert pd.isna(kept.loc[0, "plan_json"])
    stored = Plan.from_json(kept.loc[1, "plan_json"])
    direct = plan(cells[1].scenario(), scheme="qap", seed=1)
    assert plans_equal(stored, direct)
    r = small_scenario.radio
    assert kept.loc[1, "objective"] == direct.evaluation.objective(r.mu_pr, r.mu_nr)
    assert kept.loc[1, "oracle_objective"] == direct.oracle.objective
    last = direct.training_returns[-20:]
    assert (
        kept.loc[1, "final_return_per_slot"]
        == last.mean() / small_scenario.learning.slots_per_episode
    )


def test_outcome_reports_time_per_plan_and_backend_overhead(tmp_path):
    res = tmp_path / "r.parquet"
    first = run_sweep(_spec(grid={"num_uavs": [2]}), results=res)
    mine = first.rows[first.rows["run_id"] == first.run_id]
    assert len(mine) == first.ran == 4
    assert first.mean_cell_s == pytest.approx(mine["time_cell_s"].mean())
    assert first.overhead_per_plan_s(1) == pytest.approx(first.wall_s / 4 - first.mean_cell_s)
    assert 0 < first.mean_cell_s <= first.wall_s
    grown = run_sweep(_spec(grid={"num_uavs": [2, 3]}), results=res)
    assert grown.run_id != first.run_id
    assert (grown.rows["run_id"] == grown.run_id).sum() == grown.ran == 4


def test_an_empty_sweep_and_a_rerun_with_nothing_to_do(tmp_path, small_scenario):
    res = tmp_path / "r.parquet"
    empty = run_cells(scenario_cells(small_scenario, schemes=["qap"], seeds=[]), results=res)
    assert (empty.total, empty.ran) == (0, 0) and empty.rows.empty
    other = tmp_path / "other.parquet"
    run_sweep(_spec(seeds=1), results=other)
    parts = sorted(other.glob("part-*.parquet"))
    again = run_sweep(_spec(seeds=1), results=other)
    assert again.ran == 0 and sorted(other.glob("part-*.parquet")) == parts  # untouched
