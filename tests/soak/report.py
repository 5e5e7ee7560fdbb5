"""One table for the whole campaign: a :class:`Row` per check (cases, failures, rate, percentiles)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


def percentile(values: Sequence[float], q: float) -> float | None:
    """The ``q`` (0..100) percentile by nearest rank; None for no values."""
    if not values:
        return None
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[rank - 1]


@dataclass(frozen=True, slots=True, kw_only=True)
class Row:
    """One check of the campaign.

    Attributes:
        part: Campaign part ("mavlink fuzz", "signing", "uploads", "safety", ...).
        check: What was checked (the property that must hold).
        cases: How many cases were tried.
        failures: How many broke the property (0 is the target of every row).
        times_s: Durations whose percentiles are shown (empty: none shown).
        note: Extra figures (rates, counts).
    """

    part: str
    check: str
    cases: int
    failures: int
    times_s: tuple[float, ...] = ()
    note: str = ""

    @property
    def ok(self) -> bool:
        return self.failures == 0 and self.cases > 0

    def cells(self) -> tuple[str, ...]:
        def fmt(v: float | None) -> str:
            return "-" if v is None else f"{v:.3g}"

        p50, p90, p99 = (percentile(self.times_s, q) for q in (50, 90, 99))
        return (
            self.part,
            self.check,
            str(self.cases),
            str(self.failures),
            "ok" if self.ok else "FAIL",
            fmt(p50),
            fmt(p90),
            fmt(p99),
            self.note,
        )


HEADER = ("part", "check", "cases", "failures", "", "p50 s", "p90 s", "p99 s", "note")


def format_rows(rows: Sequence[Row]) -> str:
    """The rows as one aligned plain-text table (Markdown-compatible pipes)."""
    table = [HEADER, *(r.cells() for r in rows)]
    widths = [max(len(r[i]) for r in table) for i in range(len(HEADER))]
    lines = [
        "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in table
    ]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


__all__ = ["HEADER", "Row", "format_rows", "percentile"]
