"""``gcqap-mission reproduce --quick``: every output written, every claim given a verdict."""

from __future__ import annotations

import csv

from gcqap_mission.cli.app import run
from gcqap_mission.reproduce import reproduction_cells


def test_quick_reproduction_writes_the_csv_figures_and_report(tmp_path) -> None:
    out = tmp_path / "fig"
    report = tmp_path / "REPRODUCTION.md"
    code = run(["reproduce", "--quick", "--seeds", "2", "--out", str(out), "--report", str(report)])
    assert code == 0
    with (out / "reproduction.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(reproduction_cells([0, 1], quick=True))
    assert {r["config"] for r in rows} >= {"letter", "letter-rb", "operational"}
    for name in (
        "fig2a_reward",
        "fig2b_outage",
        "fig2c_trajectory",
        "fig2d_mu_pr",
        "fig3_association",
    ):
        assert (out / f"{name}.png").stat().st_size > 10_000
    text = report.read_text()
    claims = text.split("## The letter's claims")[1].split("## Figures")[0]
    verdict_rows = [
        line for line in claims.splitlines() if line.startswith("| ") and "claim" not in line
    ]
    assert len(verdict_rows) >= 10
    # the verdict's first word ("holds", "holds:", "does not hold: ...", "cannot ...")
    verdicts = [r.rstrip(" |").split("|")[-1].split()[0].rstrip(":") for r in verdict_rows]
    assert set(verdicts) <= {"holds", "does", "cannot"}, verdicts
    assert "fig2b_outage.png" in text  # figures linked relative to the report


def test_reproduce_refuses_a_single_seed(capsys) -> None:
    assert run(["reproduce", "--seeds", "1", "--quick"]) == 2
    assert "--seeds" in capsys.readouterr().err
