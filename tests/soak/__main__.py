"""``python -m tests.soak [--quick] [--parts ...] [--seed N] [--uploads N] ...``: run the campaign.

Prints one table; exit 0 when every row holds, 1 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from collections.abc import Sequence

from tests.soak.parts import FULL, PARTS, SIZE_FIELDS, Sizes, sizes
from tests.soak.report import Row, format_rows


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def parse(argv: Sequence[str] | None) -> tuple[list[str], Sizes]:
    """The parts to run, in the order given, and the run's sizes."""
    p = argparse.ArgumentParser(prog="python -m tests.soak", description=__doc__)
    p.add_argument("--quick", action="store_true", help="every part in seconds (make test)")
    every = tuple(PARTS)
    p.add_argument("--parts", default=",".join(every), help=f"comma-separated of {every}")
    p.add_argument("--seed", type=int, default=1)
    for name in SIZE_FIELDS:
        default = getattr(FULL, name)
        p.add_argument(f"--{name}", type=_positive, default=None, help=f"default {default:,}")
    args = p.parse_args(argv)
    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        p.error(f"--parts: unknown {unknown}")
    given = {name: getattr(args, name) for name in SIZE_FIELDS}
    return parts, sizes(quick=args.quick, seed=args.seed, **given)


async def campaign(parts: Sequence[str], run: Sizes) -> tuple[list[Row], dict[str, float]]:
    rows: list[Row] = []
    took: dict[str, float] = {}
    for part in parts:
        start = time.monotonic()
        rows += await PARTS[part](run)
        took[part] = time.monotonic() - start
        sys.stderr.write(f"... {part}: {took[part]:.0f} s\n")
        sys.stderr.flush()
    return rows, took


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.CRITICAL)
    parts, run = parse(argv)
    start = time.monotonic()
    rows, took = asyncio.run(campaign(parts, run))
    sys.stdout.write(format_rows(rows) + "\n")
    total = time.monotonic() - start
    sys.stdout.write(
        f"\n{sum(r.cases for r in rows):,} cases, {sum(r.failures for r in rows)} failures, "
        f"{total / 60:.1f} min ({', '.join(f'{k} {v:.0f} s' for k, v in took.items())})\n"
    )
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
