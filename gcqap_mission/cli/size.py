"""``gcqap-mission size``: how many UAVs (and at which altitude) meet an outage target."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from gcqap_mission.cli.common import PresetOption, preset_value
from gcqap_mission.cli.plan import SchemeOpt
from gcqap_mission.cli.sweep import (
    BackendOpt,
    BackendOption,
    JobsOpt,
    SchedulerOpt,
    entered,
    make_backend,
    plans_progress,
)
from gcqap_mission.errors import ConfigError

#: The --altitudes example of the help and the errors: inside both presets' corridor (50-120 m).
ALTITUDES_EXAMPLE = "60,100,120"

_OPTIONS = {
    "target_priority_outage": "--target-priority-outage",
    "target_network_outage": "--target-network-outage",
    "altitudes_m": "--altitudes",
    "max_uavs": "--max-uavs",
    "min_uavs": "--min-uavs",
    "seeds": "--seeds",
    "scheme": "--scheme",
}


def _altitudes(text: str | None) -> list[float] | None:
    if text is None:
        return None
    out = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(
                f"{part.strip()!r} is not a number; give metres like {ALTITUDES_EXAMPLE}",
                field="--altitudes",
            ) from None
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{part.strip()} is not a positive altitude", field="--altitudes")
        out.append(value)
    return out


def _fmt(mean: float, high: float) -> str:
    if math.isnan(mean):
        return "n/a"
    return f"{mean:.3f} (≤ {high:.3f})" if not math.isnan(high) else f"{mean:.3f}"


def register(app: typer.Typer) -> None:
    @app.command("size")
    def size_cmd(
        target_priority_outage: Annotated[
            float, typer.Option(help="priority outage to meet with 95 % confidence, e.g. 0.10")
        ],
        target_network_outage: Annotated[
            float | None, typer.Option(help="network outage to meet too (optional)")
        ] = None,
        max_uavs: Annotated[int, typer.Option(help="largest fleet tried")] = 12,
        min_uavs: Annotated[int, typer.Option(help="smallest fleet tried")] = 1,
        altitudes: Annotated[
            str | None,
            typer.Option(
                help="flight altitudes tried at each size [m], inside the scenario's corridor "
                f"(min_alt_m..max_alt_m), e.g. {ALTITUDES_EXAMPLE} (default: the preset's)"
            ),
        ] = None,
        seeds: Annotated[int, typer.Option(help="seeds (user layouts) per point, >= 2")] = 10,
        preset: PresetOption = None,
        scenario: Annotated[
            Path | None,
            typer.Option(help="partial scenario JSON deep-merged onto the preset"),
        ] = None,
        scheme: Annotated[SchemeOpt, typer.Option(help="condensation scheme")] = SchemeOpt.qap,
        backend: BackendOption = BackendOpt.local,
        jobs: JobsOpt = None,
        scheduler: SchedulerOpt = None,
        results: Annotated[
            Path | None,
            typer.Option(help="keep every plan's row in this Parquet directory (resumable)"),
        ] = None,
        plot: Annotated[
            Path, typer.Option(help="PNG of outage per class against the number of UAVs")
        ] = Path("fleet-size.png"),
    ) -> None:
        """The smallest fleet, and its altitude, whose outage meets the targets with 95 %
        confidence (upper bound of the t interval over seeds at or below the target).

        Fleet sizes are tried upward (every altitude and seed of a size at once) and the search
        stops at the first size that meets them. Prints the curve and draws it as a PNG.
        """
        from gcqap_mission.cli.common import console
        from gcqap_mission.presets import DEFAULT_PRESET
        from gcqap_mission.sweep.sizing import CLASSES, plot_sizing, size_fleet

        alts = _altitudes(altitudes)
        overrides = None
        if scenario is not None:
            import json

            try:
                overrides = json.loads(scenario.read_text())
            except OSError as exc:
                raise ConfigError(
                    f"cannot read {scenario}: {exc.strerror}", field="--scenario"
                ) from None
            except json.JSONDecodeError as exc:
                raise ConfigError(f"not JSON: {exc}", field="--scenario") from None
        name = preset_value(preset) or DEFAULT_PRESET
        runner = make_backend(backend, jobs, scheduler)
        try:
            with entered(runner), plans_progress(0, "plans") as advance:
                result = size_fleet(
                    target_priority_outage=target_priority_outage,
                    target_network_outage=target_network_outage,
                    preset=name,
                    scenario=overrides,
                    min_uavs=min_uavs,
                    max_uavs=max_uavs,
                    altitudes_m=alts,
                    seeds=seeds,
                    scheme=scheme.value,
                    results=results,
                    backend=runner,
                    progress=advance,
                )
        except ConfigError as exc:
            raise exc.renamed(lambda field: _OPTIONS.get(field or "", field)) from None
        from rich.table import Table

        table = Table(
            title=f"{name}, {scheme.value}: outage mean (upper 95 % bound) over {seeds} seeds",
            box=None,
            pad_edge=False,
        )
        heads = ("UAVs", "altitude m", "flown m", "priority", "non-priority", "network", "meets")
        for head in heads:
            table.add_column(head, justify="right")
        for p in result.points:
            note = "yes" if p.meets else ("failed" if p.failed else "no")
            table.add_row(
                str(p.num_uavs),
                f"{p.altitude_m:g}",
                f"{p.flown_altitude_m:.0f}",
                *(_fmt(p.mean[c], p.high[c]) for c in CLASSES),
                note,
            )
        out = console()
        out.print(table)
        plot_sizing(result, plot)
        goal = f"priority outage ≤ {target_priority_outage:g}"
        if target_network_outage is not None:
            goal += f" and network outage ≤ {target_network_outage:g}"
        if result.answer is not None:
            a = result.answer
            out.print(
                f"answer: {a.num_uavs} UAVs at {a.flown_altitude_m:.0f} m meet {goal} with 95 % "
                f"confidence (priority {a.mean['outage_priority']:.3f}, upper bound "
                f"{a.high['outage_priority']:.3f}; network {a.mean['outage_network']:.3f}); "
                f"curve in {plot}"
            )
            return
        best = result.best
        if best is None:
            out.print(f"no fleet of {min_uavs} to {max_uavs} UAVs produced a plan; curve in {plot}")
        else:
            out.print(
                f"no fleet of {min_uavs} to {max_uavs} UAVs meets {goal} with 95 % confidence; "
                f"closest: {best.num_uavs} UAVs at {best.flown_altitude_m:.0f} m, priority "
                f"{best.mean['outage_priority']:.3f} (upper bound "
                f"{best.high['outage_priority']:.3f}), network "
                f"{best.mean['outage_network']:.3f} (upper bound "
                f"{best.high['outage_network']:.3f}); curve in {plot}"
            )
