"""The radio plan: the settings an operator configures, decided with the placement.

docs/MODEL.md section 2b. The letter's problem (M10) minimises over the UAVs' positions *and* the
users' transmit powers (C5) with the altitude in the corridor (C4). The planner decides, beside the
placement, what an operator of an LTE-like uplink sets: the open-loop power control (P0 in 1 dB
steps in [-126, 24] dBm, alpha_OL from 3GPP's set), the block plan (the assignment rule and
whether priority users are ranked first) and the fleet's altitude. Settings the scenario does not
hand to the planner (:class:`~gcqap_mission.model.params.RadioPlanParams`) keep their values.

Every setting is scored by the letter's objective ``mu_pr P_pr + mu_nr P_nr`` of a static
placement on common draws with conditional outage probabilities (M12), the oracle's scoring
kernel: differences between settings are not fading noise.

- :func:`best_setting`: coordinate descent over the settings at one placement (P0 by a coarse
  grid and a 1 dB refinement for each alpha; then the block plan; then the altitude), repeated
  while it improves.
- :func:`proxy_placement`: a cheap placement to tune on before learning: greedy (each UAV in turn
  at the waypoint that lowers the objective most), then coordinate descent.
- :func:`decide_radio`: alternately the proxy placement and the setting, ``rounds`` times.

Stream: ``decide_radio`` draws ``standard_exponential((S, M, K))`` and ``random((S, K))`` (the
block-order keys, under "rb") from the generator it is given, once; nothing else.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from gcqap_mission._typing import BoolArray, FloatArray, IntArray
from gcqap_mission.condensation.graph import WaypointGraph
from gcqap_mission.learning.env import WaypointEnv
from gcqap_mission.learning.evaluate import (
    OracleResult,
    fading_rows,
    moving_user_tables,
    placement_descent,
    static_oracle,
)
from gcqap_mission.learning.fast import OracleScorer, SlotTables, block_orders, map_threads
from gcqap_mission.learning.radio_record import (
    RadioDecision,
    RadioSetting,
    apply_setting,
    given_setting,
)
from gcqap_mission.learning.training import Engine
from gcqap_mission.model.params import P0_UE_OFFSET_RANGE_DB, RadioParams, RadioPlanParams
from gcqap_mission.model.radio import path_loss_db, user_p0_dbm
from gcqap_mission.model.scenario import Scenario


def altitude_levels(
    min_alt_m: float, max_alt_m: float, step_m: float, given_m: float
) -> tuple[float, ...]:
    """The altitudes considered: the corridor in ``step_m`` steps from its floor, its ceiling, and
    the scenario's own altitude (ascending, each once)."""
    n = int(math.floor((max_alt_m - min_alt_m) / step_m + 1e-9))
    levels = {min_alt_m + i * step_m for i in range(n + 1)} | {max_alt_m, given_m}
    return tuple(sorted(v for v in levels if min_alt_m <= v <= max_alt_m and v > 0))


