"""The long-running kernels release the GIL: other threads (the REST service's event loop, other
plans) keep running while a plan computes."""

from __future__ import annotations

import threading
import time
from itertools import combinations

import numpy as np

from gcqap_mission import RadioParams
from gcqap_mission.learning.fast import oracle_scores_fast
from gcqap_mission.model.radio import path_loss_db


def test_oracle_scoring_lets_other_threads_run():
    rng = np.random.default_rng(0)
    m, k, s = 30, 100, 64
    radio = RadioParams()
    table = path_loss_db(
        rng.uniform(0, 1000, (m, 2)), rng.uniform(0, 1000, (k, 2)), altitude_m=100.0, params=radio
    )
    is_pr = rng.random(k) < 0.2
    fading = rng.standard_exponential((s, m, k))
    tuples = np.array(list(combinations(range(m), 3)), dtype=np.int64)  # 4,060 tuples
    oracle_scores_fast(tuples[:2], table, fading, is_pr, radio)  # load the kernel

    def spin(until: float) -> int:  # pure-Python work: it needs the GIL to advance
        n = 0
        while time.perf_counter() < until:
            sum(range(200))
            n += 1
        return n

    calib_s = 0.2
    alone_per_s = spin(time.perf_counter() + calib_s) / calib_s

    started, done = threading.Event(), threading.Event()
    elapsed: list[float] = []

    def score() -> None:
        started.set()
        t0 = time.perf_counter()
        oracle_scores_fast(tuples, table, fading, is_pr, radio)
        elapsed.append(time.perf_counter() - t0)
        done.set()

    worker = threading.Thread(target=score)
    worker.start()
    started.wait()
    t0 = time.perf_counter()
    ticks = 0
    while not done.is_set():
        ticks += spin(time.perf_counter() + 0.01)
    spun_s = time.perf_counter() - t0
    worker.join()
    assert elapsed and elapsed[0] > 0.05, elapsed  # the kernel ran long enough to tell
    # Holding the GIL for its whole call, the kernel would leave this thread ~nothing; released,
    # this thread keeps most of its own pace (a second core, or half of a shared one).
    share = ticks / (alone_per_s * spun_s)
    assert share > 0.3, (share, ticks, alone_per_s, spun_s)
