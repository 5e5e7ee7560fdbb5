"""The service's commands as an operator runs them: ``serve`` stops cleanly on SIGTERM (exit 0,
nothing leaked), ``keys list`` prints aligned columns."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from api.cli import aligned
from tests.support.rest import small_body
from tests.support.service import Served, clean_env, cli


@pytest.mark.integration
def test_serve_stops_on_sigterm_with_exit_0_and_no_leaked_semaphores(tmp_path: Path) -> None:
    """A plan job starts a planning worker (its stop flag is a multiprocessing Event: five
    semaphores). uvicorn re-raised SIGTERM after its shutdown and the process died of it without
    its exit handlers, so every stop ended in the resource tracker's "leaked semaphore objects"
    warning; now the run ends, the exit handlers release them, and the exit code is 0."""
    db_url = f"sqlite:///{tmp_path / 'served.db'}"
    key = cli("keys", "create", "--role", "planner", "--database", db_url).stdout.strip()
    with Served(db_url) as served:
        r = httpx.post(
            f"{served.url}/plans",
            json=small_body(),
            params={"wait": "true"},
            headers={"Authorization": f"Bearer {key}"},
            timeout=120,
        )
        assert r.status_code == 200 and r.json()["status"] == "done", r.text
        # stderr is read to its end: the resource tracker (which shares it) has exited too
        code, _seconds, err = served.stop(signal.SIGTERM)
    assert code == 0, err
    assert "leaked" not in err and "Traceback" not in err, err


def test_keys_list_columns_line_up(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 'keys.db'}"
    for role, name in (("admin", "ops"), ("viewer", "a-much-longer-name")):
        assert (
            cli("keys", "create", "--role", role, "--name", name, "--database", db).returncode == 0
        )
    listed = cli("keys", "list", "--database", db)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.splitlines()
    assert len(lines) == 3 and lines[0].split() == [
        "id",
        "name",
        "role",
        "prefix",
        "created",
        "revoked",
    ]
    for head in ("name", "role", "prefix", "created", "revoked"):  # every column starts in line
        column = lines[0].index(head)
        for line in lines[1:]:
            assert line[column - 2 : column] == "  " and line[column] != " ", (head, lines)


def test_aligned_pads_every_column_to_its_widest_cell() -> None:
    assert aligned(("a", "bb"), [("xxx", "y"), ("z", "w")]) == ["a    bb", "xxx  y", "z    w"]


#: What ``keys list`` has no use for: the radio's sparse graphs, the sweep engine and its tables,
#: the plots, the compiled kernels, the web client.
_NOT_FOR_KEYS = (
    "scipy",
    "numba",
    "pandas",
    "pyarrow",
    "matplotlib",
    "httpx",
    "gcqap_mission.sweep",
    "gcqap_mission.cli.plan",
)


def test_keys_list_imports_only_what_it_runs(tmp_path: Path) -> None:
    """``keys list`` once imported every command's modules (2.8 s on a busy machine); what it
    loads is checked, not how long it takes, so the test holds on a loaded machine too."""
    db = f"sqlite:///{tmp_path / 'keys.db'}"
    code = (
        "import sys; from gcqap_mission.cli.app import run; "
        f"code = run(['keys', 'list', '--database', {db!r}]); "
        f"print(code, sorted(m for m in {_NOT_FOR_KEYS!r} if m in sys.modules), file=sys.stderr)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=clean_env()
    )
    assert out.stderr.strip().splitlines()[-1] == "0 []", out.stderr


def test_every_command_is_listed_and_a_misspelt_one_suggested() -> None:
    listed = cli("--help")
    assert listed.returncode == 0
    for command in ("plan", "sweep", "size", "upload", "serve", "keys", "demo", "sim"):
        assert f"  {command} " in listed.stdout, command
    typo = cli("kyes", "list")
    assert typo.returncode == 2 and "Did you mean 'keys'?" in typo.stderr, typo.stderr