class SettingScorer:
    """The objective of placements at radio settings, on one set of common draws.

    Path-loss tables are built once per altitude; the scoring tables once per setting.
    """

    def __init__(
        self,
        points_m: FloatArray,
        user_xy_m: FloatArray,
        is_priority: BoolArray,
        radio: RadioParams,
        *,
        num_uavs: int,
        fading: FloatArray,
        keys: FloatArray | None,
    ) -> None:
        self.points_m = points_m
        self.user_xy_m = user_xy_m
        self.is_priority = np.ascontiguousarray(is_priority, dtype=np.bool_)
        self.base = radio
        self.num_uavs = num_uavs
        self.fading = np.ascontiguousarray(fading)
        self.keys = keys
        self._tables: dict[float, FloatArray] = {}
        self._scores: dict[tuple[RadioSetting, tuple[int, ...]], float] = {}
        self._fading_at: dict[tuple[int, ...], FloatArray] = {}
        self._loaded = False
        self._radio: dict[RadioSetting, RadioParams] = {}
        self.orders = block_orders(keys, user_xy_m.shape[0], radio.interference == "rb")
        self._power: dict[tuple[RadioSetting, tuple[int, ...]], float] = {}
        self.scored = 0

    def table(self, altitude_m: float) -> FloatArray:
        if altitude_m not in self._tables:
            self._tables[altitude_m] = path_loss_db(
                self.points_m, self.user_xy_m, altitude_m=altitude_m, params=self.base
            )
        return self._tables[altitude_m]

    def radio(self, setting: RadioSetting) -> RadioParams:
        if setting not in self._radio:
            self._radio[setting] = setting.radio(self.base)
        return self._radio[setting]

    def scorer(self, setting: RadioSetting, rows: IntArray | None = None) -> OracleScorer:
        """The scoring kernel's tables at ``setting``, for the waypoints ``rows`` (all: None)."""
        table = self.table(setting.altitude_m)
        if rows is not None:
            table = table[rows]
        radio = self.radio(setting)
        if not self._loaded:  # the first build loads (or compiles) the kernels
            OracleScorer.build(table, self.is_priority, radio, self.num_uavs)
            self._loaded = True
        return OracleScorer(SlotTables.build(table, self.is_priority, radio, self.num_uavs))

    def objective(self, setting: RadioSetting, placement: tuple[int, ...]) -> float:
        """The objective of one placement at ``setting``: the tables of its own waypoints only
        (the same floats as on the whole table: every entry is computed element by element)."""
        self.prefetch((setting,), placement)
        return self._scores[(setting, placement)]

    def prefetch(self, settings: Sequence[RadioSetting], placement: tuple[int, ...]) -> None:
        """Score ``placement`` at every setting not scored yet, spread over the kernel threads
        (:func:`~gcqap_mission.learning.fast.map_threads`): the values are those of one thread,
        and the count of settings scored is the same."""
        todo = [s for s in dict.fromkeys(settings) if (s, placement) not in self._scores]
        if not todo:
            return
        rows = np.array(placement, dtype=np.int64)
        if placement not in self._fading_at:
            draws = self.fading[:, fading_rows(rows, self.fading.shape[1]), :]
            self._fading_at[placement] = np.ascontiguousarray(draws)
        for s in todo:  # the shared caches are filled here, on the caller's thread
            self.table(s.altitude_m)
            self.radio(s)
        if not self._loaded:
            self.scorer(todo[0], rows)
        draws = self._fading_at[placement]
        tup = np.arange(rows.size, dtype=np.int64)[None]

        def score(setting: RadioSetting) -> float:
            scorer = OracleScorer(
                SlotTables.build(
                    self._tables[setting.altitude_m][rows],
                    self.is_priority,
                    self._radio[setting],
                    self.num_uavs,
                )
            )
            return float(scorer.samples(tup, draws, self.keys, orders=self.orders).mean())

        for s, value in zip(todo, map_threads(score, todo), strict=True):
            self._scores[(s, placement)] = value
        self.scored += len(todo)

    def rank(self, setting: RadioSetting, placement: tuple[int, ...]) -> tuple[float, float]:
        """The order settings are chosen by: the objective, then (among equal objectives, e.g.
        every user clear of outage) the lower mean transmit power, users at their nearest UAV."""
        key = (setting, placement)
        if key not in self._power:
            loss = self.table(setting.altitude_m)[np.array(placement, dtype=np.int64)].min(axis=0)
            radio = self.radio(setting)
            tx_dbm = np.minimum(
                radio.p_max_dbm,
                user_p0_dbm(radio, self.is_priority)
                + setting.alpha_ol * loss
                + 10.0 * np.log10(radio.resource_blocks),
            )
            self._power[key] = float(tx_dbm.mean())
        return (self.objective(setting, placement), self._power[key])

    def objectives(self, setting: RadioSetting, tuples: IntArray) -> FloatArray:
        """The objective of many placements at one setting (not cached)."""
        self.scored += tuples.shape[0]
        scorer = self.scorer(setting)
        return scorer.samples(tuples, self.fading, self.keys, orders=self.orders).mean(axis=1)


