from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def test_warmup_fills_the_on_disk_kernel_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    exe = Path(sys.executable).with_name("gcqap-mission")
    out = subprocess.run([str(exe), "warmup"], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "kernels compiled and cached" in out.stdout
    cached = {p.name.split(".")[1].rsplit("-", 1)[0] for p in tmp_path.rglob("*.nbi")}
    # The kernels a plan runs (annealing, training, the oracle's scoring) are all in the cache.
    assert {"anneal_loop", "train_episode", "oracle_scores"} <= cached, cached
