"""API fuzz: ``schemathesis run`` against the service's own OpenAPI document
(``GET /v1/openapi.json``) on a real uvicorn process, once with a key of each role.

The service runs on SQLite in a temporary directory with two simulated vehicles registered and
one done plan (so the stateful phase's links find real ids). Every phase runs (examples, coverage,
fuzzing, stateful) with every check but ``positive_data_acceptance`` (a schema-valid request may be
refused for the service's state or settings: an export without ``uav`` of a plan, signing without
a key; those are 422s naming the field, as documented). Each run's NDJSON report is read back:
every case sent, its status, its time and every check's verdict. Afterwards the service must be
healthy and plan normally.
"""

from __future__ import annotations

import asyncio
import base64
import collections
import json
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from api.db.tables import ROLES
from api.demo.processes import ServeProcess
from tests.soak.harness import START_TIMEOUT_S, auth, make_keys, register_vehicles, serve
from tests.soak.report import Row
from tests.support import ROOT
from tests.support.rest import SIM_SPEED_M_S, small_body
from tests.support.service import silent_vehicle, vehicles

HANG_S = 30.0
EXCLUDED_CHECKS = ("positive_data_acceptance",)
FULL_EXAMPLES = 20  # per operation and role: with the coverage and stateful phases, > 5,000 cases
QUICK_EXAMPLES = 1


@dataclass
class Tally:
    cases: int = 0
    failed: int = 0
    server_errors: int = 0
    hangs: int = 0
    errors: int = 0
    by_check: collections.Counter[str] = field(default_factory=collections.Counter)
    by_phase: collections.Counter[str] = field(default_factory=collections.Counter)
    operations: set[str] = field(default_factory=set)
    times: list[float] = field(default_factory=list)
    examples: list[str] = field(default_factory=list)


def read_report(path: Path, tally: Tally) -> None:
    """Add one NDJSON report of ``schemathesis run`` to ``tally``."""
    for line in path.read_text().splitlines():
        event = json.loads(line)
        kind, body = next(iter(event.items()))
        if kind in ("NonFatalError", "FatalError"):
            tally.errors += 1
            tally.examples.append(f"{kind}: {str(body.get('value', body))[:200]}")
            continue
        recorder = body.get("recorder") if isinstance(body, dict) else None
        if not recorder or "interactions" not in recorder:
            continue
        tally.operations.add(recorder.get("label", "?").split(" -> ")[0])
        for case_id, interaction in recorder["interactions"].items():
            tally.cases += 1
            tally.by_phase[body.get("phase", "?")] += 1
            response = interaction.get("response")
            if response is None:
                tally.hangs += 1
            else:
                elapsed = float(response.get("elapsed", 0.0))
                tally.times.append(elapsed)
                if elapsed > HANG_S:
                    tally.hangs += 1
                if int(response["status_code"]) >= 500:
                    tally.server_errors += 1
            failed = [
                c["name"]
                for c in recorder.get("checks", {}).get(case_id, [])
                if c["status"] == "failure"
            ]
            if failed:
                tally.failed += 1
                tally.by_check.update(failed)
                req = interaction["request"]
                status = None if response is None else response["status_code"]
                encoded = (req.get("body") or {}).get("$base64")
                sent = base64.b64decode(encoded)[:300].decode("utf-8", "replace") if encoded else ""
                tally.examples.append(
                    f"{req['method']} {req['uri']} {sent} -> {status}: {failed}".replace("|", "/")
                )


async def _schemathesis(
    svc: ServeProcess,
    key: str,
    *,
    examples: int,
    seed: int,
    report: Path,
    protected: list[str],
    own_urls: list[str],
    quick: bool,
) -> int:
    exe = Path(sys.executable).with_name("schemathesis")
    cmd = [
        str(exe),
        "run",
        f"{svc.base_url}/openapi.json",
        "-H",
        f"Authorization: Bearer {key}",
        "--checks",
        "all",
        "--exclude-checks",
        ",".join(EXCLUDED_CHECKS),
        "--max-examples",
        str(examples),
        "--seed",
        str(seed),
        "--no-shrink",
        "--request-timeout",
        str(HANG_S),
        "--max-response-time",
        str(HANG_S),
        "--suppress-health-check",
        "all",
        "--workers",
        "1",
        "--warnings",
        "off",
        "--report",
        "ndjson",
        "--report-ndjson-path",
        str(report),
        "--phases",
        "examples,fuzzing" if quick else "examples,coverage,fuzzing,stateful",
    ]
    env = {
        "SCHEMATHESIS_HOOKS": "tests.soak.st_hooks",
        "SOAK_PROTECTED_KEYS": ",".join(protected),
        "SOAK_OWN_VEHICLE_URLS": ",".join(own_urls),
        # the hooks are imported from this repository's tests, whatever the folder it runs in
        "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT), os.environ.get("PYTHONPATH")))),
    }
    proc = await asyncio.create_subprocess_exec(
        *cmd,
        stdout=asyncio.subprocess.DEVNULL,
        stderr=asyncio.subprocess.DEVNULL,
        env={**os.environ, **env, "NO_COLOR": "1"},
        cwd=report.parent,
    )
    return await proc.wait()


