"""Upload benchmark driver: starts simulated vehicles (0 %, 20 %, 40 % loss) and runs
:func:`gcqap_mission.mavlink.bench.run_upload_bench` against them, ours beside MAVSDK.

    .venv/bin/python deploy/bench_upload.py [--sizes 100,500] [--trials 10] [--quick]

Loss is applied by each vehicle to every datagram in both directions (so "20 %" loses about 36 %
of request/answer round trips). The vehicles re-request after 50 ms and our client resends after
50 ms (COUNT after 300 ms): loopback timers; the protocol's 250 ms / 1.5 s radio timers scale the
lossy figures by about 5x for both clients alike.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging

from gcqap_mission.mavlink.bench import BenchVehicle, run_upload_bench
from gcqap_mission.mavlink.client import ClientOptions
from sim_vehicle.config import VehicleConfig
from sim_vehicle.fleet import SimFleet

LOSSES = (0.0, 0.2, 0.4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="100,500")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--trial-items", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="sizes 20,50; 3 trials of 30 items")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    try:  # MAVSDK logs every mission change at debug level to stdout
        from mavsdk import LogLevel, log_subscribe

        log_subscribe(lambda level, message, file, line: level.value < LogLevel.WARN.value)
    except (ImportError, AttributeError, TypeError):
        pass
    sizes = [20, 50] if args.quick else [int(s) for s in args.sizes.split(",")]
    trials, trial_items = (3, 30) if args.quick else (args.trials, args.trial_items)
    base = VehicleConfig(mission_item_timeout_s=0.05, position_rate_hz=1.0)
    configs = [
        dataclasses.replace(base, sysid=i + 1, loss_in=p, loss_out=p, fault_seed=7 + i)
        for i, p in enumerate(LOSSES)
    ]
    options = ClientOptions(timeout_s=0.3, item_timeout_s=0.05)
    with SimFleet(configs).running() as fleet:
        vehicles = [
            BenchVehicle(label=f"{int(p * 100)}% loss", url=v.pymavlink_url, system_id=v.sysid)
            for p, v in zip(LOSSES, fleet.vehicles, strict=True)
        ]
        report = run_upload_bench(
            vehicles,
            sizes=sizes,
            repeats=args.repeats,
            trials=trials,
            trial_items=trial_items,
            options=options,
            log=lambda m: print(f"... {m}", flush=True),  # noqa: T201 - progress
        )
    print("client           condition    size      median   (successes)")  # noqa: T201
    for line in report.lines():
        print(line)  # noqa: T201 - the benchmark's output


if __name__ == "__main__":
    main()
