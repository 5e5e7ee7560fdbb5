"""Every backend and worker count gives the same rows, bit for bit (timings aside)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path

import pandas as pd
import pytest

from gcqap_mission.errors import ConfigError
from gcqap_mission.sweep import TIMING_COLUMNS, DaskBackend, LocalBackend, run_sweep, spec_from_dict
from gcqap_mission.sweep.backends import MALLOC_TRIM_THRESHOLD_BYTES, BackendError

distributed = pytest.importorskip("distributed")
psutil = pytest.importorskip("psutil")

SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 4, "slots_per_episode": 20, "eval_rollouts": 4},
}
SPEC = {
    "preset": "letter",
    "scenario": SMALL,
    "grid": {"radio.mu_pr": [15, 60], "num_uavs": [2, 20]},  # 20 UAVs fail: errors match too
    "schemes": ["qap", "kmeans"],
    "seeds": 2,
    "oracle": True,
}


def _figures(df: pd.DataFrame) -> pd.DataFrame:
    keep = [c for c in df.columns if c not in TIMING_COLUMNS]
    return df[keep].sort_values("hash").reset_index(drop=True)


@pytest.fixture(scope="module")
def reference() -> pd.DataFrame:
    """The sweep planned in this process, one plan after another."""
    return _figures(run_sweep(spec_from_dict(SPEC)).rows)


def test_local_pool_gives_the_same_rows(reference, tmp_path):
    with LocalBackend(jobs=2) as backend:
        out = run_sweep(spec_from_dict(SPEC), results=tmp_path / "r.parquet", backend=backend)
    assert out.failed == 8
    pd.testing.assert_frame_equal(_figures(out.rows), reference)
    assert out.rows["worker"].nunique() == 2  # both workers planned


@pytest.mark.parametrize("batch", [1, 3])
def test_dask_local_cluster_gives_the_same_rows(reference, tmp_path, batch):
    with DaskBackend(workers=2, batch=batch) as backend:
        client = backend.client
        info = client.scheduler_info()
        assert info["address"].startswith("tcp://127.0.0.1:")
        # the scheduler's HTTP routes listen on loopback, without the dashboard's pages
        http_port = info["services"]["dashboard"]
        with pytest.raises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(f"http://127.0.0.1:{http_port}/status", timeout=10)
        assert missing.value.code == 404
        missing.value.close()  # its response holds the socket (an unclosed-socket warning later)
        workers = info["workers"]
        assert len(workers) == 2 and all(w["nthreads"] == 1 for w in workers.values())
        assert all(a.startswith("tcp://127.0.0.1:") for a in workers)

        def probe():
            from threadpoolctl import threadpool_info

            return os.environ.get("MALLOC_TRIM_THRESHOLD_"), [
                lib["num_threads"] for lib in threadpool_info()
            ]

        for trim, threads in client.run(probe).values():
            assert trim == str(MALLOC_TRIM_THRESHOLD_BYTES)
            assert threads and set(threads) == {1}
        pids = set(client.run(os.getpid).values())
        assert os.getpid() not in pids  # worker processes, not threads of this one
        for pid in (os.getpid(), *pids):  # driver (scheduler, nannies) and workers
            listening = [
                c.laddr.ip
                for c in psutil.Process(pid).net_connections(kind="inet")
                if c.status == psutil.CONN_LISTEN
            ]
            assert listening and set(listening) == {"127.0.0.1"}, (pid, listening)
        out = run_sweep(spec_from_dict(SPEC), results=tmp_path / "r.parquet", backend=backend)
    pd.testing.assert_frame_equal(_figures(out.rows), reference)
    assert pd.read_parquet(tmp_path / "r.parquet")["hash"].is_unique


def _wait_for_file(path: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Wait (on the scheduler writing its address) without a fixed sleep."""
    import time

    deadline = time.monotonic() + timeout_s
    while not (path.exists() and path.stat().st_size > 0):
        if proc.poll() is not None:
            raise AssertionError(f"dask scheduler exited with {proc.returncode}")
        if time.monotonic() > deadline:
            raise AssertionError("dask scheduler did not start")
        threading.Event().wait(0.05)


