"""``gcqap-mission sweep``: many plans over a SPEC's grid, on this machine or a dask cluster."""

from __future__ import annotations

import enum
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from gcqap_mission.errors import ConfigError

if TYPE_CHECKING:
    from gcqap_mission.sweep.backends import Backend


class BackendOpt(enum.StrEnum):
    local = "local"
    dask = "dask"


JobsOpt = Annotated[
    int | None,
    typer.Option(
        min=1,
        help="plans at once: local worker processes, or LocalCluster workers with --backend dask "
        "(default: 1 local, 2 dask)",
    ),
]
BackendOption = Annotated[
    BackendOpt,
    typer.Option(help="local: this machine's process pool; dask: dask.distributed"),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        help="tcp://HOST:PORT of a running dask scheduler (with --backend dask); "
        "default: a LocalCluster on this machine"
    ),
]


BatchOpt = Annotated[
    int,
    typer.Option(
        min=1,
        help="cells per dask task: fewer, longer tasks when the scheduler is the limit "
        "(docs/SCALING.md)",
    ),
]


def make_backend(
    backend: BackendOpt, jobs: int | None, scheduler: str | None, batch: int = 1
) -> Backend:
    """The backend the options name (not yet entered); ConfigError naming the option."""
    from gcqap_mission.sweep.backends import DaskBackend, LocalBackend

    if backend is BackendOpt.local:
        if scheduler is not None:
            raise ConfigError("needs --backend dask", field="--scheduler")
        if batch != 1:
            raise ConfigError("needs --backend dask", field="--batch")
        return LocalBackend(jobs=jobs or 1)
    if scheduler is not None and jobs is not None:
        raise ConfigError(
            "sets the workers of a LocalCluster; the cluster at --scheduler has its own",
            field="--jobs",
        )
    try:
        return DaskBackend(scheduler=scheduler, workers=jobs or 2, batch=batch)
    except ConfigError as exc:
        option = {"scheduler": "--scheduler", "jobs": "--jobs"}.get(exc.field or "", exc.field)
        raise ConfigError(str(exc).split(": ", 1)[-1], field=option) from None


@contextmanager
def entered(backend: Backend) -> Iterator[Backend]:
    """Enter and leave ``backend``, naming the option behind a configuration error."""
    try:
        ready = backend.__enter__()
    except ConfigError as exc:
        option = {"backend": "--backend", "scheduler": "--scheduler"}.get(exc.field or "")
        if option is None:
            raise
        raise ConfigError(str(exc).split(": ", 1)[-1], field=option) from None
    try:
        yield ready
    finally:
        backend.__exit__(None, None, None)