def p0_span(
    sc: SettingScorer, s: RadioSetting, placement: tuple[int, ...], lo: float, hi: float
) -> tuple[float, float]:
    """The P0 range where the setting's alpha changes anything at ``placement``.

    With ``PL_k`` a user's loss to its nearest UAV of the placement and ``d_k`` its P0 offset
    (the priority users' one, else 0), every P0 above ``P_max - min(alpha PL + d)`` puts every
    user at P_max (all the same setting), and below ``P_max - max(alpha PL + d) - 60 dB`` every
    user is 60 dB under P_max (hopeless): the grid stays between, within [lo, hi].
    """
    loss = sc.table(s.altitude_m)[np.array(placement, dtype=np.int64)].min(axis=0)
    reach = s.alpha_ol * loss + np.where(sc.is_priority, s.p0_priority_offset_db, 0.0)
    p_max = sc.base.p_max_dbm
    top = min(hi, math.ceil(p_max - float(reach.min())))
    bottom = max(lo, math.floor(p_max - float(reach.max()) - 60.0))
    return (bottom, top) if bottom <= top else (lo, hi)


def _p0_lines(
    sc: SettingScorer,
    settings: Sequence[RadioSetting],
    placement: tuple[int, ...],
    lo: float,
    hi: float,
) -> list[RadioSetting]:
    """The best P0 for each setting's alpha: a 6 dB grid over :func:`p0_span`, then 1 dB steps
    around its best (the 6 dB grid brackets a unimodal minimum within 3 dB), by
    :meth:`SettingScorer.rank`. The lines' grids are scored together, then their refinements."""
    spans: list[tuple[float, float]] = []
    grids: list[list[RadioSetting]] = []
    for s in settings:
        a, b = p0_span(sc, s, placement, lo, hi)
        p0s = np.arange(math.ceil(a), math.floor(b) + 1, 6.0)
        if p0s.size == 0 or p0s[-1] < math.floor(b):
            p0s = np.append(p0s, math.floor(b))
        spans.append((a, b))
        grids.append([replace(s, p0_dbm=float(p)) for p in p0s])
    sc.prefetch([c for grid in grids for c in grid], placement)
    fines: list[list[RadioSetting]] = []
    for line, (a, b) in zip(grids, spans, strict=True):
        best = min(line, key=lambda c: sc.rank(c, placement))
        steps = [best.p0_dbm + d for d in range(-3, 4) if a <= best.p0_dbm + d <= b]
        fines.append([replace(best, p0_dbm=float(p)) for p in steps])
    sc.prefetch([c for fine in fines for c in fine], placement)
    return [min(fine, key=lambda c: sc.rank(c, placement)) for fine in fines]


