"""The radio plan: the settings the planner decides with the placement (docs/MODEL.md 2b)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from gcqap_mission import Scenario
from gcqap_mission.learning.fast import SlotTables
from gcqap_mission.learning.radio_plan import (
    SettingScorer,
    altitude_levels,
    best_setting,
    p0_span,
)
from gcqap_mission.learning.radio_record import RadioSetting
from gcqap_mission.model.params import ALPHA_CHOICES, RadioParams, RadioPlanParams
from gcqap_mission.model.radio import evaluate_uplink, path_loss_db
from gcqap_mission.plan_file import Plan, plans_equal
from gcqap_mission.planner import plan
from gcqap_mission.presets import preset_scenario
from gcqap_mission.units import dbm_to_w

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
SMALL = {
    "users": {"count": 40, "priority_fraction": 0.2, "seed": 3},
    "num_waypoints": 16,
    "v_max_m_s": 20.0,
    "grid_spacing_m": 50.0,
    "learning": {"episodes": 30, "slots_per_episode": 20, "eval_rollouts": 4},
    "oracle": {"fading_samples": 16, "race_candidates": 8, "race_samples": 64},
}


def _small_world(seed: int, k: int = 24, m: int = 8):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 600, (m, 2))
    users = rng.uniform(0, 600, (k, 2))
    is_pr = rng.random(k) < 0.3
    return rng, points, users, is_pr


@pytest.mark.parametrize(
    ("seed", "assignments"), [(1000, ("random", "coordinated")), (1001, ("random",))]
)
def test_the_search_recovers_the_brute_force_best_setting(seed, assignments):
    """At a fixed placement the coordinate descent finds the setting a brute force over the whole
    grid (every P0 in 1 dB steps, every alpha, block plan and altitude) finds best."""
    rng, points, users, is_pr = _small_world(seed)
    # rb_count 12 < K: cells share blocks, so the block plan and the power both matter
    radio = RadioParams(interference="rb", rb_count=12, mu_pr=40.0)
    params = RadioPlanParams(
        assignments=assignments, altitude_step_m=35.0, samples=16, priority_power=False
    )
    fading = rng.standard_exponential((16, points.shape[0], users.shape[0]))
    keys = rng.random((16, users.shape[0]))
    sc = SettingScorer(points, users, is_pr, radio, num_uavs=2, fading=fading, keys=keys)
    placement = (1, 5)
    altitudes = altitude_levels(50.0, 120.0, 35.0, 100.0)
    start = RadioSetting(-80.0, 1.0, "random", False, 100.0)
    found = best_setting(sc, start, placement, params, altitudes=altitudes, rb=True)
    best = math.inf
    for alpha, assign, pf, h in itertools.product(
        ALPHA_CHOICES, assignments, (False, True), altitudes
    ):
        probe = RadioSetting(0.0, alpha, assign, pf, h)
        lo, hi = p0_span(sc, probe, placement, -126.0, 24.0)
        for p0 in range(int(lo), int(hi) + 1):
            s = RadioSetting(float(p0), alpha, assign, pf, h)
            best = min(best, sc.objective(s, placement))
    assert sc.objective(found, placement) == pytest.approx(best, abs=1e-12)
    assert sc.objective(found, placement) < sc.objective(start, placement)


@pytest.mark.parametrize("seed", [1003, 1004])
def test_the_search_recovers_the_brute_force_best_priority_offset(seed):
    """With the priority users' UE-specific P0 offset decided too, the descent finds the best
    (P0, offset) pair of a brute force over both grids (alpha, blocks and altitude held)."""
    rng, points, users, is_pr = _small_world(seed)
    radio = RadioParams(interference="rb", rb_count=12, mu_pr=40.0)
    params = RadioPlanParams(alpha_choices=(0.8,), block_plan=False, altitude=False, samples=16)
    fading = rng.standard_exponential((16, points.shape[0], users.shape[0]))
    keys = rng.random((16, users.shape[0]))
    sc = SettingScorer(points, users, is_pr, radio, num_uavs=2, fading=fading, keys=keys)
    placement = (1, 5)
    start = RadioSetting(-80.0, 0.8, "random", False, 100.0)
    found = best_setting(sc, start, placement, params, altitudes=(100.0,), rb=True)
    best = math.inf
    for d in range(-8, 8):
        probe = RadioSetting(0.0, 0.8, "random", False, 100.0, float(d))
        lo, hi = p0_span(sc, probe, placement, -126.0, 24.0)
        for p0 in range(int(lo), int(hi) + 1):
            best = min(best, sc.objective(replace(probe, p0_dbm=float(p0)), placement))
    assert sc.objective(found, placement) == pytest.approx(best, abs=1e-12)


def test_the_priority_offset_stays_at_zero_where_it_buys_no_outage():
    """With every user clear of outage (coordinated blocks, K <= R) the classes need no power
    difference: the plan keeps the offset at 0 rather than trading the priority users' margin
    for mean power. Where blocks collide the offset is decided and pays."""
    coordinated = plan(preset_scenario("operational", SMALL), scheme="qap", seed=1000)
    assert coordinated.radio_plan is not None and coordinated.radio_plan.objective == 0.0
    assert coordinated.scenario.radio.p0_priority_offset_db == 0.0
    random_blocks = {**SMALL, "radio_plan": {"assignments": ["random"]}}
    collide = plan(preset_scenario("operational", random_blocks), scheme="qap", seed=1000)
    record = collide.radio_plan
    assert record is not None and record.objective > 0.0
    offset = collide.scenario.radio.p0_priority_offset_db
    assert offset != 0.0
    # on fresh draws, at the tuning placement, the decided offset still beats no offset
    rng = np.random.default_rng(7)
    pts, users = collide.waypoints_m, collide.user_xy_m
    sc = SettingScorer(
        pts,
        users,
        collide.is_priority,
        collide.scenario.radio,
        num_uavs=collide.scenario.num_uavs,
        fading=rng.standard_exponential((256, pts.shape[0], users.shape[0])),
        keys=rng.random((256, users.shape[0])),
    )
    at_zero = replace(record.setting, p0_priority_offset_db=0.0)
    assert sc.objective(record.setting, record.placement) < sc.objective(at_zero, record.placement)


def test_the_priority_offset_moves_only_the_priority_users_power():
    """(M27): a priority user's open-loop power is P0 + offset + alpha PL, the others' P0 + alpha
    PL, both capped at P_max; the kernels' tables and the numpy reference agree."""
    users = np.array([[0.0, 0.0], [300.0, 0.0], [600.0, 0.0]])
    is_pr = np.array([True, False, True])
    radio = RadioParams(p0_dbm=-100.0, alpha_ol=1.0, p0_priority_offset_db=6.0)
    pl = path_loss_db(np.array([[0.0, 0.0]]), users, altitude_m=100.0, params=radio)[0]
    want = np.minimum(23.0, -100.0 + pl + np.where(is_pr, 6.0, 0.0))
    tables = SlotTables.build(pl[None], is_pr, radio, 1)
    np.testing.assert_array_equal(tables.tx_w[0], dbm_to_w(want))
    report = evaluate_uplink(np.array([[0.0, 0.0]]), users, is_pr, altitude_m=100.0, params=radio)
    np.testing.assert_array_equal(report.tx_power_dbm, want)
    plain = RadioParams(p0_dbm=-100.0, alpha_ol=1.0)
    assert plain.model_dump() == RadioParams().model_copy(update={"p0_dbm": -100.0}).model_dump()
    assert "p0_priority_offset_db" not in plain.model_dump_json()
    with pytest.raises(ValidationError, match="p0_priority_offset_db"):
        RadioParams(p0_priority_offset_db=8.0)


