"""The summaries' intervals stay inside what each figure can be, at one precision per kind."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from gcqap_mission.sweep.aggregate import (
    aggregate,
    figure_kind,
    fmt_figure,
    interval,
    summary_lines,
)


def test_an_outage_interval_never_leaves_0_to_1():
    """Two seeds near 1 (t = 12.7) once gave 0.9584 +/- 0.2328, an outage up to 1.19."""
    values = [0.93, 0.9868]
    mean, low, high, n = interval(values, kind="fraction")
    half = stats.t.ppf(0.975, 1) * np.std(values, ddof=1) / math.sqrt(2)
    assert n == 2 and mean == pytest.approx(0.9584)
    assert high == 1.0 and low == pytest.approx(mean - half)
    mean, low, high, _ = interval([0.0, 0.02], kind="fraction")
    assert low == 0.0 and 0.0 < mean < high < 1.0


def test_a_time_interval_stays_within_the_times_measured():
    """A skewed time (one slow first plan) once gave 0.61 +/- 3.6: below zero."""
    times = [0.2, 0.25, 0.22, 2.9, 0.21]
    mean, low, high, _ = interval(times, kind="time")
    assert min(times) <= low < mean < high <= max(times)
    assert interval(times, kind="time") == (mean, low, high, 5)  # the same rows, the same bounds


def test_a_rate_interval_stays_non_negative():
    _mean, low, high, _ = interval([10.0, 5000.0], kind="rate")
    assert low == 0.0 and high > 5000.0


def test_one_seed_has_no_interval_and_none_has_no_mean():
    assert math.isnan(interval([0.5])[1]) and interval([0.5])[0] == 0.5
    assert all(math.isnan(x) for x in interval([math.nan])[:3])


def test_kinds_and_their_precision():
    assert [figure_kind(f) for f in ("outage_network", "time_plan_s", "mean_rate_bps")] == [
        "fraction",
        "time",
        "rate",
    ]
    assert fmt_figure("outage_network", 0.9584, 0.7256, 1.0) == "0.9584 [0.7256, 1.0000]"
    assert fmt_figure("time_plan_s", 0.6123, 0.2, 1.234) == "0.61 [0.20, 1.23]"
    assert fmt_figure("outage_network", math.nan) == "n/a"
    assert fmt_figure("outage_network", 0.5) == "0.5000"


def test_summary_lines_head_with_the_figures_names():
    rows = pd.DataFrame(
        {
            "preset": "letter",
            "scheme": "qap",
            "error": None,
            "outage_network": [0.93, 0.9868],
            "time_plan_s": [0.2, 3.0],
        }
    )
    summary = aggregate(rows, keys=[], figures=("outage_network", "time_plan_s"))
    head, lines = summary_lines(summary, keys=[], figures=("outage_network", "time_plan_s"))
    assert head == ["preset", "scheme", "seeds", "failed", "outage_network", "time_plan_s"]
    assert lines[0][4].endswith(", 1.0000]") and lines[0][5] == "1.60 [0.20, 3.00]"
