"""The radio model against an independent scalar re-implementation and hand-worked edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission import RadioParams, evaluate_uplink
from gcqap_mission.errors import ConfigError

C = 299_792_458.0


def scalar_loss_db(ux, uy, kx, ky, h, p: RadioParams) -> float:
    d = math.sqrt((ux - kx) ** 2 + (uy - ky) ** 2 + h * h)
    theta = math.degrees(math.asin(h / d))
    plos = min(1.0, max(0.0, p.b1 * (theta - p.xi_deg))) ** p.b2
    if p.kappa_mixing == "linear":
        exc = 10 * math.log10(
            plos * 10 ** (p.kappa_los_db / 10) + (1 - plos) * 10 ** (p.kappa_nlos_db / 10)
        )
    else:
        exc = plos * p.kappa_los_db + (1 - plos) * p.kappa_nlos_db
    return (
        20 * math.log10(4 * math.pi * p.carrier_hz / C)
        + 10 * p.path_loss_exponent * math.log10(d)
        + exc
    )


def scalar_slot(uavs, users, prio, fading, h, p: RadioParams, blocks=None):
    """Straight loops over users, one at a time, as docs/MODEL.md reads."""
    n, k = len(uavs), len(users)
    L = [[scalar_loss_db(*uavs[i], *users[j], h, p) for j in range(k)] for i in range(n)]
    g = [[10 ** (-L[i][j] / 10) * fading[i][j] for j in range(k)] for i in range(n)]
    serving = []
    for j in range(k):
        best = 0
        for i in range(1, n):
            if g[i][j] > g[best][j]:
                best = i
        serving.append(best)
    tx_dbm = [
        min(
            p.p_max_dbm,
            p.p0_dbm + p.alpha_ol * L[serving[j]][j] + 10 * math.log10(p.resource_blocks),
        )
        for j in range(k)
    ]
    tx_w = [10 ** ((x - 30) / 10) for x in tx_dbm]
    noise_w = 10 ** ((p.noise_dbm - 30) / 10)
    sinr = []
    for i_user in range(k):
        n_srv = serving[i_user]
        interf = 0.0
        for j in range(k):
            if j == i_user:
                continue
            if blocks is None:
                if serving[j] != n_srv:
                    interf += tx_w[j] * g[n_srv][j]
            elif blocks[j] == blocks[i_user]:
                interf += tx_w[j] * g[n_srv][j]
        sinr.append(tx_w[i_user] * g[n_srv][i_user] / (noise_w + interf))
    thr = 10 ** (p.sinr_threshold_db / 10)
    outage = [s < thr for s in sinr]
    reward = []
    for i in range(n):
        served_pr = [j for j in range(k) if serving[j] == i and prio[j]]
        served_nr = [j for j in range(k) if serving[j] == i and not prio[j]]
        o_pr = sum(outage[j] for j in served_pr)
        o_nr = sum(outage[j] for j in served_nr)
        phi_pr = o_pr / len(served_pr) if served_pr else 0.0
        phi_nr = o_nr / len(served_nr) if served_nr else 0.0
        reward.append(-p.mu_pr * o_pr - p.mu_nr * o_nr - p.mu_pr * phi_pr - p.mu_nr * phi_nr)
    return L, serving, tx_dbm, sinr, outage, reward


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 4),
    k=st.integers(1, 12),
    seed=st.integers(0, 2**32 - 1),
    mixing=st.sampled_from(["linear", "db"]),
    h=st.floats(10, 300),
)
def test_matches_scalar_reimplementation(n, k, seed, mixing, h):
    rng = np.random.default_rng(seed)
    p = RadioParams(kappa_mixing=mixing)
    uavs = rng.uniform(0, 1000, (n, 2))
    users = rng.uniform(0, 1000, (k, 2))
    prio = rng.random(k) < 0.3
    fading = rng.standard_exponential((n, k))
    rep = evaluate_uplink(uavs, users, prio, params=p, fading=fading, altitude_m=h)
    L, serving, tx, sinr, outage, reward = scalar_slot(
        uavs.tolist(), users.tolist(), prio.tolist(), fading.tolist(), h, p
    )
    np.testing.assert_allclose(rep.path_loss_db, L, rtol=1e-12)
    assert rep.serving.tolist() == serving
    np.testing.assert_allclose(rep.tx_power_dbm, tx, rtol=1e-12)
    np.testing.assert_allclose(rep.sinr_db, 10 * np.log10(sinr), rtol=1e-9, atol=1e-9)
    assert rep.outage.tolist() == outage
    np.testing.assert_allclose(rep.reward, reward, rtol=1e-12)
    assert rep.outage_network == pytest.approx(np.mean(outage))
    if prio.any():
        assert rep.outage_priority == pytest.approx(
            np.mean([o for o, q in zip(outage, prio, strict=True) if q])
        )
    else:
        assert math.isnan(rep.outage_priority)


def test_free_space_reference_is_38_468_db():
    assert RadioParams().k0_db == pytest.approx(38.468, abs=5e-4)


def test_zenith_los_probability_clipped_to_one():
    # UAV straight above the user: theta = 90 deg, b1 (90 - 5) = 8.5 -> clipped to 1, pure LoS.
    rep = evaluate_uplink([[0.0, 0.0]], [[0.0, 0.0]], [False], altitude_m=100.0)
    expected = 38.46838 + 20 * math.log10(100.0) + 1.0  # K0 + 20 log10 h + kappa_LoS
    assert rep.path_loss_db[0, 0] == pytest.approx(expected, abs=1e-4)


def test_elevation_below_xi_is_pure_nlos():
    # 100 m up, 2000 m away: theta = 2.86 deg < xi = 5 -> P_LoS = 0, excess = kappa_NLoS.
    rep = evaluate_uplink([[0.0, 0.0]], [[2000.0, 0.0]], [False], altitude_m=100.0)
    d = math.hypot(2000.0, 100.0)
    assert rep.path_loss_db[0, 0] == pytest.approx(38.46838 + 20 * math.log10(d) + 20.0, abs=1e-4)


def test_power_capped_user():
    # Far user: P0 + L exceeds P_max = 23 dBm -> capped; near user follows the open-loop law.
    rep = evaluate_uplink([[0.0, 0.0]], [[0.0, 0.0], [5000.0, 0.0]], [False, False])
    near_l = rep.path_loss_db[0, 0]
    assert rep.tx_power_dbm[0] == pytest.approx(-80.0 + near_l)
    assert -80.0 + rep.path_loss_db[0, 1] > 23.0
    assert rep.tx_power_dbm[1] == 23.0


def test_empty_cell_has_zero_fraction_terms():
    # UAV 1 is far from everyone and serves nobody: phi = 0 and its reward is exactly 0.
    users = [[0.0, 0.0], [10.0, 0.0]]
    rep = evaluate_uplink([[0.0, 0.0], [9000.0, 9000.0]], users, [True, False])
    assert rep.serving.tolist() == [0, 0]
    assert rep.reward[1] == 0.0


def test_colocated_uavs_tie_to_lowest_index():
    rep = evaluate_uplink(
        [[500.0, 500.0], [500.0, 500.0]], [[400.0, 450.0], [600.0, 700.0]], [False, True]
    )
    assert rep.serving.tolist() == [0, 0]


def test_single_user_noise_limited_sinr_by_hand():
    # One UAV, one user right below: received = P0 + alpha L - L = P0 (alpha_OL = 1) -> SINR = P0 - noise = 10 dB.
    rep = evaluate_uplink([[0.0, 0.0]], [[0.0, 0.0]], [True])
    assert rep.sinr_db[0] == pytest.approx(10.0)
    assert not rep.outage[0]
    assert rep.reward.tolist() == [0.0]
    assert rep.rate_bps[0] == pytest.approx(1e6 * math.log2(11.0))


def test_outage_threshold_is_strict():
    # SINR exactly at threshold is not outage: set gamma_th to the achieved 10 dB.
    rep = evaluate_uplink(
        [[0.0, 0.0]], [[0.0, 0.0]], [True], params=RadioParams(sinr_threshold_db=10.0)
    )
    assert rep.sinr_db[0] == pytest.approx(10.0)
    # Hand SINR is 10**(1.0) within rounding; an SINR below by a hair is outage, above is not.
    low = evaluate_uplink(
        [[0.0, 0.0]], [[0.0, 0.0]], [True], params=RadioParams(sinr_threshold_db=10.0 + 1e-9)
    )
    assert low.outage[0]
    high = evaluate_uplink(
        [[0.0, 0.0]], [[0.0, 0.0]], [True], params=RadioParams(sinr_threshold_db=10.0 - 1e-9)
    )
    assert not high.outage[0]


def test_full_reuse_default_puts_nearly_everyone_in_outage():
    # docs/MODEL.md's known fact: with the letter's defaults (100 users at once) almost every user is in outage.
    rng = np.random.default_rng(1)
    users = rng.uniform(0, 1000, (100, 2))
    prio = np.arange(100) < 20
    uavs = np.array([[250.0, 250.0], [750.0, 250.0], [500.0, 750.0]])
    outs = [
        evaluate_uplink(uavs, users, prio, fading=rng.standard_exponential((3, 100))).outage_network
        for _ in range(20)
    ]
    assert np.mean(outs) > 0.85


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 3), k=st.integers(2, 10), seed=st.integers(0, 2**32 - 1))
def test_rb_option_matches_scalar(n, k, seed):
    rng = np.random.default_rng(seed)
    p = RadioParams(interference="rb", rb_count=2)
    uavs = rng.uniform(0, 1000, (n, 2))
    users = rng.uniform(0, 1000, (k, 2))
    prio = rng.random(k) < 0.3
    fading = rng.standard_exponential((n, k))
    rep = evaluate_uplink(uavs, users, prio, params=p, fading=fading)
    # Blocks in index order within each cell (rng=None): block = rank in cell mod R.
    blocks = [0] * k
    for i in range(n):
        members = [j for j in range(k) if rep.serving[j] == i]
        for r, j in enumerate(members):
            blocks[j] = r % 2
    _, serving, _, sinr, outage, reward = scalar_slot(
        uavs.tolist(), users.tolist(), prio.tolist(), fading.tolist(), 100.0, p, blocks
    )
    assert rep.serving.tolist() == serving
    np.testing.assert_allclose(rep.sinr_db, 10 * np.log10(sinr), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(rep.rate_bps, 0.5e6 * np.log2(1 + np.array(sinr)), rtol=1e-7)
    assert rep.outage.tolist() == outage
    np.testing.assert_allclose(rep.reward, reward)


def test_rb_relieves_interference_compared_with_full_reuse():
    rng = np.random.default_rng(3)
    users = rng.uniform(0, 1000, (100, 2))
    prio = np.arange(100) < 20
    uavs = np.array([[250.0, 250.0], [750.0, 250.0], [500.0, 750.0]])
    full = [
        evaluate_uplink(uavs, users, prio, fading=f).outage_network
        for f in rng.standard_exponential((10, 3, 100))
    ]
    rb = [
        evaluate_uplink(
            uavs, users, prio, fading=f, params=RadioParams(interference="rb"), rng=rng
        ).outage_network
        for f in rng.standard_exponential((10, 3, 100))
    ]
    assert np.mean(rb) < np.mean(full) - 0.2


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"uav_xy_m": [[0, 0, 0]]}, "uav_xy_m"),
        ({"is_priority": [True, False]}, "is_priority"),
        ({"fading": [[1.0, 1.0]]}, "fading"),
        ({"fading": [[-1.0]]}, "fading"),
        ({"altitude_m": 0.0}, "altitude_m"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    args = {"uav_xy_m": [[0.0, 0.0]], "user_xy_m": [[1.0, 1.0]], "is_priority": [False]}
    extra = {k: v for k, v in kwargs.items() if k not in args}
    args.update({k: v for k, v in kwargs.items() if k in args})
    with pytest.raises(ConfigError) as err:
        evaluate_uplink(args["uav_xy_m"], args["user_xy_m"], args["is_priority"], **extra)
    assert err.value.field == field


def test_radio_params_are_frozen_and_validated():
    p = RadioParams()
    with pytest.raises(ValueError, match="frozen"):
        p.b1 = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="alpha_ol"):
        RadioParams(alpha_ol=1.5)
    with pytest.raises(ValueError):
        RadioParams(unknown=1)  # type: ignore[call-arg]
