"""The deployment files agree with the settings; ``gcqap-mission serve`` and ``keys`` as real
processes: keys printed alone, refusing a public address without keys, SIGTERM with a running
job, restart recovery."""

from __future__ import annotations

import contextlib
import signal
import time
from pathlib import Path

import httpx
import pytest

from api.core.config import Settings
from api.db.engine import Database
from api.db.keys import KeyStore
from tests.support.rest import long_body, small_body
from tests.support.service import Served, cli

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_env_example_is_valid_settings() -> None:
    keys = {
        line.split("=", 1)[0]
        for line in (DEPLOY / ".env.example").read_text().splitlines()
        if line and not line.startswith("#")
    }
    service_keys = {k for k in keys if not k.startswith("GCQAP_SIM_")}
    fields = {f"GCQAP_{name.upper()}" for name in Settings.model_fields}
    assert service_keys == fields  # every setting documented, nothing stale
    s = Settings(_env_file=DEPLOY / ".env.example")  # type: ignore[call-arg]
    assert s.vehicle_hosts == ["127.0.0.1", "::1", "localhost"] and s.signing_key is None
    assert s.allowed_hosts == ["127.0.0.1", "localhost", "::1"]


@pytest.mark.integration
def test_keys_commands(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 'keys.db'}"
    made = cli("keys", "create", "--role", "planner", "--name", "ci", "--database", db)
    assert made.returncode == 0, made.stderr
    key = made.stdout
    assert key.endswith("\n") and key.count("\n") == 1 and key.startswith("gcqap_")  # only it
    key = key.strip()
    database = Database(db)
    try:
        record = KeyStore(database).authenticate(key)
        assert record is not None and record.role == "planner" and record.name == "ci"
        # only the hash is stored
        assert key not in (tmp_path / "keys.db").read_bytes().decode("latin-1")
    finally:
        database.close()
    listed = cli("keys", "list", "--database", db)
    assert listed.returncode == 0 and "ci" in listed.stdout and "planner" in listed.stdout
    assert key not in listed.stdout
    bad = cli("keys", "create", "--role", "pilot", "--database", db)
    assert bad.returncode == 2 and "--role" in bad.stderr and "Traceback" not in bad.stderr
    revoked = cli("keys", "revoke", "ci", "--database", db)
    assert revoked.returncode == 0, revoked.stderr
    database = Database(db)
    try:
        assert KeyStore(database).authenticate(key) is None
    finally:
        database.close()
    missing = cli("keys", "revoke", "nope", "--database", db)
    assert missing.returncode == 2 and "nope" in missing.stderr


@pytest.mark.integration
def test_serve_refuses_a_public_address_without_keys(tmp_path: Path) -> None:
    r = cli(
        "serve",
        "--host",
        "0.0.0.0",
        "--port",
        "9",
        "--database",
        f"sqlite:///{tmp_path / 'none.db'}",
    )
    assert r.returncode == 2
    assert "refusing to listen on 0.0.0.0 while no API key exists" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.integration
def test_serve_stops_on_sigterm_with_a_running_job_then_recovers(tmp_path: Path) -> None:
    db_url = f"sqlite:///{tmp_path / 'served.db'}"
    key = cli("keys", "create", "--role", "planner", "--database", db_url).stdout.strip()
    headers = {"Authorization": f"Bearer {key}"}
    with Served(db_url) as served:
        r = httpx.get(f"{served.url}/plans", headers=headers)
        assert r.status_code == 200 and r.json() == []
        r = httpx.post(f"{served.url}/plans", json=long_body(), headers=headers)
        assert r.status_code == 202, r.text
        plan_id = r.json()["id"]
        deadline = time.monotonic() + 60.0
        while True:  # running, with progress
            job = httpx.get(f"{served.url}/plans/{plan_id}", headers=headers).json()
            if job["status"] == "running" and job["progress"]["episodes_done"] > 0:
                break
            assert time.monotonic() < deadline, job
            time.sleep(0.05)
        code, seconds, err = served.stop(signal.SIGTERM)
    # uvicorn re-raises the signal once it has shut down: killed by SIGTERM, after a clean stop
    # (systemd counts that a clean exit).
    assert code in (0, -signal.SIGTERM), err
    assert seconds < 5.0, f"serve took {seconds:.1f} s to stop"
    assert "Traceback" not in err
    # Restart: the job shows interrupted, and re-runs.
    with Served(db_url) as served:
        job = httpx.get(f"{served.url}/plans/{plan_id}", headers=headers).json()
        assert job["status"] == "interrupted", job
        assert 0 < job["progress"]["episodes_done"] < job["progress"]["episodes"]
        r = httpx.post(
            f"{served.url}/plans",
            json=small_body(),
            headers=headers,
            params={"wait": "true"},
            timeout=60,
        )
        assert r.status_code == 200 and r.json()["status"] == "done"
        r = httpx.post(f"{served.url}/plans/{plan_id}/rerun", headers=headers)
        assert r.status_code == 202 and r.json()["id"] != plan_id
        assert r.json()["progress"]["episodes"] == job["progress"]["episodes"]
        r = httpx.post(f"{served.url}/plans/{r.json()['id']}/cancel", headers=headers)
        assert r.status_code == 200
        code, seconds, err = served.stop(signal.SIGINT)
    assert code in (0, 130, -signal.SIGINT) and seconds < 5.0, (code, seconds, err)
    assert "Traceback" not in err