def best_setting(
    sc: SettingScorer,
    start: RadioSetting,
    placement: tuple[int, ...],
    params: RadioPlanParams,
    *,
    altitudes: tuple[float, ...],
    rb: bool,
) -> RadioSetting:
    """Coordinate descent over the decided settings at ``placement`` (see the module doc)."""
    cur = start
    cur_val = sc.rank(cur, placement)
    for _ in range(4):  # a sweep that changes nothing ends the descent
        before = cur
        if params.power_control:
            lines = [replace(cur, alpha_ol=float(alpha)) for alpha in params.alpha_choices]
            cands = _p0_lines(sc, lines, placement, params.p0_min_dbm, params.p0_max_dbm)
            cands.append(cur)
            cur = min(cands, key=lambda c: sc.rank(c, placement))
        if params.priority_power and sc.is_priority.any():
            lo, hi = P0_UE_OFFSET_RANGE_DB
            # two lines through the current setting: the offset with P0 held (the priority users'
            # target moves) and, when P0 is decided too, with P0 + offset held (the others' moves)
            top = cur.p0_dbm + cur.p0_priority_offset_db
            cands = [cur]
            for d in range(int(lo), int(hi) + 1):
                cands.append(replace(cur, p0_priority_offset_db=float(d)))
                if params.power_control and params.p0_min_dbm <= top - d <= params.p0_max_dbm:
                    cands.append(replace(cur, p0_dbm=top - d, p0_priority_offset_db=float(d)))
            sc.prefetch(cands, placement)
            # the offset is a lever between the classes: among equal objectives the one nearest
            # 0 (no difference between the classes where none pays), then the lower power (the
            # power tie-break alone, with every user clear of outage, would take the priority
            # users' margin down to 3GPP's -8 dB floor to save mean power)
            cur = min(
                cands,
                key=lambda c: (
                    sc.objective(c, placement),
                    abs(c.p0_priority_offset_db),
                    sc.rank(c, placement)[1],
                ),
            )
        if params.block_plan and rb:
            cands = [
                replace(cur, block_assignment=a, priority_first=pf)
                for a in params.assignments
                for pf in (False, True)
            ] + [cur]
            sc.prefetch(cands, placement)
            cur = min(cands, key=lambda c: sc.rank(c, placement))
        if params.altitude:
            cands = [replace(cur, altitude_m=h) for h in altitudes] + [cur]
            sc.prefetch(cands, placement)
            cur = min(cands, key=lambda c: sc.rank(c, placement))
        val = sc.rank(cur, placement)
        if cur == before or val >= cur_val:
            break
        cur_val = val
    return cur


def proxy_placement(
    sc: SettingScorer, setting: RadioSetting, num_waypoints: int
) -> tuple[int, ...]:
    """Greedy placement (UAV after UAV at the waypoint that lowers the objective most), then
    coordinate descent (each UAV moved to its best waypoint, the others held) until none moves."""
    n = sc.num_uavs
    chosen: list[int] = []
    for _ in range(n):
        free = np.array([w for w in range(num_waypoints) if w not in chosen], dtype=np.int64)
        trial = (
            np.column_stack([np.repeat([chosen], free.size, axis=0), free])
            if chosen
            else free[:, None]
        )
        vals = sc.objectives(setting, np.ascontiguousarray(trial, dtype=np.int64))
        chosen.append(int(free[int(np.argmin(vals))]))
    start = np.array(sorted(chosen), dtype=np.int64)
    start_val = sc.objective(setting, tuple(int(v) for v in start))
    cur, _, _ = placement_descent(
        lambda trial: sc.objectives(setting, trial), start, start_val, num_waypoints
    )
    return tuple(int(v) for v in cur)


def decided_names(params: RadioPlanParams, rb: bool) -> tuple[str, ...]:
    names = []
    if params.power_control:
        names.append("power_control")
    if params.priority_power:
        names.append("priority_power")
    if params.block_plan and rb:
        names.append("block_plan")
    if params.altitude:
        names.append("altitude")
    return tuple(names)


