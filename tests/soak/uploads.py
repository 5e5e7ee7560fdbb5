"""Uploads under faults: verified uploads to simulated vehicles at 0 / 20 / 40 % loss each way with
10 % duplication, 10 % reordering and 5 % delayed datagrams, some vehicles killed and restarted
mid-transfer.

Each case uploads a MISSION (5-500 items, log-uniform), a FENCE polygon or RALLY points with our
client, then switches the vehicle's link faults off and reads the plan back with a raw pymavlink
reader (:mod:`soak.raw`, not our client). The vehicle must hold exactly the new plan or exactly
its previous contents (a "partial" plan is a failure), our client's ``accepted`` must mean the new
plan, and what our report says the vehicle holds (``vehicle_items``), when it says anything, must be
what the raw reader finds. Killed vehicles keep their plans in a state file (written atomically,
before the ACK), so a kill may leave either plan but never a mix.

Several vehicle/client pairs per loss level (:data:`PAIRS`) run at once, each vehicle on its own
port with its own state file; one level's pairs share its tally. The vehicles re-request after 50 ms (loopback timers; the spec's 250 ms is the radio figure) and
the client uses its defaults (per-exchange timeout measured on the link).
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import random
import tempfile
import time
from pathlib import Path

from gcqap_mission.errors import MavlinkError
from gcqap_mission.mavlink.client import ClientOptions, MissionClient
from gcqap_mission.mission.items import MissionItem, MissionType
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet
from tests.soak.raw import read_plan
from tests.soak.report import Row

LOSSES = (0.0, 0.2, 0.4)
#: Vehicle/client pairs per loss level, run side by side (each on its own port): the waits are
#: timers, so the lossier levels get more pairs and all three finish at about the same time.
PAIRS = (2, 3, 5)
KILL_SHARE = 0.15  # cases in which the vehicle is killed and restarted mid-transfer


def _mission(rng: random.Random, n: int) -> tuple[MissionItem, ...]:
    base = rng.randrange(10**6)
    return tuple(
        MissionItem(
            seq=i,
            command=16,
            param1=float(rng.randrange(10)),
            x=473977420 + 30 * i + base,
            y=85455940 - 20 * i,
            z=20.0 + i % 9,
        )
        for i in range(n)
    )


def _fence(rng: random.Random) -> tuple[MissionItem, ...]:
    n = rng.randint(3, 10)
    r = rng.uniform(200, 2000)
    return tuple(
        MissionItem(
            seq=i,
            command=5001,
            frame=0,
            param1=float(n),
            mission_type=1,
            autocontinue=0,
            x=473977420 + int(r * 90 * math.cos(2 * math.pi * i / n)),
            y=85455940 + int(r * 130 * math.sin(2 * math.pi * i / n)),
        )
        for i in range(n)
    )


def _rally(rng: random.Random) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(
            seq=i,
            command=5100,
            frame=3,
            mission_type=2,
            autocontinue=0,
            x=473977420 + rng.randrange(-9000, 9000),
            y=85455940 + i * 500,
            z=30.0,
        )
        for i in range(rng.randint(1, 10))
    )


def _case(rng: random.Random, max_items: int) -> tuple[int, tuple[MissionItem, ...]]:
    draw = rng.random()
    if draw < 0.7:  # 5..max_items, log-uniform
        n = round(5 * math.exp(rng.uniform(0, 1) * math.log(max_items / 5)))
        return MissionType.MISSION, _mission(rng, n)
    if draw < 0.85:
        return MissionType.FENCE, _fence(rng)
    return MissionType.RALLY, _rally(rng)


@dataclasses.dataclass
class _Tally:
    cases: int = 0
    accepted: int = 0
    new: int = 0
    previous: int = 0
    partial: int = 0
    false_accept: int = 0
    wrong_report: int = 0
    read_failed: int = 0
    killed: int = 0
    rounds: int = 0  # uploads our client sent again after a read-back that was not the plan
    rounds_killed: int = 0  # of them, cases with a kill (the vehicle came back with the old plan)
    items: int = 0
    partials: list[str] = dataclasses.field(default_factory=list)
    times: list[float] = dataclasses.field(default_factory=list)


async def _worker(
    fleet: SimFleet, index: int, cases: int, seed: int, tally: _Tally, max_items: int
) -> None:
    rng = random.Random(seed)
    held: dict[int, tuple[MissionItem, ...]] = {0: (), 1: (), 2: ()}
    opts = ClientOptions(deadline_s=90.0)
    for _ in range(cases):
        v = fleet.vehicles[index]
        kind, plan = _case(rng, max_items)
        previous = held[kind]
        kill = rng.random() < KILL_SHARE
        client = await MissionClient.connect(v.pymavlink_url, target_system=v.sysid, options=opts)
        start = time.monotonic()
        async with client:
            task = asyncio.create_task(client.upload(plan, kind))
            if kill:
                # Kill at a random point of the transfer (its expected length grows with size).
                await asyncio.sleep(rng.uniform(0.0, 0.02 + 0.01 * len(plan)))
                if not task.done():
                    await fleet.restart(index, kill=True)
                    tally.killed += 1
            result = await task
        took = time.monotonic() - start
        v = fleet.vehicles[index]
        v.set_faults(False)
        try:
            got = await read_plan(v.port, kind, sysid=v.sysid, timeout_s=30.0, retry_s=0.05)
        except MavlinkError:
            tally.read_failed += 1
            got = None
        finally:
            v.set_faults(True)
        tally.cases += 1
        tally.items += len(plan)
        if result.accepted:
            tally.accepted += 1
            tally.times.append(took)
        tally.rounds += result.rounds > 1
        tally.rounds_killed += result.rounds > 1 and kill
        if got is None:
            continue
        if got == plan:
            tally.new += 1
        elif got == previous:
            tally.previous += 1
        else:
            tally.partial += 1
            differs = next(
                (i for i, (a, b) in enumerate(zip(got, plan, strict=False)) if a != b),
                min(len(got), len(plan)),
            )
            tally.partials.append(
                f"vehicle {v.sysid} type {kind}: read {len(got)} items, new {len(plan)}, "
                f"previous {len(previous)}, first differing item {differs}, "
                f"{'killed' if kill else 'not killed'}, accepted {result.accepted}"
            )
        if result.accepted and got != plan:
            tally.false_accept += 1
        if result.vehicle_items is not None and result.vehicle_items != got and not kill:
            tally.wrong_report += 1
        held[kind] = got


async def run_uploads(
    *, uploads: int, seed: int, max_items: int = 500, pairs: tuple[int, ...] = PAIRS
) -> list[Row]:
    """``uploads`` verified uploads, split evenly over the loss levels; each level's share is
    split over its ``pairs`` vehicle/client pairs, every pair running at once."""
    rows: list[Row] = []
    shares = [uploads // len(LOSSES) + (i < uploads % len(LOSSES)) for i in range(len(LOSSES))]
    workers = [
        (level, cases)
        for level, (n, share) in enumerate(zip(pairs, shares, strict=True))
        for cases in (share // n + (j < share % n) for j in range(n))
        if cases
    ]
    with tempfile.TemporaryDirectory(prefix="gcqap-soak-") as tmp:
        configs = [
            VehicleConfig(
                sysid=i + 1,
                loss_in=LOSSES[level],
                loss_out=LOSSES[level],
                duplicate=0.1,
                reorder=0.1,
                delay=0.05,
                delay_s=0.1,
                fault_seed=seed + i,
                mission_item_timeout_s=0.05,
                mission_max_retries=40,
                position_rate_hz=1.0,
                state_path=Path(tmp) / f"vehicle-{i + 1}.json",
            )
            for i, (level, _cases) in enumerate(workers)
        ]
        tallies = [_Tally() for _ in LOSSES]
        async with SimFleet(configs) as fleet:
            await asyncio.gather(
                *(
                    _worker(fleet, i, cases, seed * 31 + i, tallies[level], max_items)
                    for i, (level, cases) in enumerate(workers)
                )
            )
    used = [sum(1 for level, _ in workers if level == i) for i in range(len(LOSSES))]
    for loss, t, n in zip(LOSSES, tallies, used, strict=True):
        rate = t.accepted / t.cases if t.cases else 0.0
        rows.append(
            Row(
                part="uploads",
                check=f"{loss:.0%} loss: exactly new or previous plan",
                cases=t.cases,
                failures=t.partial + t.false_accept + t.wrong_report + t.read_failed,
                times_s=tuple(t.times),
                note=f"success {rate:.1%}; new {t.new}, previous {t.previous}, partial {t.partial}; "
                f"killed {t.killed}; false accepts {t.false_accept}, wrong reports {t.wrong_report}; "
                f"sent again after the read-back {t.rounds} ({t.rounds_killed} killed); "
                f"{t.items / max(1, t.cases):.0f} items/case; {n} pairs at once"
                + "".join(f"; partial: {p}" for p in t.partials),
            )
        )
    return rows


__all__ = ["LOSSES", "PAIRS", "run_uploads"]