#: Files a user may well keep in the folder the service starts from, named like the service's
#: packages and a standard module its planning processes import before anything of ours.
_USER_MODULES = ("api", "gcqap_mission", "sim_vehicle", "selectors")


@pytest.mark.integration
def test_serve_never_imports_the_users_files_of_its_start_folder(tmp_path: Path) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    for name in _USER_MODULES:  # each leaves a mark and fails when imported
        (folder / f"{name}.py").write_text(
            f"open({str(folder / (name + '.imported'))!r}, 'w').close()\n"
            f"raise ImportError('the user\\'s {name}.py was imported')\n"
        )
    db_url = f"sqlite:///{tmp_path / 'served.db'}"
    key = cli("keys", "create", "--role", "planner", "--database", db_url).stdout.strip()
    headers = {"Authorization": f"Bearer {key}"}
    with Served(db_url, cwd=folder) as served:
        r = httpx.post(
            f"{served.url}/plans",
            json=small_body(),
            headers=headers,
            params={"wait": "true"},
            timeout=120,
        )
        code, _seconds, err = served.stop(signal.SIGTERM)
    assert r.status_code == 200 and r.json()["status"] == "done", (r.text, err)
    assert code in (0, -signal.SIGTERM) and "Traceback" not in err, err
    assert sorted(p.name for p in folder.glob("*.imported")) == []


def test_systemd_unit_runs_an_existing_command_on_loopback() -> None:
    unit = (DEPLOY / "gcqap-mission.service").read_text()
    (exec_start,) = [line for line in unit.splitlines() if line.startswith("ExecStart=")]
    argv = exec_start.removeprefix("ExecStart=").split()
    assert argv[0].endswith("/gcqap-mission") and argv[1] == "serve"
    help_text = cli("serve", "--help").stdout
    for opt in (a for a in argv[2:] if a.startswith("--")):
        assert opt in help_text, opt
    assert argv[argv.index("--host") + 1] == "127.0.0.1"
    assert "KillSignal=SIGTERM" in unit and "NoNewPrivileges=yes" in unit
    env_keys = {
        line.split("=", 1)[1].split("=", 1)[0]
        for line in unit.splitlines()
        if line.startswith("Environment=")
    }
    assert env_keys <= {f"GCQAP_{n.upper()}" for n in Settings.model_fields}


def test_compose_has_the_service_the_fleet_and_a_postgres_profile() -> None:
    yaml = pytest.importorskip("yaml", reason="PyYAML reads the compose file")
    doc = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    services = doc["services"]
    assert set(services) == {"api", "sim", "postgres"}
    assert services["postgres"]["profiles"] == ["postgres"]
    assert services["sim"]["network_mode"] == "service:api"
    assert services["api"]["ports"] == ["127.0.0.1:8000:8000"]
    assert services["api"]["stop_signal"] == "SIGTERM"
    assert "/v1/health" in (DEPLOY / "Dockerfile").read_text()


@pytest.mark.integration
def test_sigterm_with_an_event_stream_open_and_a_job_waited_on(tmp_path: Path) -> None:
    import threading

    db_url = f"sqlite:///{tmp_path / 'sse.db'}"
    key = cli("keys", "create", "--role", "planner", "--database", db_url).stdout.strip()
    headers = {"Authorization": f"Bearer {key}"}
    with Served(db_url) as served:
        opened = threading.Event()
        lines: list[str] = []

        def follow() -> None:
            try:
                with httpx.stream(
                    "GET", f"{served.url}/events", headers=headers, timeout=None
                ) as r:
                    opened.set()
                    for line in r.iter_lines():
                        lines.append(line)
            except httpx.HTTPError:
                pass

        def wait_plan() -> None:
            with contextlib.suppress(httpx.HTTPError):
                httpx.post(
                    f"{served.url}/plans",
                    json=long_body(),
                    headers=headers,
                    params={"wait": "true"},
                    timeout=None,
                )

        threads = [threading.Thread(target=follow), threading.Thread(target=wait_plan)]
        for t in threads:
            t.start()
        assert opened.wait(10)
        deadline = time.monotonic() + 30
        while not any("plan.progress" in line for line in lines):
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)
        code, seconds, err = served.stop(signal.SIGTERM)
        for t in threads:
            t.join(timeout=10)
    assert seconds < 5.0, f"{seconds:.1f} s"
    assert code in (0, -signal.SIGTERM) and "Traceback" not in err, err