def decide_radio(
    points_m: FloatArray,
    user_xy_m: FloatArray,
    is_priority: BoolArray,
    radio: RadioParams,
    params: RadioPlanParams,
    *,
    num_uavs: int,
    altitude_m: float,
    corridor_m: tuple[float, float],
    rng: np.random.Generator,
) -> RadioDecision:
    """The radio plan for a scenario's waypoints and users (see the module doc)."""
    t0 = time.perf_counter()
    m, k = points_m.shape[0], user_xy_m.shape[0]
    rb = radio.interference == "rb"
    fading = rng.standard_exponential((params.samples, m, k))
    keys = rng.random((params.samples, k)) if rb else None
    sc = SettingScorer(
        points_m, user_xy_m, is_priority, radio, num_uavs=num_uavs, fading=fading, keys=keys
    )
    altitudes = altitude_levels(*corridor_m, params.altitude_step_m, altitude_m)
    given = given_setting(radio, altitude_m)
    setting = given
    placement = proxy_placement(sc, setting, m)
    for _ in range(params.rounds):
        setting = best_setting(sc, setting, placement, params, altitudes=altitudes, rb=rb)
        nxt = proxy_placement(sc, setting, m)
        if nxt == placement:
            break
        placement = nxt
    setting = best_setting(sc, setting, placement, params, altitudes=altitudes, rb=rb)
    return RadioDecision(
        setting=setting,
        decided=decided_names(params, rb),
        given=given,
        placement=placement,
        objective=sc.objective(setting, placement),
        objective_given=sc.objective(given, placement),
        settings_scored=sc.scored,
        wall_time_s=time.perf_counter() - t0,
    )


def joint_oracle(
    scenario: Scenario,
    graph: WaypointGraph,
    user_xy_m: FloatArray,
    is_priority: BoolArray,
    decision: RadioDecision,
    *,
    slots: int,
    rollouts: int,
    rng: np.random.Generator,
    engine: Engine = "fast",
    max_rounds: int = 3,
) -> tuple[OracleResult, RadioSetting]:
    """The oracle on the joint space (placement x radio setting), docs/MODEL.md section 5.

    From the plan's setting: the static oracle's best placement at the setting (screen, race),
    then the best setting at that placement on fresh draws (:func:`best_setting`), alternately,
    until the setting no longer lowers the objective at the oracle's placement (at most
    ``max_rounds`` placements). The last static oracle, at the
    last setting, is the result: its race, standard error and evaluation are the joint winner's.
    Stream: per round the static oracle's draws, then the setting search's ``(S, M, K)`` fading
    and ``(S, K)`` keys.
    """
    params = scenario.radio_plan
    if params is None:
        raise ValueError("the joint oracle needs the scenario's radio_plan")
    base = scenario.radio
    rb = base.interference == "rb"
    m, k = graph.size, user_xy_m.shape[0]
    altitudes = altitude_levels(
        scenario.min_alt_m, scenario.max_alt_m, params.altitude_step_m, decision.given.altitude_m
    )
    setting = decision.setting
    t0 = time.perf_counter()
    result: OracleResult | None = None
    result_setting = setting
    for _ in range(max_rounds):
        sc_at = apply_setting(scenario, setting)
        table = path_loss_db(graph.points_m, user_xy_m, altitude_m=setting.altitude_m, params=base)
        result = static_oracle(
            graph,
            table,
            is_priority,
            sc_at.radio,
            num_uavs=scenario.num_uavs,
            params=scenario.oracle,
            slots=slots,
            rollouts=rollouts,
            rng=rng,
            engine=engine,
            evaluation_table_db=moving_user_tables(sc_at, graph.points_m, slots),
        )
        result_setting = setting
        fading = rng.standard_exponential((params.samples, m, k))
        keys = rng.random((params.samples, k)) if rb else None
        sc = SettingScorer(
            graph.points_m,
            user_xy_m,
            is_priority,
            base,
            num_uavs=scenario.num_uavs,
            fading=fading,
            keys=keys,
        )
        nxt = best_setting(sc, setting, result.waypoints, params, altitudes=altitudes, rb=rb)
        now, then = sc.objective(setting, result.waypoints), sc.objective(nxt, result.waypoints)
        if then >= now - 1e-9 - 1e-6 * now:
            break  # no better setting at the oracle's placement: a new search would find it again
        setting = nxt
    assert result is not None  # max_rounds >= 1
    # on the round budget, a last better setting without its oracle placement is left out
    return replace(result, wall_time_s=time.perf_counter() - t0), result_setting


