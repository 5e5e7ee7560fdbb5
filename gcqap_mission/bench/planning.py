"""Planning benchmarks: speed and memory of training, condensation, whole plans and cold starts.

:func:`run_benchmarks` measures every figure that the planning targets of ``docs/PERFORMANCE.md``
hold (median of ``repeats`` runs) and returns them as :class:`~gcqap_mission.bench.figures.Figure`
rows; ``gcqap-mission bench`` prints them. ``quick`` shrinks every size and repeat so that the whole
run takes seconds (for CI); quick figures are not comparable with the targets, which is why the CLI
asserts nothing about time.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

from gcqap_mission.bench.figures import Figure
from gcqap_mission.condensation.base import CandidateGrid, CondenseInput
from gcqap_mission.condensation.graph import build_graph
from gcqap_mission.condensation.kmeans import KMeansCondenser
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.fast import train_fast
from gcqap_mission.learning.trainer import train_reference
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.scenario import GeneratedUsers, LearningParams, Scenario
from gcqap_mission.planner import condense, plan, training_env
from gcqap_mission.rng import spawn_generators


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _env_for(scenario: Scenario, seed: int = 0) -> tuple[WaypointEnv, list[np.random.Generator]]:
    return training_env(scenario, condense(scenario, scheme="qap", seed=seed), seed=seed)


def _synthetic_env(
    n: int, k: int, m: int, slots: int, seed: int = 0
) -> tuple[WaypointEnv, list[np.random.Generator]]:
    """N UAVs, K users, M random waypoints in 1 km^2 (edges within 300 m, made connected)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1000, (m, 2))
    step = 300.0
    while True:
        try:
            graph = build_graph(pts, step_limit_m=step)
            break
        except Exception:  # noqa: BLE001 - a disconnected draw: widen the edges
            step *= 1.25
    users = rng.uniform(0, 1000, (k, 2))
    prio = rng.random(k) < 0.2
    env = WaypointEnv(
        graph,
        users,
        prio,
        num_uavs=n,
        radio=RadioParams(),
        altitude_m=100.0,
        slots_per_episode=slots,
        seed=seed,
    )
    return env, spawn_generators(np.random.SeedSequence(seed), n)


_CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from gcqap_mission import Scenario, plan
from gcqap_mission.mission.convert import plan_to_missions
sc = Scenario.from_json(sys.argv[1])
p = plan(sc, scheme="qap", seed=0, oracle=False)
plan_to_missions(p)
first = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_SELF)
peak_mb = ru.ru_maxrss / 1024.0
try:  # this image's own high-water mark: ru_maxrss also holds the parent's when it was vforked
    with open("/proc/self/status") as f:
        peak_mb = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024.0
except (OSError, StopIteration):
    pass
print(json.dumps({"first_plan_s": first, "cpu_s": ru.ru_utime + ru.ru_stime,
                  "peak_rss_mb": peak_mb}))
