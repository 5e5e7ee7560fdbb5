"""Aggregation over seeds: the mean of each figure per cell and a 95 % confidence interval that
stays inside what the figure can be.

* Fractions (outage per class, ``outage_*``) and rates (``*_rate_bps``): Student's t,
  ``mean ± t(0.975, n - 1) · s / sqrt(n)`` over the seeds whose plan succeeded (``s`` the sample
  standard deviation), intersected with the figure's range ([0, 1], [0, inf)). The mean lies in
  that range, so the intersection keeps the interval's coverage while it never claims an outage
  above 1 or below 0 (two seeds give t = 12.7: ``0.958 ± 0.233`` read as up to 1.19).
* Times (``time_*_s``): the percentile bootstrap of the mean (:data:`BOOTSTRAP_RESAMPLES`
  resamples of the seeds, a fixed generator, so the same rows give the same interval). Plan times
  are skewed (a first plan that compiles, a loaded machine), where a t interval reached below
  zero (``0.61 ± 3.6``); the bootstrap stays within the times measured.

No interval for one seed. A figure that is nan for a seed (no priority user in that layout, no
oracle) is left out of that figure's mean. The intervals are asymmetric, so every summary gives
``<figure>_low`` and ``<figure>_high`` beside ``<figure>_mean``, and prints ``mean [low, high]``
at one precision per kind of figure (:func:`fmt_figure`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

# Figures summarised per cell, in table order.
SUMMARY_FIGURES = (
    "outage_priority",
    "outage_non_priority",
    "outage_network",
    "oracle_outage_priority",
    "oracle_outage_non_priority",
    "oracle_outage_network",
    "mean_rate_bps",
    "oracle_mean_rate_bps",
    "time_plan_s",
)
CONFIDENCE = 0.95
#: Resamples of the percentile bootstrap of a time's mean (a 95 % bound moves by well under a
#: percent of the interval between generators at this count).
BOOTSTRAP_RESAMPLES = 4000
#: Decimals a figure's mean and bounds are printed with, by kind.
DECIMALS = {"fraction": 4, "time": 2, "rate": 0}


def figure_kind(figure: str) -> str:
    """``"fraction"`` (outage), ``"time"`` (seconds) or ``"rate"`` (bit/s) of a summary figure."""
    if figure.startswith("time_") or figure.endswith("_s"):
        return "time"
    if figure.endswith("_bps"):
        return "rate"
    return "fraction"


def _values(values: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    return a[~np.isnan(a)]


def mean_ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, int]:
    """(mean, half-width of the 95 % t interval, n) of the non-nan values (nan when undefined);
    unbounded: :func:`interval` gives the summaries' interval."""
    from scipy.stats import t

    a = _values(values)
    n = int(a.size)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(a.mean())
    if n == 1:
        return mean, math.nan, 1
    half = float(t.ppf(0.5 + CONFIDENCE / 2, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return mean, half, n


def interval(
    values: Sequence[float] | np.ndarray, *, kind: str = "fraction"
) -> tuple[float, float, float, int]:
    """(mean, low, high, n) of the non-nan ``values`` of a figure of ``kind`` (see the module
    docstring): low and high nan for fewer than two values, everything nan for none."""
    a = _values(values)
    mean, half, n = mean_ci(a)
    if n < 2:
        return mean, math.nan, math.nan, n
    if kind == "time":
        rng = np.random.default_rng(0)
        means = a[rng.integers(0, n, size=(BOOTSTRAP_RESAMPLES, n))].mean(axis=1)
        tail = (1.0 - CONFIDENCE) / 2 * 100
        low, high = np.percentile(means, [tail, 100 - tail])
        return mean, float(low), float(high), n
    top = 1.0 if kind == "fraction" else math.inf
    return mean, max(0.0, mean - half), min(top, mean + half), n


def fmt_figure(figure: str, mean: float, low: float = math.nan, high: float = math.nan) -> str:
    """``mean [low, high]`` of ``figure`` at its kind's precision (``n/a``, or the mean alone
    without an interval)."""
    if math.isnan(mean):
        return "n/a"
    digits = DECIMALS[figure_kind(figure)]
    if math.isnan(low) or math.isnan(high):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def aggregate(
    rows: pd.DataFrame,
    *,
    keys: Sequence[str],
    figures: Sequence[str] = SUMMARY_FIGURES,
) -> pd.DataFrame:
    """One line per cell (``preset``, ``scheme`` and ``keys``) over its seeds.

    Columns: the keys, ``seeds`` (rows), ``failed``, and per figure ``<f>_mean``, ``<f>_low``
    and ``<f>_high`` (the 95 % interval of :func:`interval`).
    """
    import pandas as pd

    group = ["preset", "scheme", *keys]
    if rows.empty:
        return pd.DataFrame(columns=[*group, "seeds", "failed"])
    out = []
    for key, g in rows.groupby(group, dropna=False, sort=False):
        ok = g[g["error"].isna()]
        line: dict[str, object] = dict(zip(group, key, strict=True))
        line["seeds"] = len(g)
        line["failed"] = len(g) - len(ok)
        for f in figures:
            values = ok[f].to_numpy(dtype=float) if f in ok else []
            mean, low, high, _n = interval(values, kind=figure_kind(f))
            line[f"{f}_mean"] = mean
            line[f"{f}_low"] = low
            line[f"{f}_high"] = high
        out.append(line)
    return pd.DataFrame(out)


def _key_text(value: object) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "none"
    return str(value)


def summary_lines(
    summary: pd.DataFrame, *, keys: Sequence[str], figures: Sequence[str] = SUMMARY_FIGURES
) -> tuple[list[str], list[list[str]]]:
    """Header (the figures' names, as in the CSV, the REST summary and the console) and text rows
    (``mean [low, high]``) of the summary."""
    shown = [f for f in figures if f"{f}_mean" in summary and summary[f"{f}_mean"].notna().any()]
    head = ["preset", "scheme", *keys, "seeds", "failed", *shown]
    lines = []
    for _, r in summary.iterrows():
        lines.append(
            [
                _key_text(r["preset"]),
                _key_text(r["scheme"]),
                *(_key_text(r[k]) for k in keys),
                str(r["seeds"]),
                str(r["failed"]),
                *(fmt_figure(f, r[f"{f}_mean"], r[f"{f}_low"], r[f"{f}_high"]) for f in shown),
            ]
        )
    return head, lines


def to_markdown(
    summary: pd.DataFrame, *, keys: Sequence[str], figures: Sequence[str] = SUMMARY_FIGURES
) -> str:
    """A Markdown table of the summary: mean [95 % interval] over seeds."""
    head, lines = summary_lines(summary, keys=keys, figures=figures)
    out = [
        "| " + " | ".join(head) + " |",
        "| " + " | ".join("---" for _ in head) + " |",
        *("| " + " | ".join(line) + " |" for line in lines),
    ]
    return "\n".join(out) + "\n"


def summary_paths(results: str | Path) -> tuple[Path, Path]:
    """Where the summary of ``results`` goes: ``<stem>.summary.csv`` and ``.md`` beside it."""
    p = Path(results)
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return p.with_name(f"{stem}.summary.csv"), p.with_name(f"{stem}.summary.md")


def write_summary(
    summary: pd.DataFrame, results: str | Path, *, keys: Sequence[str]
) -> tuple[Path, Path]:
    """Write the summary beside the results as CSV (every column) and Markdown."""
    csv_path, md_path = summary_paths(results)
    summary.to_csv(csv_path, index=False)
    md_path.write_text(SUMMARY_NOTE + "\n\n" + to_markdown(summary, keys=keys))
    return csv_path, md_path


#: What a summary table shows, for the heads of its CSV, Markdown and printed forms.
SUMMARY_NOTE = (
    f"Mean [{CONFIDENCE:.0%} confidence interval] over seeds: Student's t within the figure's "
    "range for outage and rates, the percentile bootstrap for times."
)

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "CONFIDENCE",
    "DECIMALS",
    "SUMMARY_FIGURES",
    "SUMMARY_NOTE",
    "aggregate",
    "figure_kind",
    "fmt_figure",
    "interval",
    "mean_ci",
    "summary_lines",
    "summary_paths",
    "to_markdown",
    "write_summary",
]