def _hops_to(env: WaypointEnv, goal: int) -> dict[int, int]:
    """Breadth-first hop counts over the env's feasible moves between ``goal`` and every
    waypoint (the moves are symmetric: the graph is undirected and "stay" is always one)."""
    hops, frontier = {goal: 0}, [goal]
    while frontier:
        nxt = []
        for v in frontier:
            for w in env.feasible(v):
                if int(w) not in hops:
                    hops[int(w)] = hops[v] + 1
                    nxt.append(int(w))
        frontier = nxt
    return hops


def fly_to(env: WaypointEnv, start: IntArray, target: tuple[int, ...], slots: int) -> IntArray:
    """(N, T + 1) paths from ``start`` to the waypoints of ``target``, held once reached.

    UAVs are matched to the target's waypoints to minimise the longest flight, then the total
    (every matching for N <= 7, else UAV after UAV to its nearest free waypoint); each flies a
    shortest path of feasible moves (ties to the lowest waypoint index).
    """
    n = len(start)
    to_goal = [_hops_to(env, int(w)) for w in target]
    far = env.graph.size + 1
    cost = [[to_goal[j].get(int(start[i]), far) for j in range(n)] for i in range(n)]
    if n <= 7:
        match = min(
            itertools.permutations(range(n)),
            key=lambda m: (
                max(cost[i][m[i]] for i in range(n)),
                sum(cost[i][m[i]] for i in range(n)),
                m,
            ),
        )
    else:
        free, chosen = set(range(n)), []
        for i in range(n):
            j = min(free, key=lambda j: (cost[i][j], j))
            chosen.append(j)
            free.discard(j)
        match = tuple(chosen)
    paths = np.empty((n, slots + 1), dtype=np.int64)
    for i in range(n):
        goal, back = int(target[match[i]]), to_goal[match[i]]
        cur = int(start[i])
        for t in range(slots + 1):
            paths[i, t] = cur
            if cur != goal:
                cur = min(
                    (int(w) for w in env.feasible(cur) if int(w) in back),
                    key=lambda w: (back[w], w),
                )
    return paths


def path_objective(sc: SettingScorer, setting: RadioSetting, paths: IntArray) -> float:
    """Mean of (M10) over slots 1..T of ``paths`` (N, T + 1), each slot's joint placement scored
    statically on the scorer's draws (its users do not move)."""
    slots = paths.shape[1] - 1
    total = 0.0
    for t in range(1, slots + 1):
        total += sc.objective(setting, tuple(sorted(int(v) for v in paths[:, t])))
    return total / slots


def choose_paths(
    env: WaypointEnv,
    learned: IntArray,
    start: IntArray,
    decision: RadioDecision,
    params: RadioPlanParams,
    *,
    rng: np.random.Generator,
) -> tuple[IntArray, bool]:
    """The learned trajectories, or flights to the radio plan's tuning placement held there when
    those earn a lower objective (:func:`path_objective` on fresh draws, independent of the search
    that found the placement). Independent learners end now and then with two UAVs on one
    waypoint, an equilibrium no single UAV leaves; the placement the setting was tuned at is a
    second candidate. Returns (paths, whether the flights to the placement were taken)."""
    m, k = env.graph.size, env.user_xy_m.shape[0]
    rb = env.radio.interference == "rb"
    sc = SettingScorer(
        env.graph.points_m,
        env.user_xy_m,
        env.is_priority,
        env.radio,
        num_uavs=env.num_uavs,
        fading=rng.standard_exponential((params.samples, m, k)),
        keys=rng.random((params.samples, k)) if rb else None,
    )
    flights = fly_to(env, start, decision.placement, learned.shape[1] - 1)
    if path_objective(sc, decision.setting, flights) < path_objective(
        sc, decision.setting, learned
    ):
        return flights, True
    return learned, False


__all__ = [
    "choose_paths",
    "fly_to",
    "joint_oracle",
    "path_objective",
    "SettingScorer",
    "altitude_levels",
    "best_setting",
    "decide_radio",
    "decided_names",
    "proxy_placement",
]