def test_the_p0_span_leaves_out_only_settings_equal_to_its_ends():
    rng, points, users, is_pr = _small_world(1002)
    radio = RadioParams(interference="rb", rb_count=30)
    fading = rng.standard_exponential((8, points.shape[0], users.shape[0]))
    keys = rng.random((8, users.shape[0]))
    sc = SettingScorer(points, users, is_pr, radio, num_uavs=2, fading=fading, keys=keys)
    s = RadioSetting(0.0, 0.8, "random", False, 100.0)
    lo, hi = p0_span(sc, s, (0, 3), -126.0, 24.0)
    top = RadioSetting(hi, 0.8, "random", False, 100.0)
    above = RadioSetting(min(24.0, hi + 10.0), 0.8, "random", False, 100.0)
    assert sc.objective(top, (0, 3)) == sc.objective(above, (0, 3))  # everyone at P_max


def test_operational_plans_decide_their_radio_plan_and_fly_it():
    p = plan(preset_scenario("operational", SMALL), scheme="qap", seed=1000, oracle=False)
    d = p.radio_plan
    assert d is not None
    assert set(d.decided) == {"power_control", "priority_power", "block_plan", "altitude"}
    sc = p.scenario
    # the plan's scenario holds the decided values: evaluation, missions and re-plans use them
    assert sc.radio.p0_dbm == d.setting.p0_dbm and sc.radio.alpha_ol == d.setting.alpha_ol
    assert sc.radio.block_assignment == d.setting.block_assignment
    assert sc.altitude_m == d.setting.altitude_m
    assert sc.min_alt_m <= sc.altitude_m <= sc.max_alt_m
    assert -126 <= sc.radio.p0_dbm <= 24 and sc.radio.alpha_ol in ALPHA_CHOICES
    assert d.objective <= d.objective_given
    # the same scenario and seed, the same plan, bit for bit; the file round-trips
    again = plan(preset_scenario("operational", SMALL), scheme="qap", seed=1000, oracle=False)
    assert plans_equal(p, again)
    back = Plan.from_json(p.to_json())
    assert back.radio_plan == p.radio_plan and plans_equal(p, back)
    from gcqap_mission.mission.convert import plan_to_missions

    missions = plan_to_missions(p)
    for m in missions:
        assert {round(it.z, 3) for it in m.waypoints} == {round(sc.altitude_m, 3)}