def test_separate_scheduler_and_worker_processes_give_the_same_rows(reference, tmp_path):
    """`dask scheduler` and 2 `dask worker` processes on loopback, the sweep CLI pointed at it."""
    from gcqap_mission.cli import app

    dask_exe = str(Path(sys.executable).with_name("dask"))
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": str(MALLOC_TRIM_THRESHOLD_BYTES)}
    logs = (tmp_path / "dask.log").open("w")
    scheduler = subprocess.Popen(
        [
            dask_exe,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(sched_file),
        ],
        stdout=logs,
        stderr=subprocess.STDOUT,
        env=env,
    )
    workers: list[subprocess.Popen] = []
    try:
        _wait_for_file(sched_file, scheduler)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            workers.append(
                subprocess.Popen(
                    [
                        dask_exe,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--memory-limit",
                        "2GiB",
                    ],
                    stdout=logs,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            )
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        spec = tmp_path / "spec.json"
        spec.write_text(json.dumps(SPEC))
        res = tmp_path / "r.parquet"
        code = app.run(
            ["sweep", str(spec), "--results", str(res), "--backend", "dask", "--scheduler", address]
        )
        assert code == 0
        rows = pd.read_parquet(res)
        pd.testing.assert_frame_equal(_figures(rows), reference)
        assert rows["worker"].nunique() == 2
        assert not any(w.startswith(f"{os.uname().nodename}:{os.getpid()}") for w in rows["worker"])
    finally:
        for w in workers:  # workers before the scheduler
            w.send_signal(signal.SIGTERM)
        for w in workers:
            w.wait(timeout=60)
        scheduler.send_signal(signal.SIGTERM)
        scheduler.wait(timeout=60)
        logs.close()


def test_unreachable_scheduler_is_a_backend_error():
    # a port this test holds and never listens on: refused, and nothing reaches anyone's program
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{held.getsockname()[1]}"
        with (
            pytest.raises(BackendError) as err,
            DaskBackend(scheduler=address, connect_timeout_s=1.0),
        ):
            pass
    assert address in str(err.value)


@pytest.mark.parametrize("address", ["127.0.0.1:8786", "tcp://host", "http://h:1"])
def test_bad_scheduler_address_names_the_field(address):
    with pytest.raises(ConfigError) as err:
        DaskBackend(scheduler=address)
    assert err.value.field == "scheduler"


def test_cancel_keeps_finished_rows_and_stops_early(tmp_path):
    cancel = threading.Event()

    def progress(done, total):
        if done == 2:
            cancel.set()

    spec = spec_from_dict({**SPEC, "grid": {"num_uavs": [2, 3]}, "seeds": 6})
    with LocalBackend(jobs=2) as backend:
        out = run_sweep(
            spec, results=tmp_path / "r.parquet", backend=backend, progress=progress, cancel=cancel
        )
    assert out.cancelled and 2 <= out.ran < out.total
    stored = pd.read_parquet(tmp_path / "r.parquet")
    assert len(stored) == out.ran and stored["hash"].is_unique


def _kill_a_worker_once(results: Path, killed: list[int], until=None):
    """A progress callback: after the 3rd row, SIGKILL the worker process that planned it (and
    wait until ``until()`` holds, if given)."""

    def progress(done, total):
        if done == 3 and not killed:
            last = json.loads((results / "_journal.jsonl").read_text().splitlines()[-1])
            pid = int(last["worker"].rsplit(":", 1)[1])
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            if until is not None:
                deadline = threading.Event()
                for _ in range(600):
                    if until():
                        return
                    deadline.wait(0.05)
                raise AssertionError("the pool never noticed its dead worker")

    return progress


@pytest.mark.parametrize("noticed", ["whichever comes first", "before the next submit"])
def test_local_pool_survives_a_killed_worker(reference, tmp_path, noticed):
    """A lost worker: the plans it held run again on a new pool; no row lost or doubled. The
    executor reports a dead worker through the futures it held or, when it noticed first,
    by refusing the next submit; both restart the pool."""
    res = tmp_path / "r.parquet"
    killed: list[int] = []
    with LocalBackend(jobs=2) as backend:

        def broken():
            return bool(backend._pool._broken)  # the executor's own flag

        until = broken if noticed == "before the next submit" else None
        out = run_sweep(
            spec_from_dict(SPEC),
            results=res,
            backend=backend,
            progress=_kill_a_worker_once(res, killed, until),
        )
        assert backend.pool_restarts == 1
    assert killed and not out.cancelled
    stored = pd.read_parquet(res)
    assert len(stored) == 16 and stored["hash"].is_unique
    pd.testing.assert_frame_equal(_figures(stored), reference)


def test_dask_survives_a_killed_worker(reference, tmp_path):
    """dask.distributed reschedules the plans of a lost worker; its nanny restarts it."""
    res = tmp_path / "r.parquet"
    killed: list[int] = []
    with DaskBackend(workers=2) as backend:
        out = run_sweep(
            spec_from_dict(SPEC),
            results=res,
            backend=backend,
            progress=_kill_a_worker_once(res, killed),
        )
    assert killed and not out.cancelled
    stored = pd.read_parquet(res)
    assert len(stored) == 16 and stored["hash"].is_unique
    pd.testing.assert_frame_equal(_figures(stored), reference)


def test_in_process_plans_run_on_one_thread_like_workers():
    """jobs=1 plans in the caller's process with every thread pool at one thread while it runs
    (scikit-learn's k-means inertia sums in another order on more threads), then restores them."""
    from threadpoolctl import threadpool_info

    from gcqap_mission.sweep.cells import expand
    from gcqap_mission.sweep.worker import Task

    seen = []
    task = Task.of(expand(spec_from_dict({**SPEC, "grid": {"num_uavs": [2]}}))[0])
    with LocalBackend(jobs=1) as backend:
        for _ in backend.run(iter([task])):
            seen.append({lib["internal_api"]: lib["num_threads"] for lib in threadpool_info()})
    assert seen and set(seen[0].values()) == {1}, seen
    apis = {lib["internal_api"] for lib in threadpool_info()}
    assert "openmp" in apis  # scikit-learn's runtime was loaded, and so limited


def test_workers_of_another_version_are_refused():
    from gcqap_mission.sweep.backends import _check_worker_versions
    from gcqap_mission.sweep.cells import code_version

    class Client:
        def __init__(self, versions):
            self.versions = versions

        def run(self, fn):
            assert fn is code_version
            return self.versions

    _check_worker_versions(Client({"tcp://127.0.0.1:1": code_version()}))
    with pytest.raises(BackendError) as err:
        _check_worker_versions(Client({"tcp://127.0.0.1:1": code_version(), "tcp://h:2": "0.0.1"}))
    assert "tcp://h:2" in str(err.value) and "0.0.1" in str(err.value)