"""


def _child(scenario: Scenario, *, cache_dir: str | None) -> dict[str, float]:
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, scenario.to_json(indent=None)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def run_benchmarks(
    *, quick: bool = False, repeats: int | None = None, log: Callable[[str], None] | None = None
) -> list[Figure]:
    """Measure every planning figure; ``quick`` uses small sizes and one repeat."""
    from gcqap_mission.mission.convert import plan_to_missions

    say = log or (lambda _msg: None)
    reps = repeats or (1 if quick else 5)
    letter = Scenario()
    if quick:
        letter = Scenario(
            users=GeneratedUsers(count=40, seed=3),
            num_waypoints=16,
            grid_spacing_m=50.0,
            learning=LearningParams(episodes=20, slots_per_episode=20, eval_rollouts=2),
        )
    lp = letter.learning
    figs: list[Figure] = []

    # warm-up: compile or load every kernel once
    plan(letter, scheme="qap", seed=0, oracle=True)

    say("training (fast engine)")
    walls, cpus = [], []
    for _ in range(reps):
        env, gens = _env_for(letter)
        c0 = time.process_time()
        walls.append(train_fast(env, lp, exploration=gens).wall_time_s)
        cpus.append(time.process_time() - c0)
    steps = lp.episodes * lp.slots_per_episode
    fast_rate = steps / statistics.median(walls)
    fast_cpu_rate = steps / statistics.median(cpus)
    figs.append(
        Figure("training steps/s (fast)", fast_rate, "steps/s", ">= 300,000", fast_rate >= 300_000)
    )
    figs.append(
        Figure(
            "  training steps/s (fast), per CPU second",
            fast_cpu_rate,
            "steps/s",
            ">= 300,000",
            fast_cpu_rate >= 300_000,
        )
    )
    say("training (reference engine)")
    ref_episodes = 3 if quick else 25
    ref_lp = lp.model_copy(update={"episodes": ref_episodes})
    env, gens = _env_for(letter)
    c0 = time.process_time()
    ref = train_reference(env, ref_lp, exploration=gens)
    ref_cpu_rate = ref.steps / (time.process_time() - c0)
    ref_rate = ref.steps / ref.wall_time_s
    figs.append(Figure("training steps/s (reference)", ref_rate, "steps/s", "", None))
    figs.append(
        Figure(
            "speed-up fast / reference",
            fast_rate / ref_rate,
            "x",
            ">= 30",
            fast_rate / ref_rate >= 30,
        )
    )
    figs.append(
        Figure(
            "  speed-up, per CPU second",
            fast_cpu_rate / ref_cpu_rate,
            "x",
            ">= 30",
            fast_cpu_rate / ref_cpu_rate >= 30,
        )
    )

    say("whole plan")
    parts: dict[str, list[float]] = {"condensation": [], "training": [], "evaluation": []}
    wall, cpu, conv = [], [], []
    for _ in range(reps):
        c0 = time.process_time()
        t = time.perf_counter()
        p = plan(letter, scheme="qap", seed=0, oracle=False)
        t_conv = time.perf_counter()
        plan_to_missions(p)
        end = time.perf_counter()
        cpu.append(time.process_time() - c0)
        wall.append(end - t)
        conv.append(end - t_conv)
        for key in parts:
            parts[key].append(p.timings_s[key])
    w = statistics.median(wall)
    figs.append(Figure("whole plan (qap, incl. missions)", w, "s", "< 0.5 s", w < 0.5))
    wc = statistics.median(cpu)
    figs.append(Figure("  whole plan, CPU time", wc, "s", "< 0.5 s", wc < 0.5))
    for key, vals in parts.items():
        figs.append(Figure(f"  of which {key}", statistics.median(vals), "s", "", None))
    figs.append(Figure("  of which mission conversion", statistics.median(conv), "s", "", None))
    q = statistics.median(parts["condensation"])
    figs.append(Figure("GC-QAP condensation", q, "s", "< 0.05 s", q < 0.05))
    qc = []
    for _ in range(reps):
        c0 = time.process_time()
        condense(letter, scheme="qap", seed=0)
        qc.append(time.process_time() - c0)
    qcm = statistics.median(qc)
    figs.append(
        Figure("  GC-QAP condense() CPU time (incl. grid, graph)", qcm, "s", "< 0.05 s", qcm < 0.05)
    )

    say("oracle")
    o = []
    for _ in range(max(1, reps // 2)):
        p = plan(letter, scheme="qap", seed=0, oracle=True)
        o.append(p.timings_s["oracle"])
    figs.append(Figure("static oracle (measurement aid)", statistics.median(o), "s", "", None))

    say("whole plan, operational preset")
    from gcqap_mission.presets import preset_scenario

    small = {
        "users": {"count": 40, "seed": 3},
        "num_waypoints": 16,
        "grid_spacing_m": 50.0,
        "learning": {"episodes": 40, "slots_per_episode": 20, "eval_rollouts": 2},
    }
    operational = preset_scenario("operational", small if quick else None)
    plan(operational, scheme="qap", seed=0, oracle=False)  # its kernels loaded once
    op_parts: dict[str, list[float]] = {"condensation": [], "training": [], "evaluation": []}
    op_wall, op_cpu = [], []
    for _ in range(reps):
        c0 = time.process_time()
        t = time.perf_counter()
        p = plan(operational, scheme="qap", seed=0, oracle=False)
        plan_to_missions(p)
        op_wall.append(time.perf_counter() - t)
        op_cpu.append(time.process_time() - c0)
        for key in op_parts:
            op_parts[key].append(p.timings_s[key])
    w = statistics.median(op_wall)
    figs.append(Figure("whole plan, operational (qap, incl. missions)", w, "s", "< 1 s", w < 1.0))
    wc = statistics.median(op_cpu)
    figs.append(Figure("  whole plan, operational, CPU time", wc, "s", "< 1 s", wc < 1.0))
    for key, vals in op_parts.items():
        figs.append(Figure(f"  of which {key}", statistics.median(vals), "s", "", None))
    p = plan(operational, scheme="qap", seed=0, oracle=True)
    figs.append(
        Figure("operational oracle (screening + race)", p.timings_s["oracle"], "s", "", None)
    )

    say("operational preset against the fleet")
    fleets = (2, 4) if quick else (3, 6, 12)
    per_uav_step: dict[int, float] = {}
    scenarios = {
        n: preset_scenario("operational", {**(small if quick else {}), "num_uavs": n})
        for n in fleets
    }
    fleet_walls: dict[int, list[float]] = {n: [] for n in fleets}
    trainings: dict[int, list[float]] = {n: [] for n in fleets}
    trained: dict[int, int] = {}
    # the fastest of a few plans per fleet, the fleets interleaved: the machine's speed drifts
    # from minute to minute, and a small fleet's training (0.1 s) drifts the most
    tries = {n: 2 if n == fleets[-1] else max(2, reps) for n in fleets}
    for attempt in range(max(tries.values())):
        for n in fleets:
            if attempt >= tries[n]:
                continue
            t = time.perf_counter()
            p = plan(scenarios[n], scheme="qap", seed=0, oracle=False)
            fleet_walls[n].append(time.perf_counter() - t)
            trainings[n].append(p.timings_s["training"])
            # the steps trained: the restarts end early where a run earns the bound
            trained[n] = p.training_steps or 1
    full_budget: dict[int, float] = {}
    for n in fleets:
        w = min(fleet_walls[n])
        per_uav_step[n] = min(trainings[n]) / (trained[n] * n)
        learning = scenarios[n].learning
        run_steps = learning.episodes * learning.slots_per_episode
        runs = trained[n] / run_steps
        # what the plan would train had no run earned the bound: every run of its budget
        full_budget[n] = per_uav_step[n] * n * run_steps * learning.runs(n)
        target = "< 10 s" if n == 12 else ""
        figs.append(
            Figure(f"operational plan, {n} UAVs", w, "s", target, w < 10.0 if target else None)
        )
        figs.append(Figure(f"  training, {n} UAVs", min(trainings[n]), "s", "", None))
        figs.append(Figure(f"  runs trained of {learning.runs(n)}, {n} UAVs", runs, "", "", None))
        figs.append(
            Figure(f"  training per UAV-step, {n} UAVs", per_uav_step[n] * 1e6, "us", "", None)
        )
        figs.append(
            Figure(f"  training on the full budget, {n} UAVs", full_budget[n], "s", "", None)
        )
    growth = per_uav_step[fleets[-1]] / per_uav_step[fleets[0]]
    figs.append(
        Figure(
            f"  training per UAV-step, {fleets[-1]} / {fleets[0]} UAVs (a run's cost / linear)",
            growth,
            "x",
            "",
            None,
        )
    )
    budget_growth = full_budget[fleets[-1]] / full_budget[fleets[0]]
    linear = fleets[-1] / fleets[0]
    figs.append(
        Figure(
            f"  training on the full budget, {fleets[-1]} / {fleets[0]} UAVs",
            budget_growth,
            "x",
            f"<= {linear:g} (linear in the fleet)",
            budget_growth <= linear,
        )
    )
    peak = max(per_uav_step, key=per_uav_step.__getitem__)
    figs.append(
        Figure(
            f"  training per UAV-step, peak ({peak} UAVs) / {fleets[0]} UAVs",
            per_uav_step[peak] / per_uav_step[fleets[0]],
            "x",
            "",
            None,
        )
    )

    say("GC-k-means vs scikit-learn KMeans")
    from sklearn.cluster import KMeans

    grid = CandidateGrid.for_scenario(letter)
    xy, pr = letter.user_layout()
    data = CondenseInput(grid=grid, user_xy_m=xy, is_priority=pr, scenario=letter)
    from threadpoolctl import threadpool_limits

    seed = int(np.random.default_rng(0).integers(0, 2**31 - 1))
    km_ts: list[float] = []
    sk_ts: list[float] = []
    limiter = threadpool_limits(limits=1)  # one core, like every target (OpenMP spin-waits on a

    # busy 2-core machine otherwise make single fits vary 10x)
    def run_condenser() -> None:
        KMeansCondenser().condense(data, budget=letter.num_waypoints, rng=np.random.default_rng(0))

    def run_sklearn() -> None:
        KMeans(
            n_clusters=letter.num_waypoints,
            init="k-means++",
            n_init=1,
            algorithm="lloyd",
            random_state=seed,
        ).fit(grid.points_m)

    for i in range(3 if quick else 40):  # interleaved pairs, alternating who goes first
        pair = [(km_ts, run_condenser), (sk_ts, run_sklearn)]
        for times_, fn in pair if i % 2 == 0 else pair[::-1]:
            times_.append(_median_time(fn, 1))
    limiter.unregister()
    km_t, sk_t = statistics.median(km_ts), statistics.median(sk_ts)
    figs.append(Figure("GC-k-means condensation (1 thread)", km_t, "s", "", None))
    figs.append(Figure("scikit-learn KMeans, same points (1 thread)", sk_t, "s", "", None))
    # the median of the pairs' ratios: each pair ran back to back, so slow phases of the shared
    # machine cancel
    ratio = statistics.median(a / b for a, b in zip(km_ts, sk_ts, strict=True))
    figs.append(Figure("GC-k-means / KMeans", ratio, "x", "<= 1 (+10% noise)", ratio <= 1.10))

    say("scale")
    sizes = [(3, 100, 33), (5, 300, 100), (10, 1000, 200)]
    eps, slots = (400, 100) if not quick else (5, 20)
    if quick:
        sizes = [(2, 50, 20), (3, 100, 33)]
    scale_reps = min(reps, 3)  # each run is seconds at the largest size
    for n, k, m in sizes:
        env, gens = _synthetic_env(n, k, m, slots)
        params = LearningParams(episodes=eps, slots_per_episode=slots)
        train_fast(env, params.model_copy(update={"episodes": 1}), exploration=gens)
        walls, cpus = [], []
        for _ in range(scale_reps):
            env, gens = _synthetic_env(n, k, m, slots)
            c0 = time.process_time()
            res = train_fast(env, params, exploration=gens)
            cpus.append(time.process_time() - c0)
            walls.append(res.wall_time_s)
        wall_s, cpu_s = statistics.median(walls), statistics.median(cpus)
        per_step_ns = wall_s / res.steps * 1e9
        figs.append(
            Figure(
                f"  N={n} K={k} M={m}: time per step (N*K = {n * k:,})",
                per_step_ns / 1e3,
                "us",
                "",
                None,
            )
        )
        figs.append(
            Figure(f"  N={n} K={k} M={m}: ns/step/(N*K)", per_step_ns / (n * k), "ns", "", None)
        )
        if (n, k, m) == (10, 1000, 200) or (quick and (n, k, m) == sizes[-1]):
            figs.append(
                Figure(
                    f"scale N={n} K={k} M={m}, {eps}x{slots} steps",
                    wall_s,
                    "s",
                    "< 3 s",
                    wall_s < 3.0,
                )
            )
            figs.append(Figure("  scale, CPU time", cpu_s, "s", "< 3 s", cpu_s < 3.0))

    say("fresh processes")
    child_sc = letter
    warm = _child(child_sc, cache_dir=None)
    figs.append(
        Figure(
            "first plan, fresh process, warm cache",
            warm["first_plan_s"],
            "s",
            "< 10 s",
            warm["first_plan_s"] < 10,
        )
    )
    figs.append(
        Figure(
            "  first plan, warm cache, CPU time", warm["cpu_s"], "s", "< 10 s", warm["cpu_s"] < 10
        )
    )
    figs.append(
        Figure(
            "peak RSS of a plan (subprocess)",
            warm["peak_rss_mb"],
            "MB",
            "< 300 MB",
            warm["peak_rss_mb"] < 300,
        )
    )
    if not quick:
        colds = []
        for _ in range(min(reps, 3)):  # each compiles everything (seconds)
            with tempfile.TemporaryDirectory(prefix="gcqap-numba-") as tmp:
                colds.append(_child(child_sc, cache_dir=tmp))
        cold_s = statistics.median(c["first_plan_s"] for c in colds)
        cold_cpu = statistics.median(c["cpu_s"] for c in colds)
        figs.append(
            Figure(
                "first plan, fresh process, empty cache (compiles)",
                cold_s,
                "s",
                "< 10 s",
                cold_s < 10,
            )
        )
        figs.append(
            Figure("  first plan, empty cache, CPU time", cold_cpu, "s", "< 10 s", cold_cpu < 10)
        )
    return figs


__all__ = ["run_benchmarks"]
