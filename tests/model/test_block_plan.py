"""The block plan and the per-block noise (docs/MODEL.md (M19)-(M21)) by hand, and their bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from gcqap_mission import RadioParams, evaluate_uplink
from gcqap_mission.model.radio import _rb_blocks
from gcqap_mission.units import THERMAL_NOISE_DBM_HZ

# Two cells: UAV 0 serves users 0 and 1, UAV 1 serves users 2, 3 and 4.
SERVING = np.array([[0, 0, 1, 1, 1]])
KEYS = np.array([[0.9, 0.1, 0.5, 0.05, 0.7]])


@pytest.mark.parametrize(
    ("assignment", "blocks", "expected"),
    [
        ("lowest", 4, [1, 0, 1, 0, 2]),  # ranks by key inside each cell: 0, 1, ...
        ("lowest", 2, [1, 0, 1, 0, 0]),  # cell 1 reuses block 0 for its third user
        ("coordinated", 4, [1, 0, 3, 2, 0]),  # cell 1 continues where cell 0 ended, wraps at R
        ("coordinated", 8, [1, 0, 3, 2, 4]),  # room for everyone: no block shared
        ("random", 4, [3, 0, 2, 0, 3]),  # floor(u R): 3, 0 | 2, 0, 2 -> 3 (taken: next free)
        ("random", 2, [1, 0, 1, 0, 1]),  # cell 1's third user: every block used once, reuse 1
    ],
)
def test_block_of_each_user_by_hand(assignment, blocks, expected):
    got = _rb_blocks(SERVING, KEYS, 2, blocks, assignment=assignment)
    assert got.tolist() == [expected]


def test_priority_first_gives_priority_users_the_first_blocks():
    pr = np.array([True, False, False, False, True])
    got = _rb_blocks(SERVING, KEYS, 2, 4, assignment="lowest", is_priority=pr)
    # cell 0: user 0 (priority) before user 1; cell 1: user 4 (priority), then 3 and 2 by key
    assert got.tolist() == [[0, 1, 2, 1, 0]]


def test_random_blocks_are_distinct_inside_a_cell_until_the_band_is_used():
    rng = np.random.default_rng(1000)
    serving = rng.integers(0, 3, (200, 40))
    keys = rng.random((200, 40))
    block = _rb_blocks(serving, keys, 3, 50, assignment="random")
    for b in range(200):
        for cell in range(3):
            mine = block[b, serving[b] == cell]
            assert len(set(mine.tolist())) == mine.size
    # spread over the whole band, not the lowest blocks
    assert np.bincount(block.ravel(), minlength=50).min() > 0


def test_blocks_from_the_band_and_noise_per_block():
    radio = RadioParams(
        interference="rb", bandwidth_hz=18e6, block_bandwidth_hz=180e3, noise_figure_db=7.0
    )
    assert radio.blocks_for(100, 3) == 100  # independent of K and N
    assert radio.blocks_for(7, 12) == 100
    expected = THERMAL_NOISE_DBM_HZ + 10 * math.log10(180e3) + 7.0
    assert radio.noise_dbm_for(100, 3) == pytest.approx(expected)
    assert expected == pytest.approx(-114.42, abs=0.01)
    # without a noise figure: the letter's sigma^2 on every block
    assert RadioParams(interference="rb").noise_dbm_for(100, 3) == -90.0
    # full reuse: the user transmits over the whole band
    full = RadioParams(noise_figure_db=9.0)
    assert full.noise_dbm_for(100, 3) == pytest.approx(THERMAL_NOISE_DBM_HZ + 60.0 + 9.0)


def test_noise_limited_sinr_with_per_block_noise_by_hand():
    # One UAV right above one user: received P0 (alpha 1) over kTF on B / R.
    radio = RadioParams(
        interference="rb", bandwidth_hz=1e6, rb_count=10, noise_figure_db=5.0, p0_dbm=-100.0
    )
    rep = evaluate_uplink([[0.0, 0.0]], [[0.0, 0.0]], [True], params=radio)
    noise_dbm = THERMAL_NOISE_DBM_HZ + 10 * math.log10(1e5) + 5.0
    assert rep.sinr_db[0] == pytest.approx(-100.0 - noise_dbm)
    assert rep.rate_bps[0] == pytest.approx(1e5 * math.log2(1 + 10 ** ((-100.0 - noise_dbm) / 10)))


def test_two_cells_on_one_block_by_hand():
    # UAV 0 above user 0, UAV 1 above user 1, 300 m apart, |f|^2 = 1: under "lowest" both users
    # take block 0 and each is the other's only interferer; under "coordinated" they do not meet.
    radio = RadioParams(interference="rb", rb_count=2, p0_dbm=-80.0)
    uavs = [[0.0, 0.0], [300.0, 0.0]]
    users = [[0.0, 0.0], [300.0, 0.0]]
    lowest = evaluate_uplink(uavs, users, [False, False], params=radio)
    loss = lowest.path_loss_db
    # both users at P0 + L(own): the interferer's power at the other UAV is P0 + L_own - L_cross
    signal_dbm = -80.0
    interf_w = 10 ** ((-80.0 + loss[1, 1] - loss[0, 1] - 30) / 10)
    noise_w = 10 ** ((-90.0 - 30) / 10)
    sinr = 10 ** ((signal_dbm - 30) / 10) / (noise_w + interf_w)
    assert lowest.sinr_db[0] == pytest.approx(10 * math.log10(sinr))
    coordinated = evaluate_uplink(
        uavs,
        users,
        [False, False],
        params=radio.model_copy(update={"block_assignment": "coordinated"}),
    )
    assert coordinated.sinr_db[0] == pytest.approx(10.0)  # noise only: P0 - sigma^2


def test_new_fields_are_validated_and_left_out_of_the_json_at_their_defaults():
    assert set(RadioParams().model_dump(mode="json")) == set(RadioParams.model_fields) - {
        "block_bandwidth_hz",
        "noise_figure_db",
        "block_assignment",
        "priority_first",
        "p0_priority_offset_db",
    }
    with pytest.raises(ValidationError, match="block_assignment"):
        RadioParams(block_assignment="spread")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="noise_figure_db"):
        RadioParams(noise_figure_db=-3.0)
    with pytest.raises(ValidationError, match="block_bandwidth_hz"):
        RadioParams(block_bandwidth_hz=0.0)
