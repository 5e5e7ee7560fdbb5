from __future__ import annotations

import numpy as np
import pytest

from gcqap_mission import ConfigError, GeneratedUsers, Scenario, User
from gcqap_mission.condensation import (
    AnnealingCondenser,
    CandidateGrid,
    CondenseInput,
    KMeansCondenser,
    SnrRankCondenser,
    build_graph,
)
from gcqap_mission.condensation.base import weighted_sq_distortion
from gcqap_mission.condensation.snrp import snrp_scores


def _input(scenario: Scenario) -> CondenseInput:
    xy, pr = scenario.user_layout()
    return CondenseInput(
        grid=CandidateGrid.for_scenario(scenario), user_xy_m=xy, is_priority=pr, scenario=scenario
    )


def test_grid_centres_and_index_order():
    grid = CandidateGrid.for_scenario(Scenario())
    assert grid.size == 1600 and (grid.nx, grid.ny) == (40, 40)
    assert grid.points_m[0].tolist() == [12.5, 12.5]
    assert grid.points_m[1].tolist() == [37.5, 12.5]  # index = iy * nx + ix
    assert grid.points_m[40].tolist() == [12.5, 37.5]


def test_snrp_pinned_selection_on_a_small_case():
    # Two users: a priority one at (100, 100) and a normal one at (400, 100) in a 500 x 200 area, grid 100 m.
    sc = Scenario(
        width_m=500,
        height_m=200,
        grid_spacing_m=100.0,
        num_waypoints=3,
        num_uavs=1,
        users=(User(x_m=100, y_m=100, priority=True), User(x_m=400, y_m=100)),
        launch_points_m=((50.0, 50.0),),
    )
    data = _input(sc)
    cond = SnrRankCondenser(d_min_m=150.0).condense(data, budget=3, rng=np.random.default_rng(0))
    # Worked by hand: grid centres (50|150|...|450, 50|150), index iy * 5 + ix. The four centres
    # 70.7 m from the priority user tie on it; of those, 1 = (150, 50) and 6 = (150, 150) are
    # nearer the other user, so 1 comes first (stable order). At d_min = 150 m only two centres fit
    # (1 and 3 = (350, 50)): d_min shrinks to 135 m, and the restart keeps 1, then 5 = (50, 150)
    # (141 m from 1), then 7 = (250, 150) (141 m from 1, 200 m from 5).
    scores = snrp_scores(data, priority_weight=4.0)
    assert int(np.argmax(scores)) == cond.grid_indices[0]
    assert cond.grid_indices.tolist() == [1, 5, 7]
    again = SnrRankCondenser(d_min_m=150.0).condense(data, budget=3, rng=np.random.default_rng(99))
    assert again.grid_indices.tolist() == cond.grid_indices.tolist()


def test_snrp_keeps_spatial_diversity():
    data = _input(Scenario())
    cond = SnrRankCondenser().condense(data, budget=33, rng=np.random.default_rng(0))
    d = np.hypot(*(cond.points_m[:, None] - cond.points_m[None]).transpose(2, 0, 1))
    d[np.diag_indices(33)] = np.inf
    assert d.min() >= 150.0 * 0.9**cond.iterations - 1e-9


@pytest.mark.parametrize("cost", ["weighted", "geo", "snr"])
def test_annealing_improves_on_its_random_start_and_is_seeded(cost):
    sc = Scenario(grid_spacing_m=50.0)
    data = _input(sc)
    cond = AnnealingCondenser(cost=cost)
    a = cond.condense(data, budget=20, rng=np.random.default_rng(5))
    b = cond.condense(data, budget=20, rng=np.random.default_rng(5))
    assert a.grid_indices.tolist() == b.grid_indices.tolist() and a.cost == b.cost
    assert len(set(a.grid_indices.tolist())) == 20
    # Versus the random subset it started from (same first draw).
    start = np.random.default_rng(5).choice(data.grid.size, size=20, replace=False)
    from gcqap_mission.condensation.annealing import cost_matrix

    d, w = cost_matrix(data, cost, 4.0)
    assert a.cost < float(w @ d[:, start].min(axis=1))
    assert a.wall_time_s > 0


def test_weighted_annealing_beats_kmeans_on_user_distortion():
    # Priority-weighted user distortion is what GC-QAP optimises; k-means ignores users.
    data = _input(Scenario())
    w = data.user_weights(4.0)
    qap = AnnealingCondenser().condense(data, budget=33, rng=np.random.default_rng(0))
    km = KMeansCondenser().condense(data, budget=33, rng=np.random.default_rng(0))
    assert weighted_sq_distortion(data.user_xy_m, w, qap.points_m) < weighted_sq_distortion(
        data.user_xy_m, w, km.points_m
    )


def test_geo_annealing_is_competitive_with_kmeans_on_its_own_objective():
    data = _input(Scenario())
    qap = AnnealingCondenser(cost="geo").condense(data, budget=33, rng=np.random.default_rng(0))
    km = KMeansCondenser().condense(data, budget=33, rng=np.random.default_rng(0))
    assert qap.cost <= km.cost * 1.02


def test_kmeans_is_seeded():
    data = _input(Scenario(grid_spacing_m=50.0))
    a = KMeansCondenser().condense(data, budget=10, rng=np.random.default_rng(1))
    b = KMeansCondenser().condense(data, budget=10, rng=np.random.default_rng(1))
    assert np.array_equal(a.points_m, b.points_m)


@pytest.mark.parametrize("condenser", [KMeansCondenser(), SnrRankCondenser(), AnnealingCondenser()])
def test_budget_larger_than_grid_names_the_field(condenser):
    data = _input(Scenario(grid_spacing_m=250.0, users=GeneratedUsers(count=10)))
    with pytest.raises(ConfigError) as err:
        condenser.condense(data, budget=17, rng=np.random.default_rng(0))
    assert err.value.field == "num_waypoints"
    assert "16" in str(err.value)


def test_graph_edges_within_step_limit_and_stay():
    pts = np.array([[0.0, 0.0], [300.0, 0.0], [600.0, 0.0], [600.0, 299.9], [900.0, 299.9]])
    g = build_graph(pts, step_limit_m=300.0)
    assert (
        g.adjacency[0, 1] and g.adjacency[1, 2] and not g.adjacency[0, 2]
    )  # exactly 300 m is an edge
    assert g.adjacency[2, 3] and g.adjacency[3, 4] and not g.adjacency[2, 4]  # 300.0001 m is not
    assert all(g.adjacency[i, i] for i in range(5))
    assert g.neighbours(1).tolist() == [0, 1, 2]


def test_disconnected_graph_is_a_clear_error():
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [900.0, 900.0]])
    with pytest.raises(ConfigError) as err:
        build_graph(pts, step_limit_m=300.0)
    assert err.value.field == "v_max_m_s"
    assert "v_max_m_s" in str(err.value) and "2 parts" in str(err.value)
