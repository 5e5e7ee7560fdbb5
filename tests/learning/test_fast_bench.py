"""``gcqap-mission bench --quick`` runs end to end and names every figure (no timing asserted)."""

from __future__ import annotations

from gcqap_mission.cli.app import run


def test_bench_quick_runs_and_prints_the_figures(capsys):
    assert run(["bench", "--quick"]) == 0
    out = capsys.readouterr().out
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