@contextmanager
def plans_progress(total: int, description: str, *, log_every_s: float = 30.0) -> Iterator[Any]:
    """A rich progress bar on stderr with rate and time left on a terminal; elsewhere (a log
    file, a batch job) one line with the same figures at most every ``log_every_s``."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            speed = task.finished_speed or task.speed
            return Text("-- plans/s" if speed is None else f"{speed:.2f} plans/s")

    err = Console(file=sys.stderr)
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        RateColumn(),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        console=err,
        transient=True,
        disable=not err.is_terminal,
    )
    start = time.monotonic()
    last = [start]

    def log_line(done: int, of: int) -> None:
        now = time.monotonic()
        if now - last[0] < log_every_s or done == 0:
            return
        last[0] = now
        rate = done / (now - start)
        left = (of - done) / rate if rate > 0 and of else float("nan")
        err.print(
            f"{description}: {done}/{of}, {rate:.2f} plans/s, ~{left:.0f} s left",
            highlight=False,
        )

    with bar:
        task = bar.add_task(description, total=total)

        def advance(done: int, _total: int | None = None) -> None:
            bar.update(task, completed=done, total=_total or None)
            if bar.disable:
                log_line(done, _total or total)

        yield advance


# The printed table keeps to outage per class, the oracle and the plan time; the CSV and the
# Markdown beside the results hold every summarised figure. Its heads are the figures' names, as
# in the CSV, the REST summary and the console.
_PRINTED = (
    "outage_priority",
    "outage_non_priority",
    "outage_network",
    "oracle_outage_priority",
    "oracle_outage_network",
    "time_plan_s",
)


def print_summary(summary: Any, keys: tuple[str, ...], title: str) -> None:
    from rich.markup import escape
    from rich.table import Table

    from gcqap_mission.cli.common import console
    from gcqap_mission.sweep.aggregate import summary_lines

    head, lines = summary_lines(summary, keys=keys, figures=_PRINTED)
    table = Table(title=escape(title), box=None, pad_edge=False)
    for i, name in enumerate(head):
        table.add_column(escape(name), justify="left" if i < 2 + len(keys) else "right")
    for line in lines:
        table.add_row(*(escape(x) for x in line))
    console().print(table)


def _results_option(path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise ConfigError(
            f"{path} is a file; the results are a Parquet dataset directory (give a new name)",
            field="--results",
        )
    return path


def register(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep_cmd(
        spec_path: Annotated[Path, typer.Argument(metavar="SPEC", help="sweep SPEC, YAML or JSON")],
        results: Annotated[
            Path,
            typer.Option(
                help="results: a Parquet dataset directory (pandas.read_parquet opens it); "
                "a rerun skips the cells it holds"
            ),
        ],
        backend: BackendOption = BackendOpt.local,
        jobs: JobsOpt = None,
        scheduler: SchedulerOpt = None,
        batch: BatchOpt = 1,
        yes: Annotated[
            bool, typer.Option("--yes", help="run a sweep of more than 100,000 cells")
        ] = False,
        retry_failed: Annotated[
            bool, typer.Option(help="run cells again whose stored row is a failure")
        ] = False,
    ) -> None:
        """Run every cell of SPEC (preset x grid x schemes x seeds) and summarise over seeds.

        Each finished plan is appended to --results at once: Ctrl-C or a killed run keeps every
        finished row, and the same command resumes. The summary (mean and 95 % confidence
        interval per cell, inside each figure's range) is printed and written beside the results as .summary.csv and .md.
        """
        from gcqap_mission.sweep.aggregate import aggregate, write_summary
        from gcqap_mission.sweep.cells import expand
        from gcqap_mission.sweep.engine import run_cells
        from gcqap_mission.sweep.spec import load_spec

        spec = load_spec(spec_path)
        cells = expand(spec, confirmed=yes)
        results = _results_option(results)
        runner = make_backend(backend, jobs, scheduler, batch)
        err = typer.echo
        with entered(runner), plans_progress(len(cells), "plans") as advance:
            try:
                out = run_cells(
                    cells,
                    results=results,
                    backend=runner,
                    retry_failed=retry_failed,
                    progress=advance,
                )
            except KeyboardInterrupt:
                err(
                    f"interrupted: the finished rows are in {results}; run the same command "
                    "to resume",
                    err=True,
                )
                raise typer.Exit(130) from None
        rate = out.ran / out.wall_s if out.wall_s > 0 and out.ran else 0.0
        err(
            f"{out.total} cells: {out.ran} run now ({rate:.2f} plans/s on {runner.name} x "
            f"{runner.workers}), {out.skipped} already stored, {out.failed} failed; "
            f"rows in {results}",
            err=True,
        )
        if out.ran:
            err(
                f"wall {out.wall_s:.1f} s; per plan: {out.mean_cell_s:.4f} s in a worker, "
                f"{out.overhead_per_plan_s(runner.workers):.4f} s backend overhead "
                "(wall x workers / plans - worker time)",
                err=True,
            )
        if out.failed:
            first = out.rows[out.rows["error"].notna()].iloc[0]
            err(
                f"first failure ({first['scheme']}, seed {first['seed']}): {first['error']}",
                err=True,
            )
        summary = aggregate(out.rows, keys=out.param_names)
        csv_path, md_path = write_summary(summary, results, keys=out.param_names)
        print_summary(
            summary,
            out.param_names,
            f"{spec.preset}: mean [95 % confidence interval] over {len(spec.seeds)} seeds "
            f"(every figure in {csv_path.name}, {md_path.name})",
        )
