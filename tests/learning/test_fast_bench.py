"""``gcqap-mission bench --quick`` runs end to end and names every figure (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from gcqap_mission.cli.app import run


def test_bench_quick_runs_and_prints_the_figures(capsys, tmp_path):
    record = tmp_path / "bench.json"
    assert run(["bench", "--quick", "--json", str(record)]) == 0
    out = capsys.readouterr().out
    data = json.loads(record.read_text())
    assert data["quick"] is True and data["machine"]["cpus"] >= 1
    by_name = {f["name"].strip(): f for f in data["figures"]}
    scale = next(f for name, f in by_name.items() if name.startswith("scale N="))
    assert scale["unit"] == "s" and scale["value"] > 0 and scale["target"] == "< 3 s"
    for name in (
        "training steps/s (fast)",
        "training steps/s (reference)",
        "speed-up fast / reference",
        "whole plan (qap, incl. missions)",
        "GC-QAP condensation",
        "static oracle",
        "GC-k-means / KMeans",
        "scikit-learn KMeans, same points",
        "ns/step/(N*K)",
        "first plan, fresh process, warm cache",
        "peak RSS of a plan (subprocess)",
    ):
        assert name in out, name


@pytest.mark.slow  # the parent must outgrow the child's ~200 MB peak: it touches 800 MB
def test_child_peak_rss_is_its_own_not_the_parents():
    """A subprocess's ``ru_maxrss`` on Linux also holds the (v)forking parent's high-water mark;
    the bench reads the child's own ``VmHWM``, so a big parent does not inflate the figure."""
    import numpy as np

    from gcqap_mission.bench.planning import _child
    from gcqap_mission.model.scenario import GeneratedUsers, LearningParams, Scenario

    ballast = np.ones(100_000_000)  # 800 MB touched in this (parent) process
    small = Scenario(
        users=GeneratedUsers(count=40, seed=3),
        num_waypoints=16,
        grid_spacing_m=50.0,
        learning=LearningParams(episodes=2, slots_per_episode=5, eval_rollouts=1),
    )
    peak_mb = _child(small, cache_dir=None)["peak_rss_mb"]
    assert ballast.sum() == 1e8
    assert 20 < peak_mb < 600, peak_mb
