"""``python -m soak [--quick] [--parts ...] [--seed N] [--uploads N] ...``: run the campaign.

Prints one table; exit 0 when every row holds, 1 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from collections.abc import Sequence

from tests.soak.fuzz import run_fuzz
from tests.soak.hooks import PENDING, service_parts
from tests.soak.links import run_link_fuzz
from tests.soak.report import Row, format_rows
from tests.soak.safety import run_safety
from tests.soak.signing import run_signing
from tests.soak.uploads import run_uploads

PARTS = ("fuzz", "link-fuzz", "signing", "uploads", "safety")
FULL = {
    "frames": 200_000,
    "packets": 2_000,
    "uploads": 1_000,
    "max_items": 500,
    "scenarios": 10_000,
}
QUICK = {"frames": 3_000, "packets": 50, "uploads": 6, "max_items": 20, "scenarios": 100}


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m soak", description=__doc__)
    p.add_argument("--quick", action="store_true", help="every part in seconds (make test)")
    every = (*PARTS, *service_parts())
    p.add_argument("--parts", default=",".join(every), help=f"comma-separated of {every}")
    p.add_argument("--seed", type=int, default=1)
    for name in FULL:
        p.add_argument(f"--{name}", type=_positive, default=None, help=f"default {FULL[name]:,}")
    args = p.parse_args(argv)
    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    unknown = sorted(set(parts) - set(PARTS) - set(service_parts()))
    if unknown:
        p.error(f"--parts: unknown {unknown}")
    args.parts = parts
    sizes = QUICK if args.quick else FULL
    for name in FULL:
        if getattr(args, name) is None:
            setattr(args, name, sizes[name])
    return args


async def campaign(args: argparse.Namespace) -> tuple[list[Row], dict[str, float]]:
    rows: list[Row] = []
    took: dict[str, float] = {}
    for part in args.parts:
        start = time.monotonic()
        if part == "fuzz":
            rows += await run_fuzz(frames=args.frames, seed=args.seed)
        elif part == "link-fuzz":  # a quarter as many again, at the service's links
            rows += await run_link_fuzz(frames=args.frames // 4, seed=args.seed)
        elif part == "signing":
            rows += await run_signing(packets=args.packets, seed=args.seed)
        elif part == "uploads":
            rows += await run_uploads(
                uploads=args.uploads, seed=args.seed, max_items=args.max_items
            )
        elif part == "safety":
            rows += await asyncio.to_thread(run_safety, scenarios=args.scenarios, seed=args.seed)
        else:
            rows += await service_parts()[part](args.quick, args.seed)
        took[part] = time.monotonic() - start
        sys.stderr.write(f"... {part}: {took[part]:.0f} s\n")
        sys.stderr.flush()
    return rows, took


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.CRITICAL)
    args = parse(argv)
    start = time.monotonic()
    rows, took = asyncio.run(campaign(args))
    sys.stdout.write(format_rows(rows) + "\n")
    missing = [p for p in PENDING if p not in service_parts()]
    total = time.monotonic() - start
    sys.stdout.write(
        f"\n{sum(r.cases for r in rows):,} cases, {sum(r.failures for r in rows)} failures, "
        f"{total / 60:.1f} min ({', '.join(f'{k} {v:.0f} s' for k, v in took.items())})"
        + (f"; not run (need the service): {', '.join(missing)}" if missing else "")
        + "\n"
    )
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
