"""The one record every benchmark reports, and the one way it is printed and saved.

A :class:`Figure` is a name, a measured value with its unit, the target it is held to (if any) and
whether it met it; ``note`` carries what a reader needs beside the value (``"3/3 ok"``). Every
benchmark of the project returns a list of them, printed by :func:`format_table` and written by
:func:`json_record`.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from typing import Any


@dataclass(frozen=True, slots=True)
class Figure:
    """One measured figure.

    Attributes:
        name: What was measured (indented with two spaces when it details the figure above).
        value: The measurement in ``unit``; None when nothing could be measured (every run failed).
        unit: Unit of ``value`` (``"s"``, ``"steps/s"``, ``"x"``, ``"MB"``, ...).
        target: Human-readable target, ``""`` when the figure is only reported.
        ok: Whether ``value`` meets ``target``; None when there is no target.
        note: Context printed beside the value (successes, spread), ``""`` when none.
    """

    name: str
    value: float | None
    unit: str
    target: str = ""
    ok: bool | None = None
    note: str = ""

    def row(self) -> tuple[str, str, str, str]:
        """The figure as the columns (figure, measured, target, mark) of :func:`format_table`."""
        mark = "" if self.ok is None else ("ok" if self.ok else "MISSED")
        measured = "failed" if self.value is None else f"{self.value:,.4g} {self.unit}"
        if self.note:
            measured = f"{measured}  ({self.note})"
        return (self.name, measured, self.target, mark)


def format_table(figs: Sequence[Figure]) -> str:
    """The figures as an aligned plain-text table with a header row."""
    rows = [("figure", "measured", "target", "")] + [f.row() for f in figs]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def _version(package: str) -> str | None:
    try:
        return version(package)
    except PackageNotFoundError:
        return None


def machine() -> dict[str, Any]:
    """The machine and the versions that the figures depend on."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
    }


def json_record(figs: Sequence[Figure], *, quick: bool) -> dict[str, Any]:
    """Every figure, the machine and the time of the run, ready for ``json.dumps``."""
    return {
        "when_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "quick": quick,
        "machine": machine(),
        "figures": [asdict(f) for f in figs],
    }


__all__ = ["Figure", "format_table", "json_record", "machine"]