def test_the_oracle_flown_from_the_launch_points_is_evaluated_like_the_plan():
    from gcqap_mission.learning.evaluate import evaluate_paths, start_waypoints
    from gcqap_mission.learning.radio_plan import fly_to
    from gcqap_mission.learning.radio_record import apply_setting
    from gcqap_mission.planner import condense, training_env
    from gcqap_mission.rng import generator, streams

    scenario = preset_scenario("operational", {**SMALL, "radio_plan": {"assignments": ["random"]}})
    p = plan(scenario, scheme="qap", seed=1002, oracle=True)
    d = p.radio_plan
    assert d is not None and p.oracle is not None and d.oracle_flown is not None
    assert plan(scenario, scheme="qap", seed=1002, oracle=False).radio_plan.oracle_flown is None
    # by hand: the flight from the launch waypoints to the oracle's placement, then held there,
    # at the oracle's setting, on the plan's own evaluation draws
    prep = condense(scenario, scheme="qap", seed=1002)
    at = apply_setting(scenario, d.oracle_setting)
    env, _ = training_env(at, prep, seed=1002)
    start = start_waypoints(prep.graph, at.launch_points())
    slots = at.learning.slots_per_episode
    paths = fly_to(env, start, p.oracle.waypoints, slots)
    assert sorted(paths[:, -1].tolist()) == sorted(p.oracle.waypoints)
    assert paths[:, 0].tolist() == start.tolist()
    table = path_loss_db(
        prep.graph.points_m, prep.user_xy_m, altitude_m=at.altitude_m, params=at.radio
    )
    expected = evaluate_paths(
        paths,
        table,
        prep.is_priority,
        at.radio,
        rollouts=at.learning.eval_rollouts,
        rng=generator(streams(1002)["evaluation"]),
    )
    assert d.oracle_flown == expected
    assert any("oracle flown" in q for q, _ in d.rows())
    assert Plan.from_json(p.to_json()).radio_plan == d  # kept in the plan file


def test_an_operator_fixes_a_setting_and_the_planner_plans_the_rest():
    fixed = preset_scenario(
        "operational",
        {
            **SMALL,
            "radio": {"p0_dbm": -70.0, "alpha_ol": 0.8},
            "radio_plan": {"power_control": False},
        },
    )
    p = plan(fixed, scheme="qap", seed=1001, oracle=False)
    assert p.radio_plan is not None
    assert p.radio_plan.decided == ("priority_power", "block_plan", "altitude")
    assert (p.scenario.radio.p0_dbm, p.scenario.radio.alpha_ol) == (-70.0, 0.8)


def test_the_letter_plans_what_it_planned_before_the_radio_plan():
    old = Plan.load(FIXTURES / "plan-before-radio-plan-letter.json")
    assert old.radio_plan is None
    new = plan(preset_scenario("letter", SMALL), scheme="qap", seed=5, oracle=True)
    assert new.radio_plan is None
    assert plans_equal(old, new)
    assert new.plan_id == old.plan_id


def test_letter_rb_is_the_earlier_operational_model():
    """letter-rb is the earlier operational scenario field for field, and its oracle (placements of
    distinct waypoints) finds the same placement with the same race, bit for bit. Its learned plans
    differ where the learner scored two UAVs on one waypoint: that scoring gave both one fading row
    (tests/learning/test_expected.py::test_co_located_uavs_are_scored_as_two_uavs)."""
    old = Plan.load(FIXTURES / "plan-before-radio-plan-operational.json")
    new = plan(preset_scenario("letter-rb", SMALL), scheme="qap", seed=5, oracle=True)
    assert new.scenario.model_copy(update={"preset": "operational"}) == old.scenario
    assert new.oracle is not None and old.oracle is not None
    for field in ("waypoints", "objective", "objective_se", "runner_up_gap", "evaluation"):
        assert getattr(new.oracle, field) == getattr(old.oracle, field), field
    assert np.array_equal(new.waypoints_m, old.waypoints_m)


# The content ids these files had when they were written: a scenario field added later must
# leave the JSON of scenarios without it unchanged (``exclude_if``), or every stored plan and
# every lineage that names one would change its id.
_FIXTURE_IDS = {
    "letter": "c3ddb4e9426a547c314e23094542876f87212dd0e20d050824f876b56303863e",
    "operational": "773d1ff75e170df87badfcad9bbc56bf012de534a3762513c9211cd5ee768823",
}


def test_plan_files_of_the_previous_version_still_load():
    for name in ("letter", "operational"):
        p = Plan.load(FIXTURES / f"plan-before-radio-plan-{name}.json")
        assert p.radio_plan is None and p.oracle is not None
        assert isinstance(p.scenario, Scenario)
        assert p.plan_id == _FIXTURE_IDS[name]