async def run_api_fuzz(quick: bool, seed: int) -> list[Row]:
    examples = QUICK_EXAMPLES if quick else FULL_EXAMPLES
    roles = ("admin",) if quick else ROLES
    tallies = {role: Tally() for role in roles}
    with (
        tempfile.TemporaryDirectory(prefix="gcqap-soak-fuzz-") as tmp,
        vehicles(2, max_speed_m_s=SIM_SPEED_M_S) as sims,
        silent_vehicle() as silent,
    ):
        db = f"sqlite:///{Path(tmp) / 'fuzz.db'}"
        keys = make_keys(db)
        svc = serve(db, {"GCQAP_MAX_QUEUED_JOBS": "4"})
        await asyncio.to_thread(svc.start, START_TIMEOUT_S)
        try:
            admin = keys["admin"][1]
            async with httpx.AsyncClient(
                base_url=svc.base_url, headers=auth(admin), timeout=60
            ) as http:
                vehicle_ids = await register_vehicles(http, sims)
                r = await http.post("/plans", params={"wait": "true"}, json=small_body(seed=seed))
                r.raise_for_status()
                for role in roles:
                    report = Path(tmp) / f"{role}.ndjson"
                    await _schemathesis(
                        svc,
                        keys[role][1],
                        examples=examples,
                        seed=seed,
                        report=report,
                        protected=[k for k, _ in keys.values()],
                        own_urls=[silent, *sims],
                        quick=quick,
                    )
                    if report.exists():
                        read_report(report, tallies[role])
                    else:
                        tallies[role].errors += 1
                health = await http.get("/health")
                plan = await http.post(
                    "/plans", params={"wait": "true"}, json=small_body(seed=seed + 1)
                )
                after_ok = [
                    health.status_code == 200 and health.json().get("status") == "ok",
                    plan.status_code == 200 and plan.json().get("status") == "done",
                ]
                left = await http.get("/vehicles")
                still = {v["id"] for v in left.json()} if left.status_code == 200 else set()
        finally:
            svc.stop()
    rows = []
    for role, t in tallies.items():
        checks = ", ".join(f"{k} {v}" for k, v in sorted(t.by_check.items())) or "none failed"
        phases = ", ".join(f"{k} {v}" for k, v in sorted(t.by_phase.items()))
        rows.append(
            Row(
                part="api fuzz",
                check=f"{role} key: no 5xx, responses as documented",
                cases=t.cases,
                failures=t.failed + t.server_errors + t.errors,
                times_s=tuple(t.times),
                note=f"{len(t.operations)} operations; {phases}; 5xx {t.server_errors}; checks failed: "
                f"{checks}" + (f"; e.g. {t.examples[0]}" if t.examples else ""),
            )
        )
    total = sum(t.cases for t in tallies.values())
    hangs = sum(t.hangs for t in tallies.values())
    worst = max((max(t.times, default=0.0) for t in tallies.values()), default=0.0)
    rows.append(
        Row(
            part="api fuzz",
            check=f"no response slower than {HANG_S:.0f} s (hang)",
            cases=total,
            failures=hangs,
            note=f"slowest {worst:.2f} s",
        )
    )
    kept = len(set(vehicle_ids) & still)
    rows.append(
        Row(
            part="api fuzz",
            check="healthy afterwards: /v1/health ok, a normal plan done",
            cases=len(after_ok),
            failures=after_ok.count(False),
            note=f"{kept}/{len(vehicle_ids)} simulated vehicles still registered (DELETE is fuzzed too)",
        )
    )
    return rows


__all__ = ["read_report", "run_api_fuzz"]
