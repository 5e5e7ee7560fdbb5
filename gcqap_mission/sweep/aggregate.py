"""Aggregation over seeds: mean and 95 % confidence interval of each figure, per cell.

The interval is Student's t: ``mean ± t(0.975, n - 1) · s / sqrt(n)`` over the seeds whose plan
succeeded (``s`` the sample standard deviation; no interval for one seed). A figure that is nan
for a seed (no priority user in that layout, no oracle) is left out of that figure's mean.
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


def mean_ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, int]:
    """(mean, half-width of the 95 % t interval, n) of the non-nan values (nan when undefined)."""
    from scipy.stats import t

    a = np.asarray(values, dtype=float)
    a = a[~np.isnan(a)]
    n = int(a.size)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(a.mean())
    if n == 1:
        return mean, math.nan, 1
    half = float(t.ppf(0.5 + CONFIDENCE / 2, n - 1) * a.std(ddof=1) / math.sqrt(n))
    return mean, half, n


def aggregate(
    rows: pd.DataFrame,
    *,
    keys: Sequence[str],
    figures: Sequence[str] = SUMMARY_FIGURES,
) -> pd.DataFrame:
    """One line per cell (``preset``, ``scheme`` and ``keys``) over its seeds.

    Columns: the keys, ``seeds`` (rows), ``failed``, and per figure ``<f>_mean``, ``<f>_ci95``
    (half-width), ``<f>_low``, ``<f>_high``.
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
            mean, half, _n = mean_ci(ok[f].to_numpy(dtype=float) if f in ok else [])
            line[f"{f}_mean"] = mean
            line[f"{f}_ci95"] = half
            line[f"{f}_low"] = mean - half
            line[f"{f}_high"] = mean + half
        out.append(line)
    return pd.DataFrame(out)


def _cell(mean: float, half: float) -> str:
    if math.isnan(mean):
        return "n/a"
    if math.isnan(half):
        return f"{mean:.4g}"
    return f"{mean:.4g} ± {half:.2g}"


def _key_text(value: object) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "none"
    return str(value)


def summary_lines(
    summary: pd.DataFrame, *, keys: Sequence[str], figures: Sequence[str] = SUMMARY_FIGURES
) -> tuple[list[str], list[list[str]]]:
    """Header and text rows of the summary (``mean ± 95 % half-width``)."""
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
                *(_cell(r[f"{f}_mean"], r[f"{f}_ci95"]) for f in shown),
            ]
        )
    return head, lines


def to_markdown(
    summary: pd.DataFrame, *, keys: Sequence[str], figures: Sequence[str] = SUMMARY_FIGURES
) -> str:
    """A Markdown table of the summary: mean ± half-width of the 95 % interval over seeds."""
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
    md_path.write_text(
        "Mean ± half-width of the 95 % confidence interval (Student's t) over seeds.\n\n"
        + to_markdown(summary, keys=keys)
    )
    return csv_path, md_path


__all__ = [
    "CONFIDENCE",
    "SUMMARY_FIGURES",
    "aggregate",
    "mean_ci",
    "summary_lines",
    "summary_paths",
    "to_markdown",
    "write_summary",
]
